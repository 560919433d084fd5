"""What the closed-loop studies share (Table 3, Fig. 8, Fig. 9): options, config, one run, its numbers.

Each study runs ``jaxplan.scenarios.paper_task(seed=s)`` through ``jaxplan.realtime.run`` with key
``PRNGKey(s)`` and the options of :func:`add_loop_arguments`, then scores the executed mission
(:func:`mission_metrics`: ``jaxplan.metrics`` on the trace, ``jaxplan.sim.validate`` in MuJoCo).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import jaxplan  # (sets XLA flags before jax)
import jax
import numpy as np

from experiments import _args
from experiments._args import at_least
from jaxplan import metrics, provenance, realtime, scenarios, sim, trajectory


def add_loop_arguments(p: argparse.ArgumentParser, *, seeds: int = 20) -> None:
    """Arguments of the closed loop shared by table3, fig8 and fig9 (explicit, so runs do not drift)."""
    p.add_argument("--seeds", type=int, default=seeds, help="number of seeds (paper task seeds)")
    p.add_argument("--seed0", type=int, default=0, help="first seed")
    p.add_argument("--frames", type=int, default=300, help="camera frames per run (30 Hz; 300 = the paper's 10 s)")
    p.add_argument("--particles", type=int, default=16, help="optimiser particles / population")
    p.add_argument("--archive", type=int, default=16, help="optimiser archive size")
    p.add_argument("--iterations", type=int, default=10, help="optimiser iterations per re-plan")
    p.add_argument("--horizon", type=float, default=3.0, help="forecast horizon (s)")
    p.add_argument("--horizon-points", type=int, default=25, help="forecast grid size")
    p.add_argument("--segments", type=int, default=3, help="quintic segments per plan")
    p.add_argument("--samples", type=int, default=8, help="clearance samples per segment")
    p.add_argument("--sim-rate", type=float, default=1000.0, help="MuJoCo check rate (Hz)")
    p.add_argument("--latency-frames", type=int, default=1,
                   help="a re-plan's latency budget in camera frames (Config.replan_latency_frames; default 1)")
    p.add_argument("--via-rule", default="parabola",
                   help="how plans pass their vias (Config.via_rule): " + " or ".join(trajectory.VIA_RULES)
                        + " (default parabola)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a loop setting, as for jaxplan sweep (repeatable; e.g. --set choice_weights=2,1,1 "
                        "--set fallback_brake=true; see jaxplan sweep --help for the names)")


def check_loop_arguments(args) -> None:
    """Check the options of :func:`add_loop_arguments`, before any work (compile, computation).

    Raises:
        ValueError: naming the option, its value and what is allowed: --seeds, --particles,
            --archive, --iterations, --segments, --samples integers >= 1; --seed0 and
            --latency-frames >= 0;
            --frames and --horizon-points >= 2; --horizon (s) and --sim-rate (Hz) finite and
            > 0, the MuJoCo check at least at the camera's 30 Hz; --via-rule one of
            ``jaxplan.trajectory.VIA_RULES``; --set as for ``jaxplan sweep`` (the via rule given
            once, by --via-rule or by --set); values out of range by ``realtime.Config``'s checks
            (:func:`loop_config`).
    """
    for option in ("--seeds", "--particles", "--archive", "--iterations", "--segments", "--samples"):
        _args.positive_int(option, getattr(args, option[2:].replace("-", "_")))
    _args.nonneg_int("--seed0", args.seed0)
    _args.nonneg_int("--latency-frames", args.latency_frames)
    at_least("--frames", args.frames, 2)
    at_least("--horizon-points", args.horizon_points, 2)
    _args.positive_float("--horizon", args.horizon, "s")
    _args.float_in("--sim-rate", args.sim_rate, 30.0, math.inf, "Hz")
    if args.via_rule not in trajectory.VIA_RULES:
        raise ValueError(f"--via-rule must be one of {', '.join(trajectory.VIA_RULES)}, got {args.via_rule!r}")
    if "via_rule" in _settings(args) and args.via_rule != "parabola":
        raise ValueError(f"give the via rule once: --via-rule {args.via_rule} and --set via_rule=... both given")
    _config(args)  # the --set values through Config's own checks


def _settings(args) -> dict:
    """``--set NAME=VALUE`` as ``{name: value}`` by the rules of ``jaxplan sweep --set`` (ValueError
    naming the bad one; none given: ``{}``)."""
    from experiments import sweep  # noqa: PLC0415  (sweep imports this module)

    return sweep.settings(argparse.Namespace(set=list(getattr(args, "set", None) or [])))


def loop_config(args, *, optimizer: str = "r2smmopso", prediction: str = "kf") -> realtime.Config:
    """The :class:`jaxplan.realtime.Config` of the command line (every size passed explicitly).

    Raises:
        ValueError: an option out of range (:func:`check_loop_arguments`).
    """
    check_loop_arguments(args)
    return _config(args, optimizer, prediction)


def _config(args, optimizer: str = "r2smmopso", prediction: str = "kf") -> realtime.Config:
    """The Config of the options and --set values (no option checks: :func:`loop_config`)."""
    values = {"via_rule": args.via_rule} | _settings(args)
    replan = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("replan.")}
    cfg = realtime.Config(
        optimizer=optimizer, prediction=prediction, frame_rate=30.0, num_frames=args.frames,
        horizon=args.horizon, horizon_points=args.horizon_points, num_particles=args.particles,
        archive_size=args.archive, num_iterations=args.iterations, num_segments=args.segments,
        num_samples=args.samples, t_min=0.15, warm_start=True, replan_latency_frames=args.latency_frames,
        **{k: v for k, v in values.items() if not k.startswith("replan.")})  # the rest: Config's defaults
    return dataclasses.replace(cfg, replan=dataclasses.replace(cfg.replan, **replan)) if replan else cfg


def enable_compile_cache() -> None:
    """Persist XLA compilations across processes (:func:`jaxplan.enable_compile_cache`)."""
    jaxplan.enable_compile_cache()


def start() -> None:
    """What a closed-loop study does first: float64 on (the loop runs in float64), compile cache."""
    jax.config.update("jax_enable_x64", True)
    enable_compile_cache()


def config_dict(cfg: realtime.Config) -> dict:
    """The config as plain JSON values (what chunks record and compare)."""
    return provenance.to_jsonable(cfg)


def run_paper_task(seed: int, cfg: realtime.Config, robot) -> tuple:
    """``paper_task(seed)`` through ``realtime.run`` with ``PRNGKey(seed)`` -> (scenario, trace, wall s)."""
    sc = scenarios.paper_task(seed=seed, robot=robot)
    t0 = time.perf_counter()
    trace = realtime.run(jax.random.PRNGKey(seed), sc, cfg, robot=robot)
    jax.block_until_ready(trace.frames.t)
    return sc, trace, time.perf_counter() - t0


def mission_metrics(trace, scenario, *, sim_rate: float = 1000.0) -> dict:
    """Whole-mission numbers of one (unbatched) trace, MuJoCo check included.

    S1 is the arrival time (s; NaN if the goal was not reached), S2 the MuJoCo energy
    (``mj_inverse``, J) and S3 the RMS jerk of the executed motion up to the arrival (eq. (13),
    rad/s^3); then the MuJoCo contacts and minimum distance (m), the dense limit check, what the
    loop did (:func:`jaxplan.metrics.loop_counts`) and the splice jumps
    (:func:`jaxplan.metrics.splice_jumps`).
    """
    f = trace.frames
    arrival = metrics.arrival_time(f.plan_t0, f.plan_durations, f.at_goal)
    t, q, qd, qdd, qddd = trace.executed(sim_rate)
    t_end = arrival if np.isfinite(arrival) else float(t[-1])
    rep = sim.validate(sim.Trajectory(t, q, qd, qdd, qddd), scenario, rate_hz=sim_rate)
    counts = metrics.loop_counts(f)
    return {
        "arrived": bool(np.isfinite(arrival)),
        "S1_arrival_s": float(arrival),
        "S2_mujoco_energy_J": rep.energy_J,
        "S3_executed_jerk_rms": metrics.executed_jerk_rms(t, qddd, t_end),
        "mujoco_contacts": rep.contacts,
        "mujoco_contact_pairs": rep.contact_pairs,
        "mujoco_min_distance_m": rep.min_distance,
        "min_true_clearance_m": counts.pop("min_true_clearance_m"),
        "min_predicted_clearance_m": counts.pop("min_predicted_clearance_m"),
        "within_limits": rep.within_limits,
        "max_abs_qddd": rep.max_abs_qddd.tolist(),
        **counts,
        "splice_jump": {**metrics.splice_jumps(f), "qddd": metrics.jerk_jumps(f)},
    }


def command_line(name: str, args) -> str:
    """The full command that reproduces a result: every option written out (``--report-only``,
    which only re-reads chunks, is left out: the command shown recomputes what is missing)."""
    parts = [f"jaxplan {name}"]
    for k, v in sorted(vars(args).items()):
        if k in ("command", "_run", "report_only") or v is None or v is False or v == []:
            continue
        flag = "--" + k.replace("_", "-")
        if isinstance(v, list):  # a repeatable option (--set): once per value
            parts.extend(f"{flag} {item}" for item in v)
            continue
        parts.append(flag if v is True else f"{flag} {v}" if v != "" else f"{flag} ''")
    return " ".join(parts)


def fmt(m: float, s: float, digits: int = 2) -> str:
    """``"m ± s"`` with ``digits`` decimals, or ``n/a`` for a NaN mean."""
    if not np.isfinite(m):
        return "n/a"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def fmt_mm(ms: tuple, digits: int = 0) -> str:
    """:func:`fmt` of a ``(mean, std, n)`` in metres, written in mm."""
    return fmt(ms[0] * 1e3, ms[1] * 1e3, digits)
