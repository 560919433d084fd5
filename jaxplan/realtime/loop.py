"""The loop object: :func:`make_loop` -> :class:`Loop` with ``init``, ``inputs`` and ``step``.

In the style of Brax's ``reset``/``step`` and optax's ``init``/``update``: ``loop.init(key,
scenario)`` gives the :class:`LoopState`, ``loop.step(state, inputs)`` advances it by one camera
frame and returns what the frame records (:class:`~jaxplan.realtime.trace.Frame`). Both are pure
and jittable, and vmap over scenarios and keys. ``loop.inputs(key, scenario)`` simulates the
camera for a whole run (:class:`FrameInputs` stacked over frames); a real robot feeds its own
measurements instead. The frame step is the paper's Fig. 4, in pieces: :func:`_advance`,
:func:`_sense`, :func:`_forecast`, :func:`_check_plan`, :func:`_decide`.

Non-finite data never pass as "no obstacle" (docs/design.md, "The real-time loop"): a NaN/inf
camera frame, or one with a bad covariance, is a missed frame (the KF predicts through it); a
measurement outside the KF's innovation gate is rejected and recorded (``Frame.gated``). A frame
is *unsafe* (``Frame.unsafe``) when an unmasked obstacle has a non-finite radius, a started
track with a non-finite state, covariance or forecast, or (simulation only) a non-finite true
position in the scenario. An unsafe frame counts as in contact (predicted clearance -inf) and
adopts a plain stop (:func:`jaxplan.realtime.stop_plan`; the optimiser's plans are not used, a
fallback stop already active is kept); the bad obstacle stays out of the forecast, so no NaN
reaches the optimiser.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import envelope, moo, planner
from jaxplan import trajectory as tr
from jaxplan.prediction import camera as camera_mod
from jaxplan.prediction import kalman
from jaxplan.realtime.config import Config
from jaxplan.realtime.policy import fallback_plan, initial_plan, seed_candidates, stop_plan
from jaxplan.realtime.trace import Frame, Trace
from jaxplan.robot import Robot, irb120
from jaxplan.scenarios import Scenario, obstacle_state

Array = jax.Array


class FrameInputs(NamedTuple):
    """What the loop receives per camera frame (stacked over frames by :meth:`Loop.inputs`).

    ``O`` obstacles (the scenario template's count, padding included).
    """

    frame: Array  # () int32: the frame index k (time k / frame_rate)
    key: Array  # PRNG key of this frame's re-plan (the optimiser's draws)
    z: Array  # (O, 3) m: measured obstacle positions, NaN = missed
    R: Array  # (O, 3, 3) m^2: their covariances


class LoopState(NamedTuple):
    """The loop's carry from frame to frame, and the scenario it runs on.

    Attributes:
        plan: the active :class:`jaxplan.trajectory.Plan`; plan_t0: () s, when it started.
        tracks: :class:`jaxplan.prediction.TrackState` per obstacle (leaves ``(O, 9)``,
            ``(O, 9, 9)``, ``(O,)``; NaN before an obstacle's first sighting).
        last_z: ``(O, 3)`` last valid measurement (0 before the first).
        archive_x, archive_valid: ``(A, D)``, ``(A,)`` the warm-start archive.
        fallback: () bool, the active plan is a fallback stop.
        scenario: the :class:`jaxplan.scenarios.Scenario` (goal, obstacle truth, camera).
    """

    plan: tr.Plan
    plan_t0: Array
    tracks: kalman.TrackState
    last_z: Array
    archive_x: Array
    archive_valid: Array
    fallback: Array
    scenario: Scenario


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


class Loop(NamedTuple):
    """The closed loop of one robot, one static scenario shape and one :class:`Config`.

    A pytree (robot, config and the template problem are its leaves): pass it through
    ``jax.jit`` as an argument, ``jax.jit(lambda lp, s, i: lp.step(s, i))``, to keep the robot and
    the traced config fields traced (one compile serves a sweep); ``jax.jit(loop.step)`` works
    too, with them as constants. Build it with :func:`make_loop`.
    """

    robot: Robot
    config: Config
    template: planner.ReplanProblem

    def lead_times(self) -> Array:
        """``(G,)`` s: the forecast's lead times ``linspace(0, horizon, horizon_points)``."""
        return jnp.linspace(0.0, self.config.horizon, self.config.horizon_points).astype(self.robot.dtype)

    def init(self, key, scenario: Scenario) -> LoopState:
        """The state before the first frame: the :func:`initial_plan`, no track started.

        Args:
            key: PRNG key; unused (the per-frame randomness comes with :meth:`inputs`), kept
                for the ``init(key, ...)`` convention.
            scenario: one scenario with the template's obstacle count.
        """
        del key
        dtype = self.robot.dtype
        O, A = scenario.num_obstacles, self.config.archive_size
        track = kalman.track_init(dtype)
        return LoopState(
            plan=initial_plan(self.robot, scenario, self.config), plan_t0=jnp.zeros((), dtype),
            tracks=jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (O,) + a.shape), track),
            last_z=jnp.zeros((O, 3), dtype), archive_x=jnp.zeros((A, self.template.num_vars), dtype),
            archive_valid=jnp.zeros((A,), bool), fallback=jnp.asarray(False), scenario=scenario)

    def inputs(self, key, scenario: Scenario) -> FrameInputs:
        """The simulated camera over ``num_frames`` frames (leaves with a leading axis F).

        Measurements of the true obstacles (noise, dropouts, latency of ``scenario.camera``)
        and their covariances, one optimiser key per frame.
        """
        F, dtype = self.config.num_frames, self.robot.dtype
        t = jnp.arange(F).astype(dtype) / self.config.frame_rate
        p_true, _ = obstacle_state(scenario, t)  # (F, O, 3)
        O = scenario.num_obstacles
        k_meas, k_loop = jax.random.split(key)
        zs = jax.vmap(lambda k, p: camera_mod.measure(k, scenario.camera, p), in_axes=(0, 1), out_axes=1)(
            jax.random.split(k_meas, O), p_true)
        Rs = jax.vmap(lambda zz: camera_mod.measurement_covs(scenario.camera, zz), in_axes=1, out_axes=1)(zs)
        return FrameInputs(frame=jnp.arange(F), key=jax.random.split(k_loop, F), z=zs.astype(dtype),
                           R=Rs.astype(dtype))

    def problem(self, scenario: Scenario, q, qd, qdd, forecast: planner.Forecast) -> planner.ReplanProblem:
        """The re-planning problem from the state (q, qd, qdd) and a forecast (traced)."""
        K, dtype = self.config.num_segments, self.robot.dtype
        t_hi = _duration_upper(self.robot, q, scenario.q_goal, self.config.t_min)
        upper = self.template.upper.at[-K:].set(t_hi)
        return dataclasses.replace(self.template, q0=q, qd0=qd, qdd0=qdd, qg=scenario.q_goal.astype(dtype),
                                   forecast=forecast, upper=upper)

    def problem_at(self, trace: Trace, scenario: Scenario, frame: int) -> planner.ReplanProblem:
        """The re-planning problem the loop built at ``frame`` of ``trace`` (state and forecast as
        recorded)."""
        f = jax.tree_util.tree_map(lambda x: x[frame], trace.frames)
        fc = planner.Forecast(times=self.lead_times(), means=f.forecast_means, sigma=f.forecast_sigma,
                              radius=scenario.obstacle_radius.astype(self.robot.dtype), mask=f.forecast_mask)
        return self.problem(scenario, f.q, f.qd, f.qdd, fc)

    def step(self, state: LoopState, inputs: FrameInputs) -> tuple[LoopState, Frame]:
        """One camera frame: advance, sense and filter, forecast, check, decide (re-plan or keep).

        Args:
            state: the :class:`LoopState` after the previous frame.
            inputs: this frame's :class:`FrameInputs` (unstacked).

        Returns:
            ``(state, frame)``: the next state and what this frame records.
        """
        scenario, dtype = state.scenario, self.robot.dtype
        t = inputs.frame.astype(dtype) / self.config.frame_rate
        lead = self.lead_times()
        q, qd, qdd = _advance(state, t)
        tracks, last_z, gated = _sense(self, state, inputs)
        fc, estimate, bad = _forecast(self, tracks, last_z, scenario, lead)
        p_true, _ = obstacle_state(scenario, t)
        # the simulated world itself has no place for an obstacle: unsafe, never "absent"
        bad = bad | (scenario.obstacle_mask & ~jnp.all(jnp.isfinite(p_true), axis=-1))
        unsafe = jnp.any(bad)
        pred, at_goal, triggered = _check_plan(self, state, t, q, fc, lead, unsafe)
        problem = self.problem(scenario, q, qd, qdd, fc)
        do = triggered & ~at_goal & ~(unsafe & state.fallback)  # a stop in progress is kept
        d = _decide(self, state, inputs.key, t, problem, do, unsafe)
        replanned, fell_back = do & d.feasible, do & ~d.feasible
        true_obs = envelope.Obstacles(a=p_true, b=p_true, radius=scenario.obstacle_radius,
                                      mask=scenario.obstacle_mask)
        true_clear = envelope.clearance(self.robot, q, true_obs)
        new_state = LoopState(plan=d.plan, plan_t0=d.plan_t0, tracks=tracks, last_z=last_z,
                              archive_x=d.archive_x, archive_valid=d.archive_valid, fallback=d.fallback,
                              scenario=scenario)
        frame = Frame(t=t, q=q, qd=qd, qdd=qdd, z=inputs.z, estimate=estimate, forecast_means=fc.means,
                      forecast_sigma=fc.sigma, forecast_mask=fc.mask, predicted_clearance=pred,
                      true_clearance=true_clear, triggered=triggered, replanned=replanned, fallback=fell_back,
                      feasible_found=d.feasible, chosen_x=d.x, chosen_F=d.F, evaluations=d.evaluations,
                      plan_coeffs=d.plan.coeffs, plan_durations=d.plan.durations, plan_t0=d.plan_t0,
                      at_goal=at_goal, unsafe=unsafe, gated=gated)
        return new_state, frame


