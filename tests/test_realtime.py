"""The closed loop: splices are continuous, re-plans follow the prediction, pieces against numpy;
the loop object (init/step) is what the drivers run."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import realtime, scenarios, sim, trajectory

# Small sizes: the loop compiles once per static config (the optimiser and MJX are inside).
CONFIG = realtime.Config(num_frames=75, num_particles=8, archive_size=8, num_iterations=3,
                         horizon_points=9)


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


@pytest.fixture(scope="module")
def crossing(robot):
    sc = scenarios.paper_task(robot=robot)
    return sc, realtime.run(jax.random.PRNGKey(0), sc, CONFIG, robot=robot)


@pytest.fixture(scope="module")
def loop(robot, crossing):
    return realtime.make_loop(robot, crossing[0], CONFIG)


class _Counted:
    """``jax.jit`` of ``fn`` that counts its traces (a second compile shows as a second trace)."""

    def __init__(self, fn):
        self.traces = 0

        def counted(*args):
            self.traces += 1
            return fn(*args)

        self.jit = jax.jit(counted)


@pytest.fixture(scope="module")
def vinit():
    """``loop.init`` over a batch of (key, scenario), jitted, the loop passed as an argument."""
    return _Counted(jax.vmap(lambda lp, key, scenario: lp.init(key, scenario), in_axes=(None, 0, 0)))


@pytest.fixture(scope="module")
def vstep():
    """``loop.step`` over a batch of states and frame inputs (the re-plan's cond becomes a select)."""
    return _Counted(jax.vmap(lambda lp, state, inputs: lp.step(state, inputs), in_axes=(None, 0, 0)))


_vinputs = jax.jit(jax.vmap(lambda lp, key, scenario: lp.inputs(key, scenario), in_axes=(None, 0, 0)))


def _stack(*trees):
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *trees)


def _python_loop(loop, vinit, vstep, keys, scenarios, num):
    """A Python loop over the jitted, vmapped ``loop.step``: frames ``(B, num, ...)``."""
    state = vinit.jit(loop, keys, scenarios)
    inputs = _vinputs(loop, keys, scenarios)
    frames = []
    for k in range(num):
        state, frame = vstep.jit(loop, state, jax.tree_util.tree_map(lambda x: x[:, k], inputs))
        frames.append(frame)
    return jax.tree_util.tree_map(lambda *x: np.stack(x, axis=1), *frames)


# Fields that follow from the camera inputs alone (not from the plan or the optimiser).
_SENSED = ("t", "z", "estimate", "forecast_means", "forecast_sigma", "forecast_mask")


def _assert_same_frames(got, want, until):
    """``got`` and ``want`` record the same run: the sensed fields on every frame, every field on
    the frames before ``until`` (a scenario's first trigger) and the trigger flag up to it.

    From a re-plan on, two XLA programs of the same step (a ``lax.scan`` body and a jitted step,
    or a vmapped one) may round the optimiser's arithmetic differently in the last bit, and the
    swarm turns that into another archive: those frames are not compared.
    """
    for name in realtime.Frame._fields:
        a, b = (np.asarray(getattr(f, name)) for f in (got, want))
        a, b = (x.astype(int) if x.dtype == bool else x for x in (a, b))
        upto = len(a) if name in _SENSED else until + (name == "triggered")
        np.testing.assert_allclose(a[:upto], b[:upto], rtol=1e-12, atol=1e-12, err_msg=name)


def _first_trigger(frames) -> int:
    hit = np.flatnonzero(np.asarray(frames.triggered))
    return int(hit[0]) if hit.size else len(np.asarray(frames.t))


@pytest.fixture(scope="module")
def far(robot, crossing):
    sc, _ = crossing
    far = dataclasses.replace(sc, obstacle_p=sc.obstacle_p + jnp.array([3.0, 0.0, 0.0]))
    return far, realtime.run(jax.random.PRNGKey(0), far, CONFIG, robot=robot)


def test_choose_is_the_normalised_tchebycheff_minimum():
    rng = np.random.default_rng(0)
    for _ in range(20):
        F = rng.uniform(0, 10, (12, 3))
        V = np.where(rng.uniform(size=12) < 0.4, rng.uniform(0.1, 1, 12), 0.0)
        valid = rng.uniform(size=12) < 0.9
        i, ok = realtime.choose(jnp.asarray(F), jnp.asarray(V), jnp.asarray(valid))
        feas = valid & (V <= 0)
        assert bool(ok) == feas.any()
        if feas.any():
            Ff = F[feas]
            Fn = (F - Ff.min(0)) / np.where(Ff.max(0) > Ff.min(0), Ff.max(0) - Ff.min(0), 1)
            score = np.where(feas, Fn.max(1), np.inf)
            assert int(i) == int(np.argmin(score))


