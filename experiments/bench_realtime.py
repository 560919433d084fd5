"""Benchmark the closed loop over batches of scenarios: lax.map vs vmap (writes results/bench/realtime.json).

``jaxplan.realtime.run_batch`` (its jitted runner ``realtime.batch_fn(mode)``, compiled apart) on
B copies of the paper's task (one scenario, B different keys: camera noise and optimiser draws
differ, so re-plans fall on different frames), for each batch size and both batch modes:

* ``map`` (``vectorize=False``): scenarios one after the other; the re-plan's ``lax.cond`` stays a
  cond, so a frame pays for the optimiser only when it re-plans;
* ``vmap`` (``vectorize=True``): all scenarios in lock-step; under vmap the cond becomes a select
  and every frame of every scenario runs the optimiser;
* ``compact``: in lock-step, and only the triggered scenarios run the optimiser, gathered into a
  bucket of ``--bucket`` slots per frame (default half the batch); overflow waits a
  frame and is counted (``deferred_per_run``).

``--scenarios random`` runs B random scenarios (``scenarios.sample``, seed ``--seed``) instead
of B copies of the paper's task (whose re-plans all fall near the same frames); ``--devices n``
shards the scenarios over the first n of ``jax.devices()``.

Reported per (mode, B): compile time (``lower().compile()``), run time (median of ``--repeats``),
scenario-frames per second, and the mean number of re-plans per run (a run's frames that adopted
an optimised plan or a fallback). The point: on a CPU ``map`` wins (most frames only check the
plan); on a GPU ``vmap`` amortises the optimiser over many scenarios. Sizes are small by default
(compile time dominates on 2 cores); ``--float32`` for GPUs.
"""

from __future__ import annotations

import argparse
import sys
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--batches", default="1,8", help="comma-separated scenario counts (default 1,8)")
    p.add_argument("--modes", default="map,vmap", help="comma-separated: map, vmap, compact (default map,vmap)")
    p.add_argument("--bucket", type=int, default=None,
                   help="compact mode: re-plan slots per frame (default: half the batch)")
    p.add_argument("--scenarios", default="paper", choices=("paper", "random"),
                   help="paper: B copies of the paper's task (default); random: scenarios.sample")
    p.add_argument("--seed", type=int, default=7000, help="seed of the random scenarios (default 7000)")
    p.add_argument("--devices", type=int, default=1, help="shard the scenarios over this many devices (default 1)")
    p.add_argument("--frames", type=int, default=60, help="camera frames per run (default 60 = 2 s)")
    p.add_argument("--particles", type=int, default=16, help="swarm size per re-plan (default 16)")
    p.add_argument("--iterations", type=int, default=10, help="optimiser iterations per re-plan (default 10)")
    p.add_argument("--repeats", type=int, default=2, help="timed runs per point (median; default 2)")
    p.add_argument("--float32", action="store_true", help="float32 (default float64)")
    p.add_argument("--out", default="results/bench/realtime.json", help="result JSON")


