"""Benchmark planner.evaluate over (particles x problems) and the S2 quadrature error (writes results/bench/evaluate.json).

Throughput: evaluations per second of ``jit(vmap(vmap(evaluate)))`` on the paper's example
problem (one spherical obstacle; problems differ by a random start offset) for (particles x
problems) = 64 x 1, 64 x 64, 64 x 1024 by default; compile time apart from run time (median of
repeats). Split: the same batch timed for the clearance part alone (decode, samples, FK,
envelope distances to obstacles and self-collision), the energy part alone (decode, MJX inverse
dynamics at the Gauss-Legendre nodes, |power| on the fine grid) and the whole evaluation; "rest"
is the whole minus the two parts (limits, S3, bookkeeping).

Quadrature error: S2 of random plans of the example problem (uniform in the box, and moderate
plans near the straight line with limit-derived durations) at several node counts, both methods (``interp``: torques at the nodes interpolated, |power| resolved on a fine grid;
``gauss``: plain Gauss-Legendre of |power|), against a dense reference: C MuJoCo ``mj_inverse``
at 2001 points per segment and Simpson's rule.

Each of the three parts is a chunk in ``<out>_parts/`` (e.g. ``results/bench/evaluate_parts/``),
reused when its config, seed and jaxplan sources match (resume; ``--force`` recomputes).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jaxplan
import jax
import jax.numpy as jnp
import numpy as np

from experiments import _chunks
from experiments._log import log
from jaxplan import objectives, planner, provenance, scenarios
from jaxplan import trajectory as tr


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--particles", type=int, default=64, help="particles per problem (default 64)")
    p.add_argument("--problems", default="1,64,1024", help="comma-separated problem counts (default 1,64,1024)")
    p.add_argument("--split-problems", type=int, default=64,
                   help="problem count at which the time split is measured (default 64)")
    p.add_argument("--plans", type=int, default=5, help="random plans for the quadrature error (default 5)")
    p.add_argument("--nodes", default="4,6,8,12,16,32", help="node counts for the quadrature error")
    p.add_argument("--dense", type=int, default=2000, help="reference sub-intervals per segment (default 2000)")
    p.add_argument("--float32", action="store_true", help="float32 (default float64)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk", type=int, default=1,
                   help="problems per lax.map step of the chunked variant (default 1)")
    p.add_argument("--out", default="results/bench/evaluate.json", help="result JSON")
    p.add_argument("--force", action="store_true",
                   help="recompute every part (default: reuse a part in <out>_parts/ whose config, seed and "
                        "jaxplan sources match)")


def _progress(msg: str) -> None:
    log("bench-evaluate", msg)


def _dense_energy(mj, plan, n):
    """Dense reference of S2 (both variants): mj_inverse at n+1 points per segment, Simpson."""
    import mujoco
    import numpy as np
    from scipy.integrate import simpson

    m, d = mj
    P = np.polynomial.polynomial
    total = np.zeros(2)
    for k in range(plan.num_segments):
        t = np.linspace(0.0, float(plan.durations[k]), n + 1)
        c = np.asarray(plan.coeffs[k], np.float64)
        q, qd, qdd = (np.stack([P.polyval(t, P.polyder(c[j], o) if o else c[j]) for j in range(6)], 1)
                      for o in range(3))
        pw = np.zeros((t.size, 2))
        for i in range(t.size):
            d.qpos[:], d.qvel[:], d.qacc[:] = q[i], qd[i], qdd[i]
            mujoco.mj_inverse(m, d)
            tau = np.asarray(d.qfrc_inverse)
            pw[i] = abs(tau @ qd[i]), np.sum(np.abs(tau * qd[i]))
        total += simpson(pw, x=t, axis=0)
    return total


def _problems(robot, base, rng, n):
    """``n`` copies of the example problem, each start offset by U(-0.05, 0.05) rad, stacked."""
    offsets = rng.uniform(-0.05, 0.05, (n, 6))
    hi = np.asarray(base.upper)
    return planner.stack_problems(
        [planner.make_problem(robot, np.asarray(base.q0) + o, base.qg, forecast=base.forecast,
                              t_max=float(hi[-1])) for o in offsets])


def _particles(rng, base, n_prob, num_particles, dtype):
    """``(n_prob, num_particles, D)`` decision vectors uniform in the problem's box."""
    lo, hi = np.asarray(base.lower), np.asarray(base.upper)
    return jnp.asarray(lo + rng.uniform(size=(n_prob, num_particles, lo.size)) * (hi - lo), dtype)


def _batched(fn):
    """``fn(problem, x)`` over (problems, particles)."""
    return lambda probs, X: jax.vmap(jax.vmap(fn, in_axes=(None, 0)),
                                     in_axes=(planner.problem_axes(probs), 0))(probs, X)


