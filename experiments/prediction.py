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
fig7_<model>.png); ARIMA chunks are cached there and skipped when re-run (resume).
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

from jaxplan import provenance
from jaxplan.prediction import camera as cam
from jaxplan.prediction import kalman, lstm, motion

CHI2_3_95 = 7.814727903251178  # 95 % quantile of chi-square with 3 dof
Z95 = 1.959963984540054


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


def _log(msg: str) -> None:
    print(f"[prediction {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def _check(args) -> list[str]:
    models = [m for m in args.models.split(",") if m]
    unknown = [m for m in models if m not in motion.MODELS]
    if unknown or not models:
        raise ValueError(f"--models: unknown {unknown}; allowed {list(motion.MODELS)}")
    if args.n_traj < 1 or args.n_train < 1:
        raise ValueError("--n-traj and --n-train must be >= 1")
    if not (args.duration > 0 and args.rate > 0 and args.horizon > 0):
        raise ValueError("--duration, --rate and --horizon must be > 0")
    if args.seed == args.train_seed:
        raise ValueError("--seed and --train-seed must differ (training must not see test data)")
    if args.arima_every < 1 or args.arima_window < 8:
        raise ValueError("--arima-every must be >= 1 and --arima-window >= 8")
    return models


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


# ------------------------------------------------------------------ main
def run(args) -> int:
    models = _check(args)
    out = Path(args.out)
    if args.plot_only:
        res = provenance.read_json(out / "results.json")
        if res is None:
            raise ValueError(f"--plot-only: {out / 'results.json'} not found")
        provenance.write_text(out / "summary.md", _summary(res))
        return 0
    t_start = time.perf_counter()
    ts = jnp.asarray(cam.frame_times(args.duration, args.rate))
    dt = 1.0 / args.rate
    n_frames = ts.shape[0]
    h_steps = int(round(args.horizon * args.rate))
    steps = (1, h_steps)
    camera = cam.kinect(rate_hz=args.rate, dropout_prob=args.dropout, latency_s=args.latency)
    lstm_cfg = lstm.LSTMConfig(window=30, hidden=args.lstm_hidden,
                               horizons=tuple(range(1, h_steps + 1)))
    warm = max(lstm_cfg.window, args.arima_window) - 1
    if warm + h_steps >= n_frames:
        raise ValueError("--duration too short for the windows and the horizon")
    frames_all = np.arange(warm, n_frames - h_steps)
    frames_sub = frames_all[::args.arima_every]
    config = {k: v for k, v in vars(args).items() if not k.startswith("_")}
    config.update(models=models, steps=steps, warm_frames=int(warm), camera=camera)
    tag = hashlib.sha1(json.dumps(provenance.to_jsonable(
        {k: config[k] for k in ("n_traj", "duration", "rate", "horizon", "seed", "train_seed",
                                "dropout", "latency", "arima_every", "arima_window",
                                "arima_order")}), sort_keys=True).encode()).hexdigest()[:10]
    cache = out / "cache" / tag

    # training data (disjoint keys), used for KF/ARIMA tuning and LSTM training
    _log("generating training trajectories")
    train = {m: _data(m, args.train_seed, args.n_train, ts, camera) for m in models}

    # --- KF tuning: jerk_std with the smallest horizon RMSE on 20 training trajectories/model
    grid = [float(g) for g in args.jerk_grid.split(",")]
    tune = {}
    for j in grid:
        errs = []
        for m in models:
            truth, zs = train[m]
            pm, _ = _kf_batch(j, dt, camera, zs[:20], steps)
            errs.append(_rmse(np.asarray(pm)[:, frames_all], _targets(truth[:20], frames_all,
                                                                       steps))[1])
        tune[j] = float(np.mean(np.concatenate(errs)[:, 1]))
    jerk_std = min(grid, key=tune.get)
    _log(f"KF jerk_std = {jerk_std} (horizon RMSE on training: {tune})")

    # --- LSTM: load, or train with --retrain-lstm
    weights = Path(args.lstm_weights)
    if args.retrain_lstm:
        _log(f"training LSTM on {args.n_train} x {len(models)} training trajectories")
        t0 = time.perf_counter()
        zs_tr = jnp.concatenate([train[m][1] for m in models])
        tr_tr = jnp.concatenate([train[m][0] for m in models])
        params, hist = lstm.train(jax.random.key(args.train_seed), lstm_cfg, zs_tr, tr_tr,
                                  steps=args.lstm_steps, log=_log)
        info = {"train_seed": args.train_seed, "n_train_per_model": args.n_train,
                "models": models, "steps": args.lstm_steps, "loss_history": hist,
                "train_s": time.perf_counter() - t0, "camera": camera, "duration": args.duration}
        lstm.save(weights, params, lstm_cfg, provenance.to_jsonable(info))
    params, loaded_cfg, lstm_info = lstm.load(weights)
    if loaded_cfg != lstm_cfg:
        raise ValueError(f"{weights} was trained with {loaded_cfg}, need {lstm_cfg}; "
                         "pass --retrain-lstm")
    if lstm_info.get("train_seed") == args.seed:
        raise ValueError("the LSTM was trained on --seed's trajectories; use another --seed")

    # --- ARIMA order
    arima_order, arima_scores = None, {}
    if not args.no_arima:
        from jaxplan.prediction import arima  # noqa: PLC0415 (optional statsmodels)

        if args.arima_order == "auto":
            sel = provenance.read_json(cache / "arima_order.json")
            if sel is None:
                _log("selecting ARIMA order on training trajectories (2 per model)")
                zl = [np.asarray(train[m][1][i]) for m in models for i in range(2)]
                tl = [np.asarray(train[m][0][i]) for m in models for i in range(2)]
                order, scores = arima.select_order(zl, tl, frames_all[::30], steps,
                                                   window=args.arima_window)
                sel = {"order": list(order), "scores": scores}
                provenance.write_json(cache / "arima_order.json", sel)
            arima_order, arima_scores = tuple(sel["order"]), sel["scores"]
        else:
            arima_order = tuple(int(v) for v in args.arima_order.split(","))
            if len(arima_order) != 3 or arima_order[2] != 0:
                raise ValueError("--arima-order must be p,d,0")
        _log(f"ARIMA order {arima_order} (training RMSE: {arima_scores})")

    # --- evaluation
    results = {}
    figs = {}
    for m in models + ["white_jerk"]:
        _log(f"evaluating {m}")
        # calibration row: truth follows the KF's model; a camera with constant isotropic
        # 1 cm noise far away (no range cut-offs while the white-jerk truth drifts off)
        cam_m = camera if m != "white_jerk" else cam.kinect(
            position=(1000.0, 0.0, 0.4), target=(0.4, 0.0, 0.4), rate_hz=args.rate,
            dropout_prob=args.dropout, latency_s=args.latency, axial_c0=0.0, axial_c1=0.0,
            lateral_px=0.0, centroid_std=0.01, max_depth=2000.0)
        truth, zs = _data(m, args.seed, args.n_traj, ts, cam_m)
        truth_np, zs_np = np.asarray(truth), np.asarray(zs)
        j = jerk_std if m != "white_jerk" else float(motion.WhiteJerkParams().jerk_std)
        km, kc = _kf_batch(j, dt, cam_m, zs, steps)
        km, kc = np.asarray(km), np.asarray(kc)
        preds = {"kf": km, "hold": np.repeat(zs_np[:, :, None, :], 2, 2)}
        if m != "white_jerk":
            lp = np.asarray(_lstm_batch(params, lstm_cfg, zs))
            preds["lstm"] = lp[:, :, [s - 1 for s in steps]]
        arima_pred = None
        if arima_order is not None and m != "white_jerk":
            arima_pred = _arima_cached(cache, m, zs_np, frames_sub, steps, args, arima_order)
        entry = {"n_traj": args.n_traj}
        for frames_name, frames in (("all_frames", frames_all), ("common_frames", frames_sub)):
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
        entry["kf_coverage"] = _coverage(km[:, frames_all], kc[:, frames_all],
                                         _targets(truth_np, frames_all, steps))
        entry["camera_rmse_3d"] = _stats(np.sqrt(np.nanmean(np.sum((zs_np - truth_np) ** 2,
                                                                   -1), 1)))
        entry["dropout_fraction"] = float(np.isnan(zs_np).any(-1).mean())
        results[m] = entry
        figs[m] = (truth_np[0], zs_np[0], {k: v[0] for k, v in preds.items()},
                   None if arima_pred is None else arima_pred[0])
    for m, (tr, z, pr, ar) in figs.items():
        _figure(out / f"fig7_{m}.png", np.asarray(ts), tr, z, pr, ar, frames_sub, steps, m,
                args.horizon)
    res = {
        "meta": provenance.metadata(config, args.seed, extra_packages=("statsmodels",)),
        "steps": steps, "dt": dt, "kf": {"jerk_std": jerk_std, "tuning_rmse": tune},
        "arima": {"order": arima_order, "selection_rmse": arima_scores,
                  "every": args.arima_every, "window": args.arima_window},
        "lstm": {"weights": str(weights), "config": lstm_cfg,
                 "train_seed": lstm_info.get("train_seed"),
                 "final_loss": (lstm_info.get("loss_history") or [None])[-1]},
        "frames": {"all": [int(frames_all[0]), int(frames_all[-1]), len(frames_all)],
                   "common": len(frames_sub)},
        "models": results,
        "wall_s": time.perf_counter() - t_start,
    }
    provenance.write_json(out / "results.json", res)
    provenance.write_text(out / "summary.md", _summary(provenance.read_json(out / "results.json")))
    _log(f"done in {res['wall_s']:.0f} s -> {out}")
    print(_summary(provenance.read_json(out / "results.json")))
    return 0


def _arima_cached(cache, name, zs, frames, steps, args, order):
    from jaxplan.prediction import arima  # noqa: PLC0415

    chunk = 10
    parts = []
    for c0 in range(0, zs.shape[0], chunk):
        path = cache / f"arima_{name}_{c0:04d}.npz"
        if path.exists():
            with np.load(path) as f:
                parts.append(f["pred"])
            continue
        t0 = time.perf_counter()
        pred = np.stack([arima.rolling_forecast(z, frames, steps, window=args.arima_window,
                                                order=order) for z in zs[c0:c0 + chunk]])
        provenance.write_npz(path, pred=pred)
        parts.append(pred)
        _log(f"  arima {name} trajectories {c0}-{c0 + len(pred) - 1}: "
             f"{time.perf_counter() - t0:.0f} s")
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


def _figure(path, ts, truth, zs, preds, arima_pred, frames_sub, steps, name, horizon):
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    colours = {"kf": "C3", "lstm": "C2", "arima": "C1"}
    for col, k in enumerate((0, 1)):
        shift = steps[k]
        for ax_i, lab in enumerate("xyz"):
            ax = axes[ax_i, col]
            ax.plot(ts, truth[:, ax_i], "k-", lw=1.5, label="truth")
            ax.plot(ts, zs[:, ax_i], ".", color="0.6", ms=2, label="camera")
            for meth in ("kf", "lstm"):
                if meth in preds:
                    p = preds[meth][:, k, ax_i]
                    ax.plot(ts[shift:], p[:-shift], "-", color=colours[meth], lw=1,
                            label=meth.upper())
            if arima_pred is not None:
                tt = ts[np.asarray(frames_sub) + shift]
                ax.plot(tt, arima_pred[:, k, ax_i], "o", color=colours["arima"], ms=3,
                        label="ARIMA")
            ax.set_ylabel(f"{lab} (m)")
            if ax_i == 0:
                ax.set_title("1 frame ahead" if k == 0 else f"{horizon:g} s ahead")
    fig.suptitle(f"{name}: truth, camera frames and predictions, each plotted at the time it "
                 "predicts")
    axes[0, 0].legend(loc="best", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    provenance.savefig(fig, path)
    plt.close(fig)


def _fmt(s, scale=1000.0, idx=None):
    m, sd = np.asarray(s["mean"], float), np.asarray(s["std"], float)
    if idx is not None:
        m, sd = m[idx], sd[idx]
    return f"{m * scale:.1f} ± {sd * scale:.1f}"


def _summary(res) -> str:
    steps = res["steps"]
    h = f"{steps[1] * res['dt']:.2g} s"
    lines = [f"RMSE in mm, mean ± std over trajectories (per-trajectory RMSE). KF jerk_std = "
             f"{res['kf']['jerk_std']} m s^-2.5; ARIMA order {res['arima']['order']} (window "
             f"{res['arima']['window']} frames, refit every {res['arima']['every']} frames); "
             f"LSTM {res['lstm']['config']['hidden']} units, trained on seed "
             f"{res['lstm']['train_seed']}.", ""]
    for frames_name, title in (("common_frames", "frames where ARIMA was refitted (all methods)"),
                               ("all_frames", "every frame (KF, LSTM, hold)")):
        lines += [f"### 3-D RMSE on {title}", "",
                  f"| motion | method | 1 frame | {h} | {h} x | {h} y | {h} z |",
                  "|---|---|---|---|---|---|---|"]
        for m, e in res["models"].items():
            for meth, v in e[frames_name].items():
                lines.append(f"| {m} | {meth} | {_fmt(v['rmse_3d'], idx=0)} | "
                             f"{_fmt(v['rmse_3d'], idx=1)} | "
                             + " | ".join(f"{np.asarray(v['rmse_axis']['mean'])[1, a] * 1e3:.1f}"
                                          for a in range(3)) + " |")
        lines.append("")
    lines += ["### KF 95 % forecast-interval coverage (every frame)", "",
              f"| motion | 1 frame, per axis x/y/z | 1 frame, 3-D | {h}, per axis x/y/z | "
              f"{h}, 3-D | camera 3-D RMSE (mm) | dropped frames |", "|---|---|---|---|---|---|---|"]
    for m, e in res["models"].items():
        c = e["kf_coverage"]
        lines.append(f"| {m} | {'/'.join(f'{v:.3f}' for v in c['0']['axis'])} | "
                     f"{c['0']['ellipsoid_3d']:.3f} | "
                     f"{'/'.join(f'{v:.3f}' for v in c['1']['axis'])} | "
                     f"{c['1']['ellipsoid_3d']:.3f} | {_fmt(e['camera_rmse_3d'])} | "
                     f"{e['dropout_fraction']:.3f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["prediction", *sys.argv[1:]]))
