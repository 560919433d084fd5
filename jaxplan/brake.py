"""A jerk-limited brake: the shortest stop to rest in one three-phase jerk profile.

Layer 4, with ``trajectory`` (``docs/design.md``, "Layers"); imports ``robot`` and ``trajectory``.

The loop's plain stop (:func:`jaxplan.realtime.stop_plan`) is one quintic to rest. Its velocity
falls like ``1 - smoothstep``: the peak acceleration is 1.875 ``v0 / T`` and the peak jerk
5.77 ``v0 / T^2``, so against Table 2's acceleration and jerk limits it needs up to 1.9 times
the time (and the distance) of a stop that uses the limits fully, and its duration is searched on
a 0.1 s grid. The time-optimal stop of one joint under velocity, acceleration and jerk limits is
bang-bang in jerk (ramp the acceleration to the brake level, hold it, ramp it back to 0 as the
velocity reaches 0). :func:`brake_plan` uses that profile with phase durations shared by all
joints (a :class:`jaxplan.trajectory.Plan` shares its segment durations):

* phase 1, ``tau1`` s: constant jerk ``j1_j`` from the current acceleration ``a0_j`` to ``a_j``;
* phase 2, ``sigma`` s: constant acceleration ``a_j``;
* phase 3, ``tau3`` s: constant jerk ``j3_j = -a_j / tau3`` to acceleration 0.

At rest at the end fixes ``a_j = -(v0_j + a0_j tau1 / 2) / s`` with ``s = tau1 / 2 + sigma +
tau3 / 2``, so for given ``(tau1, tau3)`` every limit (``|a_j| <= A_j``, ``|j1_j|, |j3_j| <= J_j``,
the jump from the executing jerk ``|j1_j - qddd_j| <= jerk_jump J_j``) is an interval on ``1 / s``
and the shortest ``sigma`` is closed form; ``(tau1, tau3)`` are searched on a geometric grid and
the velocity limit (overshoot while the acceleration reverses) and joint ranges are checked on
the result. Each phase is a cubic, which a quintic segment holds exactly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxplan import trajectory as tr
from jaxplan.robot import Robot

Array = jax.Array

__all__ = ["brake_plan", "PHASE_GRID"]

#: the phase durations ``tau1, tau3`` searched (s): 40 geometric steps (14 % apart)
PHASE_GRID = (0.005, 0.9, 40)
_SIGMA_MIN = 0.005  # s: the constant-acceleration phase is at least this long (no empty segment)
_HOLD = 0.05  # s: duration of the hold segments after the stop (the plan's static shape)


def _best_sigma(v0, a0, tau1, tau3, acc, jerk, jlo, jhi):
    """For phases ``(tau1, tau3)`` (scalars): ``(1 / s, feasible)``, the largest ``1 / s`` (the
    shortest constant-acceleration phase) at which every joint's brake acceleration
    ``a = -c / s``, ``c = v0 + a0 tau1 / 2``, is within its limits (module docstring)."""
    c = v0 + 0.5 * a0 * tau1
    lo = jnp.maximum(jnp.maximum(-acc, -jerk * tau3), a0 + tau1 * jlo)  # bounds on a (6,)
    hi = jnp.minimum(jnp.minimum(acc, jerk * tau3), a0 + tau1 * jhi)
    tiny = jnp.abs(c) < 1e-9
    safe_c = jnp.where(tiny, 1.0, c)
    # -c u in [lo, hi]: u in [-hi / c, -lo / c] for c > 0, [lo / |c|, hi / |c|] for c < 0
    u_lo = jnp.where(tiny, 0.0, jnp.where(c > 0, -hi / safe_c, lo / -safe_c))
    u_hi = jnp.where(tiny, jnp.inf, jnp.where(c > 0, -lo / safe_c, hi / -safe_c))
    u_max = 1.0 / (0.5 * (tau1 + tau3) + _SIGMA_MIN)
    u = jnp.minimum(jnp.min(u_hi), u_max)
    ok = (u >= jnp.max(u_lo)) & (u > 0) & jnp.all(lo <= hi) & jnp.all(~tiny | ((lo <= 0) & (hi >= 0)))
    return u, ok


def _profile(v0, a0, tau1, tau3, u):
    """Accelerations and jerks of the three phases for ``1 / s = u``: ``(sigma, a, j1, j3)``."""
    a = -(v0 + 0.5 * a0 * tau1) * u
    return 1.0 / u - 0.5 * (tau1 + tau3), a, (a - a0) / tau1, -a / tau3


def _cubic(q, v, a, j):
    """Eq. (9) coefficients ``(6, 6)`` of constant-jerk motion from ``(q, v, a)``."""
    z = jnp.zeros_like(q)
    return jnp.stack([q, v, 0.5 * a, j / 6.0, z, z], axis=-1)


def _advance(q, v, a, j, t):
    """The state after ``t`` s of constant jerk ``j``."""
    return (q + t * (v + t * (0.5 * a + t * j / 6.0)), v + t * (a + 0.5 * t * j), a + t * j)


def brake_plan(robot: Robot, q, qd, qdd, num_segments: int, limit_scale=1.0, qddd=None,
               jerk_jump=float("inf")) -> tuple[tr.Plan, Array, Array]:
    """The shortest three-phase jerk-limited stop from ``(q, qd, qdd)`` to rest (module docstring).

    Args:
        robot: the robot (Table 2's limits, times ``limit_scale``, and joint ranges).
        q, qd, qdd: ``(6,)`` the state to stop from (rad, rad/s, rad/s^2).
        num_segments: K >= 3 of the plan returned (three phases, then ``K - 3`` hold segments).
        limit_scale: factor on Table 2's velocity, acceleration and jerk limits.
        qddd: ``(6,)`` the executing jerk (rad/s^3, default 0); with ``jerk_jump`` (default inf:
            no bound) the first phase's jerk is within ``jerk_jump`` times Table 2's of it.

    Returns:
        ``(plan, duration (s), ok)``: ``ok`` is False where no grid point stops within the limits
        and the joint ranges (the plan is then the grid's least infeasible and must not be used).

    Raises:
        ValueError: ``num_segments < 3`` (static).
    """
    if num_segments < 3:
        raise ValueError(f"brake_plan: num_segments must be >= 3 (three phases), got {num_segments}")
    dtype = q.dtype
    vel, acc, jerk = (limit_scale * m for m in (robot.qd_max, robot.qdd_max, robot.qddd_max))
    qddd = jnp.zeros_like(q) if qddd is None else qddd
    # the jump is counted in Table 2's jerk, unscaled (as the quintic stop and the planner count it)
    jlo = jnp.maximum(-jerk, qddd - jerk_jump * robot.qddd_max)
    jhi = jnp.minimum(jerk, qddd + jerk_jump * robot.qddd_max)
    lo, hi, n = PHASE_GRID
    grid = jnp.geomspace(lo, hi, n).astype(dtype)
    t1, t3 = (x.reshape(-1) for x in jnp.meshgrid(grid, grid, indexing="ij"))
    u, ok = jax.vmap(lambda a, b: _best_sigma(qd, qdd, a, b, acc, jerk, jlo, jhi))(t1, t3)
    u = jnp.where(ok, u, 1.0 / (0.5 * (t1 + t3) + _SIGMA_MIN))
    sigma, a, j1, j3 = jax.vmap(lambda a_, b_, u_: _profile(qd, qdd, a_, b_, u_))(t1, t3, u)
    # velocity overshoot while phase 1 reverses the acceleration: a0 + j1 t = 0 inside phase 1
    t_star = jnp.clip(-qdd / jnp.where(j1 == 0, 1.0, j1), 0.0, t1[:, None])
    v_star = qd + qdd * t_star + 0.5 * j1 * t_star ** 2
    # (a joint accelerating away at its velocity limit overshoots it by qdd^2 / 2 J whatever it does)
    unavoidable = jnp.abs(qd) + jnp.where(qd * qdd > 0, 0.5 * qdd ** 2 / jerk, 0.0)
    ok = ok & jnp.all(jnp.abs(v_star) <= jnp.maximum(vel, unavoidable) * (1 + 1e-6), axis=-1)
    T = t1 + sigma + t3
    i = jnp.argmin(jnp.where(ok, T, jnp.inf + T))
    i = jnp.where(jnp.any(ok), i, jnp.argmin(T))
    tau1, sig, tau3, a, j1, j3 = t1[i], sigma[i], t3[i], a[i], j1[i], j3[i]
    s1 = _advance(q, qd, qdd, j1, tau1)
    s2 = _advance(*s1, 0.0, sig)
    qf = _advance(*s2, j3, tau3)[0]
    segs = [_cubic(q, qd, qdd, j1), _cubic(*s1, jnp.zeros_like(q)), _cubic(*s2, j3)]
    z = jnp.zeros_like(q)
    segs += [_cubic(qf, z, z, z)] * (num_segments - 3)
    durations = jnp.concatenate([jnp.stack([tau1, sig, tau3]), jnp.full((num_segments - 3,), _HOLD, dtype)])
    plan = tr.Plan(coeffs=jnp.stack(segs), durations=durations)
    # the joint ranges: the stop point, and the turning point of a joint whose velocity reverses
    in_range = jnp.all((qf >= robot.q_min) & (qf <= robot.q_max))
    q_turn = tr.quintic_eval(segs[0], t_star[i])[0]
    in_range &= jnp.all((q_turn >= robot.q_min) & (q_turn <= robot.q_max))
    return plan, T[i], ok[i] & in_range
