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


def test_range_excess_per_joint_and_when_it_began(robot, nominal):
    sc, _ = nominal
    far = sc.__class__(**{**sc.__dict__, "obstacle_p": sc.obstacle_p + 5.0})
    q0 = np.zeros(6)
    qg = q0.copy()
    qg[4] = float(robot.q_max[4]) + 0.1  # J5 ends 0.1 rad beyond its range
    T = 2.0
    plan = trajectory.through_vias(jnp.asarray(q0), jnp.zeros(6), jnp.zeros(6), jnp.zeros((0, 6)), jnp.asarray(qg),
                                   jnp.array([T]))
    rep = sim.validate(plan, far, robot=robot, rate_hz=500.0)
    assert not rep.q_in_range and not rep.within_limits
    np.testing.assert_allclose(rep.q_excess, [0, 0, 0, 0, 0.1, 0], atol=1e-9)
    # the rest-to-rest quintic q0 + h (10 s^3 - 15 s^4 + 6 s^5) crosses q_max at the root of this
    frac = float(robot.q_max[4]) / qg[4]
    s = [r.real for r in np.roots([6, -15, 10, 0, 0, -frac]) if abs(r.imag) < 1e-12 and 0 < r.real < 1][0]
    assert s * T <= rep.q_out_t < s * T + 1 / 500 + 1e-9
    traj = sim.from_plan(plan, 500.0)
    inside = sim.validate(traj._replace(q=np.clip(traj.q, -1.0, 1.0)), far, robot=robot, rate_hz=500.0)
    assert inside.q_in_range and np.all(inside.q_excess == 0) and np.isnan(inside.q_out_t)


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


def _static_obstacle(sc, point):
    """``sc`` with its one obstacle held at ``point`` (m)."""
    p = jnp.broadcast_to(jnp.asarray(point, sc.obstacle_p.dtype), sc.obstacle_p.shape)
    return sc.__class__(**{**sc.__dict__, "obstacle_p": p, "obstacle_v": jnp.zeros_like(sc.obstacle_v)})


def test_contact_cause_robot_moving_into_a_still_obstacle(robot, nominal):
    sc, plan = nominal
    traj = sim.from_plan(plan, 200.0)
    mid = traj.q[traj.q.shape[0] // 2]
    flange = np.asarray(jaxplan.kinematics.fk_positions(robot, jnp.asarray(mid)))[6]
    rep = sim.validate(plan, _static_obstacle(sc, flange), robot=robot, rate_hz=200.0)
    assert rep.contacts > 0 and rep.cause == "robot"
    assert rep.robot_caused_contacts > 0 and rep.max_approach_speed > 0.05
    assert rep.robot_caused_contacts + rep.obstacle_caused_contacts == rep.contacts
    assert 0.0 < rep.first_contact_t < float(plan.duration)
    assert rep.contact_onsets >= 1 and rep.robot_caused_onsets >= 1  # it ran into it


def test_contact_cause_obstacle_coming_to_a_robot_at_rest(robot, nominal):
    sc, _ = nominal
    q = np.asarray(sc.q_start)
    n = 201
    t = np.linspace(0.0, 2.0, n)
    rest = sim.Trajectory(t, np.tile(q, (n, 1)), *(np.zeros((n, 6)) for _ in range(3)))
    flange = np.asarray(jaxplan.kinematics.fk_positions(robot, jnp.asarray(q)))[6]
    # the obstacle moves in a straight line through the resting flange (truth from paper_task's grid)
    ts = np.arange(sc.obstacle_p.shape[0]) * sc.truth_dt
    path = flange + np.outer(ts - 1.0, [0.3, 0.0, 0.0])
    moving = sc.__class__(**{**sc.__dict__, "obstacle_p": jnp.asarray(path[:, None, :]),
                             "obstacle_v": jnp.broadcast_to(jnp.asarray([0.3, 0.0, 0.0]), sc.obstacle_v.shape)})
    rep = sim.validate(rest, moving, robot=robot)
    assert rep.contacts > 0 and rep.cause == "obstacle"
    assert rep.robot_caused_contacts == 0 and rep.max_approach_speed == pytest.approx(0.0, abs=1e-9)
    assert rep.contact_onsets == 1 and rep.robot_caused_onsets == 0  # one pass through the flange
    assert sim.classify_contact(0.0) == "obstacle" and sim.classify_contact(0.1) == "robot"
    assert sim.validate(rest, _static_obstacle(sc, flange + 5.0), robot=robot).cause == "none"


def test_contact_onset_is_obstacle_caused_when_the_arm_moves_only_inside_it(robot, nominal):
    """An obstacle comes to the resting flange and stays there; after it arrived the arm moves
    the flange toward the sphere's centre: the later samples are robot-caused, the episode's
    onset is not (the robot did not run into it)."""
    sc, _ = nominal
    q = np.asarray(sc.q_start, float)
    flange = np.asarray(jaxplan.kinematics.fk_positions(robot, jnp.asarray(q)))[6]
    # the flange's velocity for joint rates qd (numeric Jacobian), toward the obstacle's rest point
    h = 1e-6
    J = np.stack([(np.asarray(jaxplan.kinematics.fk_positions(robot, jnp.asarray(q + h * e)))[6] - flange) / h
                  for e in np.eye(6)], axis=1)
    n = 401
    t = np.linspace(0.0, 2.0, n)
    rest_at = flange + np.array([0.07, 0.0, 0.0])  # the obstacle's centre when it stops
    ts = np.arange(sc.obstacle_p.shape[0]) * sc.truth_dt
    path = rest_at + np.outer(np.minimum(ts - 1.0, 0.0), [0.3, 0.0, 0.0])  # arrives at t = 1 s, stays
    v = np.where(ts < 1.0, 0.3, 0.0)[:, None] * np.array([1.0, 0.0, 0.0])
    staying = sc.__class__(**{**sc.__dict__, "obstacle_p": jnp.asarray(path[:, None, :]),
                              "obstacle_v": jnp.asarray(v[:, None, :])})
    qd_dir = np.linalg.pinv(J) @ np.array([0.02, 0.0, 0.0])  # 2 cm/s toward the centre
    s = np.clip(t - 1.5, 0.0, None)  # the arm starts moving at 1.5 s, inside the obstacle
    qs = q + np.outer(s, qd_dir)
    qds = np.where((t >= 1.5)[:, None], qd_dir, 0.0)
    traj = sim.Trajectory(t, qs, qds, np.zeros((n, 6)), np.zeros((n, 6)))
    rep = sim.validate(traj, staying, robot=robot)
    assert rep.contacts > 0 and rep.cause == "robot" and rep.robot_caused_contacts > 0
    assert rep.contact_onsets == 1 and rep.robot_caused_onsets == 0
    assert rep.first_contact_t < 1.5
