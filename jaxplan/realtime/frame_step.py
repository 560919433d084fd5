"""The pieces of one frame step of :class:`jaxplan.realtime.Loop` (the paper's Fig. 4).

:meth:`jaxplan.realtime.Loop.step` calls them in order: :func:`_adopt` (a pending plan whose
latency budget has run out becomes active), :func:`_advance`, :func:`_sense`, :func:`_forecast`,
:func:`_check_plan`, :func:`_decide` (re-plan in a ``lax.cond``, or keep).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

from jaxplan import envelope, moo, planner
from jaxplan import trajectory as tr
from jaxplan.prediction import kalman
from jaxplan.realtime.escape import escape_choice, escape_clearance
from jaxplan.realtime.policy import fallback_choice, fallback_score, plain_stop, seed_candidates

if TYPE_CHECKING:  # annotations only (loop imports this module)
    from jaxplan.realtime.loop import FrameInputs, Loop, LoopState
    from jaxplan.scenarios import Scenario

Array = jax.Array


class _Decision(NamedTuple):
    plan: tr.Plan
    plan_t0: Array
    archive_x: Array
    archive_valid: Array
    feasible: Array
    x: Array
    F: Array
    evaluations: Array
    fallback: Array
    # () bool: an improving re-plan found nothing faster, so the active plan stays (nothing to adopt)
    kept: Array



def _adopt(state: LoopState, t, frame_rate):
    """0. A pending plan whose start has come becomes the active plan (``replan_latency_frames``
    after its decision). Returns ``(state, adopted)``."""
    due = state.pending & (t >= state.pending_t0 - 0.5 / frame_rate)
    return state._replace(plan=_pick(due, state.pending_plan, state.plan),
                          plan_t0=_pick(due, state.pending_t0, state.plan_t0),
                          fallback=_pick(due, state.pending_fallback, state.fallback),
                          pending=state.pending & ~due), due


def _advance(state: LoopState, t, with_jerk: bool = False):
    """1. The robot's state (q, qd, qdd) at ``t`` on the active plan (and its jerk with
    ``with_jerk``).

    The active plan never starts after ``t`` (:func:`_adopt` adopts a plan at its start), so the
    offset is clamped at 0: a start time that differs from ``t`` by a rounding error must not
    read as "before the plan" (which :func:`jaxplan.trajectory.sample` holds at rest)."""
    q, qd, qdd, qddd = (x[0] for x in tr.sample(state.plan, jnp.maximum(t - state.plan_t0, 0.0)[None]))
    return (q, qd, qdd, qddd) if with_jerk else (q, qd, qdd)


def _sense(loop: Loop, state: LoopState, inputs: FrameInputs):
    """2-3. This frame's measurements into the Kalman tracks
    (:func:`jaxplan.prediction.track_step`: eqs. 3-8; a non-finite ``z`` or a bad ``R`` =
    predict only; the innovation gate; a track starts at its obstacle's first sighting), the
    last valid measurement and ``gated (O,)``: this frame's measurement was gated."""
    cfg, dtype = loop.config, loop.robot.dtype
    model = kalman.ca_model(1.0 / cfg.frame_rate, jerk_std=cfg.jerk_std, meas_std=cfg.meas_std)
    model = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), model)
    tracks = jax.vmap(lambda s, z, R: kalman.track_step(
        model, s, z, R, gate=jnp.asarray(cfg.kf_gate, dtype), restart_after=cfg.kf_restart_after))(
        state.tracks, inputs.z, inputs.R)
    seen = jnp.all(jnp.isfinite(inputs.z), axis=-1)
    last_z = jnp.where(seen[:, None], inputs.z, state.last_z)
    return tracks, last_z, tracks.gated > state.tracks.gated


