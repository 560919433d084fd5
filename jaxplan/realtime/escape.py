"""Evasion: when the fallback's stop is forecast to be hit, a stop that moves out of the way.

Traced, like the rest of the loop's policy (``Config.fallback_escape``; design notes in
docs/design.md, "Escaping"). The fallback's own candidates (:func:`jaxplan.realtime.fallback_choice`)
move their rest point at most 0.35 rad along two directions and are scored with the robot's own
closing speed first, so a robot whose stop an obstacle will walk into keeps standing there. The
escape family is wider: quintic stops (:func:`jaxplan.realtime.stop_plan`) whose rest point moves
:data:`ESCAPE_STEPS` rad along each signed joint axis and along the two directions away from the
forecast obstacle, carried on along the motion or turned back; a candidate counts if its samples
keep Table 2's rate limits (times ``limit_scale``) and the joint ranges, and it is judged by one
number, its smallest forecast clearance over :data:`ESCAPE_WINDOW` (the obstacle radii inflated
by ``k_sigma`` sigma, the self-clearance less ``self_margin``: :func:`forecast_clearance`). The
loop acts only where the fallback's own choice is forecast to be hit within the window: a
fallback in progress that is forecast to keep clear is then kept, and otherwise the best escape
is taken where it is forecast to keep clear (> 0).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxplan import planner
from jaxplan import trajectory as tr
from jaxplan.realtime.policy import _unit, forecast_clearance, stop_plan
from jaxplan.robot import NUM_JOINTS

Array = jax.Array

__all__ = ["ESCAPE_STEPS", "ESCAPE_WINDOW", "escape_choice", "escape_clearance"]

ESCAPE_STEPS = (0.35, 0.6, 1.0)  # rad: how far an escape moves its rest point
ESCAPE_WINDOW = 2.5  # s: how long an escape must be forecast to keep clear
_SAMPLES = 51  # samples over the window (50 ms apart)
_TOL = 1e-6  # normalised limit excess tolerated (rounding)


def _window(dtype) -> Array:
    return jnp.linspace(0.0, ESCAPE_WINDOW, _SAMPLES).astype(dtype)


def escape_clearance(problem: planner.ReplanProblem, plan: tr.Plan, offset=0.0) -> Array:
    """Smallest forecast clearance (m, :func:`forecast_clearance`) of ``plan`` sampled at
    ``offset + s`` for ``s`` over :data:`ESCAPE_WINDOW` (plan time ``offset`` is the problem's
    time 0: ``offset`` > 0 judges what is left of a plan that started earlier)."""
    s = _window(problem.q0.dtype)
    q = tr.sample(plan, offset + s)[0]
    c = forecast_clearance(problem, q, s)
    return jnp.min(jnp.where(jnp.isnan(c), -jnp.inf, c))


def _judged(problem: planner.ReplanProblem, plan: tr.Plan, limit_scale) -> Array:
    """A candidate's smallest forecast clearance over the window; -inf where its samples leave a
    rate limit or a joint range."""
    robot, s = problem.robot, _window(problem.q0.dtype)
    q, qd, qdd, qddd = tr.sample(plan, s)
    lim = tr.limit_violations(robot, q, qd, qdd, qddd, scale=limit_scale)
    ok = jnp.maximum(jnp.maximum(lim.position, lim.velocity), jnp.maximum(lim.acceleration, lim.jerk)) <= _TOL
    c = forecast_clearance(problem, q, s)
    return jnp.where(ok, jnp.min(jnp.where(jnp.isnan(c), -jnp.inf, c)), -jnp.inf)


def escape_choice(problem: planner.ReplanProblem, num_segments: int, limit_scale=1.0) -> tuple[tr.Plan, Array]:
    """The escape family's best candidate from the problem's start state (see the module).

    Args:
        problem: the re-planning problem (its start state, forecast, executing jerk and
            ``jerk_jump``); the loop passes the fallback's, with the undamped forecast.
        num_segments: segments of each stop plan.
        limit_scale: factor on Table 2's rate limits.

    Returns:
        ``(plan, its smallest forecast clearance over the window (m; -inf: no valid candidate))``.
    """
    robot = problem.robot
    q, qd, qdd = problem.q0, problem.qd0, problem.qdd0
    lead = problem.forecast.times
    jj = dict(qddd=problem.qddd0, jerk_jump=problem.params.jerk_jump)
    rest = stop_plan(robot, q, qd, qdd, num_segments, limit_scale, **jj).coeffs[-1, :, 0]

    def worst(qq):
        return jnp.min(forecast_clearance(problem, jnp.broadcast_to(qq, (lead.shape[0], NUM_JOINTS)), lead))

    def now(qq):
        return forecast_clearance(problem, qq[None], jnp.zeros((1,), q.dtype))[0]

    eye = jnp.eye(NUM_JOINTS, dtype=q.dtype)
    dirs = jnp.concatenate([eye, -eye, jnp.stack([_unit(jax.grad(worst)(rest)), _unit(jax.grad(now)(q))])])
    steps = jnp.asarray(ESCAPE_STEPS, q.dtype)
    offsets = (steps[None, :, None] * dirs[:, None, :]).reshape(-1, NUM_JOINTS)
    carry = jnp.repeat(jnp.asarray([1.0, 0.0], q.dtype), offsets.shape[0])
    offsets = jnp.concatenate([offsets, offsets])

    def candidate(offset, c):
        plan = stop_plan(robot, q, qd, qdd, num_segments, limit_scale, offset=offset, carry=c, **jj)
        return plan, _judged(problem, plan, limit_scale)

    plans, clear = jax.vmap(candidate)(offsets, carry)
    i = jnp.argmax(clear)
    return jax.tree_util.tree_map(lambda x: x[i], plans), clear[i]
