"""The fallback's candidate score (:func:`jaxplan.realtime.fallback_score`) against its formula
evaluated with the envelope's own clearance functions, and what it prefers; the stop near a range."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import envelope, realtime, scenarios, sim, trajectory


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


def _problem(robot, qd0, rise=0.05):
    """The example problem's start, moving with ``qd0``, and a 5 cm sphere under the tool that
    rises ``rise`` m/s over a 1 s forecast of 7 lead times."""
    problem = scenarios.example_problem(robot)
    tool = np.asarray(jaxplan.kinematics.fk_positions(robot, problem.q0))[6]
    times = np.linspace(0.0, 1.0, 7)
    path = tool + [0.0, 0.0, -0.12] + np.outer(times, [0.0, 0.0, rise])
    fc = jaxplan.planner.make_forecast(times, path[None], [0.05], dtype=robot.dtype)
    assert not np.asarray(problem.static.mask).any()  # the forecast sphere is the only obstacle
    return dataclasses.replace(problem, qd0=jnp.asarray(qd0, robot.dtype), forecast=fc), times, path


CLOSING = 1e-4  # m/s: the score's closing-speed scale


def _reference(robot, problem, plan, offset, times, path, others=(), closing_scale=CLOSING):
    """The score's formula, one lead time at a time, with envelope.clearance / self_clearance;
    ``others``: the paths of more 5 cm spheres (the closing speed is the largest over the spheres,
    from numpy point-segment distances)."""
    def sphere(centre):
        return envelope.Obstacles(a=jnp.asarray(centre[None]), b=jnp.asarray(centre[None]),
                                  radius=jnp.asarray([0.05]), mask=jnp.asarray([True]))

    def capsule_distances(q, centre):  # every envelope capsule to the 5 cm sphere, numpy
        a, b, r = (np.asarray(x) for x in envelope.capsules_world(robot, q))
        u = np.clip(np.einsum("cj,cj->c", centre - a, b - a) / np.maximum(np.einsum("cj,cj->c", b - a, b - a), 1e-30), 0, 1)
        return np.linalg.norm(a + u[:, None] * (b - a) - centre, axis=-1) - r - 0.05

    def closing_on(centre, q, q_next):  # the sphere's separation (nearest capsule) under 10 cm
        d = capsule_distances(q, centre)  # shrinking, or any capsule in contact going deeper
        d_next = capsule_distances(q_next, centre)
        sep = -(d_next.min() - d.min()) * 60.0 if d.min() < 0.10 else 0.0
        deeper = np.where(d < 0.0, -(d_next - d) * 60.0, 0.0)
        return float(max(sep, deeper.max(), 0.0))

    paths = [path, *others]
    score, smallest = 0.0, np.inf
    for k, t in enumerate(times):
        q = trajectory.sample(plan, jnp.asarray([offset + t]))[0][0]
        q_next = trajectory.sample(plan, jnp.asarray([offset + t + 1.0 / 60.0]))[0][0]
        d_obs = min(float(envelope.clearance(robot, q, sphere(p[k]))) for p in paths)
        d_self = float(envelope.self_clearance(robot, q)) - float(problem.params.self_margin)
        c = float(np.clip(min(d_obs, d_self), -0.1, 1.0))
        # each sphere where it will be at t, and where it is at t = 0 (times[0])
        closing = max(max(closing_on(p[k], q, q_next), closing_on(p[0], q, q_next)) for p in paths)
        score += np.exp(-t / 0.5) * (np.exp(-c / 0.02) + closing / closing_scale)
        smallest = min(smallest, c)
    return score, smallest


def test_fallback_score_is_its_formula(robot):
    problem, times, path = _problem(robot, [0.3, 0.1, -0.1, 0.0, 0.1, 0.0])
    plan = realtime.stop_plan(robot, problem.q0, problem.qd0, jnp.zeros(6), 3)
    score_fn = jax.jit(realtime.fallback_score)
    for offset in (0.0, 0.2):
        score, clear = score_fn(problem, plan, offset)
        ref, ref_clear = _reference(robot, problem, plan, offset, times, path)
        np.testing.assert_allclose(float(score), ref, rtol=1e-9)
        np.testing.assert_allclose(float(clear), ref_clear, rtol=1e-9, atol=1e-12)
    # Config.fallback_closing_speed's scale (traced: the same compile), and it matters here
    score, _ = score_fn(problem, plan, 0.0, 1e-5)
    np.testing.assert_allclose(float(score), _reference(robot, problem, plan, 0.0, times, path, closing_scale=1e-5)[0],
                               rtol=1e-9)
    assert float(score) > 1.5 * float(score_fn(problem, plan, 0.0)[0])


def test_fallback_score_penalises_the_robot_closing_on_a_near_obstacle(robot):
    """Two stops from mirror-image velocities, one driving the arm down toward the sphere under
    the tool, one up: the closing one scores worse."""
    problem, times, path = _problem(robot, np.zeros(6), rise=0.0)
    score_fn = jax.jit(realtime.fallback_score)
    down = jnp.asarray([0.0, 0.6, 0.4, 0.0, 0.0, 0.0])  # shoulder and elbow forward: the tool drops
    scores = {}
    for name, qd in (("toward", down), ("away", -down)):
        prob = dataclasses.replace(problem, qd0=qd)
        plan = realtime.stop_plan(robot, prob.q0, qd, jnp.zeros(6), 3)
        scores[name] = float(score_fn(prob, plan)[0])
        ref, _ = _reference(robot, prob, plan, 0.0, times, path)
        np.testing.assert_allclose(scores[name], ref, rtol=1e-9)
    assert scores["toward"] > scores["away"]


def test_fallback_score_counts_the_closing_on_each_obstacle(robot):
    """A stop that lifts the tool away from the sphere under it and toward a second sphere above
    it: the clearance to the nearest sphere grows, but the arm closes on the other one, and that
    counts (the closing speed is taken per obstacle, not on the minimum clearance)."""
    problem, times, _ = _problem(robot, np.zeros(6), rise=0.0)
    tool = np.asarray(jaxplan.kinematics.fk_positions(robot, problem.q0))[6]
    below = np.broadcast_to(tool + [0.0, 0.0, -0.12], (times.size, 3))
    above = np.broadcast_to(tool + [0.0, 0.0, 0.34], (times.size, 3))
    up = jnp.asarray([0.0, -0.6, -0.4, 0.0, 0.0, 0.0])  # shoulder and elbow back: the tool rises
    plan = realtime.stop_plan(robot, problem.q0, up, jnp.zeros(6), 3)
    score_fn = jax.jit(realtime.fallback_score)
    scores = {}
    for name, paths in (("below", [below]), ("both", [below, above])):
        fc = jaxplan.planner.make_forecast(times, np.stack(paths), [0.05] * len(paths), dtype=robot.dtype)
        prob = dataclasses.replace(problem, qd0=up, forecast=fc)
        scores[name] = float(score_fn(prob, plan)[0])
        ref, _ = _reference(robot, prob, plan, 0.0, times, paths[0], others=paths[1:])
        np.testing.assert_allclose(scores[name], ref, rtol=1e-9)
    # the sphere below is the nearest while the stop moves (lead times 0 and 1/6 s: its
    # clearance -1.0 and 3.9 cm, the one above 5.6 and 4.8 cm), so a closing speed taken on the
    # minimum clearance would not see the arm closing on the one above
    assert scores["both"] > scores["below"] + 100.0


def test_initial_plan_is_within_table_2_on_random_moves(robot):
    """The rest-to-rest move through K - 1 vias peaks higher than one quintic (its jerk at t = 0
    was up to 1.19 x Table 2 on sampled scenarios): the plan is slowed until it is within
    ``limit_scale`` of every rate limit, checked on a 2 kHz resampling."""
    from types import SimpleNamespace

    from jaxplan import sim

    # random starts and goals as scenarios.sample draws them (its draw alone: one small compile)
    q = scenarios.random_configurations(jax.random.PRNGKey(3), 24, robot=robot)
    batch = SimpleNamespace(q_start=q[:12], q_goal=q[12:])
    config = realtime.Config()
    make = jax.jit(lambda qs, qg: realtime.initial_plan(robot, SimpleNamespace(q_start=qs, q_goal=qg), config))
    scale = float(config.replan.limit_scale)
    for qs, qg in zip(batch.q_start, batch.q_goal):
        dense = sim.from_plan(make(qs, qg), 2000.0)
        for x, limit in ((dense.qd, robot.qd_max), (dense.qdd, robot.qdd_max), (dense.qddd, robot.qddd_max)):
            assert (np.abs(x).max(0) <= scale * np.asarray(limit) * (1 + 2e-3)).all()
        np.testing.assert_allclose(dense.q[0], np.asarray(qs), atol=1e-12)
        np.testing.assert_allclose(dense.q[-1], np.asarray(qg), atol=1e-9)
    # with a jerk-jump bound the start from rest keeps its first jerk within it (2 kHz samples)
    held = dataclasses.replace(config, replan=dataclasses.replace(config.replan, jerk_jump=0.2))
    make = jax.jit(lambda qs, qg: realtime.initial_plan(robot, SimpleNamespace(q_start=qs, q_goal=qg), held))
    bound = []
    for qs, qg in zip(batch.q_start[:4], batch.q_goal[:4]):
        j0 = sim.from_plan(make(qs, qg), 2000.0).qddd[0]
        bound.append(np.max(np.abs(j0) / np.asarray(robot.qddd_max)))
    assert max(bound) <= 0.2 * (1 + 1e-6) and max(bound) > 0.15  # held to the bound, and it binds



def test_a_turn_back_stop_ends_at_rest_near_its_start(robot):
    """``carry = 0``: brake and come back to ``q + offset`` (at rest), starting at the state,
    within Table 2 (2 kHz resampling)."""
    from jaxplan import sim

    q = jnp.asarray([0.1, 0.3, 0.2, 0.0, 0.5, 0.0])
    qd = jnp.asarray([0.8, -0.5, 0.3, 0.2, 0.0, 0.5])
    offset = jnp.asarray([-0.1, 0.05, 0.0, 0.0, 0.1, 0.0])
    make = jax.jit(realtime.stop_plan, static_argnums=4)
    plan = make(robot, q, qd, jnp.zeros(6), 3, 1.0, offset, 0.0)
    s = trajectory.sample(plan, jnp.asarray([0.0, float(plan.duration)]))
    np.testing.assert_allclose(np.asarray(s[0][0]), q, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[1][0]), qd, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[0][1]), q + offset, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s[1][1]), 0.0, atol=1e-12)
    carried = make(robot, q, qd, jnp.zeros(6), 3, 1.0, offset, 1.0)  # the stop point lies ahead
    ahead = np.asarray(trajectory.sample(carried, jnp.asarray([float(carried.duration)]))[0][0]) - np.asarray(q)
    assert float(np.dot(ahead - np.asarray(offset), np.asarray(qd))) > 0.05
    dense = sim.from_plan(plan, 2000.0)
    for x, limit in ((dense.qd, robot.qd_max), (dense.qdd, robot.qdd_max), (dense.qddd, robot.qddd_max)):
        assert (np.abs(x).max(0) <= np.asarray(limit) * (1 + 2e-3)).all()


def test_fallback_choice_is_the_least_scored_candidate(robot):
    """The chosen fallback's score is its :func:`fallback_score`, no worse than the plain stop's
    or the plain turn back's (both are candidates)."""
    problem, _, _ = _problem(robot, [0.0, 0.6, 0.4, 0.0, 0.0, 0.0], rise=0.0)  # driving toward the sphere
    plan, clear, score = jax.jit(realtime.fallback_choice, static_argnums=1)(problem, 3)
    score_fn = jax.jit(realtime.fallback_score)
    again, again_clear = score_fn(problem, plan)
    np.testing.assert_allclose(float(score), float(again), rtol=1e-9)
    np.testing.assert_allclose(float(clear), float(again_clear), rtol=1e-9, atol=1e-12)
    z = jnp.zeros(6)
    for carry in (1.0, 0.0):
        other = realtime.stop_plan(robot, problem.q0, problem.qd0, z, 3, 1.0, z, carry)
        assert float(score) <= float(score_fn(problem, other)[0]) * (1 + 1e-9)


