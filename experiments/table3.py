"""Table 3: S1, S2, S3 before and after optimisation on the paper's task, over many seeds.

For every seed the paper's task (jaxplan.scenarios.paper_task(seed=s): one obstacle crossing
the nominal path mid-motion, seeds change its direction and speed and the camera noise) runs
through the closed loop (jaxplan.realtime.run, KF + R2SMMOPSO by default). At the first frame
that adopts a new plan (re-plan or fallback) the re-planning problem of that frame is rebuilt
from the trace (jaxplan.realtime.problem_at: the robot's state, the recorded KF forecast, the
goal, the obstacle radius) and scored twice (the first frame whose re-plan found a feasible
plan; a fallback stop before it has no optimised plan to compare and is only counted):

  before  jaxplan.planner.reference_plan(problem): the non-optimised reference plan (lifted
          vias, limit-derived durations with a safety factor, first feasible candidate);
  after   jaxplan.planner.evaluate(problem, chosen_x): the plan R2SMMOPSO chose and executed.

Improvement = (before - after) / before per objective. Extra columns: the executed whole
mission (arrival time, MuJoCo energy by mj_inverse, RMS jerk of the executed motion, MuJoCo
contacts and minimum distance, dense limit check, splice continuity), and the nominal plan (no
avoidance) played in MuJoCo. Per-seed chunks in --out/seed_NNN.json are reused when their
config, seed and jaxplan sources match (resume); --md writes the summary beside the paper's
numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax.numpy as jnp
import numpy as np

from experiments import _args, _chunks
from experiments._log import Progress, log
from experiments._loop_study import (add_loop_arguments, check_loop_arguments, command_line, config_dict, fmt,
                                     fmt_mm, loop_config, mission_metrics, run_paper_task, start)
from jaxplan import moo, objectives, planner, provenance, realtime, sim
from jaxplan.metrics import mean_std
from jaxplan.robot import irb120

# the paper's Table 3 (IRB 120 pick task)
PAPER = {"before": {"S1": 18.26, "S2": 985.48, "S3": 7.27}, "after": {"S1": 12.73, "S2": 687.29, "S3": 2.61}}
OBJ = ("S1", "S2", "S3")
#: the study's computing code outside jaxplan/ (a chunk made by other code is recomputed)
SOURCES = tuple(str(Path(__file__).with_name(n)) for n in ("table3.py", "_loop_study.py"))


def _nominal(scenario, cfg, robot, sim_rate) -> dict:
    plan = realtime.initial_plan(robot, scenario, cfg)
    rep = sim.validate(plan, scenario, rate_hz=sim_rate)
    return {"S1": float(plan.duration), "S2_mujoco": rep.energy_J, "S3": float(objectives.jerk_rms(plan)),
            "mujoco_contacts": rep.contacts, "mujoco_min_distance_m": rep.min_distance}


def baseline(problem, limit_scale) -> dict:
    """The "before" plan of a problem, by a stated rule (a fair baseline: feasible where one is).

    1. :func:`jaxplan.planner.reference_plan`: the first feasible lifted-via plan (smallest
       safety factor on the limit-derived durations, then smallest lift);
    2. else the first feasible of the loop's structured seed rows
       (:func:`jaxplan.realtime.seed_candidates`, in their order: detours, wait-then-go,
       back-off-wait-go), none of them optimised;
    3. else none: the problem is named in the table and left out of the comparison.

    Returns:
        ``{"F": [S1, S2, S3], "feasible", "rule": "reference" | "seed row i" | "none", ...}``.
    """
    _, info = planner.reference_plan(problem)
    if info["feasible"]:
        return info | {"rule": "reference"}
    rows = realtime.seed_candidates(problem, limit_scale)
    F, V = planner.evaluate_batch(problem, rows)
    ok = np.flatnonzero(np.asarray(V) <= 0.0)
    if ok.size:
        i = int(ok[0])
        return {"F": np.asarray(F[i]).tolist(), "feasible": True, "rule": f"seed row {i}", "lift": None,
                "safety": None, "violation": float(np.asarray(V)[i])}
    return info | {"rule": "none"}


def _before_after(trace, sc, cfg, robot, k: int) -> dict:
    """The baseline (:func:`baseline`) and the executed choice, scored on the problem of frame ``k``."""
    f = trace.frames
    problem = realtime.problem_at(trace, sc, cfg, k, robot=robot)
    info = baseline(problem, cfg.replan.limit_scale)
    F_after, V_after = planner.evaluate(problem, jnp.asarray(f.chosen_x[k]))
    F_rec = np.asarray(f.chosen_F[k], float)
    return {
        "frame": k, "t": float(np.asarray(f.t)[k]), "fallback": bool(np.asarray(f.fallback)[k]),
        "before": dict(zip(OBJ, map(float, info["F"]))), "before_feasible": info["feasible"],
        "before_rule": info["rule"], "before_lift": info["lift"], "before_safety": info["safety"],
        "after": dict(zip(OBJ, map(float, np.asarray(F_after)))), "after_violation": float(V_after),
        "rebuild_error": float(np.max(np.abs(np.asarray(F_after) - F_rec))) if np.all(np.isfinite(F_rec)) else None,
    }


def seed_chunk(seed: int, cfg: realtime.Config, args) -> dict:
    """One seed's run: its mission, the nominal plan, and Table 3's before/after (or None)."""
    robot = irb120(jnp.float64)
    sc, trace, wall = run_paper_task(seed, cfg, robot)
    out = {"seed": seed, "run_wall_s": wall, "mission": mission_metrics(trace, sc, sim_rate=args.sim_rate),
           "nominal": _nominal(sc, cfg, robot, args.sim_rate)}
    # the first frame that adopted an *optimised* plan (a fallback stop has no optimised plan)
    adopted = np.flatnonzero(np.asarray(trace.frames.replanned))
    out["table3"] = _before_after(trace, sc, cfg, robot, int(adopted[0])) if adopted.size else None
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_loop_arguments(p)
    p.add_argument("--out", default="results/table3", help="folder of the per-seed chunks and summary.json")
    p.add_argument("--md", default="results/table3.md", help="markdown summary to write ('' = none)")
    p.add_argument("--json", default="results/table3.json",
                   help="per-seed values and the improvements as JSON ('' = none)")
    p.add_argument("--report-only", action="store_true", help="only summarise the chunks already there")


def _improvement(rows: list[dict]) -> dict:
    pct = {o: [100 * (r["before"][o] - r["after"][o]) / r["before"][o] for r in rows] for o in OBJ}
    return {"improvement_pct": {o: mean_std(pct[o]) for o in OBJ},
            "improvement_median_pct": {o: float(np.median(pct[o])) if rows else float("nan") for o in OBJ}}


def _mission_summary(m: list[dict]) -> dict:
    s = {key: mean_std([x[key] for x in m]) for key in
         ("S1_arrival_s", "S2_mujoco_energy_J", "S3_executed_jerk_rms", "min_true_clearance_m",
          "mujoco_min_distance_m", "replans", "fallbacks", "fallback_frames")}
    s["contact_runs"] = sum(x["mujoco_contacts"] > 0 for x in m)
    s["within_limits_runs"] = sum(bool(x["within_limits"]) for x in m)
    s["arrived_runs"] = sum(bool(x["arrived"]) for x in m)
    s["max_splice_jump"] = {k: max(x["splice_jump"][k] for x in m) for k in ("q", "qd", "qdd", "qddd")}
    s["max_abs_qddd"] = float(max(max(x["max_abs_qddd"]) for x in m))
    s["max_abs_qddd_per_joint"] = np.max([x["max_abs_qddd"] for x in m], axis=0).tolist()
    return s


def summarise(chunks: list[dict]) -> dict:
    """Mean ± std over seeds of Table 3's rows, the mission and the nominal plan."""
    rows = [c["table3"] for c in chunks if c.get("table3")]
    ok = [r for r in rows if not r["fallback"] and r["before_feasible"]]  # the fair-baseline rule
    s: dict = {"num_seeds": len(chunks), "num_with_replan": len(rows), "num_used": len(ok),
               "num_before_feasible": sum(r["before_feasible"] for r in rows),
               "left_out_no_feasible_baseline": [c["seed"] for c in chunks
                                                 if c.get("table3") and not c["table3"]["before_feasible"]],
               "baseline_rules": {rule: sum(r.get("before_rule") == rule for r in ok)
                                  for rule in sorted({str(r.get("before_rule")) for r in ok})}}
    for part in ("before", "after"):
        s[part] = {o: mean_std([r[part][o] for r in ok]) for o in OBJ}
    s |= _improvement(ok)
    s["improvement_of_means_pct"] = {o: 100 * (s["before"][o][0] - s["after"][o][0]) / s["before"][o][0]
                                     if ok else float("nan") for o in OBJ}
    s["paper_improvement_pct"] = {o: 100 * (PAPER["before"][o] - PAPER["after"][o]) / PAPER["before"][o]
                                  for o in OBJ}
    s["rebuild_error_max"] = max((r["rebuild_error"] or 0.0) for r in rows) if rows else None
    s["mission"] = _mission_summary([c["mission"] for c in chunks])
    n = [c["nominal"] for c in chunks]
    s["nominal"] = {key: mean_std([x[key] for x in n]) for key in ("S1", "S2_mujoco", "S3", "mujoco_min_distance_m")}
    s["nominal"]["contact_runs"] = sum(x["mujoco_contacts"] > 0 for x in n)
    s["wall_s_per_run"] = mean_std([c["run_wall_s"] for c in chunks[1:]] or [chunks[0]["run_wall_s"]])
    return s


