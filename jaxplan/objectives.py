"""The three objectives of the paper (eqs. (11)-(13)) for a piecewise-quintic :class:`Plan`.

Layer 4 (docs/design.md, "Layers"; beside ``trajectory``): imports the robot, dynamics and
trajectory layers.

- S1 (eq. 11), :func:`total_time`: the sum of the segment durations. The printed sum
  ``sum_{i=0}^{1} (t_{i+1} - t_i)`` is read as the sum over all segments (docs/design.md,
  "Reading the paper").
- S2 (eq. 12), :func:`energy`: ``integral |tau . qd| dt`` (total absolute mechanical power) with
  tau from the MJX inverse dynamics of :mod:`jaxplan.dynamics`; ``per_joint=True`` gives
  ``integral sum_j |tau_j qd_j| dt`` instead (the variant cuRobo reports; it counts regenerative
  joints as spending energy). Torques are computed at a static number of Gauss-Legendre nodes
  per segment; the kink of |.| where the power changes sign is resolved on a fine grid of the
  interpolated power (see :func:`energy`; plain Gauss-Legendre is ``method="gauss"``).
- S3 (eq. 13), :func:`jerk_rms`: ``sum_j sqrt(1/T integral_0^T qddd_j^2 dt)`` with T the total
  duration; exact, since the jerk of a quintic is a quadratic whose square integrates in closed
  form. The printed index runs over n = 1..N with J_i inside; read as a sum over the joints.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import dynamics
from jaxplan._precision import einsum, mm
from jaxplan.robot import Robot
from jaxplan.trajectory import Plan, sample_normalised

Array = jax.Array

DEFAULT_ENERGY_NODES = 8  # inverse-dynamics nodes per segment (errors: experiments/bench_evaluate.py)
DEFAULT_ENERGY_FINE = 32  # sub-intervals per segment on which |power| is resolved (even)


def total_time(plan: Plan) -> Array:
    """S1 (eq. 11): total duration of the plan (s), ``()``."""
    return plan.duration


@functools.lru_cache(maxsize=None)
def gauss_legendre(num_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on ``[0, 1]`` (host numpy, cached per count).

    Args:
        num_nodes: number of nodes n >= 1 (exact for polynomials of degree 2n - 1).

    Returns:
        ``(s (n,), w (n,))`` with ``sum(w) = 1``.
    """
    if int(num_nodes) < 1:
        raise ValueError(f"num_nodes must be a positive integer, got {num_nodes}")
    x, w = np.polynomial.legendre.leggauss(int(num_nodes))
    return 0.5 * (x + 1.0), 0.5 * w


@functools.lru_cache(maxsize=None)
def _lagrange_matrix(num_nodes: int, num_fine: int) -> np.ndarray:
    """``(m+1, n)``: values at ``linspace(0, 1, m+1)`` of the Lagrange basis on the GL nodes."""
    s, _ = gauss_legendre(num_nodes)
    x = np.linspace(0.0, 1.0, num_fine + 1)
    L = np.ones((x.size, s.size))
    for j in range(s.size):
        for k in range(s.size):
            if k != j:
                L[:, j] *= (x - s[k]) / (s[j] - s[k])
    return L


def abs_integral(p: Array, h) -> Array:
    """Integral of |p| from samples ``p (..., m+1)`` at spacing h (m even) -> ``(...)``.

    Pairs of sub-intervals on which p keeps its sign use Simpson's rule (error O(h^4)); a pair
    where p changes sign is integrated as piecewise linear with its zero crossing exact (on a
    sub-interval from a to b of opposite signs: ``h (a^2 + b^2) / (2 (|a| + |b|))``).
    """
    a, b = p[..., :-1], p[..., 1:]
    s = jnp.abs(a) + jnp.abs(b)
    cross = h * (a * a + b * b) / (2.0 * jnp.where(s > 0.0, s, 1.0))
    linear = jnp.where(a * b >= 0.0, 0.5 * h * s, cross)  # (..., m)
    linear_pairs = linear[..., 0::2] + linear[..., 1::2]
    p0, p1, p2 = p[..., 0:-1:2], p[..., 1::2], p[..., 2::2]
    same = (p0 * p1 >= 0.0) & (p1 * p2 >= 0.0) & (p0 * p2 >= 0.0)
    simpson = h / 3.0 * jnp.abs(p0 + 4.0 * p1 + p2)
    return jnp.sum(jnp.where(same, simpson, linear_pairs), axis=-1)


def power_at(robot: Robot, plan: Plan, s, *, per_joint: bool = False) -> tuple[Array, Array]:
    """Mechanical power at normalised times ``s`` of every segment.

    Args:
        robot: the robot whose MJX inverse dynamics gives tau.
        plan: a :class:`Plan` with K segments.
        s: ``(n,)`` normalised times in ``[0, 1]``.
        per_joint: ``False``: ``|tau . qd|``; ``True``: ``sum_j |tau_j qd_j|``.

    Returns:
        ``(t (K, n), P (K, n))``: absolute times (s) and power (W).
    """
    t, (q, qd, qdd, _) = sample_normalised(plan, s)
    return t, dynamics.power(robot, q, qd, qdd, per_joint=per_joint)