def test_stop_plan_starts_at_the_state_and_ends_at_rest(robot):
    q = jnp.asarray([0.1, 0.3, 0.2, 0.0, 0.5, 0.0])
    qd = jnp.asarray([0.8, -0.5, 0.3, 0.2, 0.0, 0.5])
    qdd = jnp.asarray([1.0, 0.5, -0.5, 0.0, 0.3, 0.0])
    plan = jax.jit(realtime.stop_plan, static_argnums=4)(robot, q, qd, qdd, 3)
    s = trajectory.sample(plan, jnp.asarray([0.0, float(plan.duration)]))
    np.testing.assert_allclose(np.asarray(s[0][0]), q, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[1][0]), qd, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[2][0]), qdd, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[1][1]), 0.0, atol=1e-12)
    dense = sim.from_plan(plan, 2000.0)
    assert (np.abs(dense.qd).max(0) <= np.asarray(robot.qd_max) * (1 + 1e-6)).all()
    assert (np.abs(dense.qddd).max(0) <= np.asarray(robot.qddd_max) * (1 + 1e-6)).all()
    # a bound on the jerk jump from the executing jerk: the start's jerk (from the dense
    # samples, sim.from_plan) keeps to it, and the stop is no shorter than without it
    qddd = jnp.asarray([-2.0, 1.0, 0.0, 0.5, 0.0, -1.0])
    held = jax.jit(realtime.stop_plan, static_argnums=4)(robot, q, qd, qdd, 3, qddd=qddd, jerk_jump=0.3)
    j0 = sim.from_plan(held, 2000.0).qddd[0]
    assert (np.abs(j0 - np.asarray(qddd)) <= 0.3 * np.asarray(robot.qddd_max) * (1 + 1e-6)).all()
    assert float(held.durations[0]) >= float(plan.durations[0])
    assert np.max(np.abs(dense.qddd[0] - np.asarray(qddd)) / np.asarray(robot.qddd_max)) > 0.3  # it binds


def test_seed_candidates_lie_in_the_box(robot):
    problem = scenarios.example_problem(robot)
    X = jax.jit(realtime.seed_candidates)(problem)
    assert X.shape == (36, problem.num_vars)  # 18 detours, 2 wait-then-go, 16 back-off-wait-go
    assert (np.asarray(X) >= np.asarray(problem.lower)).all() and (np.asarray(X) <= np.asarray(problem.upper)).all()


def test_splices_are_continuous_in_q_qd_qdd(crossing):
    sc, trace = crossing
    f = trace.frames
    changed = np.flatnonzero(np.asarray(f.adopted))
    assert changed.size > 0
    # each decided plan is adopted replan_latency_frames later, and starts there
    L = CONFIG.replan_latency_frames
    decided = np.flatnonzero(np.asarray(f.replanned) | np.asarray(f.fallback))
    np.testing.assert_array_equal(changed, decided[decided + L < len(f.t)] + L)
    # a fallback kept under Config.fallback_hysteresis is adopted again unchanged; every other
    # adopted plan starts at its frame
    t0 = np.asarray(f.plan_t0)
    kept = np.asarray([k > 0 and t0[k] == t0[k - 1] and np.array_equal(f.plan_coeffs[k], f.plan_coeffs[k - 1])
                       for k in changed])
    assert np.asarray(f.fallback)[changed[kept] - L].all()
    np.testing.assert_allclose(t0[changed[~kept]], np.asarray(f.t)[changed[~kept]], atol=1e-12)
    for k in changed:
        if k == 0:
            continue
        old = trajectory.Plan(coeffs=f.plan_coeffs[k - 1], durations=f.plan_durations[k - 1])
        new = trajectory.Plan(coeffs=f.plan_coeffs[k], durations=f.plan_durations[k])
        t = f.t[k]
        a = trajectory.sample(old, jnp.asarray([t - f.plan_t0[k - 1]]))
        b = trajectory.sample(new, jnp.asarray([t - f.plan_t0[k]]))
        for x, y in zip(a[:3], b[:3]):
            np.testing.assert_allclose(np.asarray(y), np.asarray(x), atol=1e-9)
        # the recorded state of an adopting frame is the robot's, moving (not "before the new
        # plan", which would read as at rest)
        for x, y in zip(a[:3], (f.q[k], f.qd[k], f.qdd[k])):
            np.testing.assert_allclose(np.asarray(y), np.asarray(x)[0], atol=1e-9)
    # the dense executed motion is continuous too (no jump between consecutive 1 kHz samples)
    t, q, qd, qdd, _ = trace.executed(1000.0)
    assert np.abs(np.diff(q, axis=0)).max() < 5e-3
    assert np.abs(np.diff(qd, axis=0)).max() < 2e-2
    # and it passes through the recorded frame states (300 Hz puts a sample on every frame time)
    t300, q300 = trace.executed(300.0)[:2]
    k = np.round(np.asarray(f.t) * 300).astype(int)
    np.testing.assert_allclose(t300[k], np.asarray(f.t), atol=1e-12)
    np.testing.assert_allclose(q300[k], np.asarray(f.q), atol=1e-9)
    np.testing.assert_allclose(trace.executed(300.0)[2][k], np.asarray(f.qd), atol=1e-9)


