"""Fig. 9, frozen problems: every optimiser on the same recorded re-plan problems, equal budgets.

  jaxplan frozen --out results/frozen --md results/frozen.md [--paper-problems 50]
                 [--random-problems 50] [--per-run 3] [--runs 5] [--evaluations 336]
                 [--particles 16] [--archive 16] [--optimizers r2smmopso,mmopso,mopso,nsga2]

In the closed loop (``jaxplan fig9``) every optimiser meets different problems, because what it
did earlier changes where the robot is. Here the problems are frozen:

1. **Record.** The default loop (KF forecast, R2SMMOPSO; the sizes below) runs on
   ``paper_task(seed=s)`` for s = --paper-seed0, ... (key ``PRNGKey(s)``, --frames frames) and on
   random scenarios i = 0, 1, ... of --random-seed (``scenarios.sample(fold_in(PRNGKey(S), i),
   1)``, key ``fold_in(PRNGKey(S + 1), i)``, --random-frames frames, as ``jaxplan sweep`` draws
   them). Of each run's frames where the optimiser ran, up to --per-run evenly spaced ones are
   kept (``realtime.problem_at``: state and forecast as the loop saw them), until
   --paper-problems and --random-problems are reached. Paper-task problems are padded to the
   random scenarios' obstacle count with masked obstacles (no effect on any number), so all
   problems are one batch.
2. **Solve.** Each optimiser of --optimizers runs --runs times on every problem (keys
   ``fold_in(PRNGKey(--seed), problem * runs + run)``, the same for every optimiser) with the
   same swarm/population and archive sizes and the same evaluation budget (--evaluations,
   converted to iterations by ``moo.iterations_for_budget``: PSOs with an archive step cost
   particles + archive evaluations, the others particles). Two variants: *seeded* -- the
   structured seeds of the loop (``realtime.seed_candidates``) as the warm start, as the loop does
   (the loop's previous archive is not part of a frozen problem); *unseeded* (the ablation) --
   the same number of rows drawn uniformly in the box instead, so both variants spend the same
   evaluations. One jitted call per optimiser and variant (vmap over problems and runs).
3. **Score.** Normalised archive hypervolume per run (``experiments/_frozen_score.py``: moocore
   exact HV, per-problem normalisation by the pooled front, reference 1.1), feasible-run counts,
   Friedman's test and mean ranks per variant, Wilcoxon signed-rank tests (R2SMMOPSO vs each,
   seeded vs unseeded) with Holm's correction, on per-problem medians over runs.

Writes --out/problems.json (the recorded problems: a chunk, reused when config and sources
match), --out/solve_<optimizer>_<variant>.json (archives, reused likewise: kill it and rerun,
nothing is computed twice), --out/results.json (summary, tests, provenance), --out/results.csv
(one row per problem x method x run), --out/frozen.png (HV box plots) and --md. --report-only
rewrites these from the stored chunks as they are (made by whatever code their provenance names).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import sys
import time
import warnings
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax
import jax.numpy as jnp
import numpy as np

from experiments import _args, _chunks
from experiments._frozen_score import chosen_objectives, compare, normalised_hypervolumes
from experiments._log import Progress, log
from experiments._loop_study import command_line, config_dict, start
from jaxplan import moo, planner, provenance, realtime, scenarios
from jaxplan.robot import irb120

VARIANTS = ("seeded", "unseeded")
SOURCES = ("paper", "random")
_SOURCES = ("experiments/frozen.py", "experiments/_frozen_score.py")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--paper-problems", type=int, default=50, help="problems recorded on the paper task")
    p.add_argument("--random-problems", type=int, default=50, help="problems recorded on random scenarios")
    p.add_argument("--per-run", type=int, default=3, help="problems kept per closed-loop run at most")
    p.add_argument("--paper-seed0", type=int, default=0, help="first paper-task seed")
    p.add_argument("--random-seed", type=int, default=6000, help="seed of the random scenarios")
    p.add_argument("--frames", type=int, default=300, help="camera frames of a paper-task run")
    p.add_argument("--random-frames", type=int, default=360, help="camera frames of a random-scenario run")
    p.add_argument("--particles", type=int, default=16, help="swarm / population size (loop and solve)")
    p.add_argument("--archive", type=int, default=16, help="archive size (loop and solve)")
    p.add_argument("--iterations", type=int, default=10, help="R2SMMOPSO iterations of the recording loop")
    p.add_argument("--evaluations", type=int, default=336,
                   help="evaluation budget per solve besides the warm-start rows (default: the loop's "
                        "R2SMMOPSO, 16 + 10 x (16 + 16))")
    p.add_argument("--runs", type=int, default=5, help="independent runs per problem and optimiser")
    p.add_argument("--optimizers", default=",".join(moo.OPTIMIZERS),
                   help=f"comma-separated subset of {list(moo.OPTIMIZERS)}")
    p.add_argument("--seed", type=int, default=0, help="seed of the solve keys")
    p.add_argument("--out", default="results/frozen", help="output folder")
    p.add_argument("--md", default="results/frozen.md", help="markdown summary ('' = none)")
    p.add_argument("--report-only", action="store_true",
                   help="only rewrite the report from the stored chunks in --out (compute nothing)")


def check_arguments(args) -> dict:
    """Check every option before any work; returns the optimiser -> iterations map.

    Raises:
        ValueError: naming the option, its value and what is allowed.
    """
    for option in ("--per-run", "--particles", "--archive", "--iterations", "--runs"):
        _args.positive_int(option, getattr(args, option[2:].replace("-", "_")))
    for option in ("--paper-problems", "--random-problems", "--paper-seed0", "--random-seed", "--seed"):
        _args.nonneg_int(option, getattr(args, option[2:].replace("-", "_")))
    if args.paper_problems + args.random_problems < 1:
        raise ValueError("--paper-problems + --random-problems must be >= 1, got 0")
    _args.at_least("--frames", args.frames, 2)
    _args.at_least("--random-frames", args.random_frames, 2)
    names = [s for s in str(args.optimizers).split(",") if s]
    bad = [s for s in names if s not in moo.OPTIMIZERS]
    if bad or not names or len(set(names)) != len(names):
        raise ValueError(f"--optimizers must be a comma-separated subset of {list(moo.OPTIMIZERS)} "
                         f"without repeats, got {args.optimizers!r}")
    _args.positive_int("--evaluations", args.evaluations)
    try:
        iters = {n: moo.iterations_for_budget(n, args.evaluations, args.particles, args.archive) for n in names}
    except ValueError as err:
        raise ValueError(f"--evaluations: {err}") from None
    _args.out_dir("--out", args.out)
    if args.md:
        _args.out_file("--md", args.md)
    return iters


def loop_config(args, frames: int) -> realtime.Config:
    """The recording loop's Config: ``realtime.Config``'s defaults, the sizes of the command line."""
    return realtime.Config(num_frames=frames, num_particles=args.particles, archive_size=args.archive,
                           num_iterations=args.iterations)


# ---------------------------------------------------------------------------------- record

def _pad_obstacles(problem: planner.ReplanProblem, num: int) -> planner.ReplanProblem:
    """The problem with its forecast padded to ``num`` obstacles (masked, radius 0, at obstacle 0)."""
    fc = problem.forecast
    extra = num - fc.num
    if extra <= 0:
        return problem
    rep = lambda a, fill=None: jnp.concatenate(  # noqa: E731
        [a, jnp.repeat(a[:1], extra, 0) if fill is None else jnp.full((extra, *a.shape[1:]), fill, a.dtype)])
    fc = dataclasses.replace(fc, means=rep(fc.means), sigma=rep(fc.sigma, 0), radius=rep(fc.radius, 0),
                             mask=rep(fc.mask, False))
    return dataclasses.replace(problem, forecast=fc)


def _decision_frames(trace, keep: int) -> list[int]:
    """Up to ``keep`` evenly spaced frames of the run where the optimiser ran."""
    frames = np.flatnonzero(np.asarray(trace.frames.evaluations) > 0)
    if not frames.size:
        return []
    return sorted({int(frames[i]) for i in np.linspace(0, frames.size - 1, min(keep, frames.size)).round().astype(int)})


def _runs(source: str, args, robot):
    """(label, scenario, key, config) of the recording runs of one source, in order."""
    if source == "paper":
        cfg = loop_config(args, args.frames)
        s = args.paper_seed0
        while True:
            yield f"paper_task(seed={s})", scenarios.paper_task(seed=s, robot=robot), jax.random.PRNGKey(s), cfg
            s += 1
    cfg = loop_config(args, args.random_frames)
    base, keys, i = jax.random.PRNGKey(args.random_seed), jax.random.PRNGKey(args.random_seed + 1), 0
    while True:
        sc = jax.tree_util.tree_map(lambda x: x[0], scenarios.sample(jax.random.fold_in(base, i), 1, robot=robot))
        yield f"sample(seed={args.random_seed}, i={i})", sc, jax.random.fold_in(keys, i), cfg
        i += 1


def record(args, robot) -> tuple[list[planner.ReplanProblem], list[dict]]:
    """The recorded problems (each padded to the largest obstacle count) and what each is."""
    problems, meta = [], []
    for source, want in zip(SOURCES, (args.paper_problems, args.random_problems)):
        prog, got, tries = Progress(f"frozen:{source}", want, unit="problems"), 0, 0
        for label, sc, key, cfg in _runs(source, args, robot):
            if got >= want or tries >= 20 * max(want, 1):
                break
            tries += 1
            trace = realtime.run(key, sc, cfg, robot=robot)
            for frame in _decision_frames(trace, min(args.per_run, want - got)):
                problems.append(realtime.problem_at(trace, sc, cfg, frame, robot=robot))
                meta.append({"source": source, "run": label, "frame": frame, "t_s": float(trace.frames.t[frame]),
                             "loop_feasible": bool(trace.frames.feasible_found[frame]),
                             "obstacles": int(np.sum(np.asarray(problems[-1].forecast.mask)))})
                got += 1
            prog(got)
        if got < want:
            log("frozen", f"only {got} of {want} {source} problems after {tries} runs")
    if not problems:
        raise ValueError("no re-plan problem was recorded: the loop never ran its optimiser on the runs tried "
                         "(try other --paper-seed0 / --random-seed values or more --paper-problems / --random-problems)")
    num = max(p.forecast.num for p in problems)
    return [_pad_obstacles(p, num) for p in problems], meta


def _problem_chunk(args, robot) -> tuple[planner.ReplanProblem, list[dict]]:
    """The recorded problems, stacked (from --out/problems.json when it may be reused)."""
    config = {k: getattr(args, k) for k in ("paper_problems", "random_problems", "per_run", "paper_seed0",
                                            "random_seed", "frames", "random_frames", "particles", "archive",
                                            "iterations")}

    def compute() -> dict:
        problems, meta = record(args, robot)
        return {"meta": meta, "leaves": to_leaves(planner.stack_problems(problems)),
                "num_obstacles": int(problems[0].forecast.num)}

    path = Path(args.out) / "problems.json"
    if args.report_only:
        chunk = _stored(path, ("meta", "leaves", "num_obstacles"))
    else:
        chunk = _chunks.load_or_compute(path, config, None, compute, tag="frozen", sources=_SOURCES)
    template = _template(args, robot, chunk["num_obstacles"])
    return from_leaves(chunk["leaves"], template, len(chunk["meta"])), chunk["meta"]


def to_leaves(problems: planner.ReplanProblem) -> list:
    """A stack of problems as JSON lists (the robot left out: it is the template's)."""
    return [np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(dataclasses.replace(problems, robot=None))]


def from_leaves(leaves: list, template: planner.ReplanProblem, num: int) -> planner.ReplanProblem:
    """The stack of ``num`` problems that :func:`to_leaves` wrote, with the structure, dtypes and
    robot of the single problem ``template``. JSON drops the shape of an empty array (no static
    obstacles: ``(num, 0, 3)`` reads back as ``(num, 0)``): the template's shapes restore it."""
    bare = dataclasses.replace(template, robot=None)
    like = jax.tree_util.tree_leaves(bare)
    if len(leaves) != len(like):
        raise ValueError(f"stored problems have {len(leaves)} leaves, the template {len(like)}")
    arrays = [jnp.asarray(np.asarray(x, np.asarray(t).dtype).reshape((num, *np.shape(t)))) for x, t in zip(leaves, like)]
    stacked = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(bare), arrays)
    return dataclasses.replace(stacked, robot=template.robot)


