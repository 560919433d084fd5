"""Random scenarios through the closed loop, every run checked in MuJoCo: how often is it safe?

  jaxplan sweep --scenarios N --seed S --out DIR [--frames F] [--particles P] [--iterations I]
                [--chunk C] [--batch-mode map|vmap|compact] [--bucket M] [--devices D]
                [--workers W] [--sim-rate HZ] [--hindsight]
                [--coordinator HOST:PORT --num-processes N --process-id I]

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
  scenarios.csv    one row per scenario: the outcome, the reason when a run failed, the limits it left,
                   the warning a contact had (alarm_s), how fast its obstacle came, its motion models
  clearance_cdf.png, arrival_ratio.png, outcomes.png   the same as pictures
  provenance.json  config, seed, versions, device, git commit

--hindsight asks of every contact run whether it was avoidable: from the state at the alarm's
first frame, the best clearance a fixed family of limit-respecting motions (stops to moved rest
points, the brake) keeps from the obstacles' true paths over 2.5 s (jaxplan.hindsight; a lower
bound on what hindsight allows), in three more columns and a summary line.

--batch-mode compact runs a chunk in lock-step and gives the optimiser only to the scenarios
that need it, at most --bucket per frame (the rest wait a frame: deferred_frames per scenario);
--devices D shards each chunk over D local devices (jax.shard_map). Several processes or hosts
(jax.distributed): start the same command in each with --coordinator (process 0's HOST:PORT),
--num-processes N and its --process-id; each runs every N-th chunk into the shared DIR, process 0
waits for all and writes the summary (byte-identical to a one-process run).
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

from experiments import _args, _chunks, _sweep_hindsight, _sweep_report
from experiments._log import Progress, log
from experiments._loop_study import enable_compile_cache
from jaxplan import provenance, realtime, scenarios, sim
from jaxplan.robot import irb120

FRAME_RATE = 30.0
limit_excess, warning = _sweep_report.limit_excess, _sweep_report.warning  # scenarios.csv columns (public for tests)
#: the sweep's own computing code outside jaxplan/ (its digest must match for a chunk to be reused)
SOURCES = tuple(str(Path(__file__).with_name(n)) for n in ("sweep.py", "_sweep_report.py", "_sweep_hindsight.py"))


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
                        "triggered), vmap (lock-step, every frame runs the optimiser) or compact (lock-step, "
                        "only the triggered scenarios re-plan, --bucket of them per frame; for a GPU)")
    p.add_argument("--bucket", type=int, default=None,
                   help="compact mode: re-plan slots per frame and chunk (default: half the chunk)")
    p.add_argument("--devices", type=int, default=1,
                   help="shard each chunk's scenarios over this many of jax.devices() (default 1; "
                        "--chunk must be a multiple)")
    p.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="several processes (hosts): process 0's address for jax.distributed; each process "
                        "runs the chunks j with j %% num-processes == process-id, process 0 merges")
    p.add_argument("--num-processes", type=int, default=1, help="processes of a multi-host sweep (default 1)")
    p.add_argument("--process-id", type=int, default=0, help="this process's index in [0, --num-processes)")
    p.add_argument("--workers", type=int, default=0, help="MuJoCo check processes (0 = one per CPU core)")
    p.add_argument("--sim-rate", type=float, default=200.0, help="MuJoCo check rate (Hz)")
    p.add_argument("--float32", action="store_true", help="run the loop in float32 (default float64)")
    p.add_argument("--hindsight", action="store_true", help="per contact run: could a limit-respecting motion from "
                   "the alarm's first frame have kept clear of the true obstacle paths? (jaxplan.hindsight)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a loop setting (repeatable; numbers, hold_braking, fallback_retry, fallback_brake, fallback_escape true/false, choice_weights S1,S2,S3, evasion_steps 0,S1,..., via_rule parabola/min_jerk): one of " + ", ".join(SETTABLE)
                        + " (see jaxplan.realtime.Config; replan.* are planner.ReplanParams)")


#: the loop settings ``--set`` may change (realtime.Config's traced fields, improve_ratio, evasion_steps, via_rule, fallback_brake)
SETTABLE = ("trigger_margin", "jerk_std", "velocity_decay", "accel_decay", "sigma_cap", "fallback_hysteresis",
            "fallback_velocity_decay", "fallback_closing_speed", "hold_braking", "fallback_retry", "choice_weights", "evasion_steps",
            "kf_gate", "improve_ratio", "replan.margin", "replan.k_sigma", "replan.limit_scale", "replan.self_margin",
            "replan.ssm_time", "replan.jerk_jump", "replan.escape_tol", "via_rule", "fallback_brake", "fallback_escape")


_BOOLEAN = ("hold_braking", "fallback_retry", "fallback_brake", "fallback_escape")  # the settings of SETTABLE that are bools (--set hold_braking=false)
_NAMES = ("via_rule",)  # the settings of SETTABLE that are names, checked by Config (--set via_rule=min_jerk)

#: the settings of SETTABLE that are comma-separated numbers, and what they must be
_TUPLES = {"choice_weights": "three numbers S1,S2,S3",
           "evasion_steps": "comma-separated rad steps starting with 0 (e.g. 0,0.1,0.2,0.35)"}


def settings(args) -> dict[str, float | bool | str | tuple]:
    """``--set NAME=VALUE`` options as ``{name: value}`` (ValueError naming the bad one)."""
    out = {}
    for item in args.set:
        name, eq, value = str(item).partition("=")
        if not eq or name not in SETTABLE:
            raise ValueError(f"--set must be NAME=VALUE with NAME one of {', '.join(SETTABLE)}, got {item!r}")
        if name in _BOOLEAN:
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"--set {name} must be true or false (or 1 / 0), got {value!r}")
            out[name] = value.lower() in ("true", "1")
        elif name in _NAMES:
            out[name] = value
        else:
            what = _TUPLES.get(name, "a number")
            try:
                out[name] = tuple(float(v) for v in value.split(",")) if name in _TUPLES else float(value)
            except ValueError:
                raise ValueError(f"--set {name} must be {what}, got {value!r}") from None
    return out


def check_arguments(args) -> None:
    """Every option checked before any work (ValueError naming the option)."""
    for name in ("scenarios", "frames", "particles", "archive", "iterations", "chunk"):
        _args.positive_int(f"--{name}", getattr(args, name))
    _args.nonneg_int("--seed", args.seed)
    _args.nonneg_int("--latency-frames", args.latency_frames)
    _args.nonneg_int("--workers", args.workers)
    _args.positive_int("--devices", args.devices)
    if args.bucket is not None:
        _args.positive_int("--bucket", args.bucket)
        if args.batch_mode != "compact":
            raise ValueError(f"--bucket is for --batch-mode compact only, got --batch-mode {args.batch_mode}")
    if args.chunk % args.devices:
        raise ValueError(f"--chunk must be a multiple of --devices {args.devices}, got {args.chunk}")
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


def scenario_batch(seed: int, indices, robot, with_models: bool = False):
    """Scenarios ``indices`` of ``seed`` (stacked): scenario i is
    ``sample(fold_in(PRNGKey(seed), i), 1)``, whatever the chunk it runs in. ``with_models``:
    also each one's obstacle motion models, ``"line+sinusoidal"`` (``scenarios.sample_with_models``)."""
    base = jax.random.PRNGKey(seed)
    drawn = [scenarios.sample_with_models(jax.random.fold_in(base, int(i)), 1, robot=robot) for i in indices]
    batch = jax.tree_util.tree_map(lambda *x: np.concatenate([np.asarray(a) for a in x]), *[d[0] for d in drawn])
    models = ["+".join(scenarios.MOTION_NAMES[j] for j in m[0] if j >= 0) for _, m in drawn]
    return (batch, models) if with_models else batch


