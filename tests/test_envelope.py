"""Robot-envelope clearance against MuJoCo's own distance (mj_geomDistance) on the generated MJCF."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import jaxplan
from jaxplan import dynamics, envelope


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


@pytest.fixture(scope="module")
def mj(robot):
    model = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot, contacts=True, obstacles=1))
    return model, mujoco.MjData(model)


def _random_q(robot, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 6))


def _robot_geoms(robot, model):
    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in robot.capsule_names]


def test_clearance_matches_mujoco_geom_distance(robot, mj):
    model, data = mj
    rng = np.random.default_rng(0)
    n = 300
    q = _random_q(robot, n, seed=1)
    centres = rng.uniform([-0.7, -0.7, -0.1], [0.7, 0.7, 0.9], (n, 3))
    radii = rng.uniform(0.02, 0.2, n)
    obstacle = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "obstacle_0")
    geoms = _robot_geoms(robot, model)
    ref = np.empty(n)
    for i in range(n):
        data.qpos[:] = q[i]
        data.mocap_pos[0] = centres[i]
        model.geom_size[obstacle, 0] = radii[i]
        mujoco.mj_kinematics(model, data)
        ref[i] = min(mujoco.mj_geomDistance(model, data, g, obstacle, 10.0, None) for g in geoms)
    clear = jax.jit(jax.vmap(lambda qi, c, r: jaxplan.clearance(robot, qi, envelope.Obstacles.spheres(c[None], r[None]))))(
        jnp.asarray(q), jnp.asarray(centres), jnp.asarray(radii))
    np.testing.assert_allclose(np.asarray(clear), ref, atol=1e-7)
    assert (ref < 0).any() and (ref > 0).any()  # both penetrating and separated cases were checked


def test_self_distances_match_mujoco(robot, mj):
    model, data = mj
    q = _random_q(robot, 200, seed=2)
    geoms = _robot_geoms(robot, model)
    ours = np.asarray(jax.jit(lambda q: envelope.self_distances(robot, q))(jnp.asarray(q)))
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        ref = [mujoco.mj_geomDistance(model, data, geoms[a], geoms[b], 10.0, None) for a, b in robot.self_pairs]
        np.testing.assert_allclose(ours[i], ref, atol=1e-7)


def test_self_clearance_positive_at_home(robot):
    assert float(envelope.self_clearance(robot, jnp.zeros(6))) > 0.0


def test_mask_and_empty_sets(robot):
    q = jnp.zeros(6)
    near = envelope.Obstacles.spheres(jnp.array([[0.4, 0.0, 0.63], [2.0, 0.0, 0.0]]), jnp.array([0.05, 0.1]))
    masked = envelope.Obstacles.spheres(near.a, near.radius, mask=jnp.array([False, True]))
    assert float(jaxplan.clearance(robot, q, near)) < 0
    far_only = float(jaxplan.clearance(robot, q, masked))
    assert far_only > 1.0
    assert float(jaxplan.clearance(robot, q, envelope.Obstacles.none())) == np.inf
    d = envelope.distances(robot, q, masked)
    assert d.shape == (robot.num_capsules, 2) and np.isinf(np.asarray(d[:, 0])).all()


def test_capsule_obstacle_equals_min_over_dense_spheres(robot):
    """A capsule obstacle is the union of spheres along its segment (dense approximation)."""
    a, b, r = jnp.array([0.3, -0.4, 0.5]), jnp.array([0.3, 0.4, 0.5]), 0.03
    q = jnp.asarray(_random_q(robot, 20, seed=3))
    cap = jaxplan.clearance(robot, q, envelope.Obstacles.capsules(a[None], b[None], jnp.array([r])))
    t = jnp.linspace(0, 1, 4001)[:, None]
    dense = envelope.Obstacles.spheres(a + t * (b - a), jnp.full(4001, r))
    approx = jaxplan.clearance(robot, q, dense)
    assert (np.asarray(approx) >= np.asarray(cap) - 1e-12).all()
    np.testing.assert_allclose(np.asarray(approx), np.asarray(cap), atol=1e-6)


def test_batch_shapes_jit_vmap_and_gradients(robot):
    obs = envelope.Obstacles.spheres(jnp.array([[0.35, 0.1, 0.5]]), jnp.array([0.05]))
    q = jnp.asarray(_random_q(robot, 6, seed=4)).reshape(3, 2, 6)
    c = jaxplan.clearance(robot, q, obs)
    assert c.shape == (3, 2)
    np.testing.assert_allclose(np.asarray(jax.jit(jaxplan.clearance)(robot, q, obs)), np.asarray(c), atol=1e-14)
    loop = np.array([[float(jaxplan.clearance(robot, q[i, j], obs)) for j in range(2)] for i in range(3)])
    np.testing.assert_allclose(np.asarray(c), loop, atol=1e-14)
    g = jax.grad(lambda qi: jaxplan.clearance(robot, qi, obs))(q[0, 0])
    assert np.isfinite(np.asarray(g)).all()
    # gradient against central finite differences
    e = 1e-6
    fd = np.array([(float(jaxplan.clearance(robot, q[0, 0] + e * np.eye(6)[k], obs))
                    - float(jaxplan.clearance(robot, q[0, 0] - e * np.eye(6)[k], obs))) / (2 * e) for k in range(6)])
    np.testing.assert_allclose(np.asarray(g), fd, atol=1e-6)
    # at home the tool sphere touches a sphere placed exactly on its centre: finite gradient
    on_tool = envelope.Obstacles.spheres(jnp.array([[0.404, 0.0, 0.63]]), jnp.array([0.0]))
    assert np.isfinite(np.asarray(jax.grad(lambda qi: jaxplan.clearance(robot, qi, on_tool))(jnp.zeros(6)))).all()


def test_float32(robot):
    r32 = jaxplan.irb120(jnp.float32)
    obs = envelope.Obstacles.spheres(jnp.array([[0.35, 0.1, 0.5]], jnp.float32), jnp.array([0.05], jnp.float32))
    q = jnp.asarray(_random_q(robot, 10, seed=5), jnp.float32)
    c = jaxplan.clearance(r32, q, obs)
    assert c.dtype == jnp.float32
    ref = jaxplan.clearance(robot, np.asarray(q, np.float64), obs)
    np.testing.assert_allclose(np.asarray(c), np.asarray(ref), atol=1e-5)


def test_bad_obstacles_raise_value_error():
    with pytest.raises(ValueError, match=r"\(O, 3\)"):
        envelope.Obstacles.spheres(jnp.zeros((2, 2)), jnp.ones(2))
    with pytest.raises(ValueError, match=r"radii must have shape \(2,\)"):
        envelope.Obstacles.spheres(jnp.zeros((2, 3)), jnp.ones(3))
    with pytest.raises(ValueError, match=">= 0"):
        envelope.Obstacles.spheres(jnp.zeros((1, 3)), -jnp.ones(1))
    with pytest.raises(ValueError, match="Obstacles"):
        jaxplan.clearance(jaxplan.irb120(), jnp.zeros(6), jnp.zeros((1, 3)))
