"""MuJoCo validation: contacts and distances from MuJoCo itself, dense limits, the S2 cross-check."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import envelope, objectives, scenarios, sim, trajectory


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


@pytest.fixture(scope="module")
def nominal(robot):
    sc = scenarios.paper_task(robot=robot)
    T = scenarios.nominal_duration(robot, sc.q_start, sc.q_goal)
    plan = trajectory.through_vias(sc.q_start, jnp.zeros(6), jnp.zeros(6), jnp.zeros((0, 6)), sc.q_goal,
                                   jnp.array([T]))
    return sc, plan


def test_crossing_obstacle_collides_with_the_nominal_plan(robot, nominal):
    sc, plan = nominal
    rep = sim.validate(plan, sc, robot=robot, rate_hz=200.0)
    assert rep.contacts > 0 and rep.min_distance < 0
    # MuJoCo's minimum distance equals jaxplan's clearance along the same samples
    traj = sim.from_plan(plan, 200.0)
    clear = jax.vmap(lambda q, t: envelope.clearance(robot, q, scenarios.obstacles_at(sc, t)))(
        jnp.asarray(traj.q), jnp.asarray(traj.t))
    assert float(jnp.min(clear)) == pytest.approx(rep.min_distance, abs=1e-7)
    # contacts are exactly the samples with negative clearance
    assert rep.contacts == int(np.sum(np.asarray(clear) < 0))


def test_far_obstacle_no_contact_and_limits(robot, nominal):
    sc, plan = nominal
    far = jax.tree_util.tree_map(lambda x: x, sc)
    far = far.__class__(**{**far.__dict__, "obstacle_p": sc.obstacle_p + 5.0})
    rep = sim.validate(plan, far, robot=robot, rate_hz=500.0)
    assert rep.contacts == 0 and rep.min_distance > 1.0
    assert rep.within_limits and rep.q_in_range
    # dense maxima equal the analytic ones of a rest-to-rest quintic: |qd|max = 15/8 h/T
    h = np.abs(np.asarray(sc.q_goal - sc.q_start))
    T = float(plan.duration)
    np.testing.assert_allclose(rep.max_abs_qd, 15 / 8 * h / T, rtol=1e-4)
    np.testing.assert_allclose(rep.max_abs_qddd, 60 * h / T ** 3, rtol=1e-9)


def test_energy_cross_check_against_objectives(robot, nominal):
    sc, plan = nominal
    rep = sim.validate(plan, sc, robot=robot, rate_hz=1000.0)
    s2 = float(jax.jit(lambda p: objectives.energy(robot, p))(plan))
    assert rep.energy_J == pytest.approx(s2, rel=2e-3)


def test_finite_difference_trajectory_and_bad_input(robot, nominal):
    sc, plan = nominal
    exact = sim.from_plan(plan, 1000.0)
    fd = sim.from_samples(exact.t, exact.q)
    np.testing.assert_allclose(fd.qd[5:-5], exact.qd[5:-5], atol=1e-5)
    with pytest.raises(ValueError, match=r"q \(n, 6\)"):
        sim.from_samples(np.zeros(3), np.zeros((3, 5)))
    with pytest.raises(ValueError, match="validate"):
        sim.validate(42, sc)
