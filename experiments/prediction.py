"""Fig. 7: obstacle prediction by Kalman filter, ARIMA and LSTM on simulated Kinect frames.

For each obstacle motion model (jaxplan.prediction.motion) draw --n-traj evaluation trajectories
of --duration s, measure them with the Kinect-like camera (30 Hz, depth-dependent noise,
dropouts), and predict each frame's position 1 frame and --horizon s ahead with:

  kf     constant-acceleration Kalman filter (eqs. 3-8), depth-dependent R per frame,
         jerk_std chosen on training trajectories (grid, smallest --horizon RMSE);
  lstm   JAX LSTM (jaxplan.prediction.lstm), weights loaded from --lstm-weights; trained only
         with --retrain-lstm, on trajectories from --train-seed (disjoint from --seed);
  arima  per-axis ARIMA(p, d, 0), Burg fit on a rolling --arima-window, order chosen on
         training trajectories; refitted only every --arima-every frames (slow), so the
         common-frame table compares all methods on those frames only;
  hold   the last camera frame (zero-order hold), a floor any predictor should beat.

Metrics: RMSE per axis and 3-D (sqrt of mean squared Euclidean error) against the truth, per
trajectory, then mean +- std over trajectories; the KF's 95 % interval coverage (per-axis
+-1.96 sigma and the 3-D chi-square ellipsoid). A calibration row ("white_jerk", KF only) uses
truth that follows the KF's own model (white jerk, jerk_std 1) seen with constant 1 cm noise. Results: results/prediction/ (results.json, summary.md,
fig7_<model>.png); ARIMA chunks are cached there and reused when their config, seed and jaxplan
sources match (resume).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax
import jax.numpy as jnp
import numpy as np

from experiments import _chunks, _prediction_report
from experiments._log import log
from jaxplan import provenance
from jaxplan.prediction import camera as cam
from jaxplan.prediction import kalman, lstm, motion

CHI2_3_95 = 7.814727903251178  # 95 % quantile of chi-square with 3 dof
Z95 = 1.959963984540054
TAG_KEYS = ("n_traj", "duration", "rate", "horizon", "seed", "train_seed", "dropout", "latency", "arima_every",
            "arima_window", "arima_order")  # what the ARIMA chunks depend on (their folder's name)


def _log(msg: str) -> None:
    log("prediction", msg)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="results/prediction", help="output folder")
    p.add_argument("--n-traj", type=int, default=100, help="evaluation trajectories per model")
    p.add_argument("--n-train", type=int, default=200,
                   help="training trajectories per model (LSTM; KF/ARIMA tuning use a subset)")
    p.add_argument("--duration", type=float, default=10.0, help="trajectory length (s)")
    p.add_argument("--rate", type=float, default=30.0, help="camera rate (Hz)")
    p.add_argument("--horizon", type=float, default=0.5, help="long prediction horizon (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation trajectories")
    p.add_argument("--train-seed", type=int, default=1, help="seed of the training trajectories")
    p.add_argument("--models", default=",".join(motion.MODELS),
                   help=f"comma-separated motion models among {list(motion.MODELS)}")
    p.add_argument("--dropout", type=float, default=0.05, help="camera frame dropout probability")
    p.add_argument("--latency", type=float, default=0.0, help="camera latency (s)")
    p.add_argument("--jerk-grid", default="0.25,0.5,1,2,4,8,16",
                   help="KF jerk_std candidates (m s^-2.5)")
    p.add_argument("--lstm-weights", default="results/prediction/lstm.npz")
    p.add_argument("--retrain-lstm", action="store_true", help="train the LSTM and save weights")
    p.add_argument("--lstm-steps", type=int, default=3000)
    p.add_argument("--lstm-hidden", type=int, default=32)
    p.add_argument("--arima-every", type=int, default=10, help="refit/evaluate every N frames")
    p.add_argument("--arima-window", type=int, default=60, help="rolling window (frames)")
    p.add_argument("--arima-order", default="auto", help="'auto' or p,d,q (q must be 0)")
    p.add_argument("--no-arima", action="store_true", help="skip ARIMA (no statsmodels needed)")
    p.add_argument("--plot-only", action="store_true",
                   help="redraw figures/summary from results.json")


# ------------------------------------------------------------------ data
def _data(name: str, seed: int, n: int, ts, camera):
    """Truth (n, T, 3) and camera frames (n, T, 3) for model ``name`` (index-folded keys)."""
    idx = list(motion.MODELS).index(name) if name in motion.MODELS else 99
    key = jax.random.fold_in(jax.random.key(seed), idx)
    k_motion, k_cam = jax.random.split(key)

    @jax.jit
    def gen(km, kc):
        if name == "white_jerk":
            m = motion.white_jerk(km, ts)
        else:
            m = motion.sample(name, km, ts)
        return m.p, cam.measure(kc, camera, m.p)

    return jax.vmap(gen)(jax.random.split(k_motion, n), jax.random.split(k_cam, n))


def _kf_predict_all(jerk_std, dt, camera, zs, steps):
    """KF one-trajectory predictions at every frame: means (T, K, 3), covs (T, K, 3, 3)."""
    model = kalman.ca_model(dt, jerk_std=jerk_std, meas_std=0.01)
    Rs = cam.measurement_covs(camera, zs)
    xs, Ps, _ = kalman.kf_track(model, zs, Rs)
    times = jnp.asarray(steps, zs.dtype) * dt
    return jax.vmap(lambda x, P: kalman.forecast(model, x, P, times))(xs, Ps)


_kf_batch = jax.jit(jax.vmap(_kf_predict_all, in_axes=(None, None, None, 0, None)),
                    static_argnums=(4,))


def _lstm_batch(params, config, zs):
    fn = jax.jit(jax.vmap(jax.vmap(lambda w: lstm.apply(params, config, w))))
    return fn(jax.vmap(lambda z: lstm.windows(z, config.window))(zs))


def _targets(truth, frames, steps):
    """truth (n, T, 3) at frames + steps -> (n, F, K, 3)."""
    idx = np.asarray(frames)[:, None] + np.asarray(steps)[None, :]
    return np.asarray(truth)[:, idx]


def _rmse(pred, tgt):
    """pred/tgt (n, F, K, 3) -> per-trajectory RMSE per axis (n, K, 3) and 3-D (n, K)."""
    se = (pred - tgt) ** 2
    axis = np.sqrt(np.nanmean(se, axis=1))
    overall = np.sqrt(np.nanmean(np.sum(se, -1), axis=1))  # a NaN component drops the frame
    return axis, overall


def _stats(x):
    return {"mean": np.nanmean(x, 0), "std": np.nanstd(x, 0)}


# ------------------------------------------------------------------ steps
def _setup(args, models) -> dict:
    """Times, camera, LSTM config, evaluated frames and the study's config (one dict)."""
    ts = jnp.asarray(cam.frame_times(args.duration, args.rate))
    n_frames = ts.shape[0]
    h_steps = int(round(args.horizon * args.rate))
    steps = (1, h_steps)
    camera = cam.kinect(rate_hz=args.rate, dropout_prob=args.dropout, latency_s=args.latency)
    lstm_cfg = _prediction_report.lstm_config(args)
    warm = max(lstm_cfg.window, args.arima_window) - 1  # warm + h_steps < n_frames: checked
    frames_all = np.arange(warm, n_frames - h_steps)
    config = {k: v for k, v in vars(args).items() if not k.startswith("_")}
    config.update(models=models, steps=steps, warm_frames=int(warm), camera=camera)
    tag_config = provenance.to_jsonable({k: config[k] for k in TAG_KEYS})
    tag = hashlib.sha1(json.dumps(tag_config, sort_keys=True).encode()).hexdigest()[:10]
    return {"ts": ts, "dt": 1.0 / args.rate, "steps": steps, "camera": camera, "lstm_cfg": lstm_cfg,
            "frames_all": frames_all, "frames_sub": frames_all[::args.arima_every], "config": config,
            "tag_config": tag_config, "cache": Path(args.out) / "cache" / tag}