def _template(args, robot, num_obstacles: int) -> planner.ReplanProblem:
    """A problem of the recorded shapes (its tree structure rebuilds the stored leaves)."""
    sc = jax.tree_util.tree_map(lambda x: x[0], scenarios.sample(jax.random.PRNGKey(0), 1, robot=robot,
                                                                 max_obstacles=num_obstacles))
    return realtime.template_problem(robot, sc, loop_config(args, args.random_frames))


# ----------------------------------------------------------------------------------- solve

def _fitness(x, problem):
    return planner.evaluate(problem, x)


def solver(name: str, iterations: int, num_particles: int, archive_size: int, limit_scale: float, seeded: bool):
    """``jit(vmap over problems (vmap over runs))`` of one optimiser on frozen problems.

    Returns ``fn(keys (N, R), problems) -> (F (N, R, A, 3), V (N, R, A), valid (N, R, A),
    evaluations (N, R))``.
    """
    opt = moo.optimizer(name)

    def one(key, problem):
        seeds = realtime.seed_candidates(problem, limit_scale)
        k_init, k_run = jax.random.split(key)
        if not seeded:  # as many rows, uniform in the box: the same evaluations, no structure
            u = jax.random.uniform(k_init, seeds.shape, seeds.dtype)
            seeds = problem.lower + u * (problem.upper - problem.lower)
        mp = moo.Problem(fn=_fitness, lower=problem.lower, upper=problem.upper, num_objectives=3, data=problem)
        state, trace = opt.run(k_run, mp, opt.Params(), num_particles=num_particles, archive_size=archive_size,
                               num_iterations=iterations, x0=seeds)
        _, F, valid = moo.archive(state)
        return F, state.archive.violation, valid, trace.evaluations[-1]

    def batch(keys, problems):
        runs = jax.vmap(one, in_axes=(0, None))
        return jax.vmap(runs, in_axes=(0, planner.problem_axes(problems)))(keys, problems)

    return jax.jit(batch)