def _forecast(loop: Loop, tracks: kalman.TrackState, last_z, scenario: Scenario, lead):
    """4. The obstacles over the horizon: the tracks' damped forecast (``"kf"``) or the last
    measurement held still (``"static"``); unseen and padding obstacles masked out.

    A track that has not started is NaN; it is forecast from ``x = 0, P = I`` instead, and
    masked, so no NaN reaches the forecast, its sigma, the estimate (0) or a gradient of the
    clearance (the fallback's). An unmasked obstacle with a non-finite radius, or a started
    track whose state, covariance or forecast is non-finite, is ``bad``: masked out of the
    forecast as well (radius 0 there), and the frame becomes unsafe (:meth:`Loop.step`).

    The fallback's forecast is the same tracks extrapolated with ``fallback_velocity_decay``
    (default 0: the obstacle keeps its velocity, as speed and separation monitoring assumes
    of a person): the fallback is chosen against an obstacle that does not stop.

    Returns:
        ``(forecast, fallback forecast, estimate (O, 3), bad (O,))``.
    """
    cfg, dtype = loop.config, loop.robot.dtype
    O, started = scenario.num_obstacles, tracks.started
    if cfg.prediction == "kf":
        x = jnp.where(started[:, None], tracks.x, 0.0)
        P = jnp.where(started[:, None, None], tracks.P, jnp.eye(9, dtype=dtype))
        def extrapolate(decay):
            return jax.vmap(lambda xi, Pi: kalman.damped_forecast(
                cfg.jerk_std, xi, Pi, lead, velocity_decay=decay, accel_decay=cfg.accel_decay,
                hold_braking=cfg.hold_braking))(x, P)

        means, covs = extrapolate(cfg.velocity_decay)
        fb_means, _ = extrapolate(cfg.fallback_velocity_decay)
        sigma = jnp.minimum(kalman.position_sigma(covs), cfg.sigma_cap)
        estimate = x[:, :3]
        broken = ~(jnp.all(jnp.isfinite(x), axis=-1) & jnp.all(jnp.isfinite(P), axis=(-2, -1)))
    else:  # "static": held at the last measurement, no motion, no growth of uncertainty
        means = jnp.broadcast_to(last_z[:, None, :], (O, cfg.horizon_points, 3))
        sigma = jnp.zeros((O, cfg.horizon_points), dtype)
        estimate = last_z
        broken = jnp.zeros((O,), bool)
        fb_means = means
    radius = scenario.obstacle_radius.astype(dtype)
    finite = jnp.all(jnp.isfinite(means), axis=(-2, -1)) & jnp.all(jnp.isfinite(sigma), axis=-1)
    bad = scenario.obstacle_mask & (~jnp.isfinite(radius) | (started & (broken | ~finite)))
    ok = started & scenario.obstacle_mask & finite & ~bad
    ok_fb = ok & jnp.all(jnp.isfinite(fb_means), axis=(-2, -1))
    means = jnp.where(ok[:, None, None], means, 0.0)
    sigma = jnp.where(ok[:, None], sigma, 0.0)
    fc = planner.Forecast(times=lead, means=means, sigma=sigma,
                          radius=jnp.where(jnp.isfinite(radius), radius, 0.0), mask=ok)
    fb_means = jnp.where(ok_fb[:, None, None], fb_means, 0.0)
    return fc, dataclasses.replace(fc, means=fb_means, mask=ok_fb), estimate, bad


def _check_plan(loop: Loop, state: LoopState, t, q, fc: planner.Forecast, lead, unsafe):
    """5. The remaining plan against the forecast (radii inflated by ``k_sigma`` sigma).

    Returns:
        ``(predicted clearance (m), at_goal, triggered)``: re-plan if the clearance is under
        ``trigger_margin``, the robot stands still away from the goal (after a fallback), or a
        fallback stop is active and ``Config.fallback_retry`` (resume as soon as a plan is
        found, not when the stop is over). On
        an ``unsafe`` frame the clearance is -inf (unknown = in contact), so it triggers.
    """
    cfg = loop.config
    q_ahead = tr.sample(state.plan, t - state.plan_t0 + lead)[0]
    obs_ahead = fc.at(lead, cfg.replan.k_sigma)
    pred = jnp.min(jax.vmap(lambda qi, oi: envelope.clearance(loop.robot, qi, oi))(q_ahead, obs_ahead))
    pred = jnp.where(unsafe, -jnp.inf, pred)
    remaining = state.plan.duration - (t - state.plan_t0)
    at_goal = (remaining <= 0) & (jnp.max(jnp.abs(q - state.scenario.q_goal)) < 1e-3)
    stopped_away = (remaining <= 0) & ~at_goal
    retry = state.fallback & jnp.asarray(cfg.fallback_retry, bool)
    triggered = (pred < cfg.trigger_margin) | stopped_away | retry
    return pred, at_goal, triggered


