"""The loop object: :func:`make_loop` -> :class:`Loop` with ``init``, ``inputs`` and ``step``.

In the style of Brax's ``reset``/``step`` and optax's ``init``/``update``: ``loop.init(key,
scenario)`` gives the :class:`LoopState`, ``loop.step(state, inputs)`` advances it by one camera
frame and returns what the frame records (:class:`~jaxplan.realtime.trace.Frame`). Both are pure
and jittable, and vmap over scenarios and keys. ``loop.inputs(key, scenario)`` simulates the
camera for a whole run (:class:`FrameInputs` stacked over frames); a real robot feeds its own
measurements instead. The frame step is the paper's Fig. 4, in pieces
(``jaxplan/realtime/frame_step.py``): adopt a pending plan, advance, sense, forecast, check,
decide. A re-plan has a latency budget of ``Config.replan_latency_frames`` frames: it plans from
the state at which its plan will be adopted, that many frames later.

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
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import envelope, planner
from jaxplan import trajectory as tr
from jaxplan.prediction import camera as camera_mod
from jaxplan.prediction import kalman
from jaxplan.realtime.config import Config
from jaxplan.realtime.frame_step import _adopt, _advance, _check_plan, _commit, _decide, _forecast, _sense, improving
from jaxplan.realtime.policy import initial_plan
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
        pending: () bool, a decided plan waits for its adoption (``Config.replan_latency_frames``
            > 0); pending_plan, pending_t0 (s, its start = the frame that adopts it) and
            pending_fallback (it is a fallback stop) describe it.
    """

    plan: tr.Plan
    plan_t0: Array
    tracks: kalman.TrackState
    last_z: Array
    archive_x: Array
    archive_valid: Array
    fallback: Array
    scenario: Scenario
    pending: Array = None
    pending_plan: tr.Plan = None
    pending_t0: Array = None
    pending_fallback: Array = None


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
        plan = initial_plan(self.robot, scenario, self.config)
        return LoopState(
            plan=plan, plan_t0=jnp.zeros((), dtype),
            tracks=jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (O,) + a.shape), track),
            last_z=jnp.zeros((O, 3), dtype), archive_x=jnp.zeros((A, self.template.num_vars), dtype),
            archive_valid=jnp.zeros((A,), bool), fallback=jnp.asarray(False), scenario=scenario,
            pending=jnp.asarray(False), pending_plan=plan, pending_t0=jnp.zeros((), dtype),
            pending_fallback=jnp.asarray(False))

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

    def problem(self, scenario: Scenario, q, qd, qdd, forecast: planner.Forecast,
                qddd=None) -> planner.ReplanProblem:
        """The re-planning problem from the state (q, qd, qdd), the executing plan's jerk
        ``qddd`` there (default 0) and a forecast (traced)."""
        K, dtype = self.config.num_segments, self.robot.dtype
        t_hi = _duration_upper(self.robot, q, scenario.q_goal, self.config.t_min)
        upper = self.template.upper.at[-K:].set(t_hi)
        qddd = jnp.zeros_like(q) if qddd is None else qddd
        return dataclasses.replace(self.template, q0=q, qd0=qd, qdd0=qdd, qddd0=qddd,
                                   qg=scenario.q_goal.astype(dtype), forecast=forecast, upper=upper)

    def problem_at(self, trace: Trace, scenario: Scenario, frame: int) -> planner.ReplanProblem:
        """The re-planning problem the loop built at ``frame`` of ``trace`` (state and forecast as
        recorded).

        With ``replan_latency_frames`` L > 0 its start state is the recorded active plan's state
        L frames after ``frame`` (where the decided plan is adopted) and its forecast the
        recorded one shifted by L frames, as :meth:`step` builds it. With L = 0 the state is
        the recorded one and the executing jerk that of the plan active before the frame's
        decision (the previous frame's; at frame 0 the initial plan's).
        """
        f = jax.tree_util.tree_map(lambda x: x[frame], trace.frames)
        lead, dtype = self.lead_times(), self.robot.dtype
        delay = self.config.replan_latency_frames / self.config.frame_rate
        q, qd, qdd = f.q, f.qd, f.qdd
        if self.config.replan_latency_frames:
            plan = tr.Plan(coeffs=f.plan_coeffs, durations=f.plan_durations)
            q, qd, qdd, qddd = (x[0] for x in tr.sample(plan, (f.t + delay - f.plan_t0)[None]))
        elif frame == 0:
            qddd = tr.sample(initial_plan(self.robot, scenario, self.config), jnp.zeros((1,), dtype))[3][0]
        else:
            g = jax.tree_util.tree_map(lambda x: x[frame - 1], trace.frames)
            plan = tr.Plan(coeffs=g.plan_coeffs, durations=g.plan_durations)
            qddd = tr.sample(plan, jnp.maximum(f.t - g.plan_t0, 0.0)[None])[3][0]
        fc = planner.Forecast(times=lead - jnp.asarray(delay, dtype), means=f.forecast_means,
                              sigma=f.forecast_sigma, radius=scenario.obstacle_radius.astype(dtype),
                              mask=f.forecast_mask)
        return self.problem(scenario, q, qd, qdd, fc, qddd=qddd)

    def _adoption_problem(self, state: LoopState, frame, fc: planner.Forecast):
        """The re-planning problem from where the robot will be when its result is adopted,
        ``replan_latency_frames`` frames after ``frame`` on the active plan, with the forecast
        shifted to that time. Returns ``(problem, t_adopt)``; ``t_adopt`` is computed from the
        frame index as every frame's time is, so the adopting frame finds its plan starting
        exactly then."""
        cfg, dtype = self.config, self.robot.dtype
        delay = cfg.replan_latency_frames / cfg.frame_rate
        t_adopt = (frame + cfg.replan_latency_frames).astype(dtype) / cfg.frame_rate
        q, qd, qdd, qddd = _advance(state, t_adopt, with_jerk=True)
        fc = dataclasses.replace(fc, times=self.lead_times() - jnp.asarray(delay, dtype))
        return self.problem(state.scenario, q, qd, qdd, fc, qddd=qddd), t_adopt

    def step(self, state: LoopState, inputs: FrameInputs) -> tuple[LoopState, Frame]:
        """One camera frame: advance, sense and filter, forecast, check, decide (re-plan or keep).

        Args:
            state: the :class:`LoopState` after the previous frame.
            inputs: this frame's :class:`FrameInputs` (unstacked).

        Returns:
            ``(state, frame)``: the next state and what this frame records.
        """
        p = self.prepare(state, inputs)
        d = _decide(self, p.state, inputs.key, p.t_adopt, p.problem, p.fb_problem, p.do, p.unsafe,
                    (p.t, p.q, p.qd, p.qdd), p.improve)
        return self.finish(p, d, p.do, inputs, jnp.asarray(False))

    def prepare(self, state: LoopState, inputs: FrameInputs) -> Prepared:
        """The frame up to its decision (:meth:`step` = ``prepare``, decide, :meth:`finish`):
        adopt, advance, sense and filter, forecast, check, and the re-planning problems.

        A batch driver that decides for many scenarios at once (re-plan compaction,
        :func:`jaxplan.realtime.batch_fn` ``"compact"``) vmaps this and :meth:`finish`.
        """
        scenario, dtype, cfg = state.scenario, self.robot.dtype, self.config
        t = inputs.frame.astype(dtype) / cfg.frame_rate
        lead = self.lead_times()
        state, adopted = _adopt(state, t, cfg.frame_rate)
        q, qd, qdd = _advance(state, t)
        tracks, last_z, gated = _sense(self, state, inputs)
        fc, fc_fallback, estimate, bad = _forecast(self, tracks, last_z, scenario, lead)
        p_true, _ = obstacle_state(scenario, t)
        # the simulated world itself has no place for an obstacle: unsafe, never "absent"
        bad = bad | (scenario.obstacle_mask & ~jnp.all(jnp.isfinite(p_true), axis=-1))
        unsafe = jnp.any(bad)
        pred, at_goal, triggered = _check_plan(self, state, t, q, fc, lead, unsafe)
        improve = improving(self, state, inputs.frame, t, q, qd, qdd, triggered, at_goal)
        triggered = triggered | improve
        problem, t_adopt = self._adoption_problem(state, inputs.frame, fc)
        # a stop in progress is kept; one re-plan at a time (an unsafe frame stops at once)
        do = triggered & ~at_goal & ~(unsafe & state.fallback) & (~state.pending | unsafe)
        fb_problem = dataclasses.replace(problem, forecast=dataclasses.replace(
            problem.forecast, means=fc_fallback.means, mask=fc_fallback.mask))
        return Prepared(state=state, adopted=adopted, t=t, q=q, qd=qd, qdd=qdd, tracks=tracks, last_z=last_z,
                        gated=gated, forecast=fc, estimate=estimate, p_true=p_true, unsafe=unsafe,
                        predicted_clearance=pred, at_goal=at_goal, triggered=triggered, problem=problem,
                        fb_problem=fb_problem, t_adopt=t_adopt, do=do, improve=improve)

    def finish(self, p: Prepared, d, do, inputs: FrameInputs, deferred) -> tuple[LoopState, Frame]:
        """The frame after its decision ``d`` (taken where ``do``): commit, and what it records.

        ``deferred``: () bool, a triggered re-plan waited for a slot (compaction); recorded."""
        scenario, fc = p.state.scenario, p.forecast
        do = do & ~d.kept  # an improving re-plan that found nothing faster changes nothing
        replanned, fell_back = do & d.feasible, do & d.fallback
        true_obs = envelope.Obstacles(a=p.p_true, b=p.p_true, radius=scenario.obstacle_radius,
                                      mask=scenario.obstacle_mask)
        true_clear = envelope.clearance(self.robot, p.q, true_obs)
        new_state, adopted = _commit(self.config, p.state, d, do, p.unsafe, p.adopted, tracks=p.tracks,
                                     last_z=p.last_z, scenario=scenario)
        frame = Frame(t=p.t, q=p.q, qd=p.qd, qdd=p.qdd, z=inputs.z, estimate=p.estimate, forecast_means=fc.means,
                      forecast_sigma=fc.sigma, forecast_mask=fc.mask, predicted_clearance=p.predicted_clearance,
                      true_clearance=true_clear, triggered=p.triggered, replanned=replanned, fallback=fell_back,
                      feasible_found=d.feasible, chosen_x=d.x, chosen_F=d.F, evaluations=d.evaluations,
                      plan_coeffs=new_state.plan.coeffs, plan_durations=new_state.plan.durations,
                      plan_t0=new_state.plan_t0, at_goal=p.at_goal, unsafe=p.unsafe, gated=p.gated,
                      adopted=adopted, deferred=deferred)
        return new_state, frame


class Prepared(NamedTuple):
    """A frame up to its decision (:meth:`Loop.prepare`): the state after adoption, the robot's
    state at ``t``, the filtered tracks, the forecast, the check and the two re-planning problems
    (optimiser's and fallback's), ``t_adopt`` and ``do`` (this frame decides)."""

    state: LoopState
    adopted: Array
    t: Array
    q: Array
    qd: Array
    qdd: Array
    tracks: kalman.TrackState
    last_z: Array
    gated: Array
    forecast: planner.Forecast
    estimate: Array
    p_true: Array
    unsafe: Array
    predicted_clearance: Array
    at_goal: Array
    triggered: Array
    problem: planner.ReplanProblem
    fb_problem: planner.ReplanProblem
    t_adopt: Array
    do: Array
    improve: Array  # () bool: the re-plan of ``do`` is only to arrive sooner (``Config.improve_ratio``)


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
        t_min=config.t_min, t_max=config.t_max, via_rule=config.via_rule)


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
