"""Kalman filter of jaxplan.prediction against filterpy and the closed-form CA model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from jaxplan.prediction import (
    ca_model,
    forecast,
    forecast_state,
    kf_filter,
    kf_init,
    kf_predict,
    kf_track,
    kf_update,
    process_noise,
    track_init,
    track_step,
    transition,
)

DT = 1.0 / 30.0


def _model(jerk=2.0, meas=0.01, dt=DT):
    return ca_model(dt, jerk_std=jerk, meas_std=meas)


def _measurements(rng, n, miss=0.1):
    t = np.arange(n) * DT
    truth = np.stack([0.4 + 0.3 * np.sin(0.7 * t), 0.2 * np.cos(1.1 * t), 0.3 + 0.05 * t], -1)
    zs = truth + 0.01 * rng.standard_normal(truth.shape)
    zs[rng.random(n) < miss] = np.nan
    return zs


def test_matrices_match_closed_form_and_filterpy():
    m = _model(jerk=1.7, meas=np.array([0.01, 0.02, 0.03]))
    dt = DT
    a = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
    np.testing.assert_allclose(m.F, np.kron(a, np.eye(3)), rtol=1e-14, atol=0)
    q_ref = Q_continuous_white_noise(3, dt=dt, spectral_density=1.7**2, block_size=3,
                                     order_by_dim=False)
    np.testing.assert_allclose(m.Q, q_ref, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(m.H, np.hstack([np.eye(3), np.zeros((3, 6))]))
    np.testing.assert_allclose(m.R, np.diag([1e-4, 4e-4, 9e-4]), rtol=1e-14)


def test_process_noise_composes():
    t1, t2, q = 0.13, 0.41, 2.3
    lhs = transition(t2) @ process_noise(t1, q) @ transition(t2).T + process_noise(t2, q)
    np.testing.assert_allclose(lhs, process_noise(t1 + t2, q), rtol=1e-12, atol=1e-15)


def _filterpy_run(m, x0, P0, zs, Rs=None):
    kf = KalmanFilter(dim_x=9, dim_z=3)
    kf.F, kf.H, kf.Q, kf.R = (np.asarray(a) for a in (m.F, m.H, m.Q, m.R))
    kf.x, kf.P = np.asarray(x0).copy(), np.asarray(P0).copy()
    xs, Ps = [], []
    for k, z in enumerate(zs):
        kf.predict()
        if np.all(np.isfinite(z)):
            kf.update(z, R=None if Rs is None else Rs[k])
        else:
            kf.update(None)
        xs.append(kf.x.copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps)


def test_kf_filter_matches_filterpy_1000_steps_with_missed_frames():
    rng = np.random.default_rng(0)
    zs = _measurements(rng, 1200, miss=0.15)
    zs[300:330] = np.nan  # a long occlusion too
    m = _model()
    x0, P0 = kf_init(m, zs[0])
    xs, Ps = jax.jit(kf_filter)(m, x0, P0, jnp.asarray(zs))
    xs_ref, Ps_ref = _filterpy_run(m, x0, P0, zs)
    assert np.isnan(zs).any(axis=1).sum() > 150
    np.testing.assert_allclose(xs, xs_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Ps, Ps_ref, rtol=1e-10, atol=1e-16)


def test_kf_filter_per_frame_R_matches_filterpy():
    rng = np.random.default_rng(1)
    zs = _measurements(rng, 200)
    Rs = np.einsum("t,ij->tij", 1e-4 * (1 + rng.random(200)), np.eye(3))
    m = _model()
    x0, P0 = kf_init(m, zs[0])
    xs, Ps = kf_filter(m, x0, P0, jnp.asarray(zs), jnp.asarray(Rs))
    xs_ref, Ps_ref = _filterpy_run(m, x0, P0, zs, Rs)
    np.testing.assert_allclose(xs, xs_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Ps, Ps_ref, rtol=1e-10, atol=1e-16)


def test_missed_frame_is_predict_only_and_gradients_finite():
    m = _model()
    x = jnp.arange(9.0) / 10
    P = jnp.eye(9) * 0.1
    xn, Pn = kf_update(m, x, P, jnp.array([jnp.nan, 0.0, 0.0]))
    np.testing.assert_array_equal(xn, x)
    np.testing.assert_array_equal(Pn, P)
    zs = jnp.asarray(_measurements(np.random.default_rng(2), 40, miss=0.3))
    x0, P0 = kf_init(m, zs[0])
    g = jax.grad(lambda z: kf_filter(m, x0, P0, z)[0][-1, :3].sum())(zs)
    assert np.all(np.isfinite(g))
    assert np.all(g[np.isnan(zs).any(1)] == 0) and np.any(g != 0)


def test_kf_track_starts_at_first_valid_frame():
    rng = np.random.default_rng(3)
    zs = _measurements(rng, 120)
    zs[:7] = np.nan
    m = _model()
    xs, Ps, started = jax.jit(kf_track)(m, jnp.asarray(zs))
    assert not started[:7].any() and started[7:].all()
    assert np.isnan(xs[:7]).all() and np.isfinite(xs[7:]).all()
    x0, P0 = kf_init(m, zs[7])
    xs_ref, Ps_ref = _filterpy_run(m, x0, P0, zs[8:])
    np.testing.assert_allclose(xs[7], x0, rtol=0, atol=0)
    np.testing.assert_allclose(xs[8:], xs_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Ps[8:], Ps_ref, rtol=1e-10, atol=1e-16)
    step = jax.jit(track_step)  # the per-frame API gives the same numbers
    state = track_init()
    for k in range(12):
        state = step(m, state, jnp.asarray(zs[k]))
    np.testing.assert_allclose(state.x, xs[11], rtol=1e-12, atol=1e-15)
    assert bool(state.started)


def test_forecast_mean_is_closed_form_and_cov_is_repeated_predict():
    m = _model(jerk=3.0)
    rng = np.random.default_rng(4)
    x = jnp.asarray(rng.standard_normal(9))
    L = rng.standard_normal((9, 9))
    P = jnp.asarray(L @ L.T / 9 + np.eye(9) * 1e-3)
    times = jnp.arange(1, 16) * DT
    means, covs = jax.jit(forecast)(m, x, P, times)
    p, v, a = np.asarray(x[:3]), np.asarray(x[3:6]), np.asarray(x[6:])
    ref = p + v * np.asarray(times)[:, None] + 0.5 * a * np.asarray(times)[:, None] ** 2
    np.testing.assert_allclose(means, ref, rtol=1e-12, atol=1e-14)
    xi, Pi = x, P
    for k in range(15):
        xi, Pi = kf_predict(m, xi, Pi)
        np.testing.assert_allclose(means[k], xi[:3], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(covs[k], Pi[:3, :3], rtol=1e-10, atol=1e-14)
    # non-uniform grid: repeated predictions with the grid's own steps
    grid = jnp.array([0.0, 0.01, 0.05, 0.3, 0.31, 1.2])
    ms, cs = forecast_state(m, x, P, grid)
    xi, Pi, t_prev = x, P, 0.0
    for k, t in enumerate(np.asarray(grid)):
        mk = ca_model(t - t_prev, jerk_std=3.0, meas_std=0.01) if t > t_prev else None
        if mk is not None:
            xi, Pi = kf_predict(mk, xi, Pi)
        np.testing.assert_allclose(ms[k], xi, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(cs[k], Pi, rtol=1e-10, atol=1e-13)
        t_prev = t
    bad_m, bad_c = forecast(m, x, P, jnp.array([-0.1, 0.1]))
    assert np.isnan(bad_m[0]).all() and np.isnan(bad_c[0]).all() and np.isfinite(bad_m[1]).all()


def _simulate_model_truth(key, m, n_steps):
    """Truth that follows the CA model exactly (white jerk), and camera noise with R."""
    k0, kq, kr = jax.random.split(key, 3)
    x = jnp.concatenate([jnp.zeros(3), 0.3 * jax.random.normal(k0, (6,))])
    Lq = jnp.linalg.cholesky(m.Q + 1e-18 * jnp.eye(9))
    w = jax.random.normal(kq, (n_steps, 9)) @ Lq.T

    def step(x, wk):
        x = m.F @ x + wk
        return x, x

    _, xs = jax.lax.scan(step, x, w)
    zs = xs[:, :3] + jax.random.normal(kr, (n_steps, 3)) * jnp.sqrt(jnp.diag(m.R))
    return xs, zs


def test_forecast_interval_coverage_when_truth_follows_model():
    m = _model(jerk=2.0, meas=0.01)
    n, h = 150, 15

    def one(key):
        xs_true, zs = _simulate_model_truth(key, m, n)
        x0, P0 = kf_init(m, zs[0])
        xs, Ps = kf_filter(m, x0, P0, zs[1:])
        xs_true = xs_true[1:]
        times = jnp.array([DT, h * DT])
        means, covs = jax.vmap(lambda x, P: forecast(m, x, P, times))(xs[30:-h], Ps[30:-h])
        idx = jnp.arange(30, n - 1 - h)
        truth = jnp.stack([xs_true[idx + 1, :3], xs_true[idx + h, :3]], 1)  # (N, 2, 3)
        sig = jnp.sqrt(jnp.diagonal(covs, axis1=-2, axis2=-1))
        return jnp.abs(truth - means) <= 1.959964 * sig

    inside = jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(0), 200))
    cov1, covh = inside[:, :, 0].mean(), inside[:, :, 1].mean()
    assert 0.93 < cov1 < 0.97, cov1
    assert 0.93 < covh < 0.97, covh


def test_eager_equals_jit_vmap_equals_loop_no_recompile():
    rng = np.random.default_rng(5)
    zs = jnp.asarray(np.stack([_measurements(rng, 60) for _ in range(3)]))
    jerks = jnp.array([0.5, 2.0, 8.0])
    models = jax.vmap(lambda j: ca_model(DT, jerk_std=j, meas_std=0.01))(jerks)

    def run(m, z):
        x0, P0 = kf_init(m, z[0])
        xs, Ps = kf_filter(m, x0, P0, z[1:])
        return forecast(m, xs[-1], Ps[-1], jnp.linspace(0.0, 0.5, 6))

    fast = jax.jit(jax.vmap(run))
    means_b, covs_b = fast(models, zs)
    for i in range(3):
        mi = ca_model(DT, jerk_std=float(jerks[i]), meas_std=0.01)
        me, ce = run(mi, zs[i])
        np.testing.assert_allclose(means_b[i], me, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(covs_b[i], ce, rtol=1e-12, atol=1e-16)
    fast(models, zs + 1.0)
    assert fast._cache_size() == 1


def test_float32_kept():
    f32 = np.float32
    m = ca_model(f32(DT), jerk_std=f32(2.0), meas_std=f32(0.01))
    zs = jnp.asarray(_measurements(np.random.default_rng(6), 100), dtype=jnp.float32)
    x0, P0 = kf_init(m, zs[0])
    xs, Ps = jax.jit(kf_filter)(m, x0, P0, zs[1:])
    means, covs = forecast(m, xs[-1], Ps[-1], jnp.array([0.1, 0.5], jnp.float32))
    assert xs.dtype == Ps.dtype == means.dtype == covs.dtype == jnp.float32
    m64 = _model()
    x64, P64 = kf_init(m64, jnp.asarray(zs[0], jnp.float64))
    xs64, _ = kf_filter(m64, x64, P64, jnp.asarray(zs[1:], jnp.float64))
    np.testing.assert_allclose(xs[:, :3], xs64[:, :3], atol=1e-4)
    assert np.all(np.linalg.eigvalsh(np.asarray(Ps, np.float64)) > -1e-7)


@pytest.mark.parametrize("kwargs, word", [
    (dict(dt=0.0, jerk_std=1.0, meas_std=0.01), "dt"),
    (dict(dt=-0.1, jerk_std=1.0, meas_std=0.01), "dt"),
    (dict(dt=float("nan"), jerk_std=1.0, meas_std=0.01), "dt"),
    (dict(dt=DT, jerk_std=0.0, meas_std=0.01), "jerk_std"),
    (dict(dt=DT, jerk_std=1.0, meas_std=-0.01), "meas_std"),
    (dict(dt=DT, jerk_std=1.0, meas_std=np.ones(2)), "meas_std"),
])
def test_bad_model_raises(kwargs, word):
    dt = kwargs.pop("dt")
    with pytest.raises(ValueError, match=word):
        ca_model(dt, **kwargs)


def test_bad_sequences_raise_on_host_and_flag_when_traced():
    m = _model()
    x0, P0 = kf_init(m, jnp.zeros(3))
    nan_zs = jnp.full((20, 3), jnp.nan)
    with pytest.raises(ValueError, match="NaN"):
        kf_filter(m, x0, P0, nan_zs)
    with pytest.raises(ValueError, match="NaN"):
        kf_track(m, nan_zs)
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        kf_filter(m, x0, P0, jnp.zeros((20, 2)))
    xs, Ps, started = jax.jit(kf_track)(m, nan_zs)
    assert not started.any() and np.isnan(xs).all()
    # invalid numbers inside traced code -> NaN, never silently finite
    bad = jax.jit(lambda dt, j: kf_filter(ca_model(dt, jerk_std=j, meas_std=0.01), x0, P0,
                                          jnp.zeros((5, 3)))[0])
    assert np.isnan(bad(-0.1, 1.0)).all()
    assert np.isnan(bad(DT, -1.0)).all()
    assert np.isfinite(bad(DT, 1.0)).all()


def test_damped_forecast_against_an_ode_solver():
    """scipy's solve_ivp integrates dp = v, dv = a - lv v, da = -la a; zero rates give eq. (3)."""
    from scipy.integrate import solve_ivp

    from jaxplan.prediction import kalman

    rng = np.random.default_rng(4)
    x = jnp.asarray(rng.normal(size=9))
    P = jnp.asarray(np.diag(rng.uniform(0.01, 0.1, 9)))
    times = jnp.array([0.0, 0.1, 0.7, 2.0, 3.0])
    m0, c0 = kalman.damped_forecast(2.0, x, P, times)
    m1, c1 = forecast(2.0, x, P, times)
    np.testing.assert_allclose(m0, m1, atol=1e-12)
    np.testing.assert_allclose(c0, c1, atol=1e-12)
    lv, la = 1.3, 2.7
    means, covs = kalman.damped_forecast(2.0, x, P, times, velocity_decay=lv, accel_decay=la)
    xs = np.asarray(x).reshape(3, 3)  # rows p, v, a; columns axes

    def rhs(_, y):
        p, v, a = y.reshape(3, 3)
        return np.concatenate([v, a - lv * v, -la * a])

    sol = solve_ivp(rhs, (0.0, 3.0), xs.ravel(), t_eval=np.asarray(times), rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(np.asarray(means), sol.y[:3].T, atol=1e-8)
    # a resting obstacle stays put, a moving one comes to rest at p + v / lv + a / (lv la)
    far, _ = kalman.damped_forecast(2.0, x, P, jnp.array([60.0]), velocity_decay=lv, accel_decay=la)
    np.testing.assert_allclose(far[0], xs[0] + xs[1] / lv + xs[2] / (lv * la), atol=1e-9)
    assert np.all(np.linalg.eigvalsh(np.asarray(covs)) > 0)
    assert np.isnan(kalman.damped_forecast(2.0, x, P, jnp.array([-0.1]))[0]).all()


def test_hold_braking_stops_a_braking_obstacle_where_it_comes_to_rest():
    """With ``hold_braking``, the forecast (scipy's ODE solution on a fine grid) is held from the
    first grid time at which the velocity points against the current one; an obstacle speeding
    up is not touched, and the covariance never is."""
    from scipy.integrate import solve_ivp

    from jaxplan.prediction import kalman

    lv, la = 2.0, 2.0
    times = np.linspace(0.0, 3.0, 25)
    P = jnp.eye(9) * 0.01

    def solved(x):
        def rhs(_, y):
            p, v, a = y.reshape(3, 3)
            return np.concatenate([v, a - lv * v, -la * a])
        return solve_ivp(rhs, (0.0, 3.0), np.asarray(x).reshape(3, 3).ravel(), t_eval=times,
                         rtol=1e-11, atol=1e-13).y

    # a hand at the end of a withdrawal: moving out at 0.1 m/s, braking at 2 m/s^2
    braking = jnp.asarray([0.9, -0.1, 0.25, 0.1, 0.0, 0.0, -2.0, 0.0, 0.0])
    y = solved(braking)
    flip = int(np.argmax(y[3:6].T @ np.asarray(braking[3:6]) < 0))
    assert 0 < flip < len(times) - 1
    want = y[:3].T.copy()
    want[flip:] = want[flip]
    got, covs = kalman.damped_forecast(2.0, braking, P, jnp.asarray(times), velocity_decay=lv,
                                       accel_decay=la, hold_braking=True)
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-8)
    plain, covs0 = kalman.damped_forecast(2.0, braking, P, jnp.asarray(times), velocity_decay=lv, accel_decay=la)
    np.testing.assert_allclose(np.asarray(covs), np.asarray(covs0), atol=0)
    assert plain[-1, 0] < got[-1, 0] - 0.3  # without the hold it comes back in by ~a / (lv la)
    # speeding up, or at rest: the same as without the hold (also under jit, traced flag)
    going = braking.at[6].set(2.0)
    held = jax.jit(lambda x, h: kalman.damped_forecast(2.0, x, P, jnp.asarray(times), velocity_decay=lv,
                                                       accel_decay=la, hold_braking=h)[0])
    np.testing.assert_allclose(np.asarray(held(going, True)), solved(going)[:3].T, atol=1e-8)
    np.testing.assert_allclose(np.asarray(held(jnp.zeros(9), True)), 0.0, atol=0)
    np.testing.assert_allclose(np.asarray(held(braking, True)), want, atol=1e-8)
