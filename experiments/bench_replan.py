"""Benchmark re-planning: the evaluate kernel, one re-plan, many re-plans (writes results/bench/replan.json).

Four parts, each timed as median and p95 over --runs warm runs, compile time apart, on whatever
device JAX runs on (the same command runs on a CPU and on a GPU; the JSON names the device):

1. **kernel**: ``jit(vmap(planner.evaluate))`` on the paper's example problem (K = 3 segments,
   8 clearance samples and 8 energy nodes per segment, MJX inverse dynamics, 1 moving obstacle)
   at --kernel-particles particles x 1 problem: evaluations/s. Beside it, in the same run, the
   plain numpy + C-MuJoCo implementation of the same evaluation
   (``experiments/_numpy_baseline.py``: numpy over particles, one ``mj_inverse`` per state;
   it is handed the plans already decoded, which favours it) and the ratio.
2. **one re-plan**: ``planner.solve_jit`` (R2SMMOPSO, archive = particles) for each pair of
   --particles x --iterations (paired lists): ms per re-plan, evaluations per re-plan.
3. **many re-plans**: ``vmap(planner.solve)`` over problems (start offsets) and keys at the last
   pair, for each batch size of --problems: problems/s.
4. **roofline**: FLOPs and bytes of one kernel evaluation from the compiled HLO's cost analysis
   (XLA's count, not ours), the achieved FLOP/s and bytes/s, and the fraction of the device's
   peak where that is known (``_PEAKS``, or --peak-gflops / --peak-gbs).

Float64 unless --float32 (the issue's numbers are float32). Compile times are of a fresh
process unless a persistent compilation cache already holds the programs
(``JAXPLAN_COMPILE_CACHE=off`` for cold numbers).
"""

from __future__ import annotations

import argparse
import sys
import time

# (device_kind prefix) -> (peak float32 non-tensor-core TFLOP/s, memory bandwidth TB/s), from the
# vendors' data sheets (SXM parts); looked up by the JSON's device_kind.
_PEAKS = {"NVIDIA H100": (67.0, 3.35), "NVIDIA H200": (67.0, 4.8)}
_PARTS = ("kernel", "replan", "batch")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--particles", default="32,64", help="comma-separated swarm sizes of the re-plan rows (default 32,64)")
    p.add_argument("--iterations", default="20,40",
                   help="comma-separated iterations, paired with --particles (default 20,40)")
    p.add_argument("--problems", default="1,16,64",
                   help="comma-separated batch sizes of the many-re-plans rows, at the last pair (default 1,16,64)")
    p.add_argument("--kernel-particles", type=int, default=64, help="particles of the kernel row (default 64)")
    p.add_argument("--runs", type=int, default=20, help="warm runs per row (median, p95; default 20)")
    p.add_argument("--float32", action="store_true", help="float32 (default float64)")
    p.add_argument("--no-baseline", action="store_true", help="skip the numpy + C-MuJoCo baseline")
    p.add_argument("--peak-gflops", type=float, default=None,
                   help="the device's peak GFLOP/s for the roofline (default: known GPUs only)")
    p.add_argument("--peak-gbs", type=float, default=None, help="the device's peak memory GB/s (default: known GPUs only)")
    p.add_argument("--parts", default="kernel,replan,batch",
                   help="comma-separated subset of kernel,replan,batch to run (default all; the roofline comes with kernel)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results/bench/replan.json", help="result JSON")


def _log(msg: str) -> None:
    print(f"[bench-replan {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def check_arguments(args: argparse.Namespace) -> tuple[list[int], list[int], list[int]]:
    """Check the options before any work; returns ``(particles, iterations, problems)``.

    Raises:
        ValueError: naming the option, its value and what is allowed: --particles, --iterations
            and --problems comma-separated integers >= 1, --particles and --iterations of the
            same length; --kernel-particles >= 1, --runs >= 2 (for a p95); --seed >= 0; --parts a
            subset of kernel,replan,batch;
            --peak-gflops, --peak-gbs > 0 where given; --out a file path in a writable folder.
    """
    from experiments import _args  # noqa: PLC0415

    particles = _args.int_list("--particles", args.particles)
    iterations = _args.int_list("--iterations", args.iterations)
    problems = _args.int_list("--problems", args.problems)
    if len(particles) != len(iterations):
        raise ValueError(f"--particles and --iterations must have the same length (pairs), got "
                         f"{len(particles)} and {len(iterations)}")
    _args.positive_int("--kernel-particles", args.kernel_particles)
    _args.at_least("--runs", args.runs, 2)
    _args.nonneg_int("--seed", args.seed)
    for option in ("--peak-gflops", "--peak-gbs"):
        value = getattr(args, option[2:].replace("-", "_"))
        if value is not None:
            _args.positive_float(option, value)
    parts = [x.strip() for x in str(args.parts).split(",") if x.strip()]
    if not parts or any(x not in _PARTS for x in parts):
        raise ValueError(f"--parts must be a comma-separated subset of {','.join(_PARTS)}, got {args.parts!r}")
    _args.out_file("--out", args.out)
    return particles, iterations, problems


def _warm(compiled, args_, runs: int) -> dict[str, float]:
    """Median and p95 (s) of ``runs`` warm calls (one more call warms up first)."""
    import jax  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    jax.block_until_ready(compiled(*args_))
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args_))
        times.append(time.perf_counter() - t)
    return {"median_s": float(np.median(times)), "p95_s": float(np.percentile(times, 95)), "runs": runs}