def test_stop_plan_keeps_a_joint_that_would_overshoot_its_range_inside_it(robot):
    """J4 runs toward its upper limit: the one-quintic stop (two segments: no room to split)
    overshoots the range, the three-segment stop holds J4 from its own shorter stop on and
    moves every other joint exactly as the one-quintic stop does."""
    q = jnp.asarray([-1.0129, 0.8937, -0.8519, 2.7405, 0.9776, 3.1439])
    qd = jnp.asarray([-0.316, -0.5879, 0.1706, 0.3512, 0.9448, -0.84])
    qdd = jnp.asarray([0.9298, -1.8218, -0.9455, -0.6032, -1.2866, 1.1628])
    make = jax.jit(realtime.stop_plan, static_argnums=4)
    single, split = make(robot, q, qd, qdd, 2, 0.9), make(robot, q, qd, qdd, 3, 0.9)
    one, two = sim.from_plan(single, 2000.0), sim.from_plan(split, 2000.0)
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    assert one.q[:, 3].max() > hi[3] + 1e-3  # the one-quintic stop leaves J4's range
    assert (two.q <= hi + 1e-9).all() and (two.q >= lo - 1e-9).all()
    for x, limit in ((two.qd, robot.qd_max), (two.qdd, robot.qdd_max), (two.qddd, robot.qddd_max)):
        assert (np.abs(x).max(0) <= 0.9 * np.asarray(limit) * (1 + 2e-3)).all()
    T = float(single.durations[0])
    t = jnp.linspace(0.0, T, 301)
    others = [0, 1, 2, 4, 5]
    for a, b in zip(trajectory.sample(split, t), trajectory.sample(single, t)):
        np.testing.assert_allclose(np.asarray(a)[:, others], np.asarray(b)[:, others], atol=1e-9)
    pos, vel = trajectory.sample(split, jnp.asarray([0.0, float(split.duration)]))[:2]  # (start, end)
    np.testing.assert_allclose(np.asarray(pos[0]), q, atol=1e-12)
    np.testing.assert_allclose(np.asarray(vel[0]), qd, atol=1e-12)
    np.testing.assert_allclose(np.asarray(vel[1]), 0.0, atol=1e-12)
