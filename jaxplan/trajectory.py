"""Quintic joint trajectories (the paper's eqs. (9)-(10)), piecewise plans through vias, sampling,
limits.

Layer 4 (docs/design.md, "Layers"): imports only the robot layer (for the limits it reads).

A segment is the quintic of eq. (9), ``q(tau) = a0 + a1 tau + ... + a5 tau^5``, written in the
segment's *local* time ``tau = t - t_start`` in ``[0, T]``. Eq. (10) inverts a 6x6 matrix in the
absolute times ``t_o, t_f``; the same polynomial shifted to local time has the closed-form
solution of :func:`quintic_coeffs` (no matrix inversion, and far better conditioned than powers
of absolute times up to ``t^5``).

A :class:`Plan` is K such segments, one after the other, for all joints at once. The knots are
the start state, K-1 via configurations and the goal; each knot carries a full state
(q, qd, qdd), shared by the segment that ends there and the segment that starts there, so a plan
is C2-continuous (position, velocity and acceleration) at every via by construction.
:func:`through_vias` chooses the via velocities and accelerations (see there); :func:`from_knots`
takes them from the caller.

Sampling: :func:`sample_normalised` at fixed normalised times ``s in [0, 1]`` of every segment
(a static count: the planner's constraint samples and quadrature nodes), :func:`sample` at
arbitrary absolute times from the plan's start (playback, dense checks, splicing a new plan into
an executing one). :func:`limit_violations` measures how far samples exceed Table 2's limits.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxplan import min_jerk
from jaxplan._checks import finite, floating_or_int, in_range
from jaxplan.robot import Robot

Array = jax.Array

NUM_COEFFS = 6  # a0..a5 of eq. (9)
#: the rules of :func:`through_vias` for the via velocities and accelerations
VIA_RULES = ("parabola", "min_jerk")


def quintic_coeffs(T, q0, qd0, qdd0, qf, qdf, qddf) -> Array:
    """Coefficients of the quintic that joins two states in time ``T`` (eqs. 9-10, closed form).

    With ``h = qf - q0`` the solution of eq. (10) in local time ``tau = t - t_o`` is
    ``a0 = q0, a1 = qd0, a2 = qdd0 / 2`` and::

        a3 = (20 h - (8 qdf + 12 qd0) T - (3 qdd0 - qddf) T^2) / (2 T^3)
        a4 = (-30 h + (14 qdf + 16 qd0) T + (3 qdd0 - 2 qddf) T^2) / (2 T^4)
        a5 = (12 h - 6 (qdf + qd0) T + (qddf - qdd0) T^2) / (2 T^5)

    Args:
        T: segment duration (s), ``> 0`` (``T = 0`` divides by zero). Either broadcastable
            against ``q0`` (e.g. a scalar, or one duration per joint), or of shape
            ``q0.shape[:-1]`` (one duration per row of joints), which gets a joint axis added.
        q0, qd0, qdd0: start position (rad), velocity (rad/s), acceleration (rad/s^2).
        qf, qdf, qddf: end position, velocity, acceleration; all broadcast together.

    Returns:
        ``(..., 6)``: a0..a5 on the trailing axis, the broadcast shape of the states (e.g.
        ``(6, 6)`` for one segment of 6 joints, joint axis first) in front.
    """
    q0, qd0, qdd0, qf, qdf, qddf = (jnp.asarray(v) for v in (q0, qd0, qdd0, qf, qdf, qddf))
    T = jnp.asarray(T)
    ndim_q = max(v.ndim for v in (q0, qd0, qdd0, qf, qdf, qddf))
    if T.ndim >= 1 and T.ndim == ndim_q - 1:
        T = T[..., None]
    h = qf - q0
    T2 = T * T
    T3 = T2 * T
    a0 = q0
    a1 = qd0
    a2 = 0.5 * qdd0
    a3 = (20.0 * h - (8.0 * qdf + 12.0 * qd0) * T - (3.0 * qdd0 - qddf) * T2) / (2.0 * T3)
    a4 = (-30.0 * h + (14.0 * qdf + 16.0 * qd0) * T + (3.0 * qdd0 - 2.0 * qddf) * T2) / (2.0 * T3 * T)
    a5 = (12.0 * h - 6.0 * (qdf + qd0) * T + (qddf - qdd0) * T2) / (2.0 * T3 * T2)
    parts = jnp.broadcast_arrays(a0, a1, a2, a3, a4, a5)
    return jnp.stack(parts, axis=-1)


def quintic_eval(coeffs, t) -> tuple[Array, Array, Array, Array]:
    """Position, velocity, acceleration and jerk of quintics (eq. 9) at local times (Horner).

    Args:
        coeffs: ``(..., 6)`` a0..a5 (trailing axis).
        t: local time(s) ``tau`` (s), broadcastable against ``coeffs.shape[:-1]``.

    Returns:
        ``(q, qd, qdd, qddd)``, each of the broadcast shape of ``coeffs[..., 0]`` and ``t``
        (rad, rad/s, rad/s^2, rad/s^3).
    """
    c = jnp.asarray(coeffs)
    a0, a1, a2, a3, a4, a5 = (c[..., i] for i in range(NUM_COEFFS))
    t = jnp.asarray(t, dtype=c.dtype)
    q = a0 + t * (a1 + t * (a2 + t * (a3 + t * (a4 + t * a5))))
    qd = a1 + t * (2.0 * a2 + t * (3.0 * a3 + t * (4.0 * a4 + t * 5.0 * a5)))
    qdd = 2.0 * a2 + t * (6.0 * a3 + t * (12.0 * a4 + t * 20.0 * a5))
    qddd = 6.0 * a3 + t * (24.0 * a4 + t * 60.0 * a5)
    return jnp.broadcast_arrays(q, qd, qdd, qddd)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Plan:
    """A piecewise-quintic joint trajectory: K segments, J joints, starting at time 0.

    Attributes:
        coeffs: ``(K, J, 6)`` eq. (9) coefficients of segment k, joint j, in the segment's local
            time ``tau = t - starts[k]``.
        durations: ``(K,)`` segment durations (s), > 0.
    """

    coeffs: Array
    durations: Array

    @property
    def num_segments(self) -> int:
        return self.coeffs.shape[-3]

    @property
    def num_joints(self) -> int:
        return self.coeffs.shape[-2]

    @property
    def duration(self) -> Array:
        """Total duration (s): S1 of eq. (11), the sum of the segment durations."""
        return jnp.sum(self.durations, axis=-1)

    @property
    def starts(self) -> Array:
        """``(K,)`` start time of every segment (s) from the plan's start."""
        return jnp.cumsum(self.durations, axis=-1) - self.durations