def _compile(fn, *args_):
    import jax  # noqa: PLC0415

    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args_).compile()
    return compiled, time.perf_counter() - t0


def _cost(compiled) -> dict[str, float]:
    """XLA's own count of FLOPs and bytes accessed of a compiled program."""
    cost = compiled.cost_analysis()
    if isinstance(cost, (list, tuple)):
        cost = cost[0] if cost else {}
    return {"flops": float(cost.get("flops", float("nan"))),
            "bytes": float(cost.get("bytes accessed", float("nan")))}


def _peaks(args, device: dict) -> tuple[float | None, float | None]:
    """(peak FLOP/s, peak bytes/s): the options, else the table for a known device kind."""
    flops = None if args.peak_gflops is None else 1e9 * args.peak_gflops
    bw = None if args.peak_gbs is None else 1e9 * args.peak_gbs
    kind = str(device.get("device_kind", ""))
    for prefix, (tf, tb) in _PEAKS.items():
        if kind.startswith(prefix):
            flops = 1e12 * tf if flops is None else flops
            bw = 1e12 * tb if bw is None else bw
    return flops, bw


def _problems(robot, base, rng, n):
    """``n`` copies of the example problem, each start offset by U(-0.05, 0.05) rad, stacked."""
    import numpy as np  # noqa: PLC0415

    from jaxplan import planner  # noqa: PLC0415

    hi = np.asarray(base.upper)
    return planner.stack_problems(
        [planner.make_problem(robot, np.asarray(base.q0) + o, base.qg, forecast=base.forecast, t_max=float(hi[-1]))
         for o in rng.uniform(-0.05, 0.05, (n, 6))])


def _kernel(args, base, rng) -> tuple[dict, dict]:
    """The kernel row and the roofline row."""
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from jaxplan import planner, provenance  # noqa: PLC0415

    P = args.kernel_particles
    lo, hi = np.asarray(base.lower), np.asarray(base.upper)
    X = jnp.asarray(lo + rng.uniform(size=(P, lo.size)) * (hi - lo), base.robot.dtype)
    batched = jax.vmap(planner.evaluate, in_axes=(None, 0))
    compiled, compile_s = _compile(batched, base, X)
    row = {"particles": P, "problems": 1, "compile_s": compile_s, **_warm(compiled, (base, X), args.runs)}
    row["evals_per_s"] = P / row["median_s"]
    row["evals_per_s_p95"] = P / row["p95_s"]
    _log(f"kernel {P} x 1: {row['evals_per_s']:.0f} evaluations/s (median; p95 time {1e3 * row['p95_s']:.2f} ms), "
         f"compile {compile_s:.1f} s")
    if not args.no_baseline:
        from experiments import _numpy_baseline  # noqa: PLC0415

        plans = jax.jit(jax.vmap(planner.decode, in_axes=(None, 0)))(base, X)
        host = _numpy_baseline.host_problem(base)
        coeffs, durations = np.asarray(plans.coeffs, np.float64), np.asarray(plans.durations, np.float64)
        times = []
        for _ in range(max(3, min(args.runs, 5))):
            t = time.perf_counter()
            _numpy_baseline.evaluate_plans(host, coeffs, durations)
            times.append(time.perf_counter() - t)
        row["baseline_evals_per_s"] = P / float(np.median(times))
        row["speedup_vs_baseline"] = row["evals_per_s"] / row["baseline_evals_per_s"]
        _log(f"  numpy + C-MuJoCo baseline: {row['baseline_evals_per_s']:.0f} evaluations/s "
             f"-> JAX kernel {row['speedup_vs_baseline']:.1f}x")
    cost = _cost(compiled)
    flops_e, bytes_e = cost["flops"] / P, cost["bytes"] / P
    peak_f, peak_b = _peaks(args, provenance.device_info())
    achieved_f, achieved_b = flops_e * row["evals_per_s"], bytes_e * row["evals_per_s"]
    roof = {"counted_by": "XLA cost analysis of the compiled kernel (jit(vmap(evaluate)))",
            "flops_per_eval": flops_e, "bytes_per_eval": bytes_e,
            "arithmetic_intensity_flop_per_byte": flops_e / bytes_e if bytes_e else None,
            "achieved_gflops": achieved_f / 1e9, "achieved_gbs": achieved_b / 1e9,
            "peak_gflops": None if peak_f is None else peak_f / 1e9,
            "peak_gbs": None if peak_b is None else peak_b / 1e9,
            "fraction_of_peak_flops": None if peak_f is None else achieved_f / peak_f,
            "fraction_of_peak_bandwidth": None if peak_b is None else achieved_b / peak_b}
    _log(f"  roofline: {flops_e:.3g} FLOP and {bytes_e:.3g} bytes per evaluation -> "
         f"{roof['achieved_gflops']:.2f} GFLOP/s, {roof['achieved_gbs']:.2f} GB/s")
    return row, roof


