"""With hindsight: could a limit-respecting motion have kept clear of the obstacles?

Layer 9 (with ``sim`` and ``metrics``): a host-side question about a finished run, answered with
the true obstacle paths, which the loop never has. Design notes in docs/design.md, "Which
contacts were avoidable".

:func:`escape_bound` takes the robot's state at one instant -- in ``jaxplan sweep --hindsight``,
the start of the alarm that preceded a run's first contact -- and tries a fixed family of
motions from it against the obstacles' *true* paths over a window: the plain stop and the
jerk-limited brake, and quintic stops (:func:`jaxplan.realtime.stop_plan`) whose rest point is
moved 0.1 - 1.0 rad along each joint axis (both signs), along two directions away from the
obstacles (the gradient of the resting configuration's clearance over the window, and of its
clearance now) and along fixed random directions; each carried on along the motion or turned
back. A candidate counts only if its samples keep Table 2's rate limits, the joint ranges and
the robot's self-clearance. The best candidate's smallest clearance over the window is a
*lower bound* on what hindsight allows: a motion outside the family may do better. So a
positive bound says the contact was avoidable with perfect knowledge (from that state, at that
instant, with no compute latency); a negative one says only that no motion of the family
avoided it. Clearances are the planner's capsule envelope against the true spheres
(:func:`jaxplan.envelope.clearance`), the same as the loop's ``true_clearance``, not MuJoCo's
geometry.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import envelope, scenarios, trajectory as tr
from jaxplan.brake import brake_plan
from jaxplan.realtime import stop_plan
from jaxplan.robot import NUM_JOINTS, Robot

__all__ = ["AMPLITUDES", "NUM_RANDOM", "WINDOW", "Escape", "escape_bound", "directions"]

AMPLITUDES = (0.1, 0.2, 0.35, 0.6, 1.0)  # rad: how far each candidate moves its rest point
NUM_RANDOM = 64  # random unit directions in joint space (a fixed draw, the same for every call)
WINDOW = 2.5  # s: the default window over which a candidate must keep clear
_SAMPLES = 251  # samples over the window (10 ms apart at the default window)
_TOL = 1e-6  # normalised limit excess tolerated (rounding)
_SOFT = 0.01  # m: temperature of the soft minimum behind the "away" directions


class Escape(NamedTuple):
    """What :func:`escape_bound` found (scalars unless stated).

    Attributes:
        clearance: m, the best valid candidate's smallest clearance over the window (-inf if no
            candidate is valid); > 0: the contact was avoidable with hindsight.
        stop_clearance: m, the plain stop's (the family's first candidate; -inf if it leaves a
            limit).
        index: int, the best candidate in the family's order (0 the plain stop, 1 the brake,
            then the quintic stops).
        plan: the best candidate (:class:`jaxplan.trajectory.Plan`, times from the instant).
        valid: ``(N,)`` bool, which candidates keep the limits and the self-clearance.
    """

    clearance: jax.Array
    stop_clearance: jax.Array
    index: jax.Array
    plan: tr.Plan
    valid: jax.Array


def directions(num_random: int = NUM_RANDOM, dtype=np.float64) -> np.ndarray:
    """The family's fixed directions: the 12 signed joint axes, then ``num_random`` unit vectors
    drawn from a normal distribution with numpy seed 0 -> ``(12 + num_random, 6)``."""
    axes = np.concatenate([np.eye(NUM_JOINTS), -np.eye(NUM_JOINTS)])
    rnd = np.random.default_rng(0).normal(size=(num_random, NUM_JOINTS))
    rnd /= np.linalg.norm(rnd, axis=1, keepdims=True)
    return np.concatenate([axes, rnd]).astype(dtype)


def _obstacles_at(scenario, t) -> envelope.Obstacles:
    """The true obstacles at times ``t (S,)``: spheres batched over ``S``."""
    p, _ = scenarios.obstacle_state(scenario, t)  # (S, O, 3)
    radius = jnp.broadcast_to(scenario.obstacle_radius.astype(p.dtype), p.shape[:-1])
    mask = jnp.broadcast_to(scenario.obstacle_mask, p.shape[:-1])
    return envelope.Obstacles(a=p, b=p, radius=radius, mask=mask)


def _clearance_along(robot: Robot, qs, obstacles) -> jax.Array:
    """Clearance of ``qs (S, 6)`` to the obstacles at the same samples -> ``(S,)`` m."""
    return jax.vmap(lambda q, o: envelope.clearance(robot, q, o))(qs, obstacles)


def _unit(g):
    g = jnp.where(jnp.all(jnp.isfinite(g)), g, 0.0)
    return g / jnp.maximum(jnp.linalg.norm(g), 1e-12)


def _away(robot: Robot, q, obstacles) -> jax.Array:
    """Two directions away from the obstacles ``(2, 6)``: the gradient at ``q`` of the soft
    minimum of a robot resting at ``q`` over the window, and of its clearance now."""
    def soft_min(qq):
        c = _clearance_along(robot, jnp.broadcast_to(qq, (obstacles.radius.shape[0], NUM_JOINTS)), obstacles)
        c = jnp.where(jnp.isfinite(c), c, 1.0)
        return -_SOFT * jax.nn.logsumexp(-c / _SOFT)

    def now(qq):
        c = envelope.clearance(robot, qq, jax.tree_util.tree_map(lambda x: x[0], obstacles))
        return jnp.where(jnp.isfinite(c), c, 1.0)

    return jnp.stack([_unit(jax.grad(soft_min)(q)), _unit(jax.grad(now)(q))])


def _judge(robot: Robot, plan: tr.Plan, s, obstacles, self_floor, limit_scale):
    """``(smallest clearance over the samples, within the limits and self-clear)`` of a plan."""
    q, qd, qdd, qddd = tr.sample(plan, s)
    lim = tr.limit_violations(robot, q, qd, qdd, qddd, scale=limit_scale)
    ok = (lim.velocity <= _TOL) & (lim.acceleration <= _TOL) & (lim.jerk <= _TOL) & (lim.position <= _TOL)
    ok = ok & (jnp.min(envelope.self_clearance(robot, q)) >= self_floor)
    c = _clearance_along(robot, q, obstacles)
    return jnp.min(jnp.where(jnp.isnan(c), -jnp.inf, c)), ok


def escape_bound(robot: Robot, scenario, q, qd, qdd, t0, *, window: float = WINDOW,
                 num_random: int = NUM_RANDOM, num_segments: int = 3, limit_scale=1.0) -> Escape:
    """The best clearance a family of limit-respecting motions from ``(q, qd, qdd)`` at time
    ``t0`` keeps from the scenario's true obstacles over ``[t0, t0 + window]`` (see the module).

    Pure and jittable (``window``, ``num_random``, ``num_segments`` static).

    Args:
        robot: the robot model.
        scenario: one scenario (unbatched), its true obstacle paths.
        q, qd, qdd: ``(6,)`` rad, rad/s, rad/s^2: the state at ``t0``.
        t0: s, the instant the motion starts.
        window: s, how long a candidate must keep clear.
        num_random: random directions besides the joint axes and the two "away" directions.
        num_segments: segments of each candidate plan (>= 3 for the brake).
        limit_scale: factor on Table 2's rate limits.

    Returns:
        :class:`Escape`.
    """
    dtype = q.dtype
    s = jnp.linspace(0.0, window, _SAMPLES).astype(dtype)
    obstacles = _obstacles_at(scenario, t0 + s)
    self_floor = jnp.minimum(envelope.self_clearance(robot, q), 0.0) - 1e-9
    rest = stop_plan(robot, q, qd, qdd, num_segments, limit_scale)
    dirs = jnp.concatenate([jnp.asarray(directions(num_random), dtype), _away(robot, rest.coeffs[-1, :, 0], obstacles)])
    amps = jnp.asarray(AMPLITUDES, dtype)
    offsets = (amps[None, :, None] * dirs[:, None, :]).reshape(-1, NUM_JOINTS)
    carry = jnp.repeat(jnp.asarray([1.0, 0.0], dtype), offsets.shape[0])
    offsets = jnp.concatenate([offsets, offsets])

    def candidate(offset, c):
        return stop_plan(robot, q, qd, qdd, num_segments, limit_scale, offset=offset, carry=c)

    plans = jax.vmap(candidate)(offsets, carry)
    firsts = [rest]
    if num_segments >= 3:
        firsts.append(brake_plan(robot, q, qd, qdd, num_segments, limit_scale)[0])
    plans = jax.tree_util.tree_map(lambda *x: jnp.concatenate([jnp.stack(x[:-1]), x[-1]]), *firsts, plans)
    clear, valid = jax.vmap(lambda p: _judge(robot, p, s, obstacles, self_floor, limit_scale))(plans)
    scored = jnp.where(valid, clear, -jnp.inf)
    i = jnp.argmax(scored)
    return Escape(clearance=scored[i], stop_clearance=scored[0], index=i,
                  plan=jax.tree_util.tree_map(lambda x: x[i], plans), valid=valid)
