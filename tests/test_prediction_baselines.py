"""ARIMA (statsmodels) and LSTM (JAX) baselines of jaxplan.prediction."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan.prediction import arima, lstm


# ------------------------------------------------------------------ ARIMA
def _statsmodels_forecast(y, order, steps):
    """Reference: statsmodels' full ARIMA results object and its own forecast."""
    import warnings

    from statsmodels.tsa.arima.model import ARIMA

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(ARIMA(y, order=order, trend="n").fit(method="burg").forecast(steps))


@pytest.mark.parametrize("order", [(2, 1, 0), (3, 2, 0), (1, 1, 0)])
def test_arima_forecast_matches_statsmodels_forecast(order):
    rng = np.random.default_rng(0)
    t = np.arange(60) / 30
    hist = np.stack([0.3 * np.sin(2 * t), 0.1 * t**2, 0.2 + 0.05 * t], -1)
    hist = hist + 0.003 * rng.standard_normal(hist.shape)
    out = arima.fit_forecast(hist, [1, 5, 15], order=order)
    for axis in range(3):
        ref = _statsmodels_forecast(hist[:, axis], order, 15)
        np.testing.assert_allclose(out[:, axis], ref[[0, 4, 14]], rtol=1e-8, atol=1e-10)
    again = arima.fit_forecast(hist, [1, 5, 15], order=order)
    np.testing.assert_array_equal(out, again)  # deterministic


def test_arima_gaps_and_too_few_frames():
    rng = np.random.default_rng(1)
    t = np.arange(60) / 30
    hist = np.stack([0.1 * t, -0.2 * t, 0.3 + 0 * t], -1) + 1e-4 * rng.standard_normal((60, 3))
    gappy = hist.copy()
    gappy[[5, 6, 7, 30, 59]] = np.nan
    filled = arima.fill_gaps(gappy[:, 0])
    np.testing.assert_allclose(filled[6], np.interp(6, [4, 8], gappy[[4, 8], 0]))
    assert filled[59] == gappy[58, 0]
    out = arima.fit_forecast(gappy, [1, 15], order=(2, 2, 0))  # d = 2: follows a ramp
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out[1, :2], hist[-1, :2] + np.array([0.1, -0.2]) * 15 / 30,
                               atol=0.02)
    sparse = np.full((60, 3), np.nan)
    sparse[[3, 40]] = 1.0
    assert np.isnan(arima.fit_forecast(sparse, [1])).all()
    roll = arima.rolling_forecast(hist, [20, 40], [1, 2], window=30)
    assert roll.shape == (2, 2, 3)
    np.testing.assert_allclose(roll[1], arima.fit_forecast(hist[11:41], [1, 2]), rtol=1e-12)
    with pytest.raises(ValueError, match="horizons"):
        arima.fit_forecast(hist, [0])


def test_arima_select_order_prefers_d2_on_quadratic():
    t = np.arange(120) / 30
    rng = np.random.default_rng(2)
    truth = [np.stack([0.5 * a * t**2, 0.1 * t, 0 * t], -1) for a in (0.4, -0.3)]
    zs = [x + 1e-4 * rng.standard_normal(x.shape) for x in truth]
    best, scores = arima.select_order(zs, truth, [60, 90], [1, 10],
                                      candidates=[(1, 1, 0), (2, 2, 0)], window=40)
    assert best == (2, 2, 0) and scores["(2, 2, 0)"] < scores["(1, 1, 0)"]


# ------------------------------------------------------------------ LSTM
CFG = lstm.LSTMConfig(window=8, hidden=6, horizons=(1, 3), scale=0.1)


def _sigmoid(x):
    return 1 / (1 + np.exp(-x))