def _replan_rows(args, base, pairs) -> list[dict]:
    import jax  # noqa: PLC0415

    from jaxplan import planner  # noqa: PLC0415

    rows = []
    for P, I in pairs:
        def one(key, problem, P=P, I=I):
            sol = planner.solve(key, problem, num_particles=P, archive_size=P, num_iterations=I)
            return sol.x, sol.F, sol.feasible
        key = jax.random.PRNGKey(args.seed)
        compiled, compile_s = _compile(one, key, base)
        row = {"particles": P, "iterations": I, "compile_s": compile_s, **_warm(compiled, (key, base), args.runs)}
        # evaluations per re-plan: the swarm at init plus, per iteration, the swarm and the archive children
        row["evaluations"] = P + I * 2 * P
        row["median_ms"], row["p95_ms"] = 1e3 * row["median_s"], 1e3 * row["p95_s"]
        rows.append(row)
        _log(f"one re-plan {P} x {I}: median {row['median_ms']:.1f} ms, p95 {row['p95_ms']:.1f} ms, "
             f"compile {compile_s:.1f} s")
    return rows


def _batch_rows(args, robot, base, rng, pair, counts) -> list[dict]:
    import jax  # noqa: PLC0415

    from jaxplan import planner  # noqa: PLC0415

    P, I = pair
    rows = []
    for n in counts:
        problems = _problems(robot, base, rng, n)
        keys = jax.random.split(jax.random.PRNGKey(args.seed), n)

        def many(keys, problems):
            sol = jax.vmap(lambda k, p: planner.solve(k, p, num_particles=P, archive_size=P, num_iterations=I),
                           in_axes=(0, planner.problem_axes(problems)))(keys, problems)
            return sol.x, sol.F, sol.feasible
        try:
            compiled, compile_s = _compile(many, keys, problems)
            row = {"particles": P, "iterations": I, "problems": n, "compile_s": compile_s,
                   **_warm(compiled, (keys, problems), args.runs)}
        except Exception as err:  # noqa: BLE001 (e.g. out of device memory: record it, go on)
            if "RESOURCE_EXHAUSTED" not in str(err) and "out of memory" not in str(err).lower():
                raise
            rows.append({"particles": P, "iterations": I, "problems": n, "error": str(err).splitlines()[0][:300]})
            _log(f"many re-plans {P} x {I} x {n} problems: out of memory")
            break
        row["problems_per_s"] = n / row["median_s"]
        rows.append(row)
        _log(f"many re-plans {P} x {I} x {n} problems: {row['problems_per_s']:.1f} problems/s "
             f"(median {row['median_s']:.3f} s), compile {compile_s:.1f} s")
    return rows


def run(args: argparse.Namespace) -> int:
    particles, iterations, counts = check_arguments(args)
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    import numpy as np

    import jaxplan
    from jaxplan import provenance, scenarios

    robot = jaxplan.irb120()
    base = scenarios.example_problem(robot)
    rng = np.random.default_rng(args.seed)
    pairs = list(zip(particles, iterations))
    parts = [x.strip() for x in str(args.parts).split(",") if x.strip()]
    kernel, roofline = _kernel(args, base, rng) if "kernel" in parts else (None, None)
    replan = _replan_rows(args, base, pairs) if "replan" in parts else None
    batch = _batch_rows(args, robot, base, rng, pairs[-1], counts) if "batch" in parts else None
    cfg = {k: v for k, v in vars(args).items() if not k.startswith("_") and k != "command"}
    provenance.write_json(args.out, {"kernel": kernel, "roofline": roofline, "replan": replan, "batch": batch,
                                     "provenance": provenance.metadata(cfg, seed=args.seed)})
    print(f"wrote {args.out}")
    return 0
