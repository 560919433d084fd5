"""A plain numpy + C MuJoCo baseline of :func:`jaxplan.planner.evaluate_plan`, batched over plans.

What a user would write in an afternoon without JAX, for benchmarks against the JAX kernel: the
same numbers (``tests/test_numpy_baseline.py``: to 1e-6; S2 of a few plans in a hundred by ~3e-5,
the sign of rounding noise at the rest end flipping ``abs_integral``'s rule), numpy over the N
plans, one C ``mujoco.mj_inverse`` per state (N * K * num_nodes: the only loop over data).

- S1 total time (s); S3 exact RMS jerk (rad/s^3) (``objectives.total_time``, ``jerk_rms``);
- S2 energy (J), ``objectives.energy`` method ``"interp"``: torques at the ``num_nodes``
  Gauss-Legendre nodes of each segment, their Lagrange interpolant on ``num_fine + 1`` uniform
  points times the exact quintic velocity there, |power| integrated as ``objectives.abs_integral``.
  The MuJoCo model has its constraints disabled (``mjDSBL_CONSTRAINT``): else ``mj_inverse`` adds
  joint-limit forces wherever a plan leaves the joint ranges, which the MJX kernel never does;
- joint-limit violations on the same uniform grid (``trajectory.limit_violations``, rates scaled
  by ``params.limit_scale``);
- clearance at ``s = 1/n .. 1`` of every segment (``clearance_at``): numpy standard-DH FK, the
  capsule envelope, capsule-sphere distances to the forecast spheres interpolated linearly at the
  sample's absolute time (held beyond the grid), radii inflated by ``k_sigma * sigma``;
  capsule-capsule distances to the static obstacles and between the self pairs (``geometry``'s
  branch-free closest points and degeneracy thresholds); masks;
- the jerk jump at the start (``6 a3`` of the first segment against ``qddd0``); the start's
  escape (``planner.escape_shortfall``: per capsule-obstacle pair at four early fractions of the
  first segment; clearance code in :mod:`experiments._numpy_clearance`); the total as
  ``Violations.total`` (``bounds`` = 0: a plan has no decision vector); NaN -> +inf. Per plan.

Float64 throughout. :func:`host_problem` reads the problem out once (and builds the MuJoCo
model), so that a timed call is the evaluation only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from experiments._numpy_clearance import clearances, pair_clearances
from jaxplan import dynamics, objectives

__all__ = ["HostProblem", "host_problem", "evaluate_plans", "evaluate_plans_full"]

_F = np.float64
_KINDS = ("position", "velocity", "acceleration", "jerk", "clearance", "self_collision", "bounds", "jerk_jump",
          "escape")
_ESCAPE = (0.0, 1.0 / 64.0, 1.0 / 32.0, 1.0 / 16.0)  # planner.ESCAPE_FRACTIONS


@dataclasses.dataclass(frozen=True)
class HostProblem:
    """The numbers of a :class:`jaxplan.planner.ReplanProblem` as float64 numpy (SI units).

    Robot: DH ``dh_*``, ``theta_offset`` (6,); limits ``q_min .. qddd_max`` (6,); envelope
    ``cap_a, cap_b`` (C, 3) in their frames, ``cap_r`` (C,), ``cap_frame`` (C,) int; self pairs
    ``self_i, self_j`` (P,) int. Forecast: ``fc_times`` (G >= 2,), ``fc_means`` (G, O, 3) (time
    first), ``fc_sigma`` (G, O), ``fc_radius``, ``fc_mask`` (O,). Static obstacles ``st_a, st_b``
    (S, 3), ``st_r``, ``st_mask`` (S,). Params and counts as in the problem; ``lagrange``
    ``(num_fine + 1, num_nodes)``, ``gl_nodes`` ``(num_nodes,)``, ``mj``; ``qddd0`` (6,) jerk."""

    dh_d: np.ndarray
    dh_a: np.ndarray
    dh_alpha: np.ndarray
    theta_offset: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    qddd_max: np.ndarray
    cap_a: np.ndarray
    cap_b: np.ndarray
    cap_r: np.ndarray
    cap_frame: np.ndarray
    self_i: np.ndarray
    self_j: np.ndarray
    fc_times: np.ndarray
    fc_means: np.ndarray
    fc_sigma: np.ndarray
    fc_radius: np.ndarray
    fc_mask: np.ndarray
    st_a: np.ndarray
    st_b: np.ndarray
    st_r: np.ndarray
    st_mask: np.ndarray
    margin: float
    k_sigma: float
    self_margin: float
    limit_scale: float
    length_scale: float
    jerk_jump: float
    escape_tol: float
    qddd0: np.ndarray
    num_samples: int
    num_nodes: int
    num_fine: int
    per_joint: bool
    gl_nodes: np.ndarray
    lagrange: np.ndarray
    mj: tuple


def lagrange_matrix(nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``(len(x), len(nodes))``: the Lagrange basis polynomials of ``nodes`` evaluated at ``x``."""
    same = np.eye(nodes.size, dtype=bool)  # [j, k]: the factor k = j is left out
    factors = (x[:, None, None] - nodes) / np.where(same, 1.0, nodes[:, None] - nodes)  # [x, j, k]
    return np.prod(np.where(same, 1.0, factors), axis=-1)