def _solve_chunk(name, variant, iterations, problems, digest, args, prog) -> dict:
    N, R = problems.q0.shape[0], args.runs
    config = {"optimizer": name, "variant": variant, "iterations": iterations, "evaluations": args.evaluations,
              "particles": args.particles, "archive": args.archive, "runs": R, "problems_sha256": digest}

    def compute() -> dict:
        base = jax.random.PRNGKey(args.seed)
        keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(N * R)).reshape(N, R, -1)
        fn = solver(name, iterations, args.particles, args.archive, float(realtime.Config().replan.limit_scale),
                    variant == "seeded")
        t0 = time.perf_counter()
        compiled = fn.lower(keys, problems).compile()
        t1 = time.perf_counter()
        F, V, valid, evals = jax.block_until_ready(compiled(keys, problems))
        t2 = time.perf_counter()
        return {"F": np.asarray(F).tolist(), "V": np.asarray(V).tolist(), "valid": np.asarray(valid).tolist(),
                "evaluations": np.asarray(evals).tolist(), "compile_s": t1 - t0, "run_s": t2 - t1}

    if args.report_only:
        return _stored(Path(args.out) / f"solve_{name}_{variant}.json", ("F", "V", "valid", "evaluations"))
    chunk = _chunks.load_or_compute(Path(args.out) / f"solve_{name}_{variant}.json", config, args.seed, compute,
                                    tag="frozen", on_reuse=prog.skip, sources=_SOURCES)
    return chunk