def _markdown_problem(s: dict, cmd: str, cfg: dict, label: str) -> list[str]:
    b, a, imp = s["before"], s["after"], s["improvement_pct"]
    P, pimp, med, of_means = PAPER, s["paper_improvement_pct"], s["improvement_median_pct"], s["improvement_of_means_pct"]
    return [
        "# Table 3: before vs after optimisation (paper task)", "",
        f"Command: `{cmd}`", "",
        f"Seeds: {s['num_seeds']} (paper_task(seed=s), key PRNGKey(s)); {s['num_used']} runs adopted an optimised plan "
        "and are used below, each at its first frame whose re-plan found a feasible plan (fallback stops "
        f"before it have no optimised plan to compare). Optimiser {label} with {cfg['num_particles']} particles, "
        f"archive {cfg['archive_size']}, {cfg['num_iterations']} iterations per re-plan, "
        f"{cfg['num_segments']} quintic segments, KF forecast {cfg['horizon']} s on {cfg['horizon_points']} "
        f"points, {cfg['num_frames']} frames at {cfg['frame_rate']:.0f} Hz (small sizes: compile time "
        "dominates on 2 CPU cores; the loop's own defaults are larger). Mean ± std (sample std) over seeds; "
        "the mission's S1 averages the runs that reached the goal within the run "
        f"({cfg['num_frames'] / cfg['frame_rate']:.1f} s).", "",
        "## The re-planning problem at the first re-plan", "",
        "| | S1 time (s) | S2 energy (J) | S3 jerk (rad/s³) | paper S1 | paper S2 | paper S3 |",
        "|---|---|---|---|---|---|---|",
        f"| before (reference plan) | {fmt(*b['S1'][:2])} | {fmt(*b['S2'][:2])} | {fmt(*b['S3'][:2])} "
        f"| {P['before']['S1']} | {P['before']['S2']} | {P['before']['S3']} |",
        f"| after ({label}'s chosen plan) | {fmt(*a['S1'][:2])} | {fmt(*a['S2'][:2])} | {fmt(*a['S3'][:2])} "
        f"| {P['after']['S1']} | {P['after']['S2']} | {P['after']['S3']} |",
        f"| improvement per seed (%) | {fmt(*imp['S1'][:2], 1)} | {fmt(*imp['S2'][:2], 1)} | {fmt(*imp['S3'][:2], 1)} "
        f"| {pimp['S1']:.1f} | {pimp['S2']:.1f} | {pimp['S3']:.1f} |",
        f"| median improvement per seed (%) | {med['S1']:.1f} | {med['S2']:.1f} | {med['S3']:.1f} | | | |",
        f"| improvement of the means (%) | {of_means['S1']:.1f} | {of_means['S2']:.1f} | {of_means['S3']:.1f} | | | |",
        "",
        f"Baseline rule (`experiments/table3.py: baseline`): the first feasible lifted-via reference plan, "
        f"else the first feasible structured seed row of the loop, else none (left out). Used: "
        f"{', '.join(f'{k} {v}' for k, v in s['baseline_rules'].items()) or 'none'}; left out for having no "
        f"feasible baseline: {', '.join(f'seed {x}' for x in s['left_out_no_feasible_baseline']) or 'none'}. "
        f"Rebuild check: the problem rebuilt from the trace scores the executed decision vector within "
        f"{s['rebuild_error_max']:.2e} of the objectives the loop recorded.", "",
    ]