def test_replanning_is_triggered_by_the_prediction(crossing, far):
    (_, trace), (_, trace_far) = crossing, far
    f, g = trace.frames, trace_far.frames
    assert int(np.sum(np.asarray(g.triggered))) == 0  # an obstacle 3 m away never triggers
    assert int(np.sum(np.asarray(g.replanned))) == 0
    triggered = np.flatnonzero(np.asarray(f.triggered))
    assert triggered.size > 0
    # every trigger has a predicted clearance under the margin (or the robot stood still)
    pred = np.asarray(f.predicted_clearance)[triggered]
    assert (pred < float(CONFIG.trigger_margin)).all() or np.asarray(f.fallback).any()


def test_kf_estimate_tracks_the_true_obstacle(crossing):
    sc, trace = crossing
    f = trace.frames
    p_true = np.asarray(scenarios.obstacle_state(sc, f.t)[0])[:, 0]
    est = np.asarray(f.estimate)[:, 0]
    err = np.linalg.norm(est - p_true, axis=-1)
    assert np.median(err[10:]) < 0.05


def test_an_obstacle_not_yet_seen_leaves_no_nan(robot, crossing):
    """A camera latency of 0.2 s: the first frames see nothing, the tracks start later (NaN
    before, by their convention); no NaN reaches the forecast, its sigma, the estimate, the
    predicted clearance (inf while nothing is forecast) or a plan. Latency is a traced camera
    field: the same compiled run."""
    sc, _ = crossing
    lag = jnp.asarray(0.2, sc.camera.latency_s.dtype)  # the leaf's dtype: no new compile
    late = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, latency_s=lag))
    f = realtime.run(jax.random.PRNGKey(0), late, CONFIG, robot=robot).frames
    unseen = ~np.isfinite(np.asarray(f.z)).all(axis=-1)[:, 0]
    assert unseen[:6].all() and not unseen[6:].all()
    first = int(np.argmin(unseen))
    assert not np.asarray(f.forecast_mask)[:first].any() and np.asarray(f.forecast_mask)[first:].any()
    for name in ("estimate", "forecast_means", "forecast_sigma", "predicted_clearance", "plan_coeffs",
                 "plan_durations", "q", "qd", "qdd"):
        assert not np.isnan(np.asarray(getattr(f, name))).any(), name
    np.testing.assert_array_equal(np.asarray(f.estimate)[:first], 0.0)
    assert np.isposinf(np.asarray(f.predicted_clearance)[:first]).all()


def test_true_clearance_is_the_envelope_distance(robot, crossing):
    sc, trace = crossing
    f = trace.frames
    for k in (0, 20, 40):
        ref = jaxplan.clearance(robot, f.q[k], scenarios.obstacles_at(sc, f.t[k]))
        assert float(f.true_clearance[k]) == pytest.approx(float(ref), abs=1e-12)


def test_problem_at_rebuilds_the_replan_problem(robot, crossing):
    sc, trace = crossing
    f = trace.frames
    k = int(np.flatnonzero(np.asarray(f.replanned) | np.asarray(f.fallback))[0])
    problem = realtime.problem_at(trace, sc, CONFIG, k, robot=robot)
    # planned from the state at adoption, replan_latency_frames later on the unchanged plan
    L = CONFIG.replan_latency_frames
    assert L >= 1
    np.testing.assert_allclose(np.asarray(problem.q0), np.asarray(f.q[k + L]), atol=1e-12)
    np.testing.assert_allclose(np.asarray(problem.qd0), np.asarray(f.qd[k + L]), atol=1e-12)
    if bool(f.replanned[k]):
        F, V = jaxplan.planner.evaluate(problem, f.chosen_x[k])
        np.testing.assert_allclose(np.asarray(F), np.asarray(f.chosen_F[k]), rtol=1e-9)
    # the executing jerk at adoption: a central difference of the executed acceleration at 1 kHz
    t, _, _, qdd, _ = trace.executed(rate_hz=1000.0)
    i = int(round(float(f.t[k + L]) * 1000.0))
    jerk = (qdd[i - 1] - qdd[i - 3]) / 2e-3  # just before the adopting frame: the old plan
    np.testing.assert_allclose(np.asarray(problem.qddd0), jerk, atol=0.5)