def _check_mj(mj) -> None:
    """ValueError unless ``mj[0]`` has its constraints disabled (no joint-limit forces, as MJX)."""
    import mujoco  # noqa: PLC0415

    if not mj[0].opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT):
        raise ValueError("mj: the MjModel must have opt.disableflags |= mjDSBL_CONSTRAINT "
                         "(jaxplan's inverse dynamics has no joint-limit constraint forces)")


def host_problem(problem, mj=None) -> HostProblem:
    """Read everything :func:`evaluate_plans` needs out of a ``ReplanProblem``, once.

    Args:
        problem: a :class:`jaxplan.planner.ReplanProblem` (concrete values, not traced).
        mj: optional ``(mujoco.MjModel, mujoco.MjData)`` with ``mjDSBL_CONSTRAINT`` set in
            ``opt.disableflags`` (ValueError otherwise); default the model of
            ``jaxplan.dynamics.mj_model(problem.robot)`` with that flag set, and fresh data.
    """
    import mujoco  # noqa: PLC0415

    if mj is None:
        model = dynamics.mj_model(problem.robot)
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        mj = (model, mujoco.MjData(model))
    _check_mj(mj)
    rb, fc, st, p = problem.robot, problem.forecast, problem.static, problem.params
    f = lambda v: np.asarray(v, _F)  # noqa: E731
    pairs = np.asarray(rb.self_pairs, int).reshape(-1, 2)
    nodes, _ = objectives.gauss_legendre(problem.num_nodes)
    times, g = f(fc.times), slice(None)
    if times.size == 1:  # a constant forecast: the same point twice, 1 s apart (held either way)
        times, g = np.array([times[0], times[0] + 1.0]), [0, 0]
    if problem.num_fine < 2 or problem.num_fine % 2:
        raise ValueError(f"num_fine must be an even integer >= 2, got {problem.num_fine}")
    return HostProblem(
        dh_d=f(rb.dh_d), dh_a=f(rb.dh_a), dh_alpha=f(rb.dh_alpha), theta_offset=f(rb.theta_offset),
        q_min=f(rb.q_min), q_max=f(rb.q_max), qd_max=f(rb.qd_max), qdd_max=f(rb.qdd_max),
        qddd_max=f(rb.qddd_max), cap_a=f(rb.capsule_a), cap_b=f(rb.capsule_b),
        cap_r=f(rb.capsule_radius), cap_frame=np.asarray(rb.capsule_frame, int),
        self_i=pairs[:, 0], self_j=pairs[:, 1],
        fc_times=times, fc_means=np.swapaxes(f(fc.means), 0, 1)[g], fc_sigma=f(fc.sigma).T[g],
        fc_radius=f(fc.radius), fc_mask=np.asarray(fc.mask, bool),
        st_a=f(st.a), st_b=f(st.b), st_r=f(st.radius), st_mask=np.asarray(st.mask, bool),
        margin=float(p.margin), k_sigma=float(p.k_sigma), self_margin=float(p.self_margin),
        limit_scale=float(p.limit_scale), length_scale=float(p.length_scale),
        jerk_jump=float(p.jerk_jump), escape_tol=float(p.escape_tol), qddd0=f(problem.qddd0),
        num_samples=int(problem.num_samples), num_nodes=int(problem.num_nodes),
        num_fine=int(problem.num_fine), per_joint=bool(problem.per_joint),
        gl_nodes=nodes, lagrange=lagrange_matrix(nodes, np.linspace(0.0, 1.0, problem.num_fine + 1)),
        mj=mj,
    )