# --- pieces of the frame step (the paper's Fig. 4) ----------------------------------------------

def _advance(state: LoopState, t):
    """1. The robot's state (q, qd, qdd) at ``t`` on the active plan."""
    q, qd, qdd, _ = (x[0] for x in tr.sample(state.plan, (t - state.plan_t0)[None]))
    return q, qd, qdd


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

    Returns:
        ``(forecast, estimate (O, 3), bad (O,))``.
    """
    cfg, dtype = loop.config, loop.robot.dtype
    O, started = scenario.num_obstacles, tracks.started
    if cfg.prediction == "kf":
        x = jnp.where(started[:, None], tracks.x, 0.0)
        P = jnp.where(started[:, None, None], tracks.P, jnp.eye(9, dtype=dtype))
        means, covs = jax.vmap(lambda xi, Pi: kalman.damped_forecast(
            cfg.jerk_std, xi, Pi, lead, velocity_decay=cfg.velocity_decay,
            accel_decay=cfg.accel_decay))(x, P)
        sigma = jnp.minimum(kalman.position_sigma(covs), cfg.sigma_cap)
        estimate = x[:, :3]
        broken = ~(jnp.all(jnp.isfinite(x), axis=-1) & jnp.all(jnp.isfinite(P), axis=(-2, -1)))
    else:  # "static": held at the last measurement, no motion, no growth of uncertainty
        means = jnp.broadcast_to(last_z[:, None, :], (O, cfg.horizon_points, 3))
        sigma = jnp.zeros((O, cfg.horizon_points), dtype)
        estimate = last_z
        broken = jnp.zeros((O,), bool)
    radius = scenario.obstacle_radius.astype(dtype)
    finite = jnp.all(jnp.isfinite(means), axis=(-2, -1)) & jnp.all(jnp.isfinite(sigma), axis=-1)
    bad = scenario.obstacle_mask & (~jnp.isfinite(radius) | (started & (broken | ~finite)))
    ok = started & scenario.obstacle_mask & finite & ~bad
    means = jnp.where(ok[:, None, None], means, 0.0)
    sigma = jnp.where(ok[:, None], sigma, 0.0)
    fc = planner.Forecast(times=lead, means=means, sigma=sigma,
                          radius=jnp.where(jnp.isfinite(radius), radius, 0.0), mask=ok)
    return fc, estimate, bad


def _check_plan(loop: Loop, state: LoopState, t, q, fc: planner.Forecast, lead, unsafe):
    """5. The remaining plan against the forecast (radii inflated by ``k_sigma`` sigma).

    Returns:
        ``(predicted clearance (m), at_goal, triggered)``: re-plan if the clearance is under
        ``trigger_margin`` or the robot stands still away from the goal (after a fallback). On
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
    triggered = (pred < cfg.trigger_margin) | stopped_away
    return pred, at_goal, triggered