def from_knots(q, qd, qdd, durations) -> Plan:
    """The plan through given knot states.

    Args:
        q, qd, qdd: ``(K+1, J)`` state at every knot (start, K-1 vias, end); rad, rad/s, rad/s^2.
        durations: ``(K,)`` segment durations (s), > 0.

    Returns:
        The :class:`Plan`; C2 at every via since both segments meeting there use its state.

    Raises:
        ValueError: shapes that do not fit (always: static) or, where concrete, durations that
            are not finite and > 0.
    """
    q, qd, qdd = jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)
    if q.ndim != 2 or q.shape[0] < 2:
        raise ValueError(f"from_knots: q must have shape (K+1, J) with K >= 1, got shape {q.shape}")
    for name, v in (("qd", qd), ("qdd", qdd)):
        if v.shape != q.shape:
            raise ValueError(f"from_knots: {name} must have the shape of q {q.shape}, got shape {v.shape}")
    _check_durations("from_knots: durations", durations, q.shape[0] - 1)
    durations = jnp.asarray(durations, dtype=q.dtype)
    coeffs = quintic_coeffs(durations, q[:-1], qd[:-1], qdd[:-1], q[1:], qd[1:], qdd[1:])
    return Plan(coeffs=coeffs, durations=durations)


def _real(what: str, v) -> None:
    """ValueError unless ``v`` holds real numbers (checked on its dtype; a list may hold tracers)."""
    if not hasattr(v, "dtype"):
        try:
            v = jnp.asarray(v)
        except TypeError:
            raise ValueError(f"{what} must hold real numbers, got {type(v).__name__} {v!r:.60}") from None
    floating_or_int(what, v)