def test_bad_config_raises_value_error(crossing):
    sc, _ = crossing
    with pytest.raises(ValueError, match="optimizer"):
        realtime.Config(optimizer="adam")
    with pytest.raises(ValueError, match="prediction"):
        realtime.Config(prediction="oracle")
    with pytest.raises(ValueError, match="num_frames"):
        realtime.Config(num_frames=0)
    with pytest.raises(ValueError, match="velocity_decay"):
        realtime.Config(velocity_decay=-1.0)
    with pytest.raises(ValueError, match="sigma_cap"):
        realtime.Config(sigma_cap=float("nan"))
    with pytest.raises(ValueError, match="fallback_hysteresis"):
        realtime.Config(fallback_hysteresis=-1.0)
    with pytest.raises(ValueError, match="fallback_velocity_decay"):
        realtime.Config(fallback_velocity_decay=float("nan"))
    with pytest.raises(ValueError, match="frame_rate"):
        realtime.run(jax.random.PRNGKey(0), sc, realtime.Config(frame_rate=15.0))


def test_choice_weights_pick_the_executed_plan(robot, crossing):
    """``Config.choice_weights`` reaches the choice rule: up to the first optimised re-plan the
    runs are the same (same key, same archive there), and all weight on S1 (S2) picks a plan at
    least as fast (frugal) as the equal weights do. Traced: the same compiled run as ``crossing``."""
    sc, trace = crossing
    k = int(np.flatnonzero(np.asarray(trace.frames.replanned))[0])
    base = np.asarray(trace.frames.chosen_F[k])
    for i, w in ((0, (1.0, 0.0, 0.0)), (1, (0.0, 1.0, 0.0))):
        f = realtime.run(jax.random.PRNGKey(0), sc, dataclasses.replace(CONFIG, choice_weights=w), robot=robot).frames
        assert bool(f.replanned[k]) and not np.any(np.asarray(f.replanned[:k]))
        np.testing.assert_array_equal(np.asarray(f.q[:k + 1]), np.asarray(trace.frames.q[:k + 1]))
        assert float(f.chosen_F[k][i]) <= base[i] + 1e-12
        if i == 0:
            fast = np.asarray(f.chosen_F[k])
    assert not np.allclose(fast, base) or not np.allclose(np.asarray(f.chosen_F[k]), base)  # some choice changed


def test_a_fallback_in_progress_is_kept_under_hysteresis(robot, crossing):
    """With ``fallback_hysteresis`` 0 every fallback frame starts a new stop (the plan's start
    moves on at the next frame); with an infinite factor a stop in progress is never replaced by
    another stop (its start stays). Traced: the same compiled run as ``crossing``."""
    sc, _ = crossing
    changed = {}
    for h in (0.0, 1e30):
        frames = realtime.run(jax.random.PRNGKey(0), sc, dataclasses.replace(CONFIG, fallback_hysteresis=h),
                              robot=robot).frames
        fb, t0 = np.asarray(frames.fallback), np.asarray(frames.plan_t0)
        pairs = [k for k in range(1, len(fb) - 1) if fb[k - 1] and fb[k]]  # a stop active, another fallback
        assert pairs, "the run must fall back on consecutive frames for the test to mean anything"
        changed[h] = sum(bool(t0[k + 1] != t0[k]) for k in pairs)
    assert changed[0.0] > 0 and changed[1e30] == 0


def _fallback_active(frames) -> np.ndarray:
    """Per frame: the active plan (after the frame's adoption) is a fallback stop. A decision at
    frame k is adopted at k + ``replan_latency_frames``, marked by ``adopted``."""
    lat = CONFIG.replan_latency_frames
    adopted, fb = np.asarray(frames.adopted), np.asarray(frames.fallback)
    active, out = False, []
    for j in range(len(adopted)):
        if adopted[j]:
            active = bool(fb[j - lat])
        out.append(active)
    return np.asarray(out)


