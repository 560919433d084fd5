"""Benchmark: the paper's inertia study at the CEC 2009 budget as one batch, against pymoo's NSGA-II.

  jaxplan bench-uf [--evaluations 300000] [--seeds 20] [--num-particles 100] [--archive-size 100]
                   [--functions 1 .. 10] [--pymoo-runs 2] [--dispatch function|objective-count]
                   [--out results/bench/uf.json]

Ours: R2SMMOPSO with the four (a, b, c) groups of ``abc-study`` (``experiments/abc_study.py``,
``GROUPS``) on UF1-UF10 (n = 30) x ``--seeds``, float32 (the paper's four groups x 20 runs x 10
functions at 300,000 evaluations are 240 M evaluations; issue #14 asks <= 20 s of GPU run time).
``--dispatch function`` (default): one jitted call per function, vmapped over groups x seeds, the
plain ``uf(k)`` problem (``uf_family((k,))`` still switches over all seven or three functions of
its objective count); ``--dispatch objective-count``: one call per objective count vmapped over groups x
functions x seeds through ``jaxplan.moo.uf_family`` (two compiles instead of ten, but under vmap its
``lax.switch`` evaluates every function of the family for every row: on a 2-core CPU the seven
2-objective functions then run at well under half the speed; results before the option existed used
this form). Both give the same archives. Compile time is reported apart from run time, and the
scoring (HV per group and function, on the host) apart from both. pymoo: its NSGA-II (pop ``--num-particles``) with the plain numpy UF1 objective
(``experiments/_numpy_uf.py``), ``--pymoo-runs`` runs one after another at the same budget, on this
machine's CPU: its evaluations/s and the time it would take for our batch's evaluations. Writes
``--out`` (JSON: the config, the device, every number) and prints a summary. The same command runs
on a CPU (small ``--evaluations`` there) and on a GPU (``experiments/gpu/run.sh bench-uf``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("results/bench/uf.json"))
    parser.add_argument("--evaluations", type=int, default=300_000, help="budget per run")
    parser.add_argument("--seeds", type=int, default=20, help="runs per group and function")
    parser.add_argument("--num-particles", type=int, default=100)
    parser.add_argument("--archive-size", type=int, default=100)
    parser.add_argument("--functions", type=int, nargs="+", default=list(range(1, 11)), metavar="K")
    parser.add_argument("--pymoo-runs", type=int, default=2,
                        help="pymoo NSGA-II runs on UF1 for its evaluations/s (0: none)")
    parser.add_argument("--dispatch", choices=DISPATCH, default="function",
                        help="one compiled call per function (default; the function static) or per "
                             "objective count (uf_family's lax.switch: every branch runs under vmap)")


def check_arguments(args) -> int:
    """Check the options before any work; returns R2SMMOPSO's iterations for the budget.

    Raises:
        ValueError: naming the option, its value and what is allowed: --seeds, --evaluations,
            --num-particles, --archive-size integers >= 1 (--evaluations at least the initial
            swarm plus one iteration); --pymoo-runs an integer >= 0; --functions in 1..10;
            --out a file path in a writable folder.
    """
    from experiments import _args, uf_study  # noqa: PLC0415

    for option in ("--seeds", "--evaluations", "--num-particles", "--archive-size"):
        _args.positive_int(option, getattr(args, option[2:].replace("-", "_")))
    if not isinstance(args.pymoo_runs, int) or args.pymoo_runs < 0:
        raise ValueError(f"--pymoo-runs must be an integer >= 0, got {args.pymoo_runs}")
    bad = [k for k in args.functions if k not in range(1, 11)]
    if bad or not args.functions:
        raise ValueError(f"--functions must be UF numbers in 1..10, got {args.functions}")
    _args.out_file("--out", args.out)
    return uf_study.iterations("r2smmopso", args.evaluations, args.num_particles, args.archive_size)


DISPATCH = ("function", "objective-count")


def batches(functions, dispatch: str) -> dict[str, tuple[int, ...]]:
    """The compiled calls of a run: name -> the UF numbers of its ``uf_family``, e.g.
    ``{"uf1": (1,), ...}`` (``dispatch="function"``) or ``{"m2": (1, .., 7), "m3": (8, 9, 10)}``."""
    from experiments import uf_study  # noqa: PLC0415

    if dispatch == "function":
        return {f"uf{k}": (k,) for k in sorted(set(functions))}
    return {f"m{m}": ks for m, ks in uf_study.groups(tuple(functions)).items()}


def _ours(args, iters: int) -> dict:
    """The four groups on every function and seed: one compiled call per :func:`batches` entry
    (``dispatch="function"``: the plain ``uf(k)``, no problem axis)."""
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from experiments import abc_study, uf_study  # noqa: PLC0415
    from experiments._log import log  # noqa: PLC0415
    from jaxplan.moo import r2smmopso, uf, uf_family  # noqa: PLC0415

    groups = np.asarray(list(abc_study.GROUPS.values()), np.float32)  # (G, 3)
    params = r2smmopso.Params(*(jnp.asarray(groups[:, i]) for i in range(3)))
    axes = r2smmopso.Params(a=0, b=0, c=0, **{f: None for f in (
        "c_low", "c_high", "p_pbest", "mutation_rate", "pbi_theta", "eta_c", "p_c", "eta_m", "p_m")})
    keys = jax.vmap(jax.random.key)(jnp.arange(args.seeds, dtype=jnp.uint32))
    out = {"groups": list(abc_study.GROUPS), "per_call": {}, "hv_mean": {}}
    for name, ks in batches(args.functions, args.dispatch).items():
        one = args.dispatch == "function"
        problem = uf(ks[0], dtype=jnp.float32) if one else uf_family(ks, dtype=jnp.float32)
        t0 = time.perf_counter()
        f = uf_study.batch_runner(r2smmopso, args.num_particles, args.archive_size, iters, axes,
                                  over_problems=not one)
        f = f.lower(keys, problem, params).compile()
        t1 = time.perf_counter()
        state, _ = f(keys, problem, params)
        jax.block_until_ready(state)
        t2 = time.perf_counter()
        F, valid = np.asarray(state.archive.f), np.asarray(state.archive.valid)  # (G, K, S, A, m)
        if one:  # (G, S, A, m): the function's axis of 1 added on the host
            F, valid = F[:, None], valid[:, None]
        hv, _ = uf_study.score(F, valid, ks)
        t3 = time.perf_counter()
        evals = int(np.asarray(state.evaluations).sum())
        out["per_call"][name] = {"functions": list(ks), "compile_s": t1 - t0, "run_s": t2 - t1,
                                               "score_s": t3 - t2, "evaluations": evals}
        for i, k in enumerate(ks):
            out["hv_mean"][str(k)] = [float(v) for v in hv[:, i].mean(axis=1)]
        log("bench-uf", f"{name} ({len(ks)} function{'s' * (len(ks) > 1)}): compile {t1 - t0:.1f} s, run {t2 - t1:.2f} s, "
            f"{evals:,} evaluations")
    parts = out["per_call"].values()
    out["run_s"] = sum(p["run_s"] for p in parts)
    out["compile_s"] = sum(p["compile_s"] for p in parts)
    out["evaluations"] = sum(p["evaluations"] for p in parts)
    out["evaluations_per_s"] = out["evaluations"] / out["run_s"]
    return out


def run(args) -> int:
    """Time ours and pymoo (see the module docstring); checks the options first."""
    import jaxplan  # noqa: F401  (XLA flags before jax)
    import jax
    import numpy as np

    from experiments import uf_study
    from jaxplan import provenance

    iters = check_arguments(args)
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
              if not k.startswith("_") and not callable(v)}
    dev = jax.devices()[0]
    out = {"config": {**config, "num_iterations": iters, "dtype": "float32"},
           "device": f"{dev.platform} {dev.device_kind}", "ours": _ours(args, iters)}
    if args.pymoo_runs:
        _, _, ev, wall = uf_study.pymoo_nsga2_numpy_runs(1, range(args.pymoo_runs), args.evaluations,
                                                         args.num_particles)
        rate = sum(ev) / wall
        out["pymoo_nsga2_numpy_cpu"] = {"runs": args.pymoo_runs, "run_s": wall, "evaluations": int(sum(ev)),
                                        "evaluations_per_s": rate,
                                        "seconds_for_our_evaluations": out["ours"]["evaluations"] / rate}
        out["ours"]["evaluations_per_s_over_pymoo"] = out["ours"]["evaluations_per_s"] / rate
    out["meta"] = provenance.metadata(out["config"], seed=0, extra_packages=("pymoo", "moocore"))
    provenance.write_json(args.out, out)
    o = out["ours"]
    print(f"R2SMMOPSO, {len(o['groups'])} groups x {len(args.functions)} functions x {args.seeds} seeds at "
          f"{args.evaluations:,} evaluations ({out['device']}, float32): {o['evaluations']:,} evaluations, "
          f"run {o['run_s']:.2f} s (compile {o['compile_s']:.1f} s apart), {o['evaluations_per_s']:,.0f} evals/s")
    if args.pymoo_runs:
        p = out["pymoo_nsga2_numpy_cpu"]
        print(f"pymoo NSGA-II, numpy UF1, {p['runs']} runs on the CPU: {p['evaluations_per_s']:,.0f} evals/s; "
              f"ours / pymoo = {o['evaluations_per_s_over_pymoo']:.1f}x; pymoo would need "
              f"{p['seconds_for_our_evaluations']:,.0f} s for our evaluations")
    for k, v in o["hv_mean"].items():
        print(f"  UF{k}: mean HV per group " + " ".join(f"{x:.4f}" for x in v))
    return 0


if __name__ == "__main__":
    import sys

    from jaxplan.cli import main

    sys.exit(main(["bench-uf", *sys.argv[1:]]))