def _tune_kf(args, ctx, train, models) -> tuple[float, dict]:
    """KF jerk_std with the smallest horizon RMSE on 20 training trajectories per model."""
    grid = [float(g) for g in args.jerk_grid.split(",")]
    frames_all, steps = ctx["frames_all"], ctx["steps"]
    tune = {}
    for j in grid:
        errs = []
        for m in models:
            truth, zs = train[m]
            pm, _ = _kf_batch(j, ctx["dt"], ctx["camera"], zs[:20], steps)
            errs.append(_rmse(np.asarray(pm)[:, frames_all], _targets(truth[:20], frames_all, steps))[1])
        tune[j] = float(np.mean(np.concatenate(errs)[:, 1]))
    jerk_std = min(grid, key=tune.get)
    _log(f"KF jerk_std = {jerk_std} (horizon RMSE on training: {tune})")
    return jerk_std, tune


def _lstm(args, ctx, train, models):
    """The LSTM weights: trained and saved with --retrain-lstm, then loaded and checked."""
    weights = Path(args.lstm_weights)
    if args.retrain_lstm:
        _log(f"training LSTM on {args.n_train} x {len(models)} training trajectories")
        t0 = time.perf_counter()
        zs_tr = jnp.concatenate([train[m][1] for m in models])
        tr_tr = jnp.concatenate([train[m][0] for m in models])
        params, hist = lstm.train(jax.random.key(args.train_seed), ctx["lstm_cfg"], zs_tr, tr_tr,
                                  steps=args.lstm_steps, log=_log)
        info = {"train_seed": args.train_seed, "n_train_per_model": args.n_train,
                "models": models, "steps": args.lstm_steps, "loss_history": hist,
                "train_s": time.perf_counter() - t0, "camera": ctx["camera"], "duration": args.duration}
        lstm.save(weights, params, ctx["lstm_cfg"], provenance.to_jsonable(info))
    params, loaded_cfg, lstm_info = lstm.load(weights)
    if loaded_cfg != ctx["lstm_cfg"]:
        raise ValueError(f"{weights} was trained with {loaded_cfg}, need {ctx['lstm_cfg']}; pass --retrain-lstm")
    if lstm_info.get("train_seed") == args.seed:
        raise ValueError("the LSTM was trained on --seed's trajectories; use another --seed")
    return params, lstm_info


