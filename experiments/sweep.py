"""Random scenarios through the closed loop, every run checked in MuJoCo: how often is it safe?

  jaxplan sweep --scenarios N --seed S --out DIR [--frames F] [--particles P] [--iterations I]
                [--chunk C] [--batch-mode map|vmap] [--workers W] [--sim-rate HZ]

Scenario i of seed S is jaxplan.scenarios.sample(fold_in(PRNGKey(S), i), 1): random start and
goal, 1-3 obstacles crossing the nominal path (motion models line, min_jerk_reach, sinusoidal,
random_smooth), random camera noise and dropouts; its loop key is fold_in(PRNGKey(S + 1), i).
Scenarios run through jaxplan.realtime in chunks of --chunk, each chunk one jitted call
(realtime.batch_fn(--batch-mode)); the executed motion of every run is then played in MuJoCo (C,
in --workers processes) with the obstacles on their true paths (jaxplan.sim.validate): contacts,
each classified robot-caused (the robot's own motion closing on the obstacle) or obstacle-caused
(robot at rest or moving away), minimum distance, Table 2 limits.

Each chunk is written atomically to DIR/chunks/chunk_NNNNN.json and reused on a rerun when its
config, seed and jaxplan sources match (kill it and run the same command again: nothing is lost
or computed twice; results do not depend on --chunk). Then DIR gets:

  summary.md       the same as a table, with the reasons of failed runs
  summary.json     rates with 95 % Wilson intervals (contacts by cause, safe stops, goal reached),
                   min-distance and arrival-ratio quantiles, re-plans and fallbacks per scenario,
                   limit violations (deterministic: byte-identical for the same command and code)
  speed.json       scenario-frames/s of the loop (compile apart), MuJoCo check time, the device
  scenarios.csv    one row per scenario, with the outcome and the reason when a run failed
  clearance_cdf.png, arrival_ratio.png, outcomes.png   the same as pictures
  provenance.json  config, seed, versions, device, git commit
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import multiprocessing
import os
import sys
import time
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax
import numpy as np

from experiments import _args, _chunks, _sweep_report
from experiments._log import Progress, log
from experiments._loop_study import enable_compile_cache
from jaxplan import metrics, provenance, realtime, scenarios, sim
from jaxplan.robot import irb120

FRAME_RATE = 30.0
#: the sweep's own computing code outside jaxplan/ (its digest must match for a chunk to be reused)
SOURCES = tuple(str(Path(__file__).with_name(n)) for n in ("sweep.py", "_sweep_report.py"))


def _valid_chunk(payload: dict) -> str | None:
    """Why a chunk's payload is malformed (None if it is fine)."""
    rows = payload.get("rows")
    if not isinstance(rows, list) or not rows or not isinstance(payload.get("timing"), dict):
        return "no rows or no timing"
    missing = [k for k in _sweep_report.COLUMNS if any(k not in r for r in rows)]
    if missing:
        return f"rows without {missing[:3]}"
    if [r["index"] for r in rows] != payload.get("indices"):
        return "rows and indices differ"
    return None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenarios", type=int, default=200, help="number of random scenarios")
    p.add_argument("--seed", type=int, default=0, help="seed of the scenarios (and, + 1, of the loop)")
    p.add_argument("--out", default="results/sweep", help="results folder")
    p.add_argument("--frames", type=int, default=360, help="camera frames per run (30 Hz; 360 = 12 s)")
    p.add_argument("--particles", type=int, default=24, help="optimiser particles per re-plan")
    p.add_argument("--archive", type=int, default=24, help="optimiser archive size")
    p.add_argument("--iterations", type=int, default=16, help="optimiser iterations per re-plan")
    p.add_argument("--chunk", type=int, default=8, help="scenarios per jitted call")
    p.add_argument("--latency-frames", type=int, default=1,
                   help="a re-plan's latency budget in camera frames (Config.replan_latency_frames; default 1)")
    p.add_argument("--batch-mode", default="map", choices=realtime.BATCH_MODES,
                   help="how a chunk runs its scenarios: map (one after another; re-plans only when "
                        "triggered) or vmap (lock-step; best on a GPU)")
    p.add_argument("--workers", type=int, default=0, help="MuJoCo check processes (0 = one per CPU core)")
    p.add_argument("--sim-rate", type=float, default=200.0, help="MuJoCo check rate (Hz)")
    p.add_argument("--float32", action="store_true", help="run the loop in float32 (default float64)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a numeric loop setting (repeatable): one of " + ", ".join(SETTABLE)
                        + " (see jaxplan.realtime.Config; replan.* are planner.ReplanParams)")


