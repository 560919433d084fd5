"""Obstacle motion models and the Kinect-like camera of jaxplan.prediction."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxplan.prediction import camera as cam
from jaxplan.prediction import motion

TS = jnp.linspace(0.0, 10.0, 2001)  # 5 ms grid
_measure = jax.jit(cam.measure)
SMOOTH = ["min_jerk_reach", "sinusoidal", "circular", "random_smooth"]


def _sample(name, key, ts=TS):
    return jax.jit(lambda k, t: motion.sample(name, k, t))(key, ts)


@pytest.mark.parametrize("name", sorted(motion.MODELS))
def test_derivatives_consistent_with_finite_differences(name):
    m = _sample(name, jax.random.key(1))
    h = float(TS[1] - TS[0])
    v_fd = (m.p[2:] - m.p[:-2]) / (2 * h)
    a_fd = (m.v[2:] - m.v[:-2]) / (2 * h)
    if name == "piecewise_ca":  # acceleration jumps: compare away from switch instants
        ok = np.all(np.abs(np.diff(m.a, axis=0)) < 1e-12, -1)
        ok = ok[1:] & ok[:-1]
        np.testing.assert_allclose(v_fd[ok], m.v[1:-1][ok], atol=1e-9)
        np.testing.assert_allclose(a_fd[ok], m.a[1:-1][ok], atol=1e-8)
        assert ok.mean() > 0.9 and (~ok).sum() > 5  # it does switch
    else:
        np.testing.assert_allclose(v_fd, m.v[1:-1], atol=2e-3)
        ok = np.ones(len(a_fd), bool)
        if name == "min_jerk_reach":  # jerk jumps at move starts/ends: O(jump * h) there
            moving = np.any(m.a != 0, -1)
            ok = (moving[:-2] & moving[2:]) | ~(moving[:-2] | moving[1:-1] | moving[2:])
            assert ok.mean() > 0.95
        np.testing.assert_allclose(a_fd[ok], m.a[1:-1][ok], atol=2e-2)  # h^2 snap / 6
    assert np.all(np.isfinite(m.p)) and np.abs(m.p - np.array([0.4, 0, 0.4])).max() < 1.5


@pytest.mark.parametrize("name", SMOOTH)
def test_smooth_models_have_finite_jerk(name):
    """Jerk estimated from accelerations stays bounded when the grid is refined 10x."""
    coarse = jnp.linspace(0.0, 10.0, 1001)
    fine = jnp.linspace(0.0, 10.0, 10001)
    jerk = [np.abs(np.diff(_sample(name, jax.random.key(2), t).a, axis=0)).max() / float(t[1])
            for t in (coarse, fine)]
    assert jerk[1] < 1.5 * jerk[0] + 1e-9 and jerk[1] < 300.0, jerk


def test_piecewise_ca_velocity_continuous_acceleration_jumps():
    fine = jnp.linspace(0.0, 10.0, 20001)
    m = _sample("piecewise_ca", jax.random.key(3), fine)
    h = float(fine[1])
    assert np.abs(np.diff(m.v, axis=0)).max() < 3.0 * h * np.abs(m.a).max() + 1e-12
    assert np.abs(np.diff(m.a, axis=0)).max() > 0.05  # a genuine jump


@pytest.mark.parametrize("name", sorted(motion.MODELS))
def test_reproducible_and_vmappable(name):
    keys = jax.random.split(jax.random.key(4), 3)
    ts = TS[:200]
    fast = jax.jit(jax.vmap(lambda k: motion.sample(name, k, ts)))
    batch = fast(keys)
    np.testing.assert_allclose(batch.p[1], motion.sample(name, keys[1], ts).p, rtol=1e-12,
                               atol=1e-14)  # eager single == jit(vmap) batch
    np.testing.assert_array_equal(fast(keys).p, batch.p)  # same key, same numbers
    assert np.abs(batch.p[0] - batch.p[1]).max() > 1e-3


def test_vmap_over_params_and_float32():
    ts = jnp.linspace(0.0, 5.0, 50, dtype=jnp.float32)
    amp = jnp.array([0.1, 0.2], jnp.float32)
    params = motion.SinusoidalParams(centre=jnp.zeros((2, 3), jnp.float32), amp=(amp, amp))
    axes = motion.SinusoidalParams(centre=0, amp=(0, 0), freq=(None, None))
    out = jax.vmap(motion.sinusoidal, in_axes=(None, None, axes))(jax.random.key(0), ts, params)
    assert out.p.dtype == jnp.float32 and out.p.shape == (2, 50, 3)
    np.testing.assert_allclose(np.abs(out.p).max(axis=(1, 2)), [0.1, 0.2], rtol=0.05)
    for name in motion.MODELS:
        out = jax.jit(lambda k, name=name: motion.sample(name, k, ts))(jax.random.key(0))
        assert out.p.dtype == out.v.dtype == out.a.dtype == jnp.float32


@settings(max_examples=10, deadline=None)
@given(px=st.floats(-0.5, 0.8), py=st.floats(-0.6, 0.6), pz=st.floats(0.0, 0.8),
       t_cross=st.floats(0.0, 9.0), seed=st.integers(0, 2**30),
       model=st.sampled_from(["line", "piecewise_ca", "min_jerk_reach", "random_smooth"]))
def test_crossing_passes_through_point(px, py, pz, t_cross, seed, model):
    point = jnp.array([px, py, pz])
    h = 1e-5
    ts = jnp.concatenate([jnp.linspace(0.0, 10.0, 31), jnp.array([t_cross - h, t_cross + h,
                                                                   t_cross])])
    m = _crossing(model)(jax.random.key(seed), point, t_cross, ts)
    np.testing.assert_allclose(m.p[-1], point, atol=1e-12)
    np.testing.assert_allclose((m.p[-2] - m.p[-3]) / (2 * h), m.v[-1], atol=1e-4)
    if model == "line":
        assert 0.2 - 1e-9 <= np.linalg.norm(m.v[-1]) <= 0.8 + 1e-9


_CROSS_CACHE = {}


def _crossing(model):
    if model not in _CROSS_CACHE:
        _CROSS_CACHE[model] = jax.jit(lambda k, p, t, ts: motion.crossing(k, p, t, ts,
                                                                          model=model))
    return _CROSS_CACHE[model]


def test_white_jerk_follows_the_kalman_model():
    """Empirical covariance of the state after a non-uniform grid = F P0 F^T + Q (closed form)."""
    from jaxplan.prediction import process_noise

    prm = motion.WhiteJerkParams(spread=0.0, speed_std=0.0, acc_std=0.0, jerk_std=2.0)
    ts = jnp.array([0.0, 0.1, 0.15, 0.4])
    out = jax.jit(jax.vmap(lambda k: motion.white_jerk(k, ts, prm)))(
        jax.random.split(jax.random.key(7), 4000))
    x_end = np.concatenate([out.p[:, -1], out.v[:, -1], out.a[:, -1]], 1)
    ref = np.asarray(process_noise(0.4, 2.0))
    idx = [0, 3, 6]  # x-axis p, v, a
    np.testing.assert_allclose(np.cov(x_end[:, idx].T), ref[np.ix_(idx, idx)], rtol=0.1)
    np.testing.assert_allclose(out.p[:, 0], np.broadcast_to([0.4, 0.0, 0.4], (4000, 3)))


def test_unknown_model_raises():
    with pytest.raises(ValueError, match="unknown"):
        motion.sample("teleport", jax.random.key(0), TS)
    with pytest.raises(ValueError, match="unknown"):
        motion.crossing(jax.random.key(0), jnp.zeros(3), 1.0, TS, model="teleport")


# ------------------------------------------------------------------ camera
def _nguyen_std(depth):
    """Independent numpy transcription of Nguyen et al. 2012 + 5 mm centroid jitter."""
    axial = 0.0012 + 0.0019 * (depth - 0.4) ** 2
    lateral = 0.8 * depth / 585.0
    return np.sqrt(np.array([lateral, lateral, axial]) ** 2 + 0.005**2)


def test_camera_noise_matches_model_in_camera_frame():
    c = cam.kinect(position=(3.0, 0.0, 0.4), target=(0.0, 0.0, 0.4), dropout_prob=0.0)
    p = jnp.array([0.2, 0.1, 0.4])  # depth 2.8 m along -x
    n = 20000
    zs = jax.jit(cam.measure)(jax.random.key(0), c, jnp.broadcast_to(p, (n, 3)))
    err_cam = (zs - p) @ np.asarray(c.R_world_cam)
    std_ref = _nguyen_std(2.8)
    np.testing.assert_allclose(err_cam.std(0), std_ref, rtol=0.03)
    assert np.abs(err_cam.mean(0)).max() < 4 * std_ref.max() / np.sqrt(n)
    # camera z is world -x here, so the world-x std is the axial one
    np.testing.assert_allclose(np.std(zs[:, 0] - 0.2), std_ref[2], rtol=0.03)
    np.testing.assert_allclose(cam.measurement_cov(c, p), np.cov((zs - p).T), rtol=0.06,
                               atol=3e-6)  # off-diagonal sampling std ~6e-7
    near = cam.noise_std(c, jnp.array([2.0, 0.0, 0.4]))[0]
    assert np.all(np.asarray(cam.noise_std(c, p)[0]) >= np.asarray(near))


def test_camera_dropouts_range_and_latency():
    c = cam.kinect(dropout_prob=0.2)
    n = 5000
    zs = _measure(jax.random.key(1), c, jnp.broadcast_to(jnp.array([0.4, 0, 0.4]), (n, 3)))
    lost = np.isnan(zs).any(1)
    assert np.all(np.isnan(zs[lost])) and abs(lost.mean() - 0.2) < 4 * np.sqrt(0.16 / n)
    far = _measure(jax.random.key(2), c, jnp.broadcast_to(jnp.array([-4.0, 0, 0.4]), (10, 3)))
    close = _measure(jax.random.key(2), c, jnp.broadcast_to(c.position, (10, 3)))
    assert np.isnan(far).all() and np.isnan(close).all()
    quiet = cam.kinect(latency_s=0.1, dropout_prob=0.0, centroid_std=0.0, axial_c0=0.0,
                       axial_c1=0.0, lateral_px=0.0)
    p = motion.sample("sinusoidal", jax.random.key(3), jnp.asarray(cam.frame_times(2.0))).p
    zq = _measure(jax.random.key(4), quiet, p)
    assert np.isnan(zq[:3]).all()
    np.testing.assert_allclose(zq[3:], p[:-3], atol=1e-15)
    Rs = cam.measurement_covs(c, zs)
    assert np.isfinite(Rs).all() and Rs.shape == (n, 3, 3)


def test_camera_vmap_jit_and_float32():
    c = cam.kinect()
    p = jnp.broadcast_to(jnp.array([0.4, 0.0, 0.4]), (30, 3))
    keys = jax.random.split(jax.random.key(5), 4)
    batch = jax.jit(jax.vmap(cam.measure, in_axes=(0, None, None)))(keys, c, p)
    for i in range(4):
        one = _measure(keys[i], c, p)
        np.testing.assert_array_equal(np.isnan(batch[i]), np.isnan(one))
        np.testing.assert_allclose(batch[i], one, rtol=1e-12)
    np.testing.assert_allclose(cam.measure(keys[0], c, p), batch[0], rtol=1e-12)
    c32 = cam.kinect(dtype=jnp.float32)
    z32 = _measure(keys[0], c32, p.astype(jnp.float32))
    assert z32.dtype == jnp.float32


@pytest.mark.parametrize("kwargs", [dict(rate_hz=0.0), dict(latency_s=-0.1),
                                    dict(dropout_prob=1.0), dict(centroid_std=-1e-3),
                                    dict(min_depth=5.0), dict(target=(1.6, 0.0, 0.9))])
def test_camera_bad_input_raises(kwargs):
    with pytest.raises(ValueError):
        cam.kinect(**kwargs)
    with pytest.raises(ValueError):
        cam.frame_times(0.0)