def _check_durations(what: str, durations, K: int) -> None:
    """ValueError unless ``durations`` has shape ``(K,)`` and (where concrete) is finite and > 0."""
    _real(what, durations)
    if tuple(jnp.shape(durations)) != (K,):
        raise ValueError(f"{what} must have shape ({K},) (one per segment), got shape "
                         f"{tuple(jnp.shape(durations))}")
    in_range(what, durations, 0.0, lo_open=True, unit="s")


def _check_state(what: str, v, J: int) -> None:
    """ValueError unless ``v`` (a knot state) holds real numbers of shape ``(J,)``."""
    _real(what, v)
    if tuple(jnp.shape(v)) != (J,):
        raise ValueError(f"{what} must have shape ({J},) (one value per joint, J = len(q0)), got "
                         f"shape {tuple(jnp.shape(v))}")


def via_derivatives(q_prev, q_via, q_next, T_in, T_out) -> tuple[Array, Array]:
    """Velocity and acceleration at a via: those of the parabola through it and its neighbours.

    The parabola through ``(-T_in, q_prev), (0, q_via), (T_out, q_next)`` has, at the via,
    ``qd = (T_out s_in + T_in s_out) / (T_in + T_out)`` and
    ``qdd = 2 (s_out - s_in) / (T_in + T_out)`` with the slopes ``s_in = (q_via - q_prev) / T_in``
    and ``s_out = (q_next - q_via) / T_out`` (the three-point finite-difference derivatives on a
    non-uniform grid). Local, cheap, exact for a quadratic path, zero for coincident knots, and
    the velocity keeps the sign of both slopes when they agree.

    Args:
        q_prev, q_via, q_next: ``(..., J)`` neighbouring knot positions (rad).
        T_in, T_out: ``(...)`` durations of the segments before and after the via (s), > 0.

    Returns:
        ``(qd, qdd)`` at the via, ``(..., J)``.
    """
    T_in = jnp.asarray(T_in)[..., None]
    T_out = jnp.asarray(T_out)[..., None]
    s_in = (q_via - q_prev) / T_in
    s_out = (q_next - q_via) / T_out
    total = T_in + T_out
    return (T_out * s_in + T_in * s_out) / total, 2.0 * (s_out - s_in) / total


def _check_through_vias(q0, states, vias, durations, rule):
    """through_vias's argument checks (ValueError naming the argument); ``vias`` as ``(K-1, J)``."""
    if rule not in VIA_RULES:
        raise ValueError(f"through_vias: rule must be one of {', '.join(VIA_RULES)}, got {rule!r}")
    if jnp.ndim(q0) != 1:
        raise ValueError(f"through_vias: q0 must have shape (J,), got shape {tuple(jnp.shape(q0))}")
    J = jnp.shape(q0)[0]
    _check_state("through_vias: q0", q0, J)
    for name, v in states:
        if v is not None:
            _check_state(f"through_vias: {name}", v, J)
    _real("through_vias: vias", vias)
    if jnp.size(vias) == 0 and jnp.ndim(vias) == 1:
        vias = jnp.zeros((0, J))  # [] for no vias
    if jnp.ndim(vias) != 2 or jnp.shape(vias)[1] != J:
        raise ValueError(f"through_vias: vias must have shape (K-1, {J}) (one row of J = len(q0) "
                         f"joints per via), got shape {tuple(jnp.shape(vias))}")
    _check_durations("through_vias: durations", durations, jnp.shape(vias)[0] + 1)
    return vias


