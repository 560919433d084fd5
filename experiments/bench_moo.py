"""Benchmark: one 20-seed UF1 batch of R2SMMOPSO (and our NSGA-II) versus pymoo NSGA-II, same budget.

Ours: one jitted call vmapped over the seeds (compile timed apart, then the best of --repeats
runs). pymoo: the same number of NSGA-II runs one after another, same budget and population,
objective = the same UF1 (jitted JAX in JAX's default float: float32 unless --float64), then
again with a plain numpy UF1 (``experiments/_numpy_uf.py``, float64: the fair peer, no JAX call per
generation). Prints and writes results/bench/moo.json with wall times, evaluations/s and the
ratios pymoo time / our time against both, all from this one run. Timings on
a shared machine are inflated; regenerate on a quiet one.

``--rounds R`` (default 1) repeats the timing R times, ours and pymoo's numpy runs one after the
other in each round, and reports each round's ratio and their median beside the first round's
numbers: on a shared VM whose speed drifts by a third within minutes, a ratio of two timings
taken apart in time is only as good as that drift, and the spread of the rounds shows it.
"""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("results/bench/moo.json"))
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--evaluations", type=int, default=5_000)
    parser.add_argument("--num-particles", type=int, default=50)
    parser.add_argument("--archive-size", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=1,
                        help="timing rounds, each ours then pymoo's numpy runs: per-round ratios and their median (default 1)")
    parser.add_argument("--float64", action="store_true", help="run ours in float64")
    from jaxplan import moo  # noqa: PLC0415

    parser.add_argument("--optimizers", nargs="+", default=["r2smmopso", "nsga2"], choices=list(moo.OPTIMIZERS),
                        help="our optimisers to time (default: the paper's and the NSGA-II that pymoo also has)")


def check_arguments(args) -> dict[str, int]:
    """Check the options before any work.

    Returns:
        The iterations of the budget per optimiser in --optimizers.

    Raises:
        ValueError: naming the option, its value and what is allowed: --seeds, --evaluations,
            --num-particles, --archive-size, --repeats, --rounds integers >= 1; --evaluations at least the
            initial swarm plus one iteration of each optimiser (and two populations, for pymoo);
            --out a file path in a writable folder (not a folder).
    """
    from experiments import _args, uf_study  # noqa: PLC0415

    for option in ("--seeds", "--evaluations", "--num-particles", "--archive-size", "--repeats", "--rounds"):
        _args.positive_int(option, getattr(args, option[2:].replace("-", "_")))
    P, A = args.num_particles, args.archive_size
    iters = {name: uf_study.iterations(name, args.evaluations, P, A) for name in args.optimizers}
    if args.evaluations < 2 * P:
        raise ValueError(f"--evaluations must be an integer >= {2 * P} for pymoo's NSGA-II with "
                         f"--num-particles {P} (two populations), got {args.evaluations}")
    _args.out_file("--out", args.out)
    return iters


def run(args) -> int:
    """Time the optimisers (see the module docstring); checks the options first (:func:`check_arguments`)."""
    import jaxplan  # noqa: F401
    import jax
    import jax.numpy as jnp
    import numpy as np

    from experiments import uf_study
    from experiments.uf_study import pymoo_nsga2_runs
    from jaxplan import moo, provenance

    iters_of = check_arguments(args)
    if args.float64:
        jax.config.update("jax_enable_x64", True)
    dt = jnp.float64 if args.float64 else jnp.float32
    P, A = args.num_particles, args.archive_size
    prob = moo.uf(1, dtype=dt)
    keys = jax.random.split(jax.random.key(0), args.seeds)
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
              if not k.startswith("_") and not callable(v)}
    out = {"config": config, "ours": {}}
    compiled = {}
    for name in args.optimizers:
        mod = moo.optimizer(name)
        iters = iters_of[name]
        f = jax.jit(jax.vmap(functools.partial(mod.run, num_particles=P, archive_size=A,
                                               num_iterations=iters), in_axes=(0, None, None)))
        t0 = time.perf_counter()
        c = f.lower(keys, prob, mod.Params()).compile()
        compile_s = time.perf_counter() - t0
        best, st = _best_time(c, (keys, prob, mod.Params()), args.repeats)
        compiled[name] = c
        evals = int(np.asarray(st.evaluations).sum())
        hv = [uf_study.platemo_hv(np.asarray(st.archive.f[i])[np.asarray(st.archive.valid[i])], 1)
              for i in range(args.seeds)]
        out["ours"][name] = {"compile_s": compile_s, "run_s": best, "evaluations": evals,
                             "evaluations_per_s": evals / best, "num_iterations": iters,
                             "hv_mean": float(np.mean(hv))}
    for key, runner in (("pymoo_nsga2", pymoo_nsga2_runs), ("pymoo_nsga2_numpy", uf_study.pymoo_nsga2_numpy_runs)):
        hv, _, ev, wall = runner(1, range(args.seeds), args.evaluations, P)
        out[key] = {"run_s": wall, "evaluations": int(sum(ev)), "evaluations_per_s": sum(ev) / wall,
                    "hv_mean": float(np.mean(hv))}
    for name, r in out["ours"].items():
        r["speedup_vs_pymoo"] = out["pymoo_nsga2"]["run_s"] / r["run_s"]
        r["speedup_vs_pymoo_numpy"] = out["pymoo_nsga2_numpy"]["run_s"] / r["run_s"]
    if args.rounds > 1:
        out["rounds"] = _rounds(args, compiled, (keys, prob), out)
    out["meta"] = provenance.metadata(out["config"], seed=0, extra_packages=("pymoo", "moocore"))
    provenance.write_json(args.out, out)
    _report(args, out, np.dtype(dt).name)
    return 0