def _markdown_mission(s: dict, label: str) -> list[str]:
    mi, no, n = s["mission"], s["nominal"], s["num_seeds"]
    jump = mi["max_splice_jump"]
    return [
        "## The executed whole mission (extra columns)", "",
        "| | S1 arrival (s) | S2 MuJoCo energy (J) | S3 RMS jerk (rad/s³) | runs with MuJoCo contacts | "
        "min distance (mm, MuJoCo) |",
        "|---|---|---|---|---|---|",
        f"| nominal plan, no avoidance | {fmt(*no['S1'][:2])} | {fmt(*no['S2_mujoco'][:2])} | {fmt(*no['S3'][:2])} "
        f"| {no['contact_runs']} / {n} | {fmt_mm(no['mujoco_min_distance_m'])} |",
        f"| closed loop (KF + {label}) | {fmt(*mi['S1_arrival_s'][:2])} ({mi['arrived_runs']} / {n} arrived) "
        f"| {fmt(*mi['S2_mujoco_energy_J'][:2])} | {fmt(*mi['S3_executed_jerk_rms'][:2])} | {mi['contact_runs']} / {n} "
        f"| {fmt_mm(mi['mujoco_min_distance_m'])} |",
        "",
        f"Closed loop: arrived at the goal in {mi['arrived_runs']} / {n} runs; every 1 kHz sample within "
        f"Table 1/2 limits in {mi['within_limits_runs']} / {n} runs (max |qddd| over all runs and joints "
        f"{mi['max_abs_qddd']:.3f} rad/s³; per joint "
        f"{' / '.join(f'{v:.2f}' for v in mi['max_abs_qddd_per_joint'])} rad/s³ against the paper's 5.784); re-plans per run {fmt(*mi['replans'][:2])}, fallback stops "
        f"{fmt(*mi['fallbacks'][:2])} (frames in a fallback stop {fmt(*mi['fallback_frames'][:2])}); largest jump at a splice: q {jump['q']:.1e} rad, "
        f"qd {jump['qd']:.1e} rad/s, qdd {jump['qdd']:.1e} rad/s², qddd {jump['qddd']:.1f} rad/s³ "
        "(a quintic spline is C2: the jerk jumps; `ReplanParams.jerk_jump` bounds it, off by default); "
        f"min true clearance (frame rate, envelope) {fmt_mm(mi['min_true_clearance_m'])} mm.",
        "",
    ]