def _log(msg: str) -> None:
    print(f"[bench-realtime {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def check_arguments(args: argparse.Namespace) -> tuple[list[int], list[str]]:
    """Check the options before any work; returns ``(batches, modes)``.

    Raises:
        ValueError: naming the option, its value and what is allowed: --batches comma-separated
            integers >= 1, --modes a comma-separated subset of map,vmap,compact, --bucket None or
            >= 1, --devices >= 1 dividing every batch, --frames an integer >= 2,
            --particles, --iterations and --repeats >= 1, --out a file path in a writable folder.
    """
    from experiments import _args  # noqa: PLC0415
    from experiments._args import at_least  # noqa: PLC0415
    from experiments._args import int_list  # noqa: PLC0415

    batches = int_list("--batches", args.batches)
    modes = [m.strip() for m in str(args.modes).split(",") if m.strip()]
    if not modes or any(m not in ("map", "vmap", "compact") for m in modes):
        raise ValueError(f"--modes must be a comma-separated subset of map,vmap,compact, got {args.modes!r}")
    if args.bucket is not None:
        _args.positive_int("--bucket", args.bucket)
    _args.positive_int("--devices", args.devices)
    if any(b % args.devices for b in batches):
        raise ValueError(f"--devices {args.devices} must divide every batch size, got --batches {args.batches}")
    at_least("--frames", args.frames, 2)
    for option in ("--particles", "--iterations", "--repeats"):
        _args.positive_int(option, getattr(args, option[2:]))
    _args.out_file("--out", args.out)
    return batches, modes


def _batch(args, B: int, robot):
    """B scenarios: copies of the paper's task or ``scenarios.sample`` (seed ``--seed``)."""
    import jax
    import jax.numpy as jnp

    from jaxplan import scenarios

    if args.scenarios == "random":
        return scenarios.sample(jax.random.PRNGKey(args.seed), B, robot=robot, max_obstacles=3)
    one = scenarios.paper_task(seed=0, robot=robot)
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (B,) + jnp.shape(x)), one)


def _row(args, mode: str, B: int, robot, config) -> dict:
    """Compile apart, then the median of ``--repeats`` warm runs of one (mode, batch size)."""
    import jax
    import numpy as np

    from jaxplan import realtime, scenarios

    batch = _batch(args, B, robot)
    loop = realtime.make_loop(robot, scenarios.index(batch, 0), config)
    keys = jax.random.split(jax.random.PRNGKey(0), B)
    fn = realtime.batch_fn(mode, bucket=args.bucket if mode == "compact" else None,
                           num_devices=args.devices if args.devices > 1 else None)
    t0 = time.perf_counter()
    compiled = fn.lower(loop, keys, batch).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(args.repeats + 1):  # the first run warms up
        t = time.perf_counter()
        trace = compiled(loop, keys, batch)
        jax.block_until_ready(trace.frames.t)
        times.append(time.perf_counter() - t)
    run_s = float(np.median(times[1:]))
    f = trace.frames
    decided = np.asarray(f.replanned) | np.asarray(f.fallback)
    bucket = realtime.bucket_size(B // args.devices, None if args.bucket is None else -(-args.bucket // args.devices))
    return {"mode": mode, "batch": B, "devices": args.devices, "bucket": bucket * args.devices if mode == "compact" else None,
            "compile_s": compile_s, "run_s": run_s, "scenario_frames_per_s": B * args.frames / run_s,
            "ms_per_frame_per_scenario": 1000.0 * run_s / (B * args.frames),
            "decisions_per_run": float(decided.sum(axis=-1).mean()),
            "deferred_per_run": float(np.asarray(f.deferred).sum(axis=-1).mean())}


def run(args: argparse.Namespace) -> int:
    batches, modes = check_arguments(args)
    import jax

    jax.config.update("jax_enable_x64", not args.float32)

    import jaxplan
    from jaxplan import provenance, realtime

    robot = jaxplan.irb120()
    config = realtime.Config(num_frames=args.frames, num_particles=args.particles,
                             archive_size=args.particles, num_iterations=args.iterations)
    rows = []
    for B in batches:
        for mode in modes:
            row = _row(args, mode, B, robot, config)
            rows.append(row)
            _log(f"{mode:>7} B={B:<5} compile {row['compile_s']:6.1f} s  run {row['run_s']:7.3f} s  "
                 f"{row['scenario_frames_per_s']:9.1f} scenario-frames/s  "
                 f"({row['decisions_per_run']:.1f} re-plan/fallback frames, {row['deferred_per_run']:.1f} "
                 "deferred per run)")
    cfg = {k: v for k, v in vars(args).items() if not k.startswith("_") and k != "command"}
    provenance.write_json(args.out, {"rows": rows, "provenance": provenance.metadata(cfg, seed=0)})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["bench-realtime", *sys.argv[1:]]))