def _decide(loop: Loop, state: LoopState, key, t, problem: planner.ReplanProblem, do, unsafe) -> _Decision:
    """6. Re-plan where ``do`` (a ``lax.cond``: only the frames that need it pay), else keep."""
    return jax.lax.cond(do, functools.partial(_replan, loop, state, key, t, problem, unsafe),
                        functools.partial(_keep, loop, state, problem.num_vars), None)


def _replan(loop: Loop, state: LoopState, key, t, problem: planner.ReplanProblem, unsafe, _) -> _Decision:
    """Optimise from the current state (seeds and the warm-start archive), choose the feasible
    member nearest the ideal point (:func:`jaxplan.planner.choose`); nothing feasible: the
    fallback stop; an ``unsafe`` frame (its problem lacks the bad obstacle): a plain stop
    (:func:`jaxplan.realtime.stop_plan`)."""
    cfg = loop.config
    mproblem = moo.Problem(fn=_fitness, lower=problem.lower, upper=problem.upper, num_objectives=3,
                           data=problem)
    seeds = seed_candidates(problem, cfg.replan.limit_scale)
    x0, v0 = seeds, jnp.ones((seeds.shape[0],), bool)
    if cfg.warm_start:
        x0 = jnp.concatenate([seeds, state.archive_x])
        v0 = jnp.concatenate([v0, state.archive_valid])
    opt_state, opt_trace = moo.optimizer(cfg.optimizer).run(
        key, mproblem, cfg.optimizer_params(), num_particles=cfg.num_particles,
        archive_size=cfg.archive_size, num_iterations=cfg.num_iterations, x0=x0, x0_valid=v0)
    X, F, valid = moo.archive(opt_state)
    i, feasible = planner.choose(F, opt_state.archive.violation, valid)
    feasible = feasible & ~unsafe
    x = X[i]
    new_plan = planner.decode(problem, x)
    stop, _ = fallback_plan(problem, cfg.num_segments, cfg.replan.limit_scale, steps=cfg.evasion_steps)
    # unsafe: where the unknown obstacle is is unknown, so a plain stop (no backing away)
    halt = stop_plan(loop.robot, problem.q0, problem.qd0, problem.qdd0, cfg.num_segments, cfg.replan.limit_scale)
    stop = jax.tree_util.tree_map(lambda a, b: jnp.where(unsafe, a, b), halt, stop)
    plan = jax.tree_util.tree_map(lambda a, b: jnp.where(feasible, a, b), new_plan, stop)
    # warm start: keep the previous archive if this one found nothing usable
    keep_new = jnp.any(valid) & ~unsafe
    archive_x = jnp.where(keep_new, X, state.archive_x)
    archive_valid = jnp.where(keep_new, valid, state.archive_valid)
    return _Decision(plan=plan, plan_t0=t, archive_x=archive_x, archive_valid=archive_valid,
                     feasible=feasible, x=x, F=F[i], evaluations=opt_trace.evaluations[-1].astype(jnp.int32),
                     fallback=~feasible)