def _markdown_not_met(s: dict) -> list[str]:
    mi, n = s["mission"], s["num_seeds"]
    problems = []
    if mi["contact_runs"]:
        problems.append(f"MuJoCo found robot-obstacle contacts in {mi['contact_runs']} of {n} runs")
    if mi["within_limits_runs"] < n:
        problems.append(f"{n - mi['within_limits_runs']} of {n} runs left the Table 1/2 limits somewhere (1 kHz check)")
    if mi["arrived_runs"] < n:
        problems.append(f"{n - mi['arrived_runs']} of {n} runs did not reach the goal within the run")
    if not problems:
        return []
    return ["**Not yet met (at these optimiser sizes and this version of the loop):** " + "; ".join(problems)
            + ". Issue 6 asks for zero contacts and every sample within the limits over 20 seeds; these rows "
            "are reported as measured, not tuned.", ""]


def markdown(s: dict, cmd: str, cfg: dict) -> str:
    """The summary tables of :func:`summarise` beside the paper's numbers (markdown)."""
    label = moo.LABELS[cfg["optimizer"]]
    return "\n".join(_markdown_problem(s, cmd, cfg, label) + _markdown_mission(s, label)
                     + _markdown_not_met(s)) + "\n"


WHY = """## Why these numbers differ from the paper's

The paper's Table 3 scores one whole pick task (18.26 s before, 12.73 s after); ours scores the
re-planning problem at the first re-plan of a closed-loop run, so S1 is the time *remaining* from
that instant to the goal and S2, S3 cover that remainder only. The differences, without tuning to
the paper:

* **Dynamics parameters.** S2 uses the URDF inertials (`irb120_3_58_macro.xacro`: 11.9 kg moving
  mass, no payload, no motor/gear losses or friction) through MJX; the paper's numbers imply its own
  (unstated) model. Energy is |tau . qd| integrated, so it scales with these masses and with how much
  of the move fights gravity.
* **Work-object frame.** The paper's task points are not reachable in the base frame; we read them
  in a work object at (0.30, -0.28, 0.25) m with the tool pointing down (`jaxplan.scenarios.PAPER_WOBJ`),
  so the joint-space move (and therefore every objective) is ours, not the paper's.
* **Shorter moves.** The re-plan starts mid-motion, with part of the move already done, and our
  limit-derived durations at 0.9 x the Table 2 rates give seconds, not the paper's ~12-18 s.
* **The "before" plan.** The paper does not say what its non-optimised trajectory is; ours is
  the `baseline` rule of `experiments/table3.py`: `jaxplan.planner.reference_plan` (first
  feasible lifted-via plan with a safety factor on the limit-derived durations), else the first
  feasible of the loop's structured seed rows; a problem with neither is left out and named. It
  is a stronger baseline in time than an arbitrary slow plan and weaker in jerk than a carefully
  smoothed one, and always feasible where it is compared. The improvement percentages therefore measure
  R2SMMOPSO against that rule, with small optimiser sizes (see above).
* **The chosen plan.** After optimisation we execute the archive member nearest the ideal point
  (normalised Tchebycheff with the loop's `choice_weights`, by default (2, 1, 1): time counts
  twice), which trades the three objectives; the paper does not state its choice rule.
"""