def loop_keys(seed: int, indices) -> jax.Array:
    base = jax.random.PRNGKey(seed + 1)
    return jax.numpy.stack([jax.random.fold_in(base, int(i)) for i in indices])


def _worker_init() -> None:
    jax.config.update("jax_platforms", "cpu")  # a worker opening the GPU finds its memory taken by the loop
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


def _traces(loop, keys, batch, mode: tuple):
    """The chunk's traces through ``realtime.batch_fn(*mode)`` (mode, bucket, devices), compiled once per shape in this
    process (every chunk of a sweep has the same shapes; the compile is timed apart)."""
    compile_s = 0.0
    sig = _signature(mode, loop, keys, batch)
    if sig not in _EXECUTABLES:
        t0 = time.perf_counter()
        _EXECUTABLES[sig] = realtime.batch_fn(mode[0], bucket=mode[1], num_devices=mode[2]).lower(
            loop, keys, batch).compile()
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
    batch, models = scenario_batch(args.seed, indices, robot, with_models=True)
    batch = jax.tree_util.tree_map(lambda x: jax.numpy.asarray(x), batch)
    loop = realtime.make_loop(robot, scenarios.index(batch, 0), cfg)
    mode = (args.batch_mode, args.bucket, args.devices if args.devices > 1 else None)
    traces, compile_s, run_s = _traces(loop, loop_keys(args.seed, indices), batch, mode)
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
    rows = [_sweep_report.scenario_row(i, tr, sc, rep, robot, cfg) | {"motion_models": m}
            for i, (tr, sc), rep, m in zip(indices, singles, reports, models)]
    if args.hindsight:
        _sweep_hindsight.annotate(rows, singles, reports, cfg, pool)
    return {"indices": list(indices), "rows": rows,
            "timing": {"compile_s": compile_s, "run_s": run_s, "check_s": check_s,
                       "scenario_frames": args.chunk * cfg.num_frames}}