def energy(robot: Robot, plan: Plan, num_nodes: int = DEFAULT_ENERGY_NODES, *,
           per_joint: bool = False, method: str = "interp",
           num_fine: int = DEFAULT_ENERGY_FINE) -> Array:
    """S2 (eq. 12): energy ``integral_0^T |tau . qd| dt`` (J), from n inverse-dynamics calls per segment.

    The torques are smooth along a segment but the power's absolute value has a kink wherever
    ``tau . qd`` changes sign, which plain Gauss-Legendre quadrature of ``|P|`` resolves only
    algebraically (about 0.5 % error at 8 nodes, 1e-3 at 32 on random plans). Two methods:

    - ``"interp"`` (default): tau from MJX at the n Gauss-Legendre nodes of each segment, its
      degree n-1 interpolant (spectrally accurate: tau is smooth) evaluated on ``num_fine + 1``
      uniform points, times the exact quintic qd there; ``|P|`` is then integrated by Simpson's
      rule where P keeps its sign and as piecewise linear with the zero crossing exact where it
      does not (:func:`abs_integral`). The dynamics cost is that of n nodes; the fine grid
      costs a small matrix product.
    - ``"gauss"``: ``E = sum_k T_k sum_i w_i |P(s_i T_k)|``, plain Gauss-Legendre.

    Args:
        robot: the robot (MJX inverse dynamics; call under ``jax.jit``).
        plan: a :class:`Plan`.
        num_nodes: Gauss-Legendre (inverse-dynamics) nodes per segment (static).
        per_joint: use ``sum_j |tau_j qd_j|`` instead of ``|tau . qd|``.
        method: ``"interp"`` or ``"gauss"`` (static).
        num_fine: sub-intervals per segment of the ``"interp"`` method (static, even).

    Returns:
        ``()`` energy (J).
    """
    s, w = gauss_legendre(num_nodes)
    if method == "gauss":
        _, P = power_at(robot, plan, s, per_joint=per_joint)
        return jnp.sum(plan.durations * mm(P, jnp.asarray(w, dtype=P.dtype)))
    if method != "interp":
        raise ValueError(f"energy method must be 'interp' or 'gauss', got {method!r}")
    if num_fine < 2 or num_fine % 2:
        raise ValueError(f"num_fine must be an even integer >= 2, got {num_fine}")
    _, (q, qd, qdd, _) = sample_normalised(plan, s)
    tau = dynamics.inverse_dynamics(robot, q, qd, qdd)  # (K, n, J)
    L = jnp.asarray(_lagrange_matrix(num_nodes, num_fine), dtype=tau.dtype)
    tau_fine = einsum("mn,knj->kmj", L, tau)
    _, (_, qd_fine, _, _) = sample_normalised(plan, jnp.linspace(0.0, 1.0, num_fine + 1))
    p = tau_fine * qd_fine  # (K, m+1, J)
    if per_joint:
        per_seg = jnp.sum(abs_integral(jnp.moveaxis(p, -1, -2), 1.0 / num_fine), axis=-1)
    else:
        per_seg = abs_integral(jnp.sum(p, axis=-1), 1.0 / num_fine)
    return jnp.sum(plan.durations * per_seg)


def _safe_sqrt(x: Array) -> Array:
    positive = x > 0.0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def jerk_sq_integral(plan: Plan) -> Array:
    """``integral qddd_j^2 dt`` over each segment, exact (rad^2/s^5), ``(K, J)``.

    The jerk of segment k is ``c0 + c1 tau + c2 tau^2`` with ``c0 = 6 a3, c1 = 24 a4, c2 = 60 a5``;
    its square integrates to ``c0^2 T + c0 c1 T^2 + (c1^2 + 2 c0 c2) T^3/3 + c1 c2 T^4/2 + c2^2 T^5/5``.
    """
    a = plan.coeffs
    c0, c1, c2 = 6.0 * a[..., 3], 24.0 * a[..., 4], 60.0 * a[..., 5]
    T = plan.durations[..., None]
    # Horner in T of the polynomial above.
    return T * (c0 * c0 + T * (c0 * c1 + T * ((c1 * c1 + 2.0 * c0 * c2) / 3.0
                                              + T * (0.5 * c1 * c2 + T * (c2 * c2 / 5.0)))))


def jerk_rms(plan: Plan) -> Array:
    """S3 (eq. 13): ``sum_j sqrt(1/T integral_0^T qddd_j^2 dt)`` (rad/s^3), ``()``, exact.

    T is the plan's total duration; zero jerk gives 0 with a finite gradient.
    """
    per_joint = jnp.sum(jerk_sq_integral(plan), axis=-2) / plan.duration
    return jnp.sum(_safe_sqrt(per_joint), axis=-1)