def _clearance_part(problem, x):
    """The clearance part of an evaluation: decode, samples, FK, envelope distances, self-collision."""
    plan = planner.decode(problem, x)
    s = jnp.arange(1, problem.num_samples + 1) / problem.num_samples
    t, (q, _, _, _) = tr.sample_normalised(plan, s)
    d_obs, d_self = planner.clearance_at(problem, q.reshape(-1, 6), t.reshape(-1))
    return jnp.min(d_obs) + jnp.min(d_self)


def _energy_part(problem, x):
    """The energy part of an evaluation: decode, MJX inverse dynamics at the nodes, |power|."""
    return objectives.energy(problem.robot, planner.decode(problem, x), problem.num_nodes,
                             per_joint=problem.per_joint, num_fine=problem.num_fine)


def _throughput(args, robot, base, rng, problem_counts) -> list[dict]:
    from experiments._timing import compile_and_time  # noqa: PLC0415

    rows = []
    chunked = lambda probs, X: planner.evaluate_problems(probs, X, args.chunk)  # noqa: E731
    for n in problem_counts:
        probs, X = _problems(robot, base, rng, n), _particles(rng, base, n, args.particles, robot.dtype)
        for variant, fn in (("vmap", _batched(planner.evaluate)), (f"lax.map chunk={args.chunk}", chunked)):
            _progress(f"throughput {args.particles} x {n} ({variant})")
            r = compile_and_time(fn, probs, X, repeats=3, min_time=0.5)
            r.update(variant=variant, particles=args.particles, problems=n,
                     evaluations=args.particles * n, evals_per_s=args.particles * n / r["run_s"],
                     us_per_eval=1e6 * r["run_s"] / (args.particles * n))
            rows.append(r)
            _progress(f"  {r['evals_per_s']:.0f} evaluations/s (compile {r['compile_s']:.1f} s)")
    return rows


def _split(args, robot, base, rng) -> dict:
    from experiments._timing import compile_and_time  # noqa: PLC0415

    _progress(f"split at {args.particles} x {args.split_problems}")
    n = args.split_problems
    probs, X = _problems(robot, base, rng, n), _particles(rng, base, n, args.particles, robot.dtype)
    return {name: compile_and_time(_batched(fn), probs, X, repeats=3, min_time=0.5)["run_s"]
            for name, fn in (("total", planner.evaluate), ("clearance", _clearance_part), ("energy", _energy_part))}


def _fractions(split: dict) -> dict:
    parts_sum = split["clearance"] + split["energy"]
    frac = {"clearance": split["clearance"] / max(parts_sum, split["total"]),
            "energy": split["energy"] / max(parts_sum, split["total"])}
    frac["rest"] = max(1.0 - frac["clearance"] - frac["energy"], 0.0)
    _progress("  " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in frac.items()))
    return frac


def _parts_folder(out) -> Path:
    """The folder of the three part chunks beside ``--out``: ``<out without suffix>_parts``."""
    parts = Path(out).with_suffix("")
    return parts.with_name(parts.name + "_parts")


def check_arguments(args: argparse.Namespace) -> tuple[list[int], list[int]]:
    """Check the options before any work; returns ``(problem counts, node counts)``.

    Raises:
        ValueError: naming the option, its value and what is allowed: --problems and --nodes
            comma-separated integers >= 1; --particles, --split-problems, --plans, --dense and
            --chunk integers >= 1, --seed >= 0; --out a file path in a writable folder, its
            parts folder ``<out>_parts/`` a writable folder.
    """
    from experiments import _args  # noqa: PLC0415
    from experiments._args import int_list  # noqa: PLC0415

    problem_counts, node_counts = int_list("--problems", args.problems), int_list("--nodes", args.nodes)
    for option in ("--particles", "--split-problems", "--plans", "--dense", "--chunk"):
        _args.positive_int(option, getattr(args, option[2:].replace("-", "_")))
    _args.nonneg_int("--seed", args.seed)
    _args.out_file("--out", args.out)
    _args.out_dir("--out", _parts_folder(args.out))
    return problem_counts, node_counts


def run(args: argparse.Namespace) -> int:
    problem_counts, node_counts = check_arguments(args)
    jax.config.update("jax_enable_x64", not args.float32)
    robot = jaxplan.irb120()
    base = scenarios.example_problem(robot)
    rng = np.random.default_rng(args.seed)
    common = {"particles": args.particles, "float32": args.float32, "seed": args.seed}
    parts_config = {
        "throughput": {**common, "problems": problem_counts, "chunk": args.chunk},
        "split_s": {**common, "split_problems": args.split_problems},
        "quadrature": {**common, "plans": args.plans, "nodes": node_counts, "dense": args.dense},
    }
    parts = _parts_folder(args.out)

    def part(name, compute):  # one chunk per part: reused when config, seed and sources match
        return _chunks.load_or_compute(parts / f"{name}.json", parts_config[name], args.seed, compute,
                                       force=args.force, tag="bench-evaluate")

    throughput = part("throughput", lambda: {"rows": _throughput(args, robot, base, rng, problem_counts)})["rows"]
    split = part("split_s", lambda: {"seconds": _split(args, robot, base, rng)})["seconds"]
    split_frac = _fractions(split)
    quad = part("quadrature", lambda: dict(zip(("rows", "reference_energy_J"), _quadrature(
        args, robot, base, np.random.default_rng(args.seed + 1), node_counts))))
    config = {"particles": args.particles, "problems": problem_counts, "split_problems": args.split_problems,
              "plans": args.plans, "nodes": node_counts, "dense": args.dense, "float32": args.float32,
              "chunk": args.chunk,
              "problem": {"num_segments": base.num_segments, "num_samples": base.num_samples,
                          "num_nodes": base.num_nodes, "num_fine": base.num_fine,
                          "obstacles": int(base.forecast.num), "capsules": robot.num_capsules,
                          "self_pairs": len(robot.self_pairs), "decision_vars": int(np.asarray(base.lower).size)}}
    out = {"meta": provenance.metadata(config, args.seed), "parts_config": parts_config,
           "throughput": throughput, "split_s": split, "split_fraction": split_frac,
           "quadrature": {"rows": quad["rows"], "reference_energy_J": quad["reference_energy_J"]}}
    provenance.write_json(args.out, out)
    _print_tables(args, throughput, split_frac, quad["rows"])
    return 0