def per_seed_markdown(chunks: list[dict]) -> str:
    L = ["## Per seed", "",
         "| seed | first re-plan (s) | before S1 / S2 / S3 | after S1 / S2 / S3 | reference feasible | "
         "re-plans | fallbacks | arrived | MuJoCo contact samples | MuJoCo min distance (mm) |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for c in chunks:
        t3, m = c.get("table3"), c["mission"]
        if t3:
            b = " / ".join(f"{t3['before'][o]:.2f}" for o in OBJ)
            a = " / ".join(f"{t3['after'][o]:.2f}" for o in OBJ)
            first, feas = f"{t3['t']:.2f}", str(t3["before_feasible"])
        else:
            b = a = first = feas = "-"
        L.append(f"| {c['seed']} | {first} | {b} | {a} | {feas} | {m['replans']} | {m['fallbacks']} | "
                 f"{m['arrived']} | {m['mujoco_contacts']} | {m['mujoco_min_distance_m'] * 1e3:.0f} |")
    return "\n".join(L) + "\n\n"


def _computed(seed: int, cfg, args, where: str) -> dict:
    chunk = seed_chunk(seed, cfg, args)
    t3, m = chunk["table3"], chunk["mission"]
    log("table3", f"seed {seed} ({where}) run {chunk['run_wall_s']:.0f} s: replans {m['replans']}, "
        f"contacts {m['mujoco_contacts']}, " + (f"before {t3['before']} after {t3['after']}" if t3 else "no re-plan"))
    return chunk


def _chunks_of(args, cfg, cfg_d, out: Path, seeds: list[int]) -> list[dict]:
    """Every seed's chunk, reused or computed (with --report-only only those already there)."""
    chunks, progress = [], Progress("table3", len(seeds), unit="seeds", quiet=args.report_only)
    for i, s in enumerate(seeds):
        path = out / f"seed_{s:03d}.json"
        if args.report_only:
            chunk = _chunks.load(path, cfg_d, s, tag="table3", sources=SOURCES)
        else:
            chunk = _chunks.load_or_compute(path, cfg_d, s, lambda: _computed(s, cfg, args, f"{i + 1}/{len(seeds)}"),
                                            tag="table3", on_reuse=progress.skip, sources=SOURCES)
        if chunk is not None:
            chunks.append(chunk)
        progress(i + 1)
    if not chunks:
        raise ValueError(f"no chunks in {out} for seeds {seeds[0]}..{seeds[-1]} with this config")
    return chunks


def table_json(chunks: list[dict], s: dict, cmd: str, cfg_d: dict, seed0: int) -> dict:
    """``results/table3.json``: every seed's before/after and the improvements (machine-readable)."""
    per_seed = []
    for c in chunks:
        t3, m = c.get("table3"), c["mission"]
        row = {"seed": c["seed"], "arrived": m["arrived"], "S1_arrival_s": m["S1_arrival_s"],
               "mujoco_contacts": m["mujoco_contacts"], "max_abs_qddd": m["max_abs_qddd"],
               "replans": m["replans"], "fallbacks": m["fallbacks"]}
        if t3:
            row |= {k: t3[k] for k in ("frame", "t", "before", "after", "before_feasible", "before_rule")}
            row["used"] = bool(t3["before_feasible"] and not t3["fallback"])
        per_seed.append(row)
    return {"command": cmd, "per_seed": per_seed,
            "improvement_of_means_pct": s["improvement_of_means_pct"],
            "improvement_median_pct": s["improvement_median_pct"],
            "improvement_pct_mean_std_n": s["improvement_pct"],
            "before": s["before"], "after": s["after"], "num_used": s["num_used"],
            "left_out_no_feasible_baseline": s["left_out_no_feasible_baseline"],
            "max_abs_qddd_per_joint": s["mission"]["max_abs_qddd_per_joint"], "paper_max_abs_qddd": 5.784,
            "paper": PAPER, "provenance": provenance.metadata(cfg_d, seed0)}


def _print(summary: dict) -> None:
    b, a, imp = summary["before"], summary["after"], summary["improvement_pct"]
    print(f"Table 3 over {summary['num_used']} seeds (mean ± std):")
    for o in OBJ:
        print(f"  {o}: before {fmt(*b[o][:2])}  after {fmt(*a[o][:2])}  improvement {fmt(*imp[o][:2], 1)} %"
              f"  (paper {PAPER['before'][o]} -> {PAPER['after'][o]}, {summary['paper_improvement_pct'][o]:.1f} %)")
    mi = summary["mission"]
    print(f"  mission: arrival {fmt(*mi['S1_arrival_s'][:2])} s, energy {fmt(*mi['S2_mujoco_energy_J'][:2])} J, "
          f"jerk {fmt(*mi['S3_executed_jerk_rms'][:2])}, contact runs {mi['contact_runs']}/{summary['num_seeds']}")


def check_arguments(args) -> None:
    """Check every option before any work (compile, runs).

    Raises:
        ValueError: naming the option, its value and what is allowed: the loop's options
            (:func:`experiments._loop_study.check_loop_arguments`); --out a writable folder (not
            an existing file) where summary.json is not a folder; --md and --json ('' = none)
            file paths in writable folders.
    """
    check_loop_arguments(args)
    out = _args.out_dir("--out", args.out)
    _args.out_file("--out", out / "summary.json")
    if args.md:
        _args.out_file("--md", args.md)
    if args.json:
        _args.out_file("--json", args.json)


def run(args) -> int:
    check_arguments(args)
    start()
    cfg = loop_config(args)
    cfg_d = config_dict(cfg)
    out = Path(args.out)
    chunks = _chunks_of(args, cfg, cfg_d, out, list(range(args.seed0, args.seed0 + args.seeds)))
    summary = summarise(chunks)
    cmd = command_line("table3", args)
    provenance.write_json(out / "summary.json", {"summary": summary, "paper": PAPER, "command": cmd,
                                                 "provenance": provenance.metadata(cfg_d, args.seed0)})
    if args.json:
        provenance.write_json(args.json, table_json(chunks, summary, cmd, cfg_d, args.seed0))
    if args.md:
        provenance.write_text(args.md, markdown(summary, cmd, cfg_d) + WHY + "\n" + per_seed_markdown(chunks))
    _print(summary)
    return 0


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["table3", *sys.argv[1:]]))
