"""``realtime.escape_choice`` / ``escape_clearance`` and ``Config.fallback_escape``.

A robot at rest, an obstacle coming along a line through its tool, the forecast the truth: the
fallback's own choice is forecast to be hit, the escape to keep clear, and replayed in MuJoCo
against the true path (its own geometry; Table 2 on finite differences of the positions) it
does. ``escape_clearance`` is the smallest ``jaxplan.clearance`` over the window; jit, float32.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import envelope, realtime, scenarios, sim, trajectory
from crossing_cases import crossing, true_forecast


def _problem(robot, sc, t0=0.0):
    times = np.linspace(0.0, 3.0, 25)
    problem = jaxplan.planner.make_problem(robot, sc.q_start, sc.q_goal, forecast=true_forecast(sc, t0, times, robot.dtype))
    return problem


_choose = jax.jit(realtime.escape_choice, static_argnums=1)  # one compile per dtype for the module


@pytest.fixture(scope="module")
def case():
    robot, sc = crossing()
    problem = _problem(robot, sc)
    esc, clear = _choose(problem, 3, 0.9)
    return robot, sc, problem, esc, clear


def test_the_escape_keeps_clear_in_mujoco_where_the_fallback_is_hit(case):
    robot, sc, problem, esc, clear = case
    stop = realtime.stop_plan(robot, problem.q0, problem.qd0, problem.qdd0, 3, 0.9)  # at rest: stay
    assert float(realtime.escape_clearance(problem, stop)) < 0 < float(clear)
    t = np.linspace(0.0, realtime.ESCAPE_WINDOW, 2501)
    q, qd, qdd, qddd = (np.asarray(x) for x in trajectory.sample(esc, jnp.asarray(t)))
    rep = sim.validate(sim.Trajectory(t, q, qd, qdd, qddd), sc, robot=robot)
    assert rep.contacts == 0 and rep.min_distance > 0 and rep.within_limits
    dt = t[1] - t[0]
    fd_v = np.gradient(q, dt, axis=0)
    assert np.all(np.abs(fd_v) <= 0.9 * np.asarray(robot.qd_max) * 1.001)
    assert np.all(np.abs(np.gradient(fd_v, dt, axis=0)[2:-2]) <= 0.9 * np.asarray(robot.qdd_max) * 1.01)


def test_escape_clearance_is_the_smallest_clearance_over_the_window(case):
    robot, sc, problem, esc, clear = case
    s = np.linspace(0.0, realtime.ESCAPE_WINDOW, 51)
    q = np.asarray(trajectory.sample(esc, jnp.asarray(s))[0])
    p, _ = scenarios.obstacle_state(sc, jnp.asarray(s))
    obs = envelope.Obstacles(a=p, b=p, radius=jnp.broadcast_to(sc.obstacle_radius, p.shape[:-1]),
                             mask=jnp.broadcast_to(sc.obstacle_mask, p.shape[:-1]))
    direct = float(jnp.min(jax.vmap(lambda qi, oi: jaxplan.clearance(robot, qi, oi))(jnp.asarray(q), obs)))
    self_c = float(np.min(np.asarray(envelope.self_clearance(robot, q)))) - float(problem.params.self_margin)
    # the forecast's linear interpolation between its 0.125 s points against the Hermite truth: < 1 mm
    np.testing.assert_allclose(float(clear), min(direct, self_c), atol=1e-3)
    np.testing.assert_allclose(float(realtime.escape_clearance(problem, esc)), float(clear), rtol=1e-12)
    # what is left of it, a frame later, from the forecast a frame later
    later = dataclasses.replace(problem, forecast=true_forecast(sc, 1 / 30, np.linspace(0.0, 3.0, 25)))
    assert abs(float(realtime.escape_clearance(later, esc, offset=1 / 30)) - float(clear)) < 0.01


def test_eager_equals_jit(case):
    robot, sc, problem, esc, clear = case
    with jax.disable_jit():
        eager = realtime.escape_clearance(problem, esc)
    np.testing.assert_allclose(float(eager), float(clear), rtol=1e-9)


@pytest.mark.slow  # a float32 compile of the escape family (about 25 s here)
def test_float32_finds_the_same_escape(case):
    robot, sc, problem, esc, clear = case
    r32, sc32 = crossing(dtype=jnp.float32)
    p32 = _problem(r32, sc32)
    plan32, clear32 = _choose(p32, 3, 0.9)
    assert plan32.coeffs.dtype == jnp.float32 and clear32.dtype == jnp.float32
    assert abs(float(clear32) - float(clear)) < 2e-3


def test_no_escape_where_the_obstacle_is_already_on_the_arm():
    robot, sc = crossing(speed=0.0, radius=0.12)
    _, clear = _choose(_problem(robot, sc), 3, 0.9)  # the same shapes: no new compile
    assert float(clear) < 0


def test_config_fallback_escape_is_a_static_bool():
    cfg = realtime.Config(fallback_escape=True)
    assert cfg.fallback_escape is True
    # static: in the tree structure (a new compile), not a leaf
    assert jax.tree_util.tree_structure(cfg) != jax.tree_util.tree_structure(realtime.Config())
    assert len(jax.tree_util.tree_leaves(cfg)) == len(jax.tree_util.tree_leaves(realtime.Config()))
    with pytest.raises(ValueError, match="Config.fallback_escape"):
        realtime.Config(fallback_escape=1)