def _stored(path: Path, keys: tuple[str, ...]) -> dict:
    """A stored chunk as it is (``--report-only``: its keys checked, its provenance not)."""
    chunk = provenance.read_json(path)
    if not isinstance(chunk, dict) or any(k not in chunk for k in keys):
        raise ValueError(f"--report-only needs the stored chunk {path}, which is missing or malformed: run the "
                         "same command without --report-only first")
    return chunk


# ---------------------------------------------------------------------------------- report

def run(args) -> int:
    iters = check_arguments(args)
    start()
    robot = irb120(jnp.float64)
    names = [s for s in args.optimizers.split(",") if s]
    problems, meta = _problem_chunk(args, robot)
    digest = provenance.checksum([np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(
        dataclasses.replace(problems, robot=None))])
    prog = Progress("frozen:solve", len(names) * len(VARIANTS), unit="solves")
    chunks = {}
    for variant in VARIANTS:
        for name in names:
            chunks[variant, name] = _solve_chunk(name, variant, iters[name], problems, digest, args, prog)
            prog(len(chunks))
    order = [(v, n) for v in VARIANTS for n in names]
    arrays = [np.stack([np.asarray(chunks[k][f], float if f != "valid" else bool) for k in order])
              for f in ("F", "V", "valid")]
    hv, solvable = normalised_hypervolumes(*arrays)
    summary = {"all": compare(hv, solvable, names, list(VARIANTS)), "chosen": _chosen(arrays, solvable, order)}
    for source in SOURCES:
        sel = np.array([m["source"] == source for m in meta])
        if sel.any():
            summary[source] = compare(hv[:, sel], solvable[sel], names, list(VARIANTS))
    evals = {f"{n}/{v}": sorted({int(e) for e in np.ravel(chunks[v, n]["evaluations"])}) for v, n in order}
    timing = {f"{n}/{v}": {"compile_s": chunks[v, n]["compile_s"], "run_s": chunks[v, n]["run_s"]} for v, n in order}
    made = sorted({(c.get("provenance") or {}).get("git_commit") or "not recorded" for c in chunks.values()})
    result = {"command": command_line("frozen", args), "iterations": iters, "evaluations": evals, "timing": timing,
              "solves_made_at": made,
              "summary": summary, "problems": meta, "loop_config": config_dict(loop_config(args, args.frames)),
              "provenance": provenance.metadata(vars_of(args), args.seed)}
    _write(args, result, hv, solvable, order, meta)
    for variant in VARIANTS:
        for n, s in summary["all"]["per_method"][variant].items():
            print(f"{variant:9s} {n:10s} HV {s['hv_mean']:.3f} ± {s['hv_std']:.3f}  rank {s['mean_rank']:.2f}  "
                  f"zero-HV runs {s['zero_hv_runs']}/{s['runs']}")
    return 0