def through_vias(q0, qd0, qdd0, vias, qg, durations, qdg=None, qddg=None, rule: str = "parabola") -> Plan:
    """The plan from a (moving) start state through via configurations to the goal.

    Via velocities and accelerations by ``rule`` (static): ``"parabola"`` (default), those of
    the parabola through each via and its two neighbouring knots (:func:`via_derivatives`; the
    first via's left neighbour is ``q0``, the last via's right neighbour is ``qg``);
    ``"min_jerk"``, those of least integrated squared jerk over the whole plan
    (:func:`jaxplan.min_jerk.via_derivatives`: vias on one quintic give back that quintic). The
    start state is imposed exactly, so a new plan joins an executing one without a jump in
    position, velocity or acceleration; by default the plan ends at rest (``qdg = qddg = 0``).

    Args:
        q0, qd0, qdd0: ``(J,)`` start state (rad, rad/s, rad/s^2).
        vias: ``(K-1, J)`` via configurations (rad); K-1 may be 0.
        qg: ``(J,)`` goal configuration (rad).
        durations: ``(K,)`` segment durations (s), > 0.
        qdg, qddg: ``(J,)`` goal velocity and acceleration; default zero (at rest).
        rule: ``"parabola"`` or ``"min_jerk"`` (:data:`VIA_RULES`).

    Returns:
        The :class:`Plan` with K segments.

    Raises:
        ValueError: naming the argument, for shapes that do not fit (checked always: shapes are
            static, so also under jit) or, where the values are concrete, durations that are not
            finite and > 0; a ``rule`` not in :data:`VIA_RULES`.
    """
    vias = _check_through_vias(q0, (("qd0", qd0), ("qdd0", qdd0), ("qg", qg), ("qdg", qdg), ("qddg", qddg)),
                               vias, durations, rule)
    q0, qg = jnp.asarray(q0), jnp.asarray(qg)
    dtype = jnp.result_type(q0, qg, vias, durations)
    q0, qg = q0.astype(dtype), qg.astype(dtype)
    qd0, qdd0 = jnp.asarray(qd0, dtype), jnp.asarray(qdd0, dtype)
    vias = jnp.asarray(vias, dtype)
    durations = jnp.asarray(durations, dtype)
    zero = jnp.zeros_like(qg)
    qdg = zero if qdg is None else jnp.asarray(qdg, dtype)
    qddg = zero if qddg is None else jnp.asarray(qddg, dtype)
    q = jnp.concatenate([q0[None], vias, qg[None]], axis=0)
    if rule == "min_jerk":  # (empty for K = 1)
        qd_v, qdd_v = min_jerk.via_derivatives(q, qd0, qdd0, qdg, qddg, durations)
    elif vias.shape[0] > 0:
        qd_v, qdd_v = via_derivatives(q[:-2], q[1:-1], q[2:], durations[:-1], durations[1:])
    else:
        qd_v = qdd_v = vias
    qd = jnp.concatenate([qd0[None], qd_v, qdg[None]], axis=0)
    qdd = jnp.concatenate([qdd0[None], qdd_v, qddg[None]], axis=0)
    return from_knots(q, qd, qdd, durations)


def sample_normalised(plan: Plan, s) -> tuple[Array, tuple[Array, Array, Array, Array]]:
    """The plan at normalised times ``s`` of every segment (``tau = s T_k``).

    Args:
        plan: a :class:`Plan` with K segments and J joints.
        s: ``(n,)`` normalised times in ``[0, 1]`` (a static count n).

    Returns:
        ``(t, (q, qd, qdd, qddd))``: absolute times ``t (K, n)`` (s) from the plan's start, and
        the states, each ``(K, n, J)``.
    """
    s = jnp.asarray(s, dtype=plan.coeffs.dtype)
    tau = plan.durations[:, None] * s[None, :]  # (K, n)
    states = quintic_eval(plan.coeffs[:, None, :, :], tau[:, :, None])
    return plan.starts[:, None] + tau, states


def sample(plan: Plan, t) -> tuple[Array, Array, Array, Array]:
    """The plan at absolute times ``t`` from its start.

    Outside ``[0, plan.duration]`` the robot is taken to hold: position clamped to the plan's
    first/last point, velocity, acceleration and jerk zero (exact after the end of a plan that
    ends at rest; before the start a plan has no defined state, so hold is a convention).

    Args:
        plan: a :class:`Plan` with K segments and J joints.
        t: ``(n,)`` (or any shape) absolute times (s).

    Returns:
        ``(q, qd, qdd, qddd)``, each ``t.shape + (J,)``.
    """
    t = jnp.asarray(t, dtype=plan.coeffs.dtype)
    starts = plan.starts
    idx = jnp.clip(jnp.searchsorted(starts, t, side="right") - 1, 0, plan.num_segments - 1)
    inside = (t >= 0.0) & (t <= plan.duration)
    tau = jnp.clip(t - starts[idx], 0.0, plan.durations[idx])
    q, qd, qdd, qddd = quintic_eval(plan.coeffs[idx], tau[..., None])
    hold = lambda x: jnp.where(inside[..., None], x, 0.0)  # noqa: E731
    return q, hold(qd), hold(qdd), hold(qddd)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LimitViolations:
    """How far samples exceed each kind of limit, normalised per kind (0 = within limits).

    Position: the largest excess beyond ``[q_min, q_max]`` divided by the joint's range
    ``q_max - q_min``. Velocity, acceleration, jerk: the largest ``|x| / (scale * x_max) - 1``
    (relative excess over the scaled Table 2 limit; 0.1 = 10 % over). Each field ``(...)``.
    """

    position: Array
    velocity: Array
    acceleration: Array
    jerk: Array