def _arima_order(args, ctx, train, models):
    """ARIMA's (p, d, 0): from --arima-order, or chosen on 2 training trajectories per model (a chunk)."""
    if args.no_arima:
        return None, {}
    from jaxplan.prediction import arima  # noqa: PLC0415 (optional statsmodels)

    order = _prediction_report.arima_order(args.arima_order)
    if order is not None:
        return order, {}

    def select() -> dict:
        _log("selecting ARIMA order on training trajectories (2 per model)")
        zl = [np.asarray(train[m][1][i]) for m in models for i in range(2)]
        tl = [np.asarray(train[m][0][i]) for m in models for i in range(2)]
        order, scores = arima.select_order(zl, tl, ctx["frames_all"][::30], ctx["steps"], window=args.arima_window)
        return {"order": list(order), "scores": scores}

    key = {**ctx["tag_config"], "models": models, "n_train": args.n_train}
    sel = _chunks.load_or_compute(ctx["cache"] / "arima_order.json", key, args.train_seed, select,
                                  extra_packages=("statsmodels",), tag="prediction")
    _log(f"ARIMA order {tuple(sel['order'])} (training RMSE: {sel['scores']})")
    return tuple(sel["order"]), sel["scores"]


def _eval_camera(args, camera, m: str):
    """The camera of motion ``m``; for the calibration row a camera with constant isotropic 1 cm noise
    far away (no range cut-offs while the white-jerk truth drifts off)."""
    if m != "white_jerk":
        return camera
    return cam.kinect(position=(1000.0, 0.0, 0.4), target=(0.4, 0.0, 0.4), rate_hz=args.rate,
                      dropout_prob=args.dropout, latency_s=args.latency, axial_c0=0.0, axial_c1=0.0,
                      lateral_px=0.0, centroid_std=0.01, max_depth=2000.0)