def _pick(c, new, old):
    """``new`` where the () bool ``c``, else ``old`` (pytrees of the same structure)."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(c, a, b), new, old)


def _commit(cfg, state: LoopState, d: _Decision, do, unsafe, adopted, **fields):
    """7. The next state: with a latency budget (``replan_latency_frames`` > 0) an optimised
    decision waits as the pending plan; an unsafe frame's stop is adopted now and cancels what
    was pending; with none, the decision is the active plan at once. ``fields``: the state's
    other updated fields (tracks, last_z, scenario). Returns ``(state, adopted)``."""
    if not cfg.replan_latency_frames:
        return state._replace(plan=d.plan, plan_t0=d.plan_t0, archive_x=d.archive_x,
                              archive_valid=d.archive_valid, fallback=d.fallback, **fields), do
    later, now = do & ~unsafe, do & unsafe
    return state._replace(
        plan=_pick(now, d.plan, state.plan), plan_t0=_pick(now, d.plan_t0, state.plan_t0),
        archive_x=d.archive_x, archive_valid=d.archive_valid, fallback=_pick(now, d.fallback, state.fallback),
        pending=later | (state.pending & ~now), pending_plan=_pick(later, d.plan, state.pending_plan),
        pending_t0=_pick(later, d.plan_t0, state.pending_t0),
        pending_fallback=_pick(later, d.fallback, state.pending_fallback), **fields), adopted | now


def improving(loop: Loop, state: LoopState, frame, t, q, qd, qdd, triggered, at_goal):
    """5b. Whether this frame re-plans only to arrive sooner (``Config.improve_ratio``, ``r``).

    Every ``improve_period`` frames, on an optimised plan (some re-plan has filled the archive;
    no fallback, nothing pending, nothing else triggering): when one quintic from the state
    ``(q, qd, qdd)`` at ``t`` to rest at the goal, in ``1 / r`` of what is left of the plan, keeps
    its dense samples within ``replan.limit_scale`` of Table 2 -- a move ``r`` times faster
    exists, obstacles aside (the re-plan then asks the optimiser for one that is also clear).
    The initial plan is never the one improved (it is the nominal move). () bool."""
    cfg, robot = loop.config, loop.robot
    if math.isinf(cfg.improve_ratio):
        return jnp.asarray(False)
    remaining = state.plan.duration - (t - state.plan_t0)
    T = remaining / cfg.improve_ratio
    z = jnp.zeros_like(q)
    coeffs = tr.quintic_coeffs(T, q, qd, qdd, state.scenario.q_goal.astype(q.dtype), z, z)  # (6, 6)
    s = jnp.linspace(0.0, 1.0, 17, dtype=q.dtype)[:, None]
    lim = tr.limit_violations(robot, *tr.quintic_eval(coeffs, s * T), scale=cfg.replan.limit_scale)
    possible = (lim.position <= 0) & (lim.velocity <= 0) & (lim.acceleration <= 0) & (lim.jerk <= 0)
    optimised = jnp.any(state.archive_valid) & ~state.fallback & ~state.pending
    long_enough = T >= cfg.num_segments * cfg.t_min  # the box's shortest plan
    return ((frame % cfg.improve_period) == 0) & long_enough & possible & optimised & ~triggered & ~at_goal


def _decide(loop: Loop, state: LoopState, key, t, problem: planner.ReplanProblem, fb_problem, do, unsafe,
            now, improve) -> _Decision:
    """6. Re-plan where ``do`` (only the frames that need it pay), else keep; on an ``unsafe``
    frame a plain stop from ``now = (t_now, q, qd, qdd)``, the state at this frame (a
    ``lax.switch``: keep, re-plan, stop). ``improve``: the re-plan is only to arrive sooner
    (:func:`improving`)."""
    branch = jnp.where(do, jnp.where(unsafe, 2, 1), 0)
    return jax.lax.switch(branch, [functools.partial(_keep, loop, state, problem.num_vars),
                                   functools.partial(_replan, loop, state, key, t, problem, fb_problem,
                                                     improve=improve),
                                   functools.partial(_unsafe_stop, loop, state, problem.num_vars, now)], None)


def _replan(loop: Loop, state: LoopState, key, t, problem: planner.ReplanProblem, fb_problem, _,
            improve=False) -> _Decision:
    """Optimise from the problem's start state (seeds and the warm-start archive), choose the
    feasible member nearest the ideal point (:func:`jaxplan.planner.choose`); nothing feasible:
    the fallback stop (:func:`jaxplan.realtime.fallback_choice`, against ``fb_problem``'s
    undamped forecast), or the fallback in progress kept under ``Config.fallback_hysteresis``.
    The plan starts at ``t`` (a kept fallback at its own start). An ``improve`` re-plan
    (:func:`improving`) chooses among the feasible members ``improve_ratio`` times faster than
    what is left of the active plan at ``t`` (the same rule); with none the active plan stays."""
    cfg = loop.config
    mproblem = moo.Problem(fn=planner.fitness, lower=problem.lower, upper=problem.upper, num_objectives=3,
                           data=problem)
    remaining = state.plan.duration - (t - state.plan_t0)
    seeds = seed_candidates(problem, cfg.replan.limit_scale)
    if not math.isinf(cfg.improve_ratio):
        seeds = jnp.concatenate([seeds, _sooner_rows(problem, remaining / cfg.improve_ratio)])
    x0, v0 = seeds, jnp.ones((seeds.shape[0],), bool)
    if cfg.warm_start:
        x0 = jnp.concatenate([seeds, state.archive_x])
        v0 = jnp.concatenate([v0, state.archive_valid])
    opt_state, opt_trace = moo.optimizer(cfg.optimizer).run(
        key, mproblem, cfg.optimizer_params(), num_particles=cfg.num_particles,
        archive_size=cfg.archive_size, num_iterations=cfg.num_iterations, x0=x0, x0_valid=v0)
    X, F, valid = moo.archive(opt_state)
    weights = jnp.asarray(cfg.choice_weights, F.dtype)
    # an improving re-plan chooses among the members improve_ratio times faster than what is left
    faster = F[:, 0] * jnp.asarray(cfg.improve_ratio, F.dtype) <= remaining  # (inf: improve is False)
    i, feasible = planner.choose(F, opt_state.archive.violation, valid & (faster | ~improve), weights)
    x = X[i]
    new_plan = planner.decode(problem, x)
    closing = cfg.fallback_closing_speed  # static: a Python number, as the constant it replaced
    stop, _, stop_score = fallback_choice(fb_problem, cfg.num_segments, cfg.replan.limit_scale,
                                          steps=cfg.evasion_steps, closing_speed=closing, brake=cfg.brake_on)
    # a fallback in progress is kept unless a new candidate beats what is left of it by the
    # hysteresis factor: replaced every frame, a stop never gets past its first frame
    old_score, _ = fallback_score(fb_problem, state.plan, offset=t - state.plan_t0, closing_speed=closing)
    keep_old = ~feasible & state.fallback & (old_score <= cfg.fallback_hysteresis * stop_score)
    if cfg.fallback_escape:
        stop, keep_old = _escape(loop, fb_problem, state, t, stop, keep_old, feasible)
    stop = _pick(keep_old, state.plan, stop)
    kept = improve & ~feasible
    stop = _pick(kept, state.plan, stop)
    keep_old = keep_old | kept
    plan = jax.tree_util.tree_map(lambda a, b: jnp.where(feasible & ~kept, a, b), new_plan, stop)
    # warm start: keep the previous archive if this one found nothing usable
    keep_new = jnp.any(valid)
    archive_x = jnp.where(keep_new, X, state.archive_x)
    archive_valid = jnp.where(keep_new, valid, state.archive_valid)
    return _Decision(plan=plan, plan_t0=jnp.where(keep_old, state.plan_t0, t), archive_x=archive_x, archive_valid=archive_valid,
                     feasible=feasible, x=x, F=F[i], evaluations=opt_trace.evaluations[-1].astype(jnp.int32),
                     fallback=~feasible & ~kept, kept=kept)


def _escape(loop: Loop, fb_problem, state: LoopState, t, stop, keep_old, feasible):
    """``Config.fallback_escape`` (:mod:`jaxplan.realtime.escape`). Only where the fallback's new
    choice ``stop`` is forecast to be hit within the window: a fallback in progress that is
    forecast to keep clear is kept; else the best escape, where it is forecast to keep clear,
    replaces ``stop`` (whatever the hysteresis). Elsewhere nothing changes.
    Returns ``(stop, keep_old)``."""
    cfg = loop.config
    esc, esc_clear = escape_choice(fb_problem, cfg.num_segments, cfg.replan.limit_scale)
    old_clear = escape_clearance(fb_problem, state.plan, offset=t - state.plan_t0)
    hit = escape_clearance(fb_problem, stop) <= 0
    keep_clear = hit & ~feasible & state.fallback & (old_clear > 0)
    take = hit & ~keep_clear & (esc_clear > 0)
    stop = _pick(take, esc, stop)
    return stop, (keep_old & ~take) | keep_clear


def _sooner_rows(problem: planner.ReplanProblem, T) -> Array:
    """Seed rows ``(2, D)`` for arriving sooner: the one quintic from the problem's state to rest
    at the goal in ``T`` and in ``0.85 T`` (s; what :func:`improving` checks), as ``K`` equal
    segments through its positions at ``k T / K``, clipped into the box."""
    K, q0 = problem.num_segments, problem.q0
    z = jnp.zeros_like(q0)
    rows = []
    for f in (1.0, 0.85):
        Tf = jnp.maximum(f * T, K * problem.lower[-K:].max())
        coeffs = tr.quintic_coeffs(Tf, q0, problem.qd0, problem.qdd0, problem.qg, z, z)
        frac = (jnp.arange(1, K) / K).astype(q0.dtype)[:, None]
        vias = tr.quintic_eval(coeffs, frac * Tf)[0]  # (K - 1, 6)
        rows.append(jnp.concatenate([vias.reshape(-1), jnp.full((K,), Tf / K, q0.dtype)]))
    return jnp.clip(jnp.stack(rows), problem.lower, problem.upper)


def _unsafe_stop(loop: Loop, state: LoopState, num_vars: int, now, _) -> _Decision:
    """An unsafe frame: where the unknown obstacle is is unknown, so a plain stop
    (:func:`jaxplan.realtime.plain_stop`, no backing away, no optimiser) from this frame's state,
    starting now (it needs no optimisation, so no latency budget); the archive is kept."""
    cfg, dtype = loop.config, loop.robot.dtype
    t, q, qd, qdd = now
    halt = plain_stop(loop.robot, q, qd, qdd, cfg.num_segments, cfg.replan.limit_scale, brake=cfg.brake_on)
    return _Decision(plan=halt, plan_t0=t, archive_x=state.archive_x, archive_valid=state.archive_valid,
                     feasible=jnp.asarray(False), x=jnp.zeros((num_vars,), dtype),
                     F=jnp.full((3,), jnp.nan, dtype), evaluations=jnp.asarray(0, jnp.int32),
                     fallback=jnp.asarray(True), kept=jnp.asarray(False))


def _keep(loop: Loop, state: LoopState, num_vars: int, _) -> _Decision:
    """The active plan stays (nothing chosen: ``x`` 0, ``F`` NaN, no evaluations)."""
    dtype = loop.robot.dtype
    return _Decision(plan=state.plan, plan_t0=state.plan_t0, archive_x=state.archive_x,
                     archive_valid=state.archive_valid, feasible=jnp.asarray(False),
                     x=jnp.zeros((num_vars,), dtype), F=jnp.full((3,), jnp.nan, dtype),
                     evaluations=jnp.asarray(0, jnp.int32), fallback=state.fallback, kept=jnp.asarray(False))