# --- trajectory: quintics, sampling, limits, jerk ------------------------------------------------

def quintic(c: np.ndarray, t: np.ndarray):
    """``q, qd, qdd, qddd`` of quintics ``c (..., 6)`` (a0..a5) at local times t (Horner)."""
    a0, a1, a2, a3, a4, a5 = (c[..., i] for i in range(6))
    q = a0 + t * (a1 + t * (a2 + t * (a3 + t * (a4 + t * a5))))
    qd = a1 + t * (2.0 * a2 + t * (3.0 * a3 + t * (4.0 * a4 + t * 5.0 * a5)))
    qdd = 2.0 * a2 + t * (6.0 * a3 + t * (12.0 * a4 + t * 20.0 * a5))
    qddd = 6.0 * a3 + t * (24.0 * a4 + t * 60.0 * a5)
    return q, qd, qdd, qddd


def sample_normalised(coeffs: np.ndarray, durations: np.ndarray, s: np.ndarray):
    """Plans ``coeffs (N, K, J, 6), durations (N, K)`` at normalised times ``s (n,)`` of each
    segment -> ``t (N, K, n)`` absolute times (s), ``(q, qd, qdd, qddd)`` each ``(N, K, n, J)``."""
    tau = durations[..., None] * s  # (N, K, n)
    states = quintic(coeffs[:, :, None], tau[..., None])
    starts = np.cumsum(durations, axis=-1) - durations
    return starts[..., None] + tau, states


def limit_violations(hp: HostProblem, q, qd, qdd, qddd) -> dict[str, np.ndarray]:
    """``trajectory.limit_violations`` per plan: samples ``(N, ..., J)`` -> four ``(N,)`` arrays."""
    worst = lambda x: np.max(x.reshape(x.shape[0], -1), axis=-1, initial=0.0)  # noqa: E731
    rate = lambda x, x_max: np.maximum(np.abs(x) / (hp.limit_scale * x_max) - 1.0, 0.0)  # noqa: E731
    pos = np.maximum(np.maximum(q - hp.q_max, hp.q_min - q), 0.0) / (hp.q_max - hp.q_min)
    return {"position": worst(pos), "velocity": worst(rate(qd, hp.qd_max)),
            "acceleration": worst(rate(qdd, hp.qdd_max)), "jerk": worst(rate(qddd, hp.qddd_max))}


