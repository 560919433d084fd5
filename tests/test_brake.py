"""The jerk-limited brake (:func:`jaxplan.brake.brake_plan`) against the closed-form time-optimal
stop of one joint, Table 2 on finite differences of its positions, the quintic stop it must beat,
the jerk-jump bound, float32 / jit / vmap, and its place among the fallback's candidates."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxplan
from jaxplan import brake, realtime, scenarios, sim, trajectory

SCALE = 0.9


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


@pytest.fixture(scope="module")
def make():
    return jax.jit(brake.brake_plan, static_argnums=4)


def _optimal_time(v0, acc, jerk):
    """The time-optimal stop of one joint from velocity ``v0`` at zero acceleration under
    acceleration and jerk limits (the textbook bang-bang jerk profile): a trapezoidal
    acceleration if the velocity is large enough to reach ``acc``, else a triangle."""
    v0 = abs(v0)
    return v0 / acc + acc / jerk if v0 >= acc * acc / jerk else 2.0 * np.sqrt(v0 / jerk)


@pytest.mark.parametrize("joint", [0, 1, 4])
@pytest.mark.parametrize("frac", [0.05, 0.3, 0.95])
def test_one_joint_stops_in_the_time_optimal_time(robot, make, joint, frac):
    """One joint moving at ``frac`` of its velocity limit, the others at rest: the brake takes the
    time-optimal time (its phase grid is 14 % apart, which costs under 1 %), never less."""
    qd = np.zeros(6)
    qd[joint] = -frac * SCALE * float(robot.qd_max[joint])
    plan, T, ok = make(robot, jnp.zeros(6), jnp.asarray(qd), jnp.zeros(6), 3, SCALE)
    best = _optimal_time(qd[joint], SCALE * float(robot.qdd_max[joint]), SCALE * float(robot.qddd_max[joint]))
    assert bool(ok)
    assert best * (1 - 1e-9) <= float(T) <= best * 1.01
    np.testing.assert_allclose(float(plan.durations[:3].sum()), float(T), rtol=1e-12)


def _state(robot, rng_values):
    """A state within ``SCALE`` of Table 2: velocity and acceleration fractions in [-1, 1]."""
    v, a = np.asarray(rng_values[:6]), np.asarray(rng_values[6:])
    q = jnp.asarray([0.2, 0.3, -0.2, 0.1, 0.5, 0.0])
    return q, jnp.asarray(0.9 * SCALE * v * np.asarray(robot.qd_max)), jnp.asarray(0.6 * SCALE * a * np.asarray(robot.qdd_max))


def _stop_time(plan, rate=2000.0):
    """When every joint is at rest for good (s), from dense samples of the plan."""
    dense = sim.from_plan(plan, rate)
    moving = np.abs(dense.qd).max(axis=1) > 1e-9
    return dense.t[np.nonzero(moving)[0][-1] + 1] if moving.any() else 0.0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=12, max_size=12))
def test_brake_is_within_table_2_ends_at_rest_and_beats_the_quintic_stop(robot, make, values):
    """From a state within the limits: starts at the state, ends at rest, velocity, acceleration
    and jerk within ``SCALE`` of Table 2 on finite differences of 2 kHz positions (np.gradient,
    not the plan's own derivatives), and at rest no later than the quintic stop."""
    q, qd, qdd = _state(robot, values)
    plan, T, ok = make(robot, q, qd, qdd, 4, SCALE)
    assert bool(ok)
    t = np.arange(0.0, float(plan.duration) + 1e-9, 1.0 / 2000.0)
    pos = np.asarray(trajectory.sample(plan, jnp.asarray(t))[0])
    fd = sim.from_samples(t, pos)
    # one velocity that grows while the acceleration turns round is allowed its unavoidable overshoot
    overshoot = np.where(np.asarray(qd * qdd) > 0, np.asarray(qdd) ** 2 / (2 * SCALE * np.asarray(robot.qddd_max)), 0.0)
    v_lim = np.maximum(SCALE * np.asarray(robot.qd_max), np.abs(np.asarray(qd)) + overshoot)
    assert (np.abs(fd.qd[2:-2]).max(0) <= v_lim * 1.002).all()
    assert (np.abs(fd.qdd[3:-3]).max(0) <= SCALE * np.asarray(robot.qdd_max) * 1.01).all()
    assert (np.abs(fd.qddd[4:-4]).max(0) <= SCALE * np.asarray(robot.qddd_max) * 1.01).all()
    start = trajectory.sample(plan, jnp.asarray([0.0, float(plan.duration)]))
    for x, want in zip(start[:3], (q, qd, qdd)):
        np.testing.assert_allclose(np.asarray(x[0]), np.asarray(want), atol=1e-12)
    np.testing.assert_allclose(np.asarray(start[1][1]), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(start[2][1]), 0.0, atol=1e-9)
    quintic = realtime.stop_plan(robot, q, qd, qdd, 4, SCALE)
    assert float(T) <= _stop_time(quintic) + 0.016  # the brake's shortest phases: 5 ms each


def test_the_first_jerk_keeps_to_the_jump_bound(robot, make):
    """With ``jerk_jump`` the first phase's jerk is within that fraction of Table 2 of the executing
    jerk, and the bound costs time. An executing jerk that drives every moving joint's
    acceleration the wrong way leaves no three-phase stop within a tight bound: ``ok`` is then
    False (and the fallback keeps its quintic candidates)."""
    q, qd, qdd = _state(robot, [0.8, -0.5, 0.3, 0.2, 0.0, 0.5, 0.4, 0.2, -0.3, 0.0, 0.1, 0.5])
    wrong_way = jnp.asarray(np.asarray(robot.qddd_max) * np.sign(np.asarray(qd)))
    assert not bool(make(robot, q, qd, qdd, 3, SCALE, wrong_way, 0.25)[2])
    qddd = jnp.zeros(6)
    free, T_free, _ = make(robot, q, qd, qdd, 3, SCALE)
    plan, T, ok = make(robot, q, qd, qdd, 3, SCALE, qddd, 0.25)
    assert bool(ok)
    first = np.asarray(trajectory.sample(plan, jnp.asarray([0.0]))[3][0])
    assert (np.abs(first - np.asarray(qddd)) <= 0.25 * np.asarray(robot.qddd_max) * (1 + 1e-9)).all()
    assert float(T) > float(T_free)


def test_brake_eager_jit_vmap_and_float32(robot, make):
    """Eager == jit; vmap over states == a loop; float32 gives a finite plan within float32 of float64."""
    states = [_state(robot, np.random.default_rng(k).uniform(-1, 1, 12)) for k in range(3)]
    eager = brake.brake_plan(robot, *states[0], 3, SCALE)
    jitted = make(robot, *states[0], 3, SCALE)
    for a, b in zip(jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-12)
    stacked = [jnp.stack(x) for x in zip(*states)]
    batched = jax.vmap(lambda q, qd, qdd: brake.brake_plan(robot, q, qd, qdd, 3, SCALE))(*stacked)
    for k, s in enumerate(states):
        one = make(robot, *s, 3, SCALE)
        for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(batched)):
            np.testing.assert_allclose(np.asarray(b[k]), np.asarray(a), rtol=1e-12, atol=1e-12)
    r32 = jaxplan.irb120(jnp.float32)
    p32, T32, ok32 = make(r32, *(x.astype(jnp.float32) for x in states[0]), 3, SCALE)
    assert p32.coeffs.dtype == jnp.float32 and bool(ok32)
    assert np.isfinite(np.asarray(p32.coeffs)).all()
    np.testing.assert_allclose(float(T32), float(jitted[1]), rtol=2e-2)