def _chosen(arrays, solvable, order) -> dict:
    """Per method, the median over the solvable problems of the per-problem median (over runs) of
    the chosen plan's S1, S2, S3 (runs without a feasible member left out)."""
    C = chosen_objectives(*arrays)[:, solvable]  # (M, n, R, 3)
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a problem no run of a method solved: NaN
        per_problem = np.nanmedian(C, axis=2)  # (M, n, 3)
        for m, (variant, name) in enumerate(order):
            med = np.nanmedian(per_problem[m], axis=0)
            out[f"{name}/{variant}"] = {"S1_s": float(med[0]), "S2_J": float(med[1]), "S3": float(med[2]),
                                        "problems": int(np.sum(np.all(np.isfinite(per_problem[m]), axis=-1)))}
    return out


def vars_of(args) -> dict:
    return {k: v for k, v in sorted(vars(args).items()) if k not in ("command", "_run")}


def _csv(hv, order, meta) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["problem", "source", "run_label", "frame", "variant", "optimizer", "run", "hv"])
    for m, (variant, name) in enumerate(order):
        for n, pm in enumerate(meta):
            for r in range(hv.shape[2]):
                w.writerow([n, pm["source"], pm["run"], pm["frame"], variant, name, r,
                            "" if np.isnan(hv[m, n, r]) else f"{hv[m, n, r]:.6f}"])
    return buf.getvalue()


def _write(args, result, hv, solvable, order, meta) -> None:
    from experiments import _frozen_report  # noqa: PLC0415

    out = Path(args.out)
    provenance.write_json(out / "results.json", result)
    provenance.write_text(out / "results.csv", _csv(hv, order, meta))
    _frozen_report.figure(hv, solvable, order, out / "frozen.png")
    if args.md:
        provenance.write_text(args.md, _frozen_report.markdown(result, str(out)))
    log("frozen", f"wrote {out}/results.json, results.csv, frozen.png" + (f" and {args.md}" if args.md else ""))


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["frozen", *sys.argv[1:]]))