def jerk_rms(coeffs: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """S3 (rad/s^3) ``(N,)``: ``sum_j sqrt(1/T integral qddd_j^2 dt)``, the square integrated exactly."""
    c0, c1, c2 = 6.0 * coeffs[..., 3], 24.0 * coeffs[..., 4], 60.0 * coeffs[..., 5]
    T = durations[..., None]
    sq = T * (c0 * c0 + T * (c0 * c1 + T * ((c1 * c1 + 2.0 * c0 * c2) / 3.0
                                            + T * (0.5 * c1 * c2 + T * (c2 * c2 / 5.0)))))
    per_joint = np.sum(sq, axis=-2) / np.sum(durations, axis=-1)[:, None]  # (N, J)
    positive = per_joint > 0.0
    return np.sum(np.where(positive, np.sqrt(np.where(positive, per_joint, 1.0)), 0.0), axis=-1)


# --- energy: C mj_inverse at the nodes, interpolated torques, |power| ------------------------------

def inverse_dynamics(mj, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Torques ``(..., 6)`` N m from one C ``mj_inverse`` per state of ``q, qd, qdd (..., 6)``."""
    import mujoco  # noqa: PLC0415

    m, d = mj
    shape = q.shape
    q, qd, qdd = (np.ascontiguousarray(x, _F).reshape(-1, shape[-1]) for x in (q, qd, qdd))
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[i], qd[i], qdd[i]
        mujoco.mj_inverse(m, d)
        out[i] = d.qfrc_inverse
    return out.reshape(shape)


def abs_integral(p: np.ndarray, h: float) -> np.ndarray:
    """``objectives.abs_integral``: integral of |p| from samples ``p (..., m+1)`` at spacing h (m even).

    Simpson on pairs of sub-intervals where p keeps its sign; elsewhere piecewise linear with the
    zero crossing exact, ``h (a^2 + b^2) / (2 (|a| + |b|))`` on a sub-interval that changes sign.
    """
    a, b = p[..., :-1], p[..., 1:]
    s = np.abs(a) + np.abs(b)
    cross = h * (a * a + b * b) / (2.0 * np.where(s > 0.0, s, 1.0))
    linear = np.where(a * b >= 0.0, 0.5 * h * s, cross)
    linear_pairs = linear[..., 0::2] + linear[..., 1::2]
    p0, p1, p2 = p[..., 0:-1:2], p[..., 1::2], p[..., 2::2]
    same = (p0 * p1 >= 0.0) & (p1 * p2 >= 0.0) & (p0 * p2 >= 0.0)
    simpson = h / 3.0 * np.abs(p0 + 4.0 * p1 + p2)
    return np.sum(np.where(same, simpson, linear_pairs), axis=-1)


def energy(hp: HostProblem, mj, coeffs, durations, qd_fine) -> np.ndarray:
    """S2 (J) ``(N,)``, ``objectives.energy(method="interp")``; ``qd_fine (N, K, m+1, J)`` on the
    uniform grid ``linspace(0, 1, num_fine + 1)`` of each segment."""
    _, (q, qd, qdd, _) = sample_normalised(coeffs, durations, hp.gl_nodes)
    tau = inverse_dynamics(mj, q, qd, qdd)  # (N, K, n, J)
    p = np.einsum("mn,aknj->akmj", hp.lagrange, tau) * qd_fine  # interpolated tau . qd
    h = 1.0 / hp.num_fine
    if hp.per_joint:
        per_seg = np.sum(abs_integral(np.moveaxis(p, -1, -2), h), axis=-1)
    else:
        per_seg = abs_integral(np.sum(p, axis=-1), h)
    return np.sum(durations * per_seg, axis=-1)


# --- the evaluation ---------------------------------------------------------------------------------

def _nan_to_inf(x: np.ndarray) -> np.ndarray:
    return np.where(np.isnan(x), np.inf, x)


def escape(hp: HostProblem, coeffs: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """``(N,)`` m: ``planner.escape_shortfall`` -- at fractions ``_ESCAPE`` of the first segment, how
    far a capsule-obstacle pair comes below ``min(margin, its clearance at s = 0) - escape_tol``."""
    tau = durations[:, :1] * np.asarray(_ESCAPE)  # (N, E): the first segment starts at 0
    q = quintic(coeffs[:, 0, None], tau[..., None])[0]  # (N, E, 6)
    d = pair_clearances(hp, q, tau)  # (N, E, C, O + S)
    floor = np.minimum(hp.margin, d[:, :1]) - hp.escape_tol
    with np.errstate(invalid="ignore"):
        short = np.where(np.isfinite(d[:, 1:]) & np.isfinite(floor), floor - d[:, 1:], 0.0)
    return np.max(np.maximum(short, 0.0).reshape(short.shape[0], -1), axis=-1, initial=0.0)


def evaluate_plans_full(problem, coeffs, durations, mj=None) -> dict[str, np.ndarray]:
    """:func:`evaluate_plans` with everything ``evaluate_plan``'s ``Evaluation`` holds.

    Returns:
        dict: ``F (N, 3)``, ``violation``, ``kinds`` (the ``Violations`` fields), ``min_clearance``,
        ``min_self_clearance``, each ``(N,)``.
    """
    hp = problem if isinstance(problem, HostProblem) else host_problem(problem, mj)
    if mj is None:
        mj = hp.mj
    else:
        _check_mj(mj)
    coeffs, durations = np.asarray(coeffs, _F), np.asarray(durations, _F)
    if coeffs.ndim != 4 or coeffs.shape[-1] != 6 or durations.shape != coeffs.shape[:2]:
        raise ValueError(f"coeffs must be (N, K, J, 6) and durations (N, K), got {coeffs.shape} "
                         f"and {durations.shape}")
    N = coeffs.shape[0]
    s1 = np.sum(durations, axis=-1)
    s3 = jerk_rms(coeffs, durations)
    _, fine = sample_normalised(coeffs, durations, np.linspace(0.0, 1.0, hp.num_fine + 1))
    s2 = energy(hp, mj, coeffs, durations, fine[1])
    kinds = limit_violations(hp, *fine)
    s = np.arange(1, hp.num_samples + 1) / hp.num_samples
    t, (q, _, _, _) = sample_normalised(coeffs, durations, s)
    min_obs, min_self = clearances(hp, q.reshape(N, -1, q.shape[-1]), t.reshape(N, -1))
    kinds["clearance"] = np.maximum(hp.margin - min_obs, 0.0) / hp.length_scale
    kinds["self_collision"] = np.maximum(hp.self_margin - min_self, 0.0) / hp.length_scale
    kinds["bounds"] = np.zeros(N)
    jump = np.abs(6.0 * coeffs[:, 0, :, 3] - hp.qddd0) / hp.qddd_max - hp.jerk_jump  # 6 a3: jerk at 0
    kinds["jerk_jump"] = np.max(np.maximum(jump, 0.0), axis=-1)
    kinds["escape"] = escape(hp, coeffs, durations) / hp.length_scale
    total = sum(kinds[k] for k in _KINDS)  # Violations.total: a sum over its fields in order
    return {"F": _nan_to_inf(np.stack([s1, s2, s3], axis=-1)), "violation": _nan_to_inf(total),
            "kinds": kinds, "min_clearance": min_obs, "min_self_clearance": min_self}


def evaluate_plans(problem, coeffs, durations, mj=None) -> tuple[np.ndarray, np.ndarray]:
    """Objectives and total violation of N decoded plans: numpy + C MuJoCo ``evaluate_plan``.

    Args:
        problem: a :class:`jaxplan.planner.ReplanProblem`, or its :func:`host_problem` (give that
            when timing: reading the problem and compiling the MuJoCo model then happen once).
        coeffs: ``(N, K, 6, 6)`` quintic coefficients (segment, joint, a0..a5) in each segment's
            local time, as ``jaxplan.trajectory.Plan.coeffs`` stacked over plans (rad, s).
        durations: ``(N, K)`` segment durations (s), > 0.
        mj: optional ``(mujoco.MjModel, mujoco.MjData)`` for ``mj_inverse``, constraints
            disabled (:func:`host_problem`); default the host problem's.

    Returns:
        ``F (N, 3)`` = (S1 s, S2 J, S3 rad/s^3) and ``violation (N,)`` (0 = feasible, the sum of
        ``jaxplan.planner.Violations``' kinds); NaN -> +inf.
    """
    out = evaluate_plans_full(problem, coeffs, durations, mj)
    return out["F"], out["violation"]
