"""The prediction study's option checks, figures and markdown summary (``jaxplan prediction``, Fig. 7)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from experiments import _args
from jaxplan import provenance

LSTM_WINDOW = 30  # frames of history the study's LSTM reads
ARIMA_MIN_WINDOW = 8  # frames: the shortest rolling window an ARIMA(p, d, 0) refit gets


def lstm_config(args):
    """The study's :class:`jaxplan.prediction.lstm.LSTMConfig`: --lstm-hidden units, horizons
    1 .. round(--horizon x --rate) frames."""
    from jaxplan.prediction import lstm  # noqa: PLC0415

    h_steps = int(round(args.horizon * args.rate))
    return lstm.LSTMConfig(window=LSTM_WINDOW, hidden=args.lstm_hidden, horizons=tuple(range(1, h_steps + 1)))


def arima_order(text: str):
    """``None`` for --arima-order ``auto``, else its ``(p, d, 0)``.

    Raises:
        ValueError: naming --arima-order unless it is ``auto`` or three integers p,d,0 >= 0.
    """
    if text == "auto":
        return None
    try:
        order = tuple(int(v) for v in text.split(","))
    except ValueError:
        order = ()
    if len(order) != 3 or order[2] != 0 or min(order) < 0:
        raise ValueError(f"--arima-order must be 'auto' or p,d,0 (integers >= 0), got {text!r}")
    return order


def _check_numbers(args) -> None:
    for option in ("--n-traj", "--n-train", "--lstm-steps", "--lstm-hidden", "--arima-every"):
        _args.positive_int(option, getattr(args, option[2:].replace("-", "_")))
    if _args.positive_int("--arima-window", args.arima_window) < ARIMA_MIN_WINDOW:
        raise ValueError(f"--arima-window must be an integer >= {ARIMA_MIN_WINDOW}, got {args.arima_window!r}")
    _args.nonneg_int("--seed", args.seed)
    _args.nonneg_int("--train-seed", args.train_seed)
    if args.seed == args.train_seed:
        raise ValueError(f"--seed and --train-seed must differ (training must not see test data), "
                         f"got {args.seed} for both")
    duration = _args.positive_float("--duration", args.duration, "s")
    rate = _args.positive_float("--rate", args.rate, "Hz")
    _args.positive_float("--horizon", args.horizon, "s")
    if not 0 <= args.dropout < 1:  # also False for NaN
        raise ValueError(f"--dropout must be a probability in [0, 1), got {args.dropout!r}")
    _args.float_in("--latency", args.latency, 0.0, duration, "s")
    grid = [v.strip() for v in args.jerk_grid.split(",") if v.strip()]
    try:
        for v in grid:
            _args.positive_float("--jerk-grid", float(v))
    except ValueError:
        grid = []
    if not grid:
        raise ValueError(f"--jerk-grid must be comma-separated finite numbers > 0 (m s^-2.5), got {args.jerk_grid!r}")
    arima_order(args.arima_order)
    h_steps = int(round(args.horizon * rate))
    if h_steps < 1:
        raise ValueError(f"--horizon must be at least half a frame (1 / (2 x --rate) = {0.5 / rate:g} s), "
                         f"got {args.horizon!r}")
    n_frames = int(round(duration * rate))
    warm = max(LSTM_WINDOW, args.arima_window) - 1
    if warm + h_steps >= n_frames:
        raise ValueError(f"--duration must cover the windows and the horizon (more than {warm + h_steps} "
                         f"frames at --rate {rate:g} Hz), got {duration!r} s ({n_frames} frames)")


def _check_weights(args) -> None:
    """--lstm-weights: writable with --retrain-lstm, else a weights file of the study's LSTM."""
    from jaxplan.prediction import lstm  # noqa: PLC0415

    if args.retrain_lstm:
        _args.out_file("--lstm-weights", args.lstm_weights)
        return
    path = Path(args.lstm_weights)
    if not path.is_file():
        raise ValueError(f"--lstm-weights must be an LSTM weights file (or pass --retrain-lstm), "
                         f"got {args.lstm_weights!r} ({'not a file' if path.exists() else 'not found'})")
    try:
        _, cfg, info = lstm.load(path)
    except Exception as err:  # noqa: BLE001 - whatever np.load makes of a file not from lstm.save
        raise ValueError(f"--lstm-weights {path}: not an LSTM weights file written by lstm.save ({err})") from None
    if cfg != lstm_config(args):
        raise ValueError(f"--lstm-weights {path} was trained with {cfg}, need {lstm_config(args)}; "
                         "pass --retrain-lstm")
    if info.get("train_seed") == args.seed:
        raise ValueError(f"--lstm-weights {path} was trained on --seed {args.seed}'s trajectories; "
                         "use another --seed")


def check_arguments(args, allowed_models) -> list[str]:
    """Check every option of ``jaxplan prediction`` before any work; returns the motion models.

    Raises:
        ValueError: naming the option, its value and what is allowed: --models a comma-separated
            subset of ``allowed_models``; --n-traj, --n-train, --lstm-steps, --lstm-hidden,
            --arima-every integers >= 1, --arima-window >= 8; --seed, --train-seed >= 0 and
            different; --duration, --rate, --horizon finite and > 0, the horizon at least one
            frame, the run longer than the windows plus the horizon; --dropout in [0, 1),
            --latency in [0, --duration] s; --jerk-grid numbers > 0; --arima-order auto or p,d,0;
            statsmodels installed unless --no-arima; --out a writable folder; --lstm-weights a
            weights file of this LSTM configuration not trained on --seed (or writable with
            --retrain-lstm).
    """
    models = [m for m in args.models.split(",") if m]
    if not models or any(m not in allowed_models for m in models):
        raise ValueError(f"--models must be a comma-separated subset of {list(allowed_models)}, got {args.models!r}")
    _check_numbers(args)
    out = _args.out_dir("--out", args.out)
    _args.out_file("--out", out / "summary.md")
    if args.plot_only:
        return models
    _args.out_file("--out", out / "results.json")
    for m in models + ["white_jerk"]:
        _args.out_file("--out", out / f"fig7_{m}.png")
    if not args.no_arima and importlib.util.find_spec("statsmodels") is None:
        raise ValueError("--no-arima is needed: the ARIMA baseline needs statsmodels, which is not installed")
    _check_weights(args)
    return models


def figure(path, ts, truth, zs, preds, arima_pred, frames_sub, steps, name, horizon):
    """Truth, camera frames and each method's predictions of one trajectory, 1 frame and the
    horizon ahead, each plotted at the time it predicts (x, y, z in m over t in s)."""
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


def summary(res) -> str:
    """The markdown tables of ``results.json``: RMSE (mm) per motion and method, KF coverage."""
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
