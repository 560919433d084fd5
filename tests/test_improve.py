"""Re-plans to arrive sooner (``realtime.Config.improve_ratio``): when they fire, what they adopt,
and that one which finds nothing faster changes nothing (no fallback)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import realtime, scenarios

CONFIG = realtime.Config(num_frames=4, num_particles=8, archive_size=8, num_iterations=2, horizon_points=9)


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


@pytest.fixture(scope="module")
def setup(robot):
    """The paper's task with its obstacle 3 m away, and a loop state whose active plan is the
    same move at 0.3 of the limit scale (an optimised plan: the archive holds rows)."""
    sc = scenarios.paper_task(robot=robot)
    sc = dataclasses.replace(sc, obstacle_p=sc.obstacle_p + jnp.array([3.0, 0.0, 0.0]))
    loop = realtime.make_loop(robot, sc, CONFIG)
    key = jax.random.PRNGKey(0)
    state = loop.init(key, sc)
    slow_cfg = dataclasses.replace(CONFIG, replan=dataclasses.replace(CONFIG.replan, limit_scale=0.3))
    slow = realtime.initial_plan(robot, sc, slow_cfg)
    mid = 0.5 * (loop.template.lower + loop.template.upper)
    optimised = state._replace(plan=slow, archive_x=jnp.broadcast_to(mid, state.archive_x.shape),
                               archive_valid=jnp.ones_like(state.archive_valid))
    return sc, loop, key, state, optimised


def _check(loop, state, frame, t=0.0):
    q, qd, qdd = (x[0] for x in jaxplan.trajectory.sample(state.plan, jnp.asarray([t]))[:3])
    return bool(realtime.improving(loop, state, jnp.asarray(frame), jnp.asarray(t), q, qd, qdd,
                                   jnp.asarray(False), jnp.asarray(False)))


def _numpy_possible(robot, state, qg, ratio, limit_scale, t=0.0) -> bool:
    """Independent of jaxplan's quintic code: per joint, the quintic from the plan's state at ``t``
    to rest at ``qg`` in (what is left) / ratio from a 6 x 6 boundary-value solve, 17 samples
    within ``limit_scale`` of Table 2 and inside the joint range."""
    q, qd, qdd = (np.asarray(x[0], float) for x in jaxplan.trajectory.sample(state.plan, jnp.asarray([t]))[:3])
    T = (float(state.plan.duration) - t) / ratio
    A = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                  [1, T, T**2, T**3, T**4, T**5], [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
                  [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3]], float)
    ts = np.linspace(0.0, T, 17)
    ok = True
    for j in range(6):
        c = np.linalg.solve(A, [q[j], qd[j], qdd[j], float(qg[j]), 0.0, 0.0])
        pos = np.polyval(c[::-1], ts)
        for k, lim in ((1, robot.qd_max), (2, robot.qdd_max), (3, robot.qddd_max)):
            d = np.polyval(np.polyder(c[::-1], k), ts)
            ok &= bool(np.all(np.abs(d) <= limit_scale * float(lim[j])))
        ok &= bool(np.all((pos >= float(robot.q_min[j])) & (pos <= float(robot.q_max[j]))))
    return ok


def test_improving_fires_on_a_slow_optimised_plan_only(setup):
    """A plan 0.3 of the limit scale slow is improvable on a check frame; not between check frames,
    not on the initial plan (the nominal move, empty archive), not when another trigger fired,
    not with ``improve_ratio = inf``, and not when 1 / ratio of what is left is too short for
    one quintic within the limits (ratio 50) -- where a numpy boundary-value solve says the same."""
    _, loop, _, initial, optimised = setup
    assert optimised.plan.duration > 1.5 * initial.plan.duration  # the premise: the plan is slow
    assert _check(loop, optimised, 0) and _check(loop, optimised, CONFIG.improve_period)
    assert not _check(loop, optimised, 1)
    assert not _check(loop, initial, 0)
    t = 0.0
    q, qd, qdd = (x[0] for x in jaxplan.trajectory.sample(optimised.plan, jnp.asarray([t]))[:3])
    assert not bool(realtime.improving(loop, optimised, jnp.asarray(0), jnp.asarray(t), q, qd, qdd,
                                       jnp.asarray(True), jnp.asarray(False)))
    for ratio in (float("inf"), 50.0):
        other = realtime.make_loop(loop.robot, setup[0], dataclasses.replace(CONFIG, improve_ratio=ratio))
        assert not _check(other, optimised, 0)
    ls, qg = float(CONFIG.replan.limit_scale), setup[0].q_goal
    seen = set()
    for ratio in (1.25, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 50.0):  # the plan is 8.3 s: fast enough up to ~5x
        other = realtime.make_loop(loop.robot, setup[0], dataclasses.replace(CONFIG, improve_ratio=ratio))
        want = _numpy_possible(loop.robot, optimised, qg, ratio, ls)
        assert _check(other, optimised, 0) == want, ratio
        seen.add(want)
    assert seen == {True, False}  # the grid crosses the limit


@pytest.fixture(scope="module")
def step():
    return jax.jit(lambda lp, s, i: lp.step(s, i))


def _frames(loop, key, sc, n):
    inputs = loop.inputs(key, sc)
    return [jax.tree_util.tree_map(lambda x: x[k], inputs) for k in range(n)]


def test_an_improving_replan_adopts_a_plan_ratio_times_faster(setup, step):
    """Frame 0 re-plans (nothing else triggers: the obstacle is 3 m away) and, one frame later
    (the latency budget), adopts a plan whose duration times ``improve_ratio`` is at most what
    was left of the slow one; no fallback."""
    sc, loop, key, _, state = setup
    (s1, f0), inputs = step(loop, state, _frames(loop, key, sc, 1)[0]), _frames(loop, key, sc, 2)
    assert bool(f0.triggered) and bool(f0.replanned) and not bool(f0.fallback)
    assert float(f0.predicted_clearance) > float(CONFIG.trigger_margin)
    s2, f1 = step(loop, s1, inputs[1])
    assert bool(f1.adopted) and not bool(s2.fallback)
    left = float(state.plan.duration) - CONFIG.replan_latency_frames / CONFIG.frame_rate
    assert float(s2.plan.duration) * CONFIG.improve_ratio <= left + 1e-9
    assert float(s2.plan_t0) == pytest.approx(CONFIG.replan_latency_frames / CONFIG.frame_rate)


def test_an_improving_replan_that_finds_nothing_keeps_the_plan(setup, step):
    """With a zero jerk jump allowed no new plan is feasible: the improving re-plan ran (its
    evaluations are recorded) but nothing is adopted or pending, and it is no fallback stop --
    the active plan is still clear of the forecast. The same compiled step (a traced field)."""
    sc, loop, key, _, state = setup
    strict = dataclasses.replace(CONFIG, replan=dataclasses.replace(CONFIG.replan, jerk_jump=0.0))
    loop = realtime.make_loop(loop.robot, sc, strict)
    s1, f0 = step(loop, state, _frames(loop, key, sc, 1)[0])
    assert bool(f0.triggered) and int(f0.evaluations) > 0
    assert not bool(f0.replanned) and not bool(f0.fallback) and not bool(s1.pending) and not bool(s1.fallback)
    np.testing.assert_array_equal(np.asarray(s1.plan.coeffs), np.asarray(state.plan.coeffs))
    assert float(s1.plan_t0) == float(state.plan_t0)