#: the numeric loop settings ``--set`` may change (the traced fields of realtime.Config)
SETTABLE = ("trigger_margin", "jerk_std", "velocity_decay", "accel_decay", "sigma_cap", "fallback_hysteresis",
            "fallback_velocity_decay",
            "kf_gate", "replan.margin", "replan.k_sigma",
            "replan.limit_scale", "replan.self_margin", "replan.ssm_time")


def settings(args) -> dict[str, float]:
    """``--set NAME=VALUE`` options as ``{name: value}`` (ValueError naming the bad one)."""
    out = {}
    for item in args.set:
        name, eq, value = str(item).partition("=")
        if not eq or name not in SETTABLE:
            raise ValueError(f"--set must be NAME=VALUE with NAME one of {', '.join(SETTABLE)}, got {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--set {name} must be a number, got {value!r}") from None
    return out


def check_arguments(args) -> None:
    """Every option checked before any work (ValueError naming the option)."""
    for name in ("scenarios", "frames", "particles", "archive", "iterations", "chunk"):
        _args.positive_int(f"--{name}", getattr(args, name))
    _args.nonneg_int("--seed", args.seed)
    _args.nonneg_int("--latency-frames", args.latency_frames)
    _args.nonneg_int("--workers", args.workers)
    _args.positive_float("--sim-rate", args.sim_rate, "Hz")
    if args.frames < 2:
        raise ValueError(f"--frames must be an integer >= 2, got {args.frames}")
    loop_config(args)  # --set values through Config's own checks
    _args.out_dir("--out", args.out)


def loop_config(args) -> realtime.Config:
    """The loop's :class:`jaxplan.realtime.Config`: the sizes and ``--set`` values of the
    command line, the rest ``Config``'s defaults."""
    values = settings(args)
    top = {k: v for k, v in values.items() if not k.startswith("replan.")}
    replan = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("replan.")}
    cfg = realtime.Config(frame_rate=FRAME_RATE, num_frames=args.frames, num_particles=args.particles,
                          archive_size=args.archive, num_iterations=args.iterations,
                          replan_latency_frames=args.latency_frames, **top)
    if replan:
        cfg = dataclasses.replace(cfg, replan=dataclasses.replace(cfg.replan, **replan))
    return cfg


def scenario_batch(seed: int, indices, robot) -> scenarios.Scenario:
    """Scenarios ``indices`` of ``seed`` (stacked): scenario i is
    ``sample(fold_in(PRNGKey(seed), i), 1)``, whatever the chunk it runs in."""
    base = jax.random.PRNGKey(seed)
    one = [scenarios.sample(jax.random.fold_in(base, int(i)), 1, robot=robot) for i in indices]
    return jax.tree_util.tree_map(lambda *x: np.concatenate([np.asarray(a) for a in x]), *one)


def loop_keys(seed: int, indices) -> jax.Array:
    base = jax.random.PRNGKey(seed + 1)
    return jax.numpy.stack([jax.random.fold_in(base, int(i)) for i in indices])


def _worker_init() -> None:
    jax.config.update("jax_enable_x64", True)


def _check_one(job: tuple) -> dict:
    """MuJoCo check of one executed run (in a worker process)."""
    traj, scenario, rate = job
    return sim.validate(traj, scenario, rate_hz=rate).to_dict()


def _pool(workers: int) -> cf.ProcessPoolExecutor:
    n = workers or os.cpu_count() or 1
    return cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                  initializer=_worker_init)


_EXECUTABLES: dict = {}  # (mode, argument structure and shapes) -> compiled batch runner


def _signature(mode: str, *args) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(args)
    return (mode, str(treedef), tuple((np.shape(x), str(np.asarray(x).dtype) if not hasattr(x, "dtype")
                                       else str(x.dtype)) for x in leaves))


def _traces(loop, keys, batch, mode: str):
    """The chunk's traces through ``realtime.batch_fn(mode)``, compiled once per shape in this
    process (every chunk of a sweep has the same shapes; the compile is timed apart)."""
    compile_s = 0.0
    sig = _signature(mode, loop, keys, batch)
    if sig not in _EXECUTABLES:
        t0 = time.perf_counter()
        _EXECUTABLES[sig] = realtime.batch_fn(mode).lower(loop, keys, batch).compile()
        compile_s = time.perf_counter() - t0
    fn = _EXECUTABLES[sig]
    t0 = time.perf_counter()
    traces = fn(loop, keys, batch)
    jax.block_until_ready(traces.frames.t)
    return traces, compile_s, time.perf_counter() - t0