def _keep(loop: Loop, state: LoopState, num_vars: int, _) -> _Decision:
    """The active plan stays (nothing chosen: ``x`` 0, ``F`` NaN, no evaluations)."""
    dtype = loop.robot.dtype
    return _Decision(plan=state.plan, plan_t0=state.plan_t0, archive_x=state.archive_x,
                     archive_valid=state.archive_valid, feasible=jnp.asarray(False),
                     x=jnp.zeros((num_vars,), dtype), F=jnp.full((3,), jnp.nan, dtype),
                     evaluations=jnp.asarray(0, jnp.int32), fallback=state.fallback)


def _fitness(x, problem):
    return planner.evaluate(problem, x)


def _duration_upper(robot: Robot, q, qg, t_min):
    """The duration bound of the box: ``max(2 T_ref, 1 s, 2 t_min)``, T_ref the rest-to-rest time
    from ``q`` to the goal within the limits."""
    t_ref = tr.rest_to_rest_time(robot, qg - q)
    return jnp.maximum(jnp.maximum(2.0 * t_ref, 1.0), 2 * t_min)


# --- building a loop ----------------------------------------------------------------------------

def template_problem(robot: Robot, scenario: Scenario, config: Config) -> planner.ReplanProblem:
    """The re-planning problem the loop fills in every frame (host side, sets the static shapes).

    Its forecast has the scenario's obstacle count and ``horizon_points`` lead times (all masked);
    the box has ``num_segments`` segments of ``[t_min, t_max]`` s. Each frame replaces the state,
    goal, forecast and duration bound (:meth:`Loop.problem`).
    """
    O, G, dtype = scenario.num_obstacles, config.horizon_points, robot.dtype
    fc = planner.Forecast(
        times=jnp.linspace(0.0, config.horizon, G).astype(dtype),
        means=jnp.zeros((O, G, 3), dtype), sigma=jnp.zeros((O, G), dtype),
        radius=jnp.zeros((O,), dtype), mask=jnp.zeros((O,), bool))
    return planner.make_problem(
        robot, np.asarray(scenario.q_start), np.asarray(scenario.q_goal), forecast=fc,
        params=config.replan, num_segments=config.num_segments, num_samples=config.num_samples,
        t_min=config.t_min, t_max=config.t_max)


