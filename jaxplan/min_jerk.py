"""Via velocities and accelerations of least integrated squared jerk (a quintic spline's knots).

Layer 4, with ``trajectory`` (``docs/design.md``, "Layers"); imports only ``_precision``.

A plan through vias (:func:`jaxplan.trajectory.through_vias`) is K quintic segments whose knots
carry full states; the positions and durations are the decision vector, the via velocities and
accelerations a rule. ``rule="min_jerk"`` takes the ones that minimise the plan's integrated
squared jerk ``sum_j int_0^T qddd_j(t)^2 dt`` for the given positions, durations and end states:
the quintic spline of least jerk through the knots (T. Flash and N. Hogan, "The coordination of
arm movements: an experimentally confirmed mathematical model", J. Neurosci. 1985, with via
points). Each segment's integral is a quadratic form in its boundary states (:data:`JERK_FORM`),
so the rule is one linear solve per plan, the same small SPD matrix for every joint.

Why: the single quintic between two states is the curve of least integrated squared jerk
(its Euler-Lagrange equation is ``q^(6) = 0``), so vias placed on it give back exactly that
quintic; the parabola rule (:func:`jaxplan.trajectory.via_derivatives`) through the same vias
gives a spline whose jerk is several times larger (a robot moving at the re-plan, K = 3).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan._precision import einsum, mm

Array = jax.Array

__all__ = ["JERK_FORM", "segment_jerk_form", "jerk_energy", "via_derivatives"]

#: ``h^5 W(h) = JERK_FORM * h^(o_i + o_j)``, o = (0, 1, 2, 0, 1, 2) the derivative order of the
#: boundary value ``(p0, v0, a0, p1, v1, a1)``: ``int_0^h qddd^2 = b^T W(h) b`` for one quintic
#: (derived symbolically from eq. (9)'s coefficients, checked against quadrature in the tests).
JERK_FORM = np.array([
    [720.0, 360.0, 60.0, -720.0, 360.0, -60.0],
    [360.0, 192.0, 36.0, -360.0, 168.0, -24.0],
    [60.0, 36.0, 9.0, -60.0, 24.0, -3.0],
    [-720.0, -360.0, -60.0, 720.0, -360.0, 60.0],
    [360.0, 168.0, 24.0, -360.0, 192.0, -36.0],
    [-60.0, -24.0, -3.0, 60.0, -36.0, 9.0]])
_ORDER = np.array([0, 1, 2, 0, 1, 2])


def segment_jerk_form(h) -> Array:
    """``W(h) (..., 6, 6)``: ``int_0^h qddd(t)^2 dt = b^T W b`` for the quintic with boundary
    values ``b = (p0, v0, a0, p1, v1, a1)`` (rad, rad/s, rad/s^2) over ``h (...)`` s."""
    h = jnp.asarray(h)[..., None, None]
    power = jnp.asarray(_ORDER[:, None] + _ORDER[None, :] - 5, h.dtype)
    return jnp.asarray(JERK_FORM, h.dtype) * h ** power


def jerk_energy(q, qd, qdd, durations) -> Array:
    """The integrated squared jerk of the quintic spline with knot states ``q, qd, qdd (K+1, J)``
    and segment ``durations (K,)`` s, summed over joints (rad^2/s^5). ``()``."""
    b = jnp.concatenate([q[:-1, None], qd[:-1, None], qdd[:-1, None], q[1:, None], qd[1:, None],
                         qdd[1:, None]], axis=1)  # (K, 6, J)
    return einsum("kij,kil,kjl->", segment_jerk_form(durations), b, b)


def _assemble(durations) -> Array:
    """The spline's quadratic form over every knot value ``(p_k, v_k, a_k)``, k = 0..K:
    ``(3 (K + 1), 3 (K + 1))``."""
    K = durations.shape[0]
    W = segment_jerk_form(durations)  # (K, 6, 6)
    H = jnp.zeros((3 * (K + 1), 3 * (K + 1)), durations.dtype)
    for k in range(K):  # K is static (a shape)
        H = H.at[3 * k:3 * k + 6, 3 * k:3 * k + 6].add(W[k])
    return H


def _spd_solve(A, B) -> Array:
    """``A^-1 B`` for a small symmetric positive definite ``A (n, n)`` and ``B (n, m)``: Jacobi
    scaling (the rows mix rad/s and rad/s^2 over segments of 0.1-10 s), then an unrolled
    Cholesky factorisation (n static; no pivoting needed for SPD)."""
    n = A.shape[0]
    d = 1.0 / jnp.sqrt(jnp.diagonal(A))
    A, B = A * d[:, None] * d[None, :], B * d[:, None]
    L = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), jnp.zeros((), A.dtype))
            L[i][j] = jnp.sqrt(s) if i == j else s / L[j][j]
    y = []
    for i in range(n):  # forward: L y = B
        y.append((B[i] - sum((L[i][k] * y[k] for k in range(i)), jnp.zeros_like(B[i]))) / L[i][i])
    x = [None] * n
    for i in reversed(range(n)):  # backward: L^T x = y
        x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), jnp.zeros_like(B[i]))) / L[i][i]
    return jnp.stack(x) * d[:, None]


def via_derivatives(q, qd0, qdd0, qdg, qddg, durations) -> tuple[Array, Array]:
    """The via velocities and accelerations of least integrated squared jerk.

    Args:
        q: ``(K+1, J)`` knot positions: start, K-1 vias, goal (rad).
        qd0, qdd0, qdg, qddg: ``(J,)`` the start's and the goal's velocity and acceleration,
            imposed (rad/s, rad/s^2).
        durations: ``(K,)`` segment durations (s), > 0.

    Returns:
        ``(qd, qdd)`` at the K-1 vias, each ``(K-1, J)`` (empty for K = 1). Every joint's spline
        minimises its own integrated squared jerk (the joints do not couple), so the vias of one
        quintic through both ends give back that quintic.
    """
    K = durations.shape[0]
    if K < 2:
        return q[1:-1], q[1:-1]
    H = _assemble(durations)
    unknown = np.array([3 * k + o for k in range(1, K) for o in (1, 2)])
    known = np.setdiff1d(np.arange(3 * (K + 1)), unknown)
    z = jnp.zeros((3 * (K + 1), q.shape[1]), q.dtype)
    z = z.at[0::3].set(q).at[1].set(qd0).at[2].set(qdd0).at[3 * K + 1].set(qdg).at[3 * K + 2].set(qddg)
    rhs = -mm(H[unknown][:, known], z[known])
    x = _spd_solve(H[unknown][:, unknown], rhs).reshape(K - 1, 2, q.shape[1])
    return x[:, 0], x[:, 1]