def compute_chunk(args, cfg: realtime.Config, robot, indices: list[int], pool) -> dict:
    """Run scenarios ``indices`` through the loop (one jitted call) and check each in MuJoCo.

    A short last chunk is padded to ``--chunk`` scenarios (its last one repeated, the copies
    dropped) so that every chunk has one shape: one compile for the whole sweep.
    """
    size = len(indices)
    indices = list(indices) + [indices[-1]] * (args.chunk - size)
    batch = scenario_batch(args.seed, indices, robot)
    batch = jax.tree_util.tree_map(lambda x: jax.numpy.asarray(x), batch)
    loop = realtime.make_loop(robot, scenarios.index(batch, 0), cfg)
    traces, compile_s, run_s = _traces(loop, loop_keys(args.seed, indices), batch, args.batch_mode)
    host = jax.tree_util.tree_map(np.asarray, traces)
    indices = indices[:size]
    jobs, singles = [], []
    for j in range(size):
        tr = jax.tree_util.tree_map(lambda x: x[j], traces)
        sc = jax.tree_util.tree_map(np.asarray, scenarios.index(batch, j))
        jobs.append((sim.Trajectory(*tr.executed(args.sim_rate)), sc, args.sim_rate))
        singles.append((jax.tree_util.tree_map(lambda x: x[j], host), sc))
    t0 = time.perf_counter()
    reports = list(pool.map(_check_one, jobs))
    check_s = time.perf_counter() - t0
    rows = [_sweep_report.scenario_row(i, tr, sc, rep, robot, cfg)
            for i, (tr, sc), rep in zip(indices, singles, reports)]
    return {"indices": list(indices), "rows": rows,
            "timing": {"compile_s": compile_s, "run_s": run_s, "check_s": check_s,
                       "scenario_frames": args.chunk * cfg.num_frames}}


def _command(args) -> str:
    """The command that reproduces the sweep, every option written out."""
    opts = {"scenarios": args.scenarios, "seed": args.seed, "out": args.out, "frames": args.frames,
            "particles": args.particles, "archive": args.archive, "iterations": args.iterations,
            "chunk": args.chunk, "batch-mode": args.batch_mode, "sim-rate": args.sim_rate}
    words = [f"--{k} {v}" for k, v in opts.items()] + [f"--set {item}" for item in args.set]
    return "jaxplan sweep " + " ".join(words) + (" --float32" if args.float32 else "")


def run(args) -> int:
    check_arguments(args)
    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    enable_compile_cache()
    robot = irb120(jax.numpy.float32 if args.float32 else jax.numpy.float64)
    cfg = loop_config(args)
    out = Path(args.out)
    config = {"loop": provenance.to_jsonable(cfg), "batch_mode": args.batch_mode, "sim_rate": args.sim_rate,
              "float32": bool(args.float32), "scenario_rule": "sample(fold_in(PRNGKey(seed), i), 1)"}
    parts = [list(range(i, min(i + args.chunk, args.scenarios))) for i in range(0, args.scenarios, args.chunk)]
    progress = Progress("sweep", args.scenarios, unit="scenarios")
    chunks, done = [], 0
    with _pool(args.workers) as pool:
        for part in parts:
            # one file per scenario range: a rerun with another --chunk recomputes, never mixes
            path = out / "chunks" / f"chunk_{part[0]:05d}_{part[-1]:05d}.json"
            chunk = _chunks.load_or_compute(path, config | {"indices": part}, args.seed,
                                            lambda: compute_chunk(args, cfg, robot, part, pool), tag="sweep",
                                            on_reuse=lambda: progress.skip(len(part)),
                                            validate=_valid_chunk, sources=SOURCES)
            chunks.append(chunk)
            done += len(part)
            progress(done)
    rows = [r for c in chunks for r in c["rows"]]
    summary = _sweep_report.summarise(rows, cfg)
    provenance.write_json(out / "summary.json", summary)
    provenance.write_json(out / "speed.json", _sweep_report.speed(chunks))
    provenance.write_json(out / "provenance.json", provenance.metadata(config, args.seed) |
                          {"command": _command(args)})
    _sweep_report.write_csv(out / "scenarios.csv", rows)
    provenance.write_text(out / "summary.md", _sweep_report.markdown(summary, _command(args)))
    _sweep_report.plots(out, rows)
    _sweep_report.print_summary(summary)
    log("sweep", f"wrote {out}/summary.json, summary.md, speed.json, scenarios.csv and 3 PNGs")
    return 0


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["sweep", *sys.argv[1:]]))