def _predictions(args, ctx, m, zs, jerk_std, lstm_params, arima_order):
    """Every method's predictions of one motion's frames: (means by method, KF covariances, ARIMA)."""
    j = jerk_std if m != "white_jerk" else float(motion.WhiteJerkParams().jerk_std)
    km, kc = _kf_batch(j, ctx["dt"], _eval_camera(args, ctx["camera"], m), zs, ctx["steps"])
    km, kc = np.asarray(km), np.asarray(kc)
    preds = {"kf": km, "hold": np.repeat(np.asarray(zs)[:, :, None, :], 2, 2)}
    if m != "white_jerk":
        lp = np.asarray(_lstm_batch(lstm_params, ctx["lstm_cfg"], zs))
        preds["lstm"] = lp[:, :, [s - 1 for s in ctx["steps"]]]
    arima_pred = None
    if arima_order is not None and m != "white_jerk":
        arima_pred = _arima_cached(ctx, m, np.asarray(zs), args, arima_order)
    return preds, kc, arima_pred


def _scores(ctx, truth_np, zs_np, preds, kc, arima_pred, n_traj) -> dict:
    """RMSE per method on every frame and on ARIMA's frames, KF coverage, camera error."""
    steps, frames_all = ctx["steps"], ctx["frames_all"]
    entry = {"n_traj": n_traj}
    for frames_name, frames in (("all_frames", frames_all), ("common_frames", ctx["frames_sub"])):
        tgt = _targets(truth_np, frames, steps)
        block = {}
        for meth, pr in preds.items():
            ax, ov = _rmse(pr[:, frames], tgt)
            block[meth] = {"rmse_axis": _stats(ax), "rmse_3d": _stats(ov)}
        if arima_pred is not None and frames_name == "common_frames":
            ax, ov = _rmse(arima_pred, tgt)
            block["arima"] = {"rmse_axis": _stats(ax), "rmse_3d": _stats(ov),
                              "nan_fraction": float(np.isnan(arima_pred).any(-1).mean())}
        entry[frames_name] = block
    entry["kf_coverage"] = _coverage(preds["kf"][:, frames_all], kc[:, frames_all],
                                     _targets(truth_np, frames_all, steps))
    entry["camera_rmse_3d"] = _stats(np.sqrt(np.nanmean(np.sum((zs_np - truth_np) ** 2, -1), 1)))
    entry["dropout_fraction"] = float(np.isnan(zs_np).any(-1).mean())
    return entry


def _evaluate(args, ctx, models, jerk_std, lstm_params, arima_order) -> dict:
    """Every motion model (and the white-jerk calibration row): scores, and the first trajectory's figure."""
    results = {}
    for m in models + ["white_jerk"]:
        _log(f"evaluating {m}")
        truth, zs = _data(m, args.seed, args.n_traj, ctx["ts"], _eval_camera(args, ctx["camera"], m))
        truth_np, zs_np = np.asarray(truth), np.asarray(zs)
        preds, kc, arima_pred = _predictions(args, ctx, m, zs, jerk_std, lstm_params, arima_order)
        results[m] = _scores(ctx, truth_np, zs_np, preds, kc, arima_pred, args.n_traj)
        _prediction_report.figure(Path(args.out) / f"fig7_{m}.png", np.asarray(ctx["ts"]), truth_np[0], zs_np[0],
                                  {k: v[0] for k, v in preds.items()}, None if arima_pred is None else arima_pred[0],
                                  ctx["frames_sub"], ctx["steps"], m, args.horizon)
    return results