def limit_violations(robot: Robot, q, qd, qdd, qddd, scale=1.0) -> LimitViolations:
    """Largest normalised excess of samples over the joint limits (Tables 1-2), per kind.

    Args:
        robot: supplies ``q_min, q_max, qd_max, qdd_max, qddd_max`` ``(J,)``.
        q, qd, qdd, qddd: ``(..., J)`` samples; the maximum runs over every axis.
        scale: factor on the rate limits (velocity, acceleration, jerk), e.g. 0.9 to keep 10 %
            in reserve; scalar (traced, sweepable).

    Returns:
        :class:`LimitViolations` of scalars (see there for the normalisation).
    """
    span = robot.q_max - robot.q_min
    pos = jnp.maximum(jnp.maximum(q - robot.q_max, robot.q_min - q), 0.0) / span

    def rate(x, x_max):
        return jnp.maximum(jnp.abs(x) / (scale * x_max) - 1.0, 0.0)

    kinds = (pos, rate(qd, robot.qd_max), rate(qdd, robot.qdd_max), rate(qddd, robot.qddd_max))
    shape = jnp.broadcast_shapes(*(k.shape for k in kinds))
    # one reduction for the four kinds (fewer, larger ops; the same maxima)
    stacked = jnp.stack([jnp.broadcast_to(k, shape).reshape(-1) for k in kinds])
    worst = jnp.max(stacked, axis=1, initial=0.0)
    return LimitViolations(position=worst[0], velocity=worst[1], acceleration=worst[2], jerk=worst[3])


def rest_to_rest_time(robot: Robot, dq, scale=1.0) -> Array:
    """Shortest duration of a rest-to-rest quintic moving ``dq`` within the rate limits.

    For the rest-to-rest quintic over distance h in time T the peaks are
    ``|qd| = 15/8 h/T``, ``|qdd| = 10/sqrt(3) h/T^2``, ``|qddd| = 60 h/T^3``; the duration is the
    largest of the three that just meet ``scale * (qd_max, qdd_max, qddd_max)`` over all joints.

    Args:
        robot: supplies the rate limits ``(J,)``.
        dq: ``(..., J)`` displacement (rad).
        scale: factor on the rate limits.

    Returns:
        ``(...)`` duration (s); 0 for a zero move.

    Raises:
        ValueError: ``dq`` whose last axis is not the robot's joint count (static), or, where
            concrete, a non-finite ``dq`` or a ``scale`` that is not finite and > 0.
    """
    J = jnp.shape(robot.qd_max)[-1]
    _real("rest_to_rest_time: dq", dq)
    if jnp.ndim(dq) < 1 or jnp.shape(dq)[-1] != J:
        raise ValueError(f"rest_to_rest_time: dq must have shape (..., {J}), got shape {tuple(jnp.shape(dq))}")
    finite("rest_to_rest_time: dq", dq, allowed="finite (rad)")
    in_range("rest_to_rest_time: scale", scale, 0.0, lo_open=True, unit="factor on the limits")
    h = jnp.abs(jnp.asarray(dq))
    t_v = 1.875 * h / (scale * robot.qd_max)
    t_a = jnp.sqrt(10.0 / jnp.sqrt(3.0) * h / (scale * robot.qdd_max))
    t_j = jnp.cbrt(60.0 * h / (scale * robot.qddd_max))
    return jnp.max(jnp.maximum(jnp.maximum(t_v, t_a), t_j), axis=-1)