def _check_args(scenario: Scenario, config: Config) -> None:
    """ValueError unless ``scenario`` is a Scenario, ``config`` a Config, and the camera's rate
    (where concrete) is ``config.frame_rate``."""
    if not isinstance(scenario, Scenario):
        raise ValueError(f"expected a jaxplan.scenarios.Scenario, got {type(scenario).__name__}")
    if not isinstance(config, Config):
        raise ValueError(f"expected a jaxplan.realtime.Config, got {type(config).__name__}")
    rate = np.asarray(scenario.camera.rate_hz)
    if not isinstance(scenario.camera.rate_hz, jax.core.Tracer) and np.any(np.abs(rate - config.frame_rate) > 1e-9):
        raise ValueError(f"the scenario's camera runs at {rate} Hz but Config.frame_rate is {config.frame_rate}")


def make_loop(robot: Robot | None, scenario: Scenario, config: Config | None = None) -> Loop:
    """The loop for ``robot`` on scenarios shaped like ``scenario`` (host side; checks the inputs).

    Args:
        robot: the robot (None: the IRB 120 in the scenario's dtype).
        scenario: one (unbatched) scenario: its obstacle count fixes the loop's static shapes;
            any scenario of that shape runs through the loop.
        config: :class:`Config` (default ``Config()``).

    Raises:
        ValueError: ``scenario`` is not a Scenario, ``config`` not a Config, or the camera's
            rate (where concrete) is not ``config.frame_rate``.
    """
    config = Config() if config is None else config
    _check_args(scenario, config)
    robot = irb120(scenario.q_start.dtype) if robot is None else robot
    return Loop(robot=robot, config=config, template=template_problem(robot, scenario, config))