def _command(args) -> str:
    """The command that reproduces the sweep, every option written out."""
    opts = {"scenarios": args.scenarios, "seed": args.seed, "out": args.out, "frames": args.frames,
            "particles": args.particles, "archive": args.archive, "iterations": args.iterations,
            "chunk": args.chunk, "batch-mode": args.batch_mode, "sim-rate": args.sim_rate}
    if args.bucket is not None:
        opts["bucket"] = args.bucket
    if args.devices > 1:
        opts["devices"] = args.devices
    words = [f"--{k} {v}" for k, v in opts.items()] + [f"--set {item}" for item in args.set]
    return "jaxplan sweep " + " ".join(words) + (" --float32" if args.float32 else "") + (" --hindsight" if args.hindsight else "")


def check_distributed(args) -> None:
    """The multi-process options (before JAX starts): --num-processes >= 1, --process-id in
    [0, --num-processes), --coordinator HOST:PORT with more than one process."""
    _args.positive_int("--num-processes", args.num_processes)
    _args.nonneg_int("--process-id", args.process_id)
    if args.process_id >= args.num_processes:
        raise ValueError(f"--process-id must be in [0, {args.num_processes}), got {args.process_id}")
    if args.num_processes > 1:
        host, _, port = str(args.coordinator or "").rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--coordinator must be HOST:PORT with --num-processes > 1, got {args.coordinator!r}")


def _start_distributed(args) -> None:
    """``jax.distributed`` for a multi-process sweep (before JAX starts its backend)."""
    if args.num_processes > 1:
        jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.num_processes,
                                   process_id=args.process_id)


#: ms a process waits at the barrier for the others' chunks (a sweep's chunks may take hours)
BARRIER_TIMEOUT_MS = 7 * 24 * 3600 * 1000


def _barrier(args) -> None:
    """Wait until every process has written its chunks: the barrier of jax.distributed's
    coordination service. (``multihost_utils.sync_global_devices`` is a collective whose CPU
    (gloo) set-up times out after 30 s, and processes finish their chunks minutes apart.)"""
    if args.num_processes > 1:
        from jax._src import distributed  # noqa: PLC0415  (its client has no public alias)

        distributed.global_state.client.wait_at_barrier("jaxplan_sweep_chunks_written", BARRIER_TIMEOUT_MS)