def _report(args, out: dict, dtype: str) -> None:
    """Print the measurement ``out`` of :func:`run`."""
    print(f"UF1, {args.seeds} seeds, {args.evaluations} evaluations each ({dtype}):")
    for name, r in out["ours"].items():
        print(f"  {name:10s} compile {r['compile_s']:6.1f} s  run {r['run_s']:7.2f} s  "
              f"{r['evaluations_per_s']:10,.0f} evals/s  HV {r['hv_mean']:.4f}  "
              f"pymoo time / ours = {r['speedup_vs_pymoo']:.1f} (JAX UF), {r['speedup_vs_pymoo_numpy']:.1f} (numpy UF)")
    for key, what in (("pymoo_nsga2", "JAX UF "), ("pymoo_nsga2_numpy", "numpy UF")):
        p = out[key]
        print(f"  pymoo NSGA-II, {what}    run {p['run_s']:7.2f} s  {p['evaluations_per_s']:10,.0f} "
              f"evals/s  HV {p['hv_mean']:.4f}")
    for name, r in out.get("rounds", {}).items():
        print(f"  {name:10s} {args.rounds} rounds, pymoo (numpy UF) time / ours: "
              + ", ".join(f"{x:.1f}" for x in r["speedup_vs_pymoo_numpy"]) + f"; median {r['median_speedup_vs_pymoo_numpy']:.1f}")


def _best_time(compiled, args, repeats: int):
    """Best wall time of ``repeats`` calls of ``compiled(*args)`` -> ``(seconds, last output's state)``."""
    import jax  # noqa: PLC0415

    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        st, _ = compiled(*args)
        jax.block_until_ready(st)
        best = min(best, time.perf_counter() - t0)
    return best, st


def _rounds(args, compiled, data, out) -> dict:
    """``--rounds``: round 0 is the main measurement above; each further round times ours (best of
    ``--repeats``) and then pymoo's numpy runs again. Per optimiser: both run times and the ratio
    of every round, and the median ratio."""
    import numpy as np  # noqa: PLC0415

    from experiments import uf_study  # noqa: PLC0415
    from jaxplan import moo  # noqa: PLC0415

    res = {name: {"run_s": [r["run_s"]], "pymoo_numpy_run_s": [out["pymoo_nsga2_numpy"]["run_s"]]}
           for name, r in out["ours"].items()}
    for i in range(1, args.rounds):
        for name, c in compiled.items():
            res[name]["run_s"].append(_best_time(c, (*data, moo.optimizer(name).Params()), args.repeats)[0])
        wall = uf_study.pymoo_nsga2_numpy_runs(1, range(args.seeds), args.evaluations, args.num_particles)[3]
        for name in compiled:
            res[name]["pymoo_numpy_run_s"].append(wall)
        print(f"  round {i + 1}/{args.rounds}: pymoo (numpy UF) {wall:.2f} s, "
              + ", ".join(f"{n} {res[n]['run_s'][-1]:.3f} s" for n in compiled), flush=True)
    for r in res.values():
        r["speedup_vs_pymoo_numpy"] = [p / o for p, o in zip(r["pymoo_numpy_run_s"], r["run_s"])]
        r["median_speedup_vs_pymoo_numpy"] = float(np.median(r["speedup_vs_pymoo_numpy"]))
    return res


if __name__ == "__main__":
    import sys

    from jaxplan.cli import main

    sys.exit(main(["bench-moo", *sys.argv[1:]]))
