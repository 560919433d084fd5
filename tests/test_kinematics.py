"""FK/IK against independent references: ABB's home pose, a numpy DH product, MuJoCo's kinematics."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import jaxplan
from jaxplan import dynamics, kinematics
from jaxplan.robot import dh_frames_numpy


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


def _random_q(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), size=(n, 6))


def _numpy_dh(robot):
    return [np.asarray(x) for x in (robot.dh_d, robot.dh_a, robot.dh_alpha, robot.theta_offset)]


def test_home_pose_is_abbs_published_tcp(robot):
    T = np.asarray(jaxplan.fk(robot, jnp.zeros(6)))
    assert T.shape == (7, 4, 4)
    np.testing.assert_allclose(T[6, :3, 3], [0.374, 0.0, 0.630], atol=1e-12)
    np.testing.assert_allclose(T[0], np.eye(4), atol=0)


def test_fk_matches_numpy_dh_product(robot):
    q = _random_q(robot, 1000)
    T = np.asarray(jaxplan.fk(robot, q))
    ref = np.stack([dh_frames_numpy(*_numpy_dh(robot), qi) for qi in q])
    np.testing.assert_allclose(T, ref, atol=1e-9)


def test_frame_points_match_the_numpy_dh_product(robot):
    """kinematics.frame_points (the envelope's fast path: a scan over the joints, entry-wise
    points) against points transformed by the numpy DH frames, every frame, batched and float32."""
    q = _random_q(robot, 200, seed=3)
    rng = np.random.default_rng(4)
    frames = (0, 6, 2, 2, 5, 1, 3, 4)
    pts = rng.normal(scale=0.2, size=(len(frames), 3))
    got = np.asarray(kinematics.frame_points(robot, q.reshape(20, 10, 6), frames, pts)).reshape(200, -1, 3)
    Ts = np.stack([dh_frames_numpy(*_numpy_dh(robot), qi) for qi in q])  # (200, 7, 4, 4)
    ref = np.stack([Ts[:, f, :3, :3] @ pts[k] + Ts[:, f, :3, 3] for k, f in enumerate(frames)], axis=1)
    np.testing.assert_allclose(got, ref, atol=1e-12)
    r32 = jaxplan.irb120(dtype=jnp.float32)
    got32 = kinematics.frame_points(r32, jnp.asarray(q, jnp.float32), frames, pts)
    assert got32.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got32), ref, atol=2e-6)
    # gradients (the fallback's directions are taken through it) are finite and match fk's
    g = jax.grad(lambda qq: jnp.sum(kinematics.frame_points(robot, qq, frames, pts) ** 2))(jnp.asarray(q[0]))
    g_ref = jax.grad(lambda qq: jnp.sum(jnp.stack(
        [kinematics.fk(robot, qq)[f, :3, :3] @ pts[k] + kinematics.fk(robot, qq)[f, :3, 3]
         for k, f in enumerate(frames)]) ** 2))(jnp.asarray(q[0]))
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=1e-10, atol=1e-12)
    for bad_frames, bad_pts, what in (((), np.zeros((0, 3)), "frames"), ((7,), pts[:1], "frames"),
                                      ((1.0,), pts[:1], "frames"), ((0, 1), pts[:1], "points"),
                                      ((0,), np.zeros((1, 2)), "points")):
        with pytest.raises(ValueError, match=what):
            kinematics.frame_points(robot, q[0], bad_frames, bad_pts)


def test_fk_matches_mujoco_body_positions(robot):
    """DH frame origins equal the URDF link origins of the generated MJCF, and frame 6 = tool0."""
    m = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot))
    d = mujoco.MjData(m)
    q = _random_q(robot, 1000, seed=1)
    T = np.asarray(jaxplan.fk(robot, q))
    tool0 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool0")
    # DH frame -> URDF body whose origin coincides with it.
    pairs = ((1, "link_2"), (2, "link_3"), (3, "link_4"), (4, "link_5"), (5, "link_5"), (6, "link_6"))
    worst = 0.0
    for i in range(len(q)):
        d.qpos[:] = q[i]
        mujoco.mj_kinematics(m, d)
        for frame, body in pairs:
            worst = max(worst, np.abs(d.body(body).xpos - T[i, frame, :3, 3]).max())
        worst = max(worst, np.abs(d.site_xmat[tool0].reshape(3, 3) - T[i, 6, :3, :3]).max())
        worst = max(worst, np.abs(d.site_xpos[tool0] - T[i, 6, :3, 3]).max())
    assert worst < 1e-9


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_ik_recovers_every_configuration_and_every_valid_branch_reproduces_the_pose(robot):
    q = _random_q(robot, 10_000, seed=2)
    T = np.asarray(kinematics.flange(robot, q))
    qs, valid = jaxplan.ik(robot, T)
    qs, valid = np.asarray(qs), np.asarray(valid)
    assert qs.shape == (10_000, 8, 6) and valid.shape == (10_000, 8)
    diff = qs - q[:, None, :]
    diff[..., 5] = _wrap(diff[..., 5])  # joint 6 is returned in (-pi, pi]; +-2pi is the same pose
    found = (np.abs(diff).max(axis=-1) < 1e-7) & valid
    assert found.any(axis=1).all()
    T_back = np.asarray(kinematics.flange(robot, qs))
    err = np.abs(T_back - T[:, None]).max(axis=(-2, -1))
    assert err[valid].max() < 1e-8
    assert np.isfinite(qs[valid]).all()
    # every valid branch is within the joint limits
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    assert ((qs[valid] >= lo - 1e-9) & (qs[valid] <= hi + 1e-9)).all()


def test_ik_nearest_returns_the_reference_configuration(robot):
    q = _random_q(robot, 2000, seed=3)
    T = kinematics.flange(robot, q)
    q_near, ok = kinematics.ik_nearest(robot, T, q)
    assert np.asarray(ok).all()
    np.testing.assert_allclose(np.asarray(q_near), q, atol=1e-7)


def test_ik_unreachable_poses_have_no_valid_branch_and_no_nan(robot):
    q = _random_q(robot, 500, seed=4)
    T = np.asarray(kinematics.flange(robot, q)).copy()
    T[:, :3, 3] = T[:, :3, 3] / np.linalg.norm(T[:, :3, 3], axis=1, keepdims=True) * 2.0  # 2 m away
    qs, valid = jaxplan.ik(robot, T)
    assert not np.asarray(valid).any()
    assert np.isfinite(np.asarray(qs)).all()


def test_ik_at_wrist_singularity_reproduces_the_pose(robot):
    q = _random_q(robot, 200, seed=5)
    q[:, 4] = 0.0
    T = np.asarray(kinematics.flange(robot, q))
    qs, valid = jaxplan.ik(robot, T)
    qs, valid = np.asarray(qs), np.asarray(valid)
    assert valid.any(axis=1).all() and np.isfinite(qs).all()
    err = np.abs(np.asarray(kinematics.flange(robot, qs)) - T[:, None]).max(axis=(-2, -1))
    assert err[valid].max() < 1e-8


@pytest.mark.parametrize("batch", [(), (1,), (3, 2)])
def test_batch_shapes(robot, batch):
    q = jnp.asarray(_random_q(robot, int(np.prod(batch)) or 1).reshape(batch + (6,)))
    T = jaxplan.fk(robot, q)
    assert T.shape == batch + (7, 4, 4)
    qs, valid = jaxplan.ik(robot, T[..., 6, :, :])
    assert qs.shape == batch + (8, 6) and valid.shape == batch + (8,)


def test_eager_equals_jit_and_vmap_equals_loop(robot):
    q = jnp.asarray(_random_q(robot, 5, seed=6))
    eager = jaxplan.fk(robot, q)
    jitted = jax.jit(jaxplan.fk)(robot, q)
    looped = jnp.stack([jaxplan.fk(robot, qi) for qi in q])
    vmapped = jax.vmap(jaxplan.fk, in_axes=(None, 0))(robot, q)
    np.testing.assert_allclose(jitted, eager, atol=1e-14)
    np.testing.assert_allclose(vmapped, looped, atol=1e-14)
    T = eager[:, 6]
    ik_loop = [jaxplan.ik(robot, Ti) for Ti in T]
    ik_vm = jax.vmap(jaxplan.ik, in_axes=(None, 0))(robot, T)
    ik_jit = jax.jit(jaxplan.ik)(robot, T)
    np.testing.assert_allclose(ik_vm[0], jnp.stack([a for a, _ in ik_loop]), atol=1e-12)
    np.testing.assert_array_equal(ik_vm[1], jnp.stack([b for _, b in ik_loop]))
    np.testing.assert_allclose(ik_jit[0], ik_vm[0], atol=1e-12)


def test_no_recompile_on_second_call(robot):
    traces = []

    def f(robot, q):
        traces.append(1)
        return jaxplan.fk(robot, q), jaxplan.ik(robot, jaxplan.fk(robot, q)[..., 6, :, :])

    jf = jax.jit(f)
    q = jnp.asarray(_random_q(robot, 4, seed=7))
    jax.block_until_ready(jf(robot, q))
    jax.block_until_ready(jf(robot, q + 0.01))
    jax.block_until_ready(jf(jaxplan.irb120(), q))  # a new but equal-structure robot
    assert len(traces) == 1


def test_float32_keeps_dtype(robot):
    r32 = jaxplan.irb120(jnp.float32)
    q = _random_q(robot, 100, seed=8)
    T = jaxplan.fk(r32, jnp.asarray(q, jnp.float32))
    assert T.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(T), np.asarray(jaxplan.fk(robot, q)), atol=2e-5)
    qs, valid = jaxplan.ik(r32, T[:, 6])
    assert qs.dtype == jnp.float32
    err = np.abs(np.asarray(jaxplan.fk(robot, np.asarray(qs, np.float64))[..., 6, :, :]) - np.asarray(T[:, None, 6])).max(axis=(-2, -1))
    assert np.asarray(valid).any(axis=1).mean() > 0.99
    assert err[np.asarray(valid)].max() < 1e-3


def test_bad_shapes_raise_value_error(robot):
    with pytest.raises(ValueError, match=r"\(\.\.\., 6\)"):
        jaxplan.fk(robot, jnp.zeros(5))
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 4\)"):
        jaxplan.ik(robot, jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="q_ref"):
        kinematics.ik_nearest(robot, jnp.eye(4), jnp.zeros(7))


def test_nan_in_q_gives_nan_out_never_a_crash(robot):
    q = jnp.asarray([0.1, np.nan, 0.2, 0.0, 0.3, 0.0])
    T = jaxplan.fk(robot, q)
    assert np.isnan(np.asarray(T[6])).any()
    assert np.isfinite(np.asarray(T[1])).all()  # frame 1 depends on q1 only
    qs, valid = jaxplan.ik(robot, T[6])
    assert not np.asarray(valid).any()