def test_fallback_retry_replans_every_frame_of_a_stop(robot, crossing):
    """``Config.fallback_retry`` (default on): every frame on which a fallback stop is the active
    plan (away from the goal) is a re-plan trigger; off, some such frames wait (the stop's
    forecast is clear). Traced: the same compiled run as ``crossing``."""
    sc, trace = crossing
    assert CONFIG.fallback_retry is True
    off = realtime.run(jax.random.PRNGKey(0), sc, dataclasses.replace(CONFIG, fallback_retry=False), robot=robot).frames
    for frames, retry in ((trace.frames, True), (off, False)):
        active = _fallback_active(frames) & ~np.asarray(frames.at_goal)
        assert active.sum() > 0, "the run must fall back for the test to mean anything"
        waiting = active & ~np.asarray(frames.triggered)
        assert (waiting.sum() == 0) if retry else (waiting.sum() > 0)


def test_fallback_backs_away_from_an_obstacle_predicted_at_the_stop_point(robot):
    """The fallback is a stop (ends at rest, starts at the state); with a sphere forecast just
    beside the stopped tool it moves the rest point away and gains clearance over a plain stop."""
    import dataclasses as dc

    problem = scenarios.example_problem(robot)
    q0 = problem.q0
    qd0 = jnp.asarray([0.3, 0.1, -0.1, 0.0, 0.1, 0.0])
    tool = np.asarray(jaxplan.kinematics.fk_positions(robot, q0))[6]
    fc = jaxplan.planner.make_forecast([0.0, 1.0], np.stack([tool + [0.0, 0.0, -0.1]] * 2)[None],
                                       [0.06], dtype=robot.dtype)
    problem = dc.replace(problem, qd0=qd0, forecast=fc)
    plan, clear = jax.jit(realtime.fallback_plan, static_argnums=1)(problem, 3)  # one compile, not op by op
    s = trajectory.sample(plan, jnp.asarray([0.0, float(plan.duration)]))
    np.testing.assert_allclose(np.asarray(s[0][0]), q0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[1][0]), qd0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[1][1]), 0.0, atol=1e-12)
    stop = realtime.stop_plan(robot, q0, qd0, jnp.zeros(6), 3)
    lead = problem.forecast.times
    clearance = jax.jit(realtime.forecast_clearance)
    stop_clear = clearance(problem, trajectory.sample(stop, lead)[0], lead)
    assert float(clear) >= float(jnp.min(stop_clear))  # the first lead time is the same for every candidate
    later = clearance(problem, trajectory.sample(plan, lead)[0], lead)[1:]
    assert float(jnp.min(later)) > float(jnp.min(stop_clear[1:])) + 0.01


@pytest.mark.slow  # the vmapped frame step's own compile (~2 min): not in the CI command
def test_run_is_a_python_loop_of_loop_step_and_vmap_is_each_alone(loop, vinit, vstep, crossing, far):
    """``run`` (one lax.scan per scenario) and a Python loop over ``vmap(loop.init)`` and the
    jitted ``vmap(loop.step)`` on both scenarios at once (one compile for both checks) record
    the same frames: the scenario that never re-plans on every frame, the one that does up to
    its first trigger, past which the batched cond runs the re-plan of both and selects."""
    (sc, trace), (sc_far, trace_far) = crossing, far
    num = _first_trigger(trace.frames) + 5  # past the frame where one triggers, the other not
    assert num < CONFIG.num_frames and _first_trigger(trace_far.frames) == CONFIG.num_frames
    keys = jnp.stack([jax.random.PRNGKey(0)] * 2)
    batched = _python_loop(loop, vinit, vstep, keys, _stack(sc, sc_far), num)
    for i, alone in enumerate((trace.frames, trace_far.frames)):
        got = jax.tree_util.tree_map(lambda x: x[i], batched)
        want = jax.tree_util.tree_map(lambda x: np.asarray(x)[:num], alone)
        _assert_same_frames(got, want, min(_first_trigger(want), num))


@pytest.mark.slow  # shares that compile
def test_init_and_step_compile_once(loop, vinit, vstep, crossing, far):
    """Other scenarios and keys of the same shapes reuse the compiled ``init`` and ``step``."""
    keys = jnp.stack([jax.random.PRNGKey(1), jax.random.PRNGKey(2)])
    _python_loop(loop, vinit, vstep, keys, _stack(far[0], crossing[0]), 2)
    _python_loop(loop, vinit, vstep, keys, _stack(crossing[0], crossing[0]), 2)
    assert vinit.traces == 1
    assert vstep.traces == 1
