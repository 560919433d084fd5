"""Bad-input catalogue, area ``library``: public constructors and host entry points.

Each case asserts the exact outcome: a ``ValueError`` that names the argument (and, with a
pattern, what is allowed). Everything here fails on the host, before any compile of the loop.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan import brake, planner, realtime, scenarios
from jaxplan import trajectory as tr
from jaxplan.prediction import camera

from bad_inputs_common import flags, rejects

NAN, INF = float("nan"), float("inf")
ROBOT = jaxplan.irb120()
Q = np.zeros(6)
Z = np.zeros(6)
KEY = jax.random.PRNGKey(0)


def _problem(**kw):
    return planner.make_problem(ROBOT, Q, np.full(6, 0.1), **kw)


def _forecast(times=(0.0, 0.5), means=None, radius=0.05, **kw):
    means = np.zeros((1, 2, 3)) + [0.4, 0.0, 0.3] if means is None else means
    return lambda: planner.make_forecast(list(times), means, radius, **kw)


def _vias(vias=np.zeros((1, 6)), durations=(1.0, 1.0), q0=Q):
    return lambda: tr.through_vias(q0, Z, Z, vias, np.full(6, 0.2), np.asarray(durations))


def _scenario(**changes):
    """A small scenario built without any loop compile (fields replaced as given)."""
    n = 11
    sc = scenarios.Scenario(
        q_start=jnp.zeros(6), q_goal=jnp.full((6,), 0.2), obstacle_p=jnp.zeros((n, 1, 3)) + 0.5,
        obstacle_v=jnp.zeros((n, 1, 3)), obstacle_radius=jnp.asarray([0.05]),
        obstacle_mask=jnp.ones((1,), bool), camera=camera.kinect(), truth_dt=0.1)
    return dataclasses.replace(sc, **changes)


def _batch(n=2, **changes):
    return jax.tree_util.tree_map(lambda x: jnp.stack([x] * n), _scenario(**changes))


def _trace():
    """A fake two-frame trace (only its shape is read before the frame check)."""
    frames = realtime.Frame(**{f: jnp.zeros((2,)) for f in realtime.Frame._fields})
    return realtime.Trace(frames=frames, latency_s=jnp.zeros((2,)))


CONFIG = [
    rejects("library/config-jerk-std-zero", lambda: realtime.Config(jerk_std=0.0), "Config.jerk_std", r"> 0"),
    rejects("library/config-jerk-std-negative", lambda: realtime.Config(jerk_std=-1.0), "Config.jerk_std", r"> 0"),
    rejects("library/config-jerk-std-nan", lambda: realtime.Config(jerk_std=NAN), "Config.jerk_std", "finite"),
    rejects("library/config-trigger-margin-nan", lambda: realtime.Config(trigger_margin=NAN),
            "Config.trigger_margin", r"finite and >= 0"),
    rejects("library/config-trigger-margin-negative", lambda: realtime.Config(trigger_margin=-0.1),
            "Config.trigger_margin", r">= 0"),
    rejects("library/config-accel-decay-inf", lambda: realtime.Config(accel_decay=INF), "Config.accel_decay",
            "finite"),
    rejects("library/config-sigma-cap-negative", lambda: realtime.Config(sigma_cap=-0.01), "Config.sigma_cap",
            r">= 0"),
    rejects("library/config-frame-rate-zero", lambda: realtime.Config(frame_rate=0.0), "Config.frame_rate",
            r"> 0"),
    rejects("library/config-horizon-nan", lambda: realtime.Config(horizon=NAN), "Config.horizon", "finite"),
    rejects("library/config-meas-std-negative", lambda: realtime.Config(meas_std=-0.01), "Config.meas_std",
            r"> 0"),
    rejects("library/config-t-max-below-t-min", lambda: realtime.Config(t_min=0.5, t_max=0.4), "Config.t_max",
            "t_min"),
    rejects("library/config-size-float", lambda: realtime.Config(num_particles=2.5), "Config.num_particles",
            "integer"),
    rejects("library/config-size-bool", lambda: realtime.Config(num_segments=True), "Config.num_segments",
            "integer"),
    rejects("library/config-size-zero", lambda: realtime.Config(num_iterations=0), "Config.num_iterations",
            "integer >= 1"),
    rejects("library/config-warm-start-int", lambda: realtime.Config(warm_start=1), "Config.warm_start", "bool"),
    rejects("library/config-replan-dict", lambda: realtime.Config(replan={"margin": 0.05}), "Config.replan",
            "ReplanParams"),
    rejects("library/config-replan-limit-scale-above-one",
            lambda: realtime.Config(replan=planner.ReplanParams(limit_scale=1.5)), "Config.replan.limit_scale",
            r"<= 1"),
    rejects("library/config-opt-wrong-type", lambda: realtime.Config(opt={"a": 1.0}), "Config.opt", "Params"),
    rejects("library/config-unknown-optimizer", lambda: realtime.Config(optimizer="adam"), "Config.optimizer"),
]

REPLAN = [
    rejects("library/replan-limit-scale-negative", lambda: planner.ReplanParams(limit_scale=-1),
            "ReplanParams.limit_scale", r"> 0"),
    rejects("library/replan-limit-scale-zero", lambda: planner.ReplanParams(limit_scale=0),
            "ReplanParams.limit_scale", r"> 0"),
    rejects("library/replan-margin-negative", lambda: planner.ReplanParams(margin=-1), "ReplanParams.margin",
            r">= 0"),
    rejects("library/replan-k-sigma-nan", lambda: planner.ReplanParams(k_sigma=NAN), "ReplanParams.k_sigma",
            "finite"),
    rejects("library/replan-self-margin-negative", lambda: planner.ReplanParams(self_margin=-0.01),
            "ReplanParams.self_margin", r">= 0"),
    rejects("library/replan-length-scale-zero", lambda: planner.ReplanParams(length_scale=0.0),
            "ReplanParams.length_scale", r"> 0"),
    rejects("library/replan-ssm-time-negative", lambda: planner.ReplanParams(ssm_time=-0.1),
            "ReplanParams.ssm_time", r">= 0"),
    rejects("library/replan-margin-string", lambda: planner.ReplanParams(margin="0.05"), "ReplanParams.margin",
            "real numbers"),
    rejects("library/replace-params-negative-margin",
            lambda: planner.replace_params(_problem(), margin=-0.5), "ReplanParams.margin", r">= 0"),
]

PROBLEM = [
    rejects("library/make-problem-q0-five-joints", lambda: planner.make_problem(ROBOT, np.zeros(5), Q), "q0",
            r"\(6,\)"),
    rejects("library/make-problem-q0-nan", lambda: planner.make_problem(ROBOT, np.full(6, NAN), Q), "q0",
            "finite"),
    rejects("library/make-problem-qg-outside-joint-range",
            lambda: planner.make_problem(ROBOT, Q, [0, 0, 3.0, 0, 0, 0]), "qg[2] (joint 3)", "joint range"),
    rejects("library/make-problem-q0-complex", lambda: planner.make_problem(ROBOT, Q + 1j, Q), "q0",
            "real numbers"),
    rejects("library/make-problem-qd0-inf", lambda: _problem(qd0=np.full(6, INF)), "qd0", "finite"),
    rejects("library/make-problem-num-segments-zero", lambda: _problem(num_segments=0), "num_segments",
            "integer >= 1"),
    rejects("library/make-problem-num-samples-float", lambda: _problem(num_samples=2.5), "num_samples",
            "integer"),
    rejects("library/make-problem-t-min-zero", lambda: _problem(t_min=0.0), "t_min", r"> 0"),
    rejects("library/make-problem-t-max-nan", lambda: _problem(t_max=NAN), "t_max", "finite"),
    rejects("library/make-problem-t-max-below-t-min", lambda: _problem(t_min=0.5, t_max=0.2), "t_max", r"> 0.5"),
    rejects("library/make-problem-via-pad-negative", lambda: _problem(via_pad=-0.1), "via_pad", r">= 0"),
    rejects("library/make-problem-forecast-type", lambda: _problem(forecast=np.zeros((1, 2, 3))), "forecast",
            "Forecast"),
    rejects("library/make-problem-params-type", lambda: _problem(params={"margin": 0.1}), "params",
            "ReplanParams"),
    rejects("library/make-problem-robot-type", lambda: planner.make_problem("irb120", Q, Q), "robot", "Robot"),
]

FORECAST = [
    rejects("library/forecast-nan-means", _forecast(means=np.full((1, 2, 3), NAN)), "forecast means", "finite"),
    rejects("library/forecast-inf-means", _forecast(means=np.full((1, 2, 3), INF)), "forecast means", "finite"),
    rejects("library/forecast-nan-times", _forecast(times=(0.0, NAN)), "forecast times"),
    rejects("library/forecast-decreasing-times", _forecast(times=(0.5, 0.0)), "forecast times",
            "strictly increasing"),
    rejects("library/forecast-nan-radius", _forecast(radius=NAN), "forecast radius", "finite"),
    rejects("library/forecast-negative-radius", _forecast(radius=-0.05), "forecast radius", r">= 0"),
    rejects("library/forecast-radius-shape", _forecast(radius=[0.05, 0.05]), "forecast radius", "shape"),
    rejects("library/forecast-means-shape", _forecast(means=np.zeros((1, 3, 3))), "forecast means", "shape"),
    rejects("library/forecast-mask-shape", _forecast(mask=[True, False]), "forecast mask", "shape"),
    rejects("library/forecast-covs-negative-definite", _forecast(covs=-np.broadcast_to(np.eye(3), (1, 2, 3, 3))),
            "forecast covs", "positive semi-definite"),
    rejects("library/forecast-covs-nan", _forecast(covs=np.full((1, 2, 3, 3), NAN)), "forecast covs", "finite"),
]

TRAJECTORY = [
    rejects("library/through-vias-five-joint-vias", _vias(vias=np.zeros((1, 5))), "through_vias: vias",
            r"\(K-1, 6\)"),
    rejects("library/through-vias-duration-zero", _vias(durations=(1.0, 0.0)), "through_vias: durations",
            r"> 0"),
    rejects("library/through-vias-duration-negative", _vias(durations=(-1.0, 1.0)), "through_vias: durations",
            r"> 0"),
    rejects("library/through-vias-duration-nan", _vias(durations=(NAN, 1.0)), "through_vias: durations",
            "finite"),
    rejects("library/through-vias-duration-count", _vias(durations=(1.0, 1.0, 1.0)), "through_vias: durations",
            r"shape \(2,\)"),
    rejects("library/through-vias-q0-matrix", _vias(q0=np.zeros((2, 6))), "through_vias: q0", "shape"),
    rejects("library/through-vias-unknown-rule",
            lambda: tr.through_vias(Q, Z, Z, np.zeros((1, 6)), Q, np.ones(2), rule="cubic"),
            "through_vias: rule", "parabola, min_jerk"),
    rejects("library/through-vias-traced-five-joint-vias",
            lambda: jax.jit(lambda v: tr.through_vias(Q, Z, Z, v, Q, jnp.ones(2)))(jnp.zeros((1, 5))),
            "through_vias: vias", r"\(K-1, 6\)"),
    rejects("library/from-knots-duration-zero",
            lambda: tr.from_knots(np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 6)), np.zeros(1)),
            "from_knots: durations", r"> 0"),
    rejects("library/rest-to-rest-scale-zero", lambda: tr.rest_to_rest_time(ROBOT, np.ones(6), 0.0),
            "rest_to_rest_time: scale", r"> 0"),
    rejects("library/rest-to-rest-five-joints", lambda: tr.rest_to_rest_time(ROBOT, np.ones(5)),
            "rest_to_rest_time: dq", "shape"),
]

DECODE = [
    rejects("library/decode-short-x", lambda: planner.decode(_problem(), np.zeros(14)), "x",
            r"num_vars.*\(15,\).*got shape \(14,\)"),
    rejects("library/evaluate-long-x", lambda: planner.evaluate(_problem(), np.zeros(16)), "x",
            r"num_vars.*\(15,\).*got shape \(16,\)"),
    rejects("library/evaluate-scalar-x", lambda: planner.evaluate(_problem(num_segments=1), np.float64(1.0)),
            "x", r"num_vars.*\(1,\)"),
    rejects("library/evaluate-batch-x-jitted", lambda: jax.jit(planner.evaluate)(_problem(), jnp.zeros((4, 15))),
            "x", r"num_vars"),
]

SCENARIOS = [
    rejects("library/paper-task-radius-nan", lambda: scenarios.paper_task(obstacle_radius=NAN, robot=ROBOT),
            "obstacle_radius", "finite"),
    rejects("library/paper-task-radius-zero", lambda: scenarios.paper_task(obstacle_radius=0.0, robot=ROBOT),
            "obstacle_radius", r"> 0"),
    rejects("library/paper-task-duration-inf", lambda: scenarios.paper_task(duration=INF, robot=ROBOT),
            "duration", "finite"),
    rejects("library/paper-task-truth-dt-above-duration",
            lambda: scenarios.paper_task(duration=1.0, truth_dt=2.0, robot=ROBOT), "truth_dt", "duration"),
    rejects("library/paper-task-cross-fraction-one", lambda: scenarios.paper_task(cross_fraction=1.0, robot=ROBOT),
            "cross_fraction", r"< 1"),
    rejects("library/paper-task-reach-s-nan", lambda: scenarios.paper_task(reach_s=NAN, robot=ROBOT), "reach_s",
            "finite"),
    rejects("library/paper-task-speed-order", lambda: scenarios.paper_task(speed=(0.5, 0.1), robot=ROBOT),
            "speed", "lo <= hi"),
    rejects("library/paper-task-seed-float", lambda: scenarios.paper_task(seed=1.5, robot=ROBOT), "seed",
            "integer"),
    rejects("library/paper-task-kind", lambda: scenarios.paper_task(kind="walk", robot=ROBOT), "kind", "reach"),
    rejects("library/paper-task-camera-type", lambda: scenarios.paper_task(camera="kinect", robot=ROBOT), "camera",
            "Camera"),
    rejects("library/sample-n-zero", lambda: scenarios.sample(KEY, 0), "n", "integer >= 1"),
    rejects("library/sample-n-bool", lambda: scenarios.sample(KEY, True), "n", "integer >= 1"),
    rejects("library/sample-max-obstacles-float", lambda: scenarios.sample(KEY, 2, max_obstacles=2.0),
            "max_obstacles", "integer >= 1"),
    rejects("library/sample-radius-nan", lambda: scenarios.sample(KEY, 2, radius=(NAN, 0.1)), "radius", "finite"),
    rejects("library/sample-radius-order", lambda: scenarios.sample(KEY, 2, radius=(0.1, 0.04)), "radius",
            "lo <= hi"),
    rejects("library/sample-noise-scale-zero", lambda: scenarios.sample(KEY, 2, noise_scale=(0.0, 1.0)),
            "noise_scale", r"> 0"),
    rejects("library/sample-dropout-one", lambda: scenarios.sample(KEY, 2, dropout=(0.0, 1.0)), "dropout", r"< 1"),
    rejects("library/sample-truth-dt-nan", lambda: scenarios.sample(KEY, 2, truth_dt=NAN), "truth_dt", "finite"),
    rejects("library/sample-key-int", lambda: scenarios.sample(0, 2), "key", "PRNG key"),
    rejects("library/random-configurations-n-zero", lambda: scenarios.random_configurations(KEY, 0), "n",
            "integer >= 1"),
    rejects("library/sample-start-clearance-negative", lambda: scenarios.sample(KEY, 2, start_clearance=-0.1),
            "start_clearance", ">= 0"),
    rejects("library/sample-start-clearance-nan", lambda: scenarios.sample(KEY, 2, start_clearance=NAN),
            "start_clearance", "finite"),
]

CAMERA = [
    rejects("library/kinect-rate-zero", lambda: camera.kinect(rate_hz=0.0), "kinect: rate_hz", r"> 0"),
    rejects("library/kinect-rate-nan", lambda: camera.kinect(rate_hz=NAN), "kinect: rate_hz", "finite"),
    rejects("library/kinect-dropout-one", lambda: camera.kinect(dropout_prob=1.0), "kinect: dropout_prob", r"< 1"),
    rejects("library/kinect-dropout-negative", lambda: camera.kinect(dropout_prob=-0.1), "kinect: dropout_prob",
            r">= 0"),
    rejects("library/kinect-noise-negative", lambda: camera.kinect(axial_c1=-1e-3), "kinect: axial_c1", r">= 0"),
    rejects("library/kinect-position-nan", lambda: camera.kinect(position=(NAN, 0.0, 0.9)), "kinect: position",
            "finite"),
    rejects("library/kinect-latency-bool", lambda: camera.kinect(latency_s=True), "kinect: latency_s", "scalar"),
    rejects("library/frame-times-duration-nan", lambda: camera.frame_times(NAN), "frame_times: duration",
            "finite"),
]

RUN = [
    rejects("library/run-not-a-scenario", lambda: realtime.run(KEY, {"q_start": Q}), "scenario", "Scenario"),
    rejects("library/run-a-batch", lambda: realtime.run(KEY, _batch()), "scenario", "one scenario"),
    rejects("library/run-batch-one-scenario", lambda: realtime.run_batch(KEY, _scenario()), "scenarios",
            "batch"),
    rejects("library/run-frame-rate-mismatch",
            lambda: realtime.run(KEY, _scenario(), realtime.Config(frame_rate=15.0)), "Config.frame_rate",
            r"rate_hz"),
    rejects("library/run-batch-frame-rate-mismatch",
            lambda: realtime.run_batch(KEY, _batch(), realtime.Config(frame_rate=15.0)), "Config.frame_rate"),
    rejects("library/run-key-int", lambda: realtime.run(0, _scenario()), "key", "PRNG key"),
    rejects("library/run-key-batch", lambda: realtime.run(jax.random.split(KEY, 3), _scenario()), "key",
            "PRNG key"),
    rejects("library/run-typed-key-batch", lambda: realtime.run(jax.random.split(jax.random.key(0), 2), _scenario()),
            "key", r"shape \(\)"),
    rejects("library/run-config-dict", lambda: realtime.run(KEY, _scenario(), {"num_frames": 3}), "config",
            "Config"),
    rejects("library/run-start-nan", lambda: realtime.run(KEY, _scenario(q_start=jnp.full((6,), jnp.nan))),
            "scenario.q_start", "finite"),
    rejects("library/run-goal-inf", lambda: realtime.run(KEY, _scenario(q_goal=jnp.full((6,), jnp.inf))),
            "scenario.q_goal", "finite"),
    rejects("library/run-radius-nan", lambda: realtime.run(KEY, _scenario(obstacle_radius=jnp.asarray([jnp.nan]))),
            "scenario.obstacle_radius", "finite"),
    rejects("library/run-radius-zero", lambda: realtime.run(KEY, _scenario(obstacle_radius=jnp.zeros(1))),
            "scenario.obstacle_radius", r"> 0"),
    rejects("library/run-batch-radius-negative",
            lambda: realtime.run_batch(KEY, _batch(obstacle_radius=jnp.asarray([-0.1]))),
            "scenarios.obstacle_radius", r"> 0"),
    rejects("library/run-camera-dropout-one",
            lambda: realtime.run(KEY, _scenario(camera=dataclasses.replace(camera.kinect(), dropout_prob=jnp.ones(())))),
            "scenario.camera.dropout_prob", r"\[0, 1\)"),
    rejects("library/run-camera-not-a-camera", lambda: realtime.run(KEY, _scenario(camera=None)), "scenario.camera",
            "Camera"),
    rejects("library/run-q-start-five-joints", lambda: realtime.run(KEY, _scenario(q_start=jnp.zeros(5))),
            "scenario.q_start", r"shape \(6,\)"),
    rejects("library/run-timed-frame-rate-mismatch",
            lambda: realtime.run_timed(KEY, _scenario(camera=camera.kinect(rate_hz=15.0))), "Config.frame_rate"),
    rejects("library/run-timed-progress-not-callable", lambda: realtime.run_timed(KEY, _scenario(), progress=3),
            "progress", "callable"),
    rejects("library/problem-at-frame-out-of-range",
            lambda: realtime.problem_at(_trace(), _scenario(), realtime.Config(), 2), "frame", r"\[0, 2\)"),
    rejects("library/problem-at-frame-negative",
            lambda: realtime.problem_at(_trace(), _scenario(), realtime.Config(), -1), "frame", r"\[0, 2\)"),
    rejects("library/problem-at-not-a-trace",
            lambda: realtime.problem_at({"frames": None}, _scenario(), realtime.Config(), 0), "trace", "Trace"),
]

def _uf_family_keeps_float32():
    """x64 on (as in these tests) and a float32 UF family: every branch stays float32 (lax.switch
    raised a branch-type error, so ``JAX_ENABLE_X64=1 jaxplan abc-study`` crashed)."""
    from jaxplan.moo import uf_family  # noqa: PLC0415

    fam = uf_family(range(1, 8), 30, jnp.float32)
    x = jnp.full((30,), 0.3, jnp.float32)
    out = jax.vmap(lambda d: fam.fn(x, d))(fam.data)
    assert out.dtype == jnp.float32 and bool(jnp.all(jnp.isfinite(out)))


GATE = [
    rejects("library/config-kf-gate-zero", lambda: realtime.Config(kf_gate=0.0), "Config.kf_gate", "> 0"),
    rejects("library/config-hold-braking-not-a-bool", lambda: realtime.Config(hold_braking=1.0),
            "Config.hold_braking", "a bool"),
    rejects("library/config-fallback-closing-speed-zero", lambda: realtime.Config(fallback_closing_speed=0.0),
            "Config.fallback_closing_speed", "> 0"),
    rejects("library/config-fallback-closing-speed-nan", lambda: realtime.Config(fallback_closing_speed=float("nan")),
            "Config.fallback_closing_speed", "finite"),
    rejects("library/config-fallback-retry-not-a-bool", lambda: realtime.Config(fallback_retry="yes"),
            "Config.fallback_retry", "a bool"),
    rejects("library/config-fallback-brake-not-a-bool", lambda: realtime.Config(fallback_brake=1),
            "Config.fallback_brake", "a bool"),
    rejects("library/config-fallback-escape-not-a-bool", lambda: realtime.Config(fallback_escape=1),
            "Config.fallback_escape", "a bool"),
    rejects("library/config-fallback-brake-two-segments", lambda: realtime.Config(fallback_brake=True, num_segments=2),
            "Config.fallback_brake", "num_segments >= 3"),
    rejects("library/brake-plan-two-segments",
            lambda: brake.brake_plan(jaxplan.irb120(), jnp.zeros(6), jnp.zeros(6), jnp.zeros(6), 2),
            "num_segments", ">= 3"),
    rejects("library/config-choice-weights-all-zero", lambda: realtime.Config(choice_weights=(0.0, 0.0, 0.0)),
            "Config.choice_weights", "not all 0"),
    rejects("library/config-choice-weights-negative", lambda: realtime.Config(choice_weights=(1.0, -1.0, 1.0)),
            "Config.choice_weights", ">= 0"),
    rejects("library/config-kf-gate-nan", lambda: realtime.Config(kf_gate=float("nan")), "Config.kf_gate", "> 0"),
    rejects("library/config-kf-restart-after-zero", lambda: realtime.Config(kf_restart_after=0),
            "Config.kf_restart_after", ">= 1"),
    rejects("library/config-replan-latency-negative", lambda: realtime.Config(replan_latency_frames=-1),
            "Config.replan_latency_frames", "int >= 0"),
    rejects("library/config-replan-latency-float", lambda: realtime.Config(replan_latency_frames=0.5),
            "Config.replan_latency_frames", "int >= 0"),
    rejects("library/config-via-rule-unknown", lambda: realtime.Config(via_rule="spline"),
            "Config.via_rule", "'parabola', 'min_jerk'"),
    rejects("library/make-problem-via-rule-unknown", lambda: _problem(via_rule="min-jerk"),
            "via_rule", "'parabola', 'min_jerk'"),
    rejects("library/config-improve-ratio-below-one", lambda: realtime.Config(improve_ratio=0.9),
            "Config.improve_ratio", ">= 1"),
    rejects("library/config-improve-ratio-nan", lambda: realtime.Config(improve_ratio=float("nan")),
            "Config.improve_ratio", ">= 1"),
    rejects("library/config-improve-period-zero", lambda: realtime.Config(improve_period=0),
            "Config.improve_period", ">= 1"),
]

MOO = [flags("library/uf-family-float32-under-x64", _uf_family_keeps_float32)]

CASES = MOO + GATE + CONFIG + REPLAN + PROBLEM + FORECAST + TRAJECTORY + DECODE + SCENARIOS + CAMERA + RUN