def _run_chunks(args, cfg, robot, config: dict, parts: list, out: Path) -> list:
    """This process's chunks (every ``--num-processes``-th from ``--process-id``), computed or
    reused, then (after the barrier) all of them read back on process 0."""
    mine = [part for j, part in enumerate(parts) if j % args.num_processes == args.process_id]
    progress = Progress("sweep", sum(len(p) for p in mine), unit="scenarios")
    chunks, done = {}, 0
    with _pool(args.workers) as pool:
        for part in mine:
            # one file per scenario range: a rerun with another --chunk recomputes, never mixes
            chunks[part[0]] = _chunks.load_or_compute(
                _chunk_path(out, part), config | {"indices": part}, args.seed,
                lambda: compute_chunk(args, cfg, robot, part, pool), tag="sweep",
                on_reuse=lambda: progress.skip(len(part)), validate=_sweep_report.valid_chunk, sources=SOURCES)
            done += len(part)
            progress(done)
    _barrier(args)
    if args.process_id != 0:
        return []
    for part in parts:
        if part[0] not in chunks:
            chunks[part[0]] = _chunks.load(_chunk_path(out, part), config | {"indices": part}, args.seed, tag="sweep",
                                           then="stopping", validate=_sweep_report.valid_chunk, sources=SOURCES)
            if chunks[part[0]] is None:
                raise RuntimeError(f"{_chunk_path(out, part)}: another process's chunk is missing or stale")
    return [_decoded(chunks[part[0]]) for part in parts]


def _decoded(chunk: dict) -> dict:
    """A chunk's rows with JSON's stand-ins for non-finite numbers (null, "inf", "-inf") turned
    back into floats: a chunk read back and one just computed give the same summary and CSV."""
    back = {"inf": np.inf, "-inf": -np.inf}

    def value(v):
        return np.nan if v is None else back.get(v, v) if isinstance(v, str) else v

    return chunk | {"rows": [{k: value(v) for k, v in r.items()} for r in chunk["rows"]]}


def _chunk_path(out: Path, part: list) -> Path:
    return out / "chunks" / f"chunk_{part[0]:05d}_{part[-1]:05d}.json"


def run(args) -> int:
    check_distributed(args)
    _start_distributed(args)
    check_arguments(args)
    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    enable_compile_cache()
    robot = irb120(jax.numpy.float32 if args.float32 else jax.numpy.float64)
    cfg = loop_config(args)
    out = Path(args.out)
    config = {"loop": provenance.to_jsonable(cfg), "batch_mode": args.batch_mode, "sim_rate": args.sim_rate,
              "float32": bool(args.float32), "scenario_rule": "sample(fold_in(PRNGKey(seed), i), 1)"}
    if args.batch_mode == "compact":
        config["bucket"] = args.bucket
    if args.devices > 1:
        config["devices"] = args.devices
    if args.hindsight:  # only then: the chunks of a sweep without it stay valid
        config["hindsight"] = True
    parts = [list(range(i, min(i + args.chunk, args.scenarios))) for i in range(0, args.scenarios, args.chunk)]
    chunks = _run_chunks(args, cfg, robot, config, parts, out)
    if args.process_id != 0:
        log("sweep", f"process {args.process_id}: its chunks are written; process 0 writes the summary")
        return 0
    rows = [r for c in chunks for r in c["rows"]]
    summary = _sweep_report.summarise(rows, cfg) | ({"hindsight": _sweep_hindsight.summarise(rows)} if args.hindsight else {})
    provenance.write_json(out / "summary.json", summary)
    provenance.write_json(out / "speed.json", _sweep_report.speed(chunks))
    provenance.write_json(out / "provenance.json", provenance.metadata(config, args.seed) |
                          {"command": _command(args)})
    _sweep_report.write_csv(out / "scenarios.csv", rows, _sweep_hindsight.COLUMNS if args.hindsight else ())
    provenance.write_text(out / "summary.md", _sweep_report.markdown(summary, _command(args)))
    _sweep_report.plots(out, rows)
    _sweep_report.print_summary(summary)
    log("sweep", f"wrote {out}/summary.json, summary.md, speed.json, scenarios.csv and 3 PNGs")
    return 0


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["sweep", *sys.argv[1:]]))