def test_the_brake_is_a_fallback_candidate_and_a_plain_stop(robot):
    """Driving toward a sphere: with the brake among the candidates the chosen fallback scores no
    worse, and its score is its fallback_score; the plain stop brakes where that stops sooner."""
    problem = scenarios.example_problem(robot)
    tool = np.asarray(jaxplan.kinematics.fk_positions(robot, problem.q0))[6]
    times = np.linspace(0.0, 1.0, 7)
    path = np.broadcast_to(tool + [0.0, 0.0, -0.12], (7, 3))
    fc = jaxplan.planner.make_forecast(times, path[None], [0.05], dtype=robot.dtype)
    problem = dataclasses.replace(problem, qd0=jnp.asarray([0.0, 0.6, 0.4, 0.0, 0.0, 0.0], robot.dtype), forecast=fc)
    choose = jax.jit(realtime.fallback_choice, static_argnums=1)
    _, _, without = choose(problem, 3)
    plan, _, score = choose(problem, 3, brake=True)  # traced: the same program decides both
    assert float(score) <= float(without) * (1 + 1e-12)
    np.testing.assert_allclose(float(score), float(realtime.fallback_score(problem, plan)[0]), rtol=1e-9)
    stop = realtime.plain_stop(robot, problem.q0, problem.qd0, problem.qdd0, 3, 0.9, brake=jnp.asarray(True))
    fast, T, ok = brake.brake_plan(robot, problem.q0, problem.qd0, problem.qdd0, 3, 0.9)
    assert bool(ok)
    np.testing.assert_allclose(np.asarray(stop.coeffs), np.asarray(fast.coeffs), atol=1e-12)
    off = realtime.plain_stop(robot, problem.q0, problem.qd0, problem.qdd0, 3, 0.9, brake=jnp.asarray(False))
    quintic = realtime.stop_plan(robot, problem.q0, problem.qd0, problem.qdd0, 3, 0.9)
    np.testing.assert_allclose(np.asarray(off.coeffs), np.asarray(quintic.coeffs), atol=1e-12)


def test_the_loop_brakes_by_default_where_it_can():
    """``Config.fallback_brake`` None (the default) is on where the brake's three phases fit
    (``num_segments >= 3``) and off below, where an explicit True is refused; an explicit value wins."""
    assert realtime.Config().fallback_brake is None and realtime.Config().brake_on is True
    assert realtime.Config(num_segments=2).brake_on is False
    assert dataclasses.replace(realtime.Config(), num_segments=1).brake_on is False
    assert realtime.Config(fallback_brake=False).brake_on is False
    flag = jnp.asarray(True)
    assert realtime.Config(fallback_brake=flag).brake_on is flag
    with pytest.raises(ValueError, match="fallback_brake"):
        realtime.Config(fallback_brake=True, num_segments=2)
    leaves = jax.tree_util.tree_leaves(realtime.Config())
    assert len(leaves) == len(jax.tree_util.tree_leaves(realtime.Config(fallback_brake=False))) - 1
    assert realtime.Config().choice_weights == (2.0, 1.0, 1.0)
