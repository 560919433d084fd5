"""Benchmark obstacle prediction: KF filter+forecast throughput, ARIMA and LSTM latency.

KF: one camera frame for N obstacles (vmap of predict + update + forecast of the mean and
covariance at --forecast-points plan sample times over --horizon s), jitted, for N in
--obstacles; and the whole filter over a --frames-frame sequence (lax.scan) for the same N.
ARIMA: one rolling refit + forecast (3 axes, Burg, window 60 frames) per obstacle per frame.
LSTM: one forecast from a 30-frame window, for one obstacle and for a batch of 1000.
Compile time is reported apart from run time (median of --repeats calls). Timings on a shared
machine are inflated; the numbers in the docs are regenerated on a quiet one.
Output: results/bench/prediction.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax
import jax.numpy as jnp
import numpy as np

from experiments._log import log
from jaxplan import provenance
from jaxplan.prediction import kalman, lstm


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--obstacles", default="1,1000,100000", help="comma-separated batch sizes")
    p.add_argument("--frames", type=int, default=300, help="frames in the filter benchmark")
    p.add_argument("--forecast-points", type=int, default=20, help="plan sample times")
    p.add_argument("--horizon", type=float, default=1.0, help="forecast span (s)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--arima-calls", type=int, default=20)
    p.add_argument("--lstm-weights", default="results/prediction/lstm.npz",
                   help="weights to time (random weights of the same shape if missing)")
    p.add_argument("--out", default="results/bench/prediction.json")
    p.add_argument("--seed", type=int, default=0)


def _time(fn, *a, repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*a))
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*a))
        runs.append(time.perf_counter() - t0)
    return compile_s, float(np.median(runs))


def _log(msg):
    log("bench-prediction", msg)


def _kf(args, sizes, key) -> dict:
    """KF frame (predict + update + forecast) and whole-filter throughput for each obstacle count."""
    dt = 1.0 / 30.0
    model = kalman.ca_model(dt, jerk_std=2.0, meas_std=0.01)
    times = jnp.linspace(dt, args.horizon, args.forecast_points)

    def frame(x, P, z):
        x, P = kalman.kf_predict(model, x, P)
        x, P = kalman.kf_update(model, x, P, z)
        return x, P, kalman.forecast(model, x, P, times)

    step = jax.jit(jax.vmap(frame))
    filt = jax.jit(jax.vmap(lambda x, P, zs: kalman.kf_filter(model, x, P, zs)[0][-1]))
    out = {"kf_frame": [], "kf_filter": []}
    for n in sizes:
        z = 0.4 + 0.01 * jax.random.normal(key, (n, 3))
        x0, P0 = jax.vmap(lambda zz: kalman.kf_init(model, zz))(z)
        c, r = _time(step, x0, P0, z, repeats=args.repeats)
        out["kf_frame"].append({"obstacles": n, "compile_s": c, "run_s": r,
                                "obstacle_frames_per_s": n / r})
        _log(f"KF frame+forecast N={n}: {r * 1e3:.3f} ms ({n / r:.3g} obstacle-frames/s)")
        frames = args.frames if n * args.frames <= 3_000_000 else max(1, 3_000_000 // n)
        zs = 0.4 + 0.01 * jax.random.normal(key, (n, frames, 3))
        c, r = _time(filt, x0, P0, zs, repeats=max(1, args.repeats // 2))
        out["kf_filter"].append({"obstacles": n, "frames": frames, "compile_s": c,
                                 "run_s": r, "obstacle_frames_per_s": n * frames / r})
        _log(f"KF filter N={n} x {frames} frames: {r:.3f} s")
    return out


def _weights(args, key) -> tuple:
    """``(params, config)`` of --lstm-weights, or random weights of the default shape if missing.

    Raises:
        ValueError: naming --lstm-weights when the file exists but is not an LSTM weights file.
    """
    path = Path(args.lstm_weights)
    if not path.exists():
        cfg = lstm.LSTMConfig()
        return lstm.init_params(key, cfg), cfg
    try:
        params, cfg, _ = lstm.load(path)
    except Exception as err:  # noqa: BLE001 - whatever np.load makes of a file not from lstm.save
        raise ValueError(f"--lstm-weights {path}: not an LSTM weights file written by lstm.save ({err})") from None
    return params, cfg


def _lstm(args, key, weights) -> dict:
    """LSTM latency: one 30-frame window, and a batch of 1000 (``weights``: :func:`_weights`)."""
    path = Path(args.lstm_weights)
    params, cfg = weights
    one = jax.jit(lambda w: lstm.apply(params, cfg, w))
    many = jax.jit(jax.vmap(lambda w: lstm.apply(params, cfg, w)))
    w = 0.4 + 0.01 * jax.random.normal(key, (cfg.window, 3), jnp.float32)
    c1, r1 = _time(one, w, repeats=args.repeats * 4)
    wb = jnp.broadcast_to(w, (1000, cfg.window, 3))
    cb, rb = _time(many, wb, repeats=args.repeats)
    _log(f"LSTM one window: {r1 * 1e3:.3f} ms; batch of 1000: {rb * 1e3:.2f} ms")
    return {"weights": str(path) if path.exists() else "random", "hidden": cfg.hidden,
            "window": cfg.window, "one_s": r1, "one_compile_s": c1, "batch1000_s": rb,
            "per_obstacle_in_batch_s": rb / 1000}


def _arima(args) -> dict:
    """ARIMA refit + forecast (3 axes, Burg, window 60) per call; skipped without statsmodels."""
    from jaxplan.prediction import arima  # noqa: PLC0415 (statsmodels is imported inside its functions)

    rng = np.random.default_rng(args.seed)
    t = np.arange(60) / 30
    hist = np.stack([0.4 + 0.2 * np.sin(t), 0.1 * t, 0.3 + 0 * t], -1)
    hist = hist + 0.005 * rng.standard_normal(hist.shape)
    try:
        arima.fit_forecast(hist, [1, 15])  # import and warm-up
    except ImportError as err:
        return {"skipped": str(err)}
    runs = []
    for _ in range(args.arima_calls):
        t0 = time.perf_counter()
        arima.fit_forecast(hist + 1e-4 * rng.standard_normal(hist.shape), [1, 15])
        runs.append(time.perf_counter() - t0)
    _log(f"ARIMA refit+forecast (3 axes): {np.median(runs) * 1e3:.1f} ms")
    return {"order": [2, 1, 0], "window": 60, "per_step_s": float(np.median(runs))}


def check_arguments(args) -> list[int]:
    """Check the options before any work; returns the obstacle counts.

    Raises:
        ValueError: naming the option, its value and what is allowed: --obstacles comma-separated
            integers >= 1; --frames, --forecast-points, --repeats, --arima-calls integers >= 1,
            --seed >= 0; --horizon finite and > 0 (s); --lstm-weights a file if it exists;
            --out a file path in a writable folder.
    """
    from experiments import _args  # noqa: PLC0415
    from experiments._args import int_list  # noqa: PLC0415

    sizes = int_list("--obstacles", args.obstacles)
    for option in ("--frames", "--forecast-points", "--repeats", "--arima-calls"):
        _args.positive_int(option, getattr(args, option[2:].replace("-", "_")))
    _args.nonneg_int("--seed", args.seed)
    _args.positive_float("--horizon", args.horizon, "s")
    weights = Path(args.lstm_weights)
    if weights.exists() and not weights.is_file():
        raise ValueError(f"--lstm-weights must be a weights file (or a missing path: random weights), "
                         f"got {args.lstm_weights!r} (not a file)")
    _args.out_file("--out", args.out)
    return sizes


def run(args) -> int:
    sizes = check_arguments(args)
    key = jax.random.key(args.seed)
    weights = _weights(args, key)  # a bad weights file fails here, before the KF benchmark
    out = _kf(args, sizes, key)
    out["lstm"] = _lstm(args, key, weights)
    out["arima"] = _arima(args)
    config = {k: v for k, v in vars(args).items() if not k.startswith("_")}
    provenance.write_json(args.out, {"meta": provenance.metadata(config, args.seed,
                                                                 ("statsmodels",)), **out})
    _log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["bench-prediction", *sys.argv[1:]]))