def run(args) -> int:
    models = _prediction_report.check_arguments(args, motion.MODELS)
    out = Path(args.out)
    if args.plot_only:
        res = provenance.read_json(out / "results.json")
        if res is None:
            raise ValueError(f"--plot-only: {out / 'results.json'} not found")
        provenance.write_text(out / "summary.md", _prediction_report.summary(res))
        return 0
    t_start = time.perf_counter()
    ctx = _setup(args, models)
    _log("generating training trajectories")  # disjoint keys; KF/ARIMA tuning and LSTM training
    train = {m: _data(m, args.train_seed, args.n_train, ctx["ts"], ctx["camera"]) for m in models}
    jerk_std, tune = _tune_kf(args, ctx, train, models)
    lstm_params, lstm_info = _lstm(args, ctx, train, models)
    arima_order, arima_scores = _arima_order(args, ctx, train, models)
    results = _evaluate(args, ctx, models, jerk_std, lstm_params, arima_order)
    frames_all = ctx["frames_all"]
    res = {
        "meta": provenance.metadata(ctx["config"], args.seed, extra_packages=("statsmodels",)),
        "steps": ctx["steps"], "dt": ctx["dt"], "kf": {"jerk_std": jerk_std, "tuning_rmse": tune},
        "arima": {"order": arima_order, "selection_rmse": arima_scores,
                  "every": args.arima_every, "window": args.arima_window},
        "lstm": {"weights": str(Path(args.lstm_weights)), "config": ctx["lstm_cfg"],
                 "train_seed": lstm_info.get("train_seed"),
                 "final_loss": (lstm_info.get("loss_history") or [None])[-1]},
        "frames": {"all": [int(frames_all[0]), int(frames_all[-1]), len(frames_all)],
                   "common": len(ctx["frames_sub"])},
        "models": results,
        "wall_s": time.perf_counter() - t_start,
    }
    provenance.write_json(out / "results.json", res)
    text = _prediction_report.summary(provenance.read_json(out / "results.json"))
    provenance.write_text(out / "summary.md", text)
    _log(f"done in {res['wall_s']:.0f} s -> {out}")
    print(text)
    return 0


def _arima_cached(ctx, name, zs, args, order):
    """ARIMA's rolling forecasts of ``zs`` at the common frames, in chunks of 10 trajectories."""
    from jaxplan.prediction import arima  # noqa: PLC0415

    chunk = 10
    parts = []
    for c0 in range(0, zs.shape[0], chunk):
        def compute(c0=c0) -> dict:
            t0 = time.perf_counter()
            pred = np.stack([arima.rolling_forecast(z, ctx["frames_sub"], ctx["steps"], window=args.arima_window,
                                                    order=order) for z in zs[c0:c0 + chunk]])
            _log(f"  arima {name} trajectories {c0}-{c0 + len(pred) - 1}: {time.perf_counter() - t0:.0f} s")
            return {"pred": pred}

        key = {**ctx["tag_config"], "model": name, "first_trajectory": c0, "order": list(order)}
        done = _chunks.load_or_compute(ctx["cache"] / f"arima_{name}_{c0:04d}.json", key, args.seed, compute,
                                       extra_packages=("statsmodels",), tag="prediction")
        parts.append(np.asarray(done["pred"], float))
    return np.concatenate(parts)


def _coverage(means, covs, tgt):
    """Fraction of truth inside the KF's 95 % intervals: per axis and 3-D, per horizon."""
    err = tgt - means
    ok = np.isfinite(err).all(-1)
    sig = np.sqrt(np.diagonal(covs, axis1=-2, axis2=-1))
    inside_axis = np.abs(err) <= Z95 * sig
    safe_c = np.where(ok[..., None, None], covs, np.eye(3))
    safe_e = np.where(ok[..., None], err, 0.0)
    maha = np.einsum("...i,...i->...", safe_e, np.linalg.solve(safe_c, safe_e[..., None])[..., 0])
    out = {}
    for k in range(means.shape[2]):
        okk = ok[:, :, k]
        out[str(k)] = {"axis": inside_axis[:, :, k][okk].mean(0).tolist(),
                       "ellipsoid_3d": float((maha[:, :, k][okk] <= CHI2_3_95).mean())}
    return out


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["prediction", *sys.argv[1:]]))