def _quadrature(args, robot, base, rng, node_counts):
    """S2 error rows for the 'box' and 'moderate' plan sets against the dense mj_inverse reference."""
    import mujoco  # noqa: PLC0415

    from jaxplan import dynamics  # noqa: PLC0415

    lo, hi = np.asarray(base.lower), np.asarray(base.upper)
    D = lo.size
    _progress(f"quadrature error on 2 x {args.plans} plans")
    m = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot))
    # free rigid-body dynamics: no joint-range constraint forces in qfrc_inverse (random plans
    # leave the ranges; the MJX dynamics model has no limit constraints)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    mj = (m, mujoco.MjData(m))
    # "box": x uniform in the box (an optimiser's first swarm: wild, far outside the limits);
    # "moderate": vias = the straight line's + N(0, 0.3 rad), durations = U(1.2, 2.5) x the
    # limit-derived rest-to-rest time (plans an optimiser converges to)
    x_line = planner.straight_line_x(base, safety=1.0)
    sets = {
        "box": lo + rng.uniform(size=(args.plans, D)) * (hi - lo),
        "moderate": np.clip(np.concatenate([
            x_line[None, :12] + rng.normal(0.0, 0.3, (args.plans, 12)),
            x_line[None, 12:] * rng.uniform(1.2, 2.5, (args.plans, 3))], axis=1), lo, hi),
    }
    quad = []
    refs_out = {}
    for set_name, xs in sets.items():
        plans = [planner.decode(base, jnp.asarray(x, robot.dtype)) for x in xs]
        refs = np.array([_dense_energy(mj, p, args.dense) for p in plans])  # (plans, 2)
        refs_out[set_name] = refs.tolist()
        stacked = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *plans)
        cases = [("interp", n, base.num_fine) for n in node_counts]
        cases += [("interp", base.num_nodes, f) for f in (8, 16, 64, 128) if f != base.num_fine]
        cases += [("gauss", n, None) for n in node_counts]
        for method, n, fine in cases:
            f = jax.jit(jax.vmap(lambda p, n=n, method=method, fine=fine: jnp.stack([
                objectives.energy(robot, p, n, per_joint=pj, method=method,
                                  num_fine=fine or objectives.DEFAULT_ENERGY_FINE)
                for pj in (False, True)], axis=-1)))
            e = np.asarray(f(stacked))  # (plans, 2)
            rel = np.abs(e - refs) / refs
            quad.append({"plans": set_name, "method": method, "nodes": n, "num_fine": fine,
                         "max_rel_error": float(rel[:, 0].max()),
                         "median_rel_error": float(np.median(rel[:, 0])),
                         "max_rel_error_per_joint": float(rel[:, 1].max())})
        _progress(f"  {set_name} done")
    return quad, refs_out


def _print_tables(args, throughput, split_frac, quad) -> None:
    print("| particles x problems | batching | evaluations/s | us/evaluation | compile (s) |")
    print("|---|---|---|---|---|")
    for r in throughput:
        print(f"| {r['particles']} x {r['problems']} | {r['variant']} | {r['evals_per_s']:,.0f} "
              f"| {r['us_per_eval']:.1f} | {r['compile_s']:.1f} |")
    print()
    print(f"time split at {args.particles} x {args.split_problems}: " + ", ".join(
        f"{k} {100 * v:.0f} %" for k, v in split_frac.items()))
    print()
    print("| plans | S2 method | nodes/segment | fine sub-intervals | max rel. error | median | max rel. error (per joint) |")
    print("|---|---|---|---|---|---|---|")
    for q in quad:
        print(f"| {q['plans']} | {q['method']} | {q['nodes']} | {q['num_fine'] or '-'} | {q['max_rel_error']:.1e} "
              f"| {q['median_rel_error']:.1e} | {q['max_rel_error_per_joint']:.1e} |")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["bench-evaluate", *sys.argv[1:]]))