def _lstm_numpy(params, cfg, zs):
    """Independent numpy LSTM of the documented features and gates (i, f, g, o)."""
    zs = np.asarray(zs, float)
    valid = np.isfinite(zs).all(1)
    newest = np.flatnonzero(valid)[-1]
    anchor = zs[newest]
    filled, last = np.empty_like(zs), None
    for k in range(len(zs)):
        if valid[k]:
            last = zs[k]
        filled[k] = anchor if last is None else last
    feats = np.concatenate([(filled - anchor) / cfg.scale, valid[:, None]], 1)
    P = {f.name: np.asarray(getattr(params, f.name), float) for f in dataclasses.fields(params)}
    H = cfg.hidden
    h, c = np.zeros(H), np.zeros(H)
    for x in feats:
        g = x @ P["W_x"] + h @ P["W_h"] + P["b"]
        i, f, gg, o = g[:H], g[H:2 * H], g[2 * H:3 * H], g[3 * H:]
        c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(gg)
        h = _sigmoid(o) * np.tanh(c)
    return anchor + cfg.scale * (h @ P["W_out"] + P["b_out"]).reshape(-1, 3)


def _random_params(key, cfg, dtype=jnp.float64):
    p = lstm.init_params(key, cfg, dtype)
    ko, kb = jax.random.split(jax.random.fold_in(key, 1))
    return dataclasses.replace(p, W_out=0.5 * jax.random.normal(ko, p.W_out.shape, dtype),
                               b_out=0.1 * jax.random.normal(kb, p.b_out.shape, dtype))


def test_lstm_matches_numpy_and_handles_gaps():
    params = _random_params(jax.random.key(0), CFG)
    rng = np.random.default_rng(3)
    zs = 0.4 + 0.05 * np.cumsum(rng.standard_normal((8, 3)), 0)
    zs[[0, 1, 4, 7]] = np.nan  # newest frame missing too
    out = jax.jit(lstm.apply, static_argnums=1)(params, CFG, jnp.asarray(zs))
    np.testing.assert_allclose(out, _lstm_numpy(params, CFG, zs), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(lstm.apply(params, CFG, jnp.asarray(zs)), out, rtol=1e-12)
    assert np.isnan(lstm.apply(params, CFG, jnp.full((8, 3), jnp.nan))).all()


def test_lstm_windows_vmap_and_float32():
    zs = jnp.asarray(np.random.default_rng(4).standard_normal((12, 3)))
    w = lstm.windows(zs, 5)
    assert w.shape == (12, 5, 3) and np.isnan(w[0, :4]).all()
    np.testing.assert_array_equal(w[7], zs[3:8])
    params = _random_params(jax.random.key(1), CFG)
    batch = jax.jit(jax.vmap(lambda z: lstm.apply(params, CFG, z)))(lstm.windows(zs, 8))
    one = jax.jit(lambda z: lstm.apply(params, CFG, z))
    for t in (0, 5, 11):
        np.testing.assert_allclose(batch[t], one(lstm.windows(zs, 8)[t]), rtol=1e-12)
    p32 = lstm.init_params(jax.random.key(2), CFG, jnp.float32)
    assert lstm.apply(p32, CFG, zs[:8].astype(jnp.float32)).dtype == jnp.float32


def test_lstm_train_is_seeded_learns_and_roundtrips(tmp_path):
    t = jnp.arange(60) / 30.0
    v = jnp.linspace(-0.5, 0.5, 16)
    truth = 0.4 + v[:, None, None] * t[None, :, None] * jnp.array([1.0, -0.5, 0.2])
    zs = truth + 0.002 * jax.random.normal(jax.random.key(5), truth.shape)
    kw = dict(steps=120, batch=32, lr=1e-2, chunk=40)
    p1, hist1 = lstm.train(jax.random.key(6), CFG, zs, truth, **kw)
    p2, hist2 = lstm.train(jax.random.key(6), CFG, zs, truth, **kw)
    np.testing.assert_array_equal(p1.W_h, p2.W_h)
    assert hist1 == hist2 and hist1[-1] < 0.5 * hist1[0], hist1
    path = lstm.save(tmp_path / "w.npz", p1, CFG, {"seed": 6})
    p3, cfg3, info = lstm.load(path)
    assert cfg3 == CFG and info == {"seed": 6}
    np.testing.assert_array_equal(p3.W_x, p1.W_x)
    with pytest.raises(ValueError, match="not found"):
        lstm.load(tmp_path / "missing.npz")
    with pytest.raises(ValueError):
        lstm.LSTMConfig(window=1)
