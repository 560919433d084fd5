"""Table 3: S1, S2, S3 before and after optimisation on the paper's task, over many seeds.

For every seed the paper's task (jaxplan.scenarios.paper_task(seed=s): one obstacle crossing
the nominal path mid-motion, seeds change its direction and speed and the camera noise) runs
through the closed loop (jaxplan.realtime.run, KF + R2SMMOPSO by default). At the first frame
that adopts a new plan (re-plan or fallback) the re-planning problem of that frame is rebuilt
from the trace (the robot's state, the recorded KF forecast, the goal, the obstacle radius) and
scored twice (the first frame whose re-plan found a feasible plan; a fallback stop before it
has no optimised plan to compare and is only counted):

  before  jaxplan.planner.reference_plan(problem): the non-optimised reference plan (lifted
          vias, limit-derived durations with a safety factor, first feasible candidate);
  after   jaxplan.planner.evaluate(problem, chosen_x): the plan R2SMMOPSO chose and executed.

Improvement = (before - after) / before per objective. Extra columns: the executed whole
mission (arrival time, MuJoCo energy by mj_inverse, RMS jerk of the executed motion, MuJoCo
contacts and minimum distance, dense limit check, splice continuity), and the nominal plan (no
avoidance) played in MuJoCo. Per-seed chunks in --out/seed_NNN.json are skipped when present
with the same config (resume); --md writes the summary beside the paper's numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxplan import objectives, planner, provenance, realtime, scenarios, sim  # noqa: E402
from jaxplan import trajectory as tr  # noqa: E402
from jaxplan.robot import irb120  # noqa: E402

# seed paper Table 3 (reference/irb120.md)
PAPER = {"before": {"S1": 18.26, "S2": 985.48, "S3": 7.27}, "after": {"S1": 12.73, "S2": 687.29, "S3": 2.61}}
OBJ = ("S1", "S2", "S3")


# ------------------------------------------------------------------ shared with fig8/fig9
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


def loop_config(args, *, optimizer: str = "r2smmopso", prediction: str = "kf") -> realtime.Config:
    """The :class:`jaxplan.realtime.Config` of the command line (every size passed explicitly)."""
    if args.seeds < 1 or args.frames < 2:
        raise ValueError("--seeds must be >= 1 and --frames >= 2")
    return realtime.Config(
        optimizer=optimizer, prediction=prediction, frame_rate=30.0, num_frames=args.frames,
        horizon=args.horizon, horizon_points=args.horizon_points, num_particles=args.particles,
        archive_size=args.archive, num_iterations=args.iterations, num_segments=args.segments,
        num_samples=args.samples, t_min=0.15, warm_start=True)  # margins, noise, decays: Config's defaults


def enable_compile_cache() -> None:
    """Persist XLA compilations across processes (table3, fig8, fig9 and resumed runs share them).

    Folder: ``$JAXPLAN_COMPILE_CACHE`` or ``~/.cache/jaxplan/xla``; set it to ``off`` to disable.
    """
    import os  # noqa: PLC0415

    where = os.environ.get("JAXPLAN_COMPILE_CACHE", os.path.expanduser("~/.cache/jaxplan/xla"))
    if where == "off":
        return
    jax.config.update("jax_compilation_cache_dir", where)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def source_digest() -> str:
    """SHA-256 (first 16 hex) of the jaxplan sources as imported (the commit may be -dirty).

    ``jaxplan/cli.py`` is left out: it only registers and dispatches subcommands (adding one must
    not invalidate every finished chunk)."""
    import hashlib  # noqa: PLC0415

    root = Path(jaxplan.__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        if f.relative_to(root).as_posix() == "cli.py":
            continue
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


_SOURCE_DIGEST = source_digest()


_GIT_COMMIT = provenance.git_commit()  # at import, like the digest: a commit made mid-run must not relabel chunks


def chunk_provenance(cfg_d: dict, seed: int) -> dict:
    """:func:`jaxplan.provenance.metadata` plus the digest of the jaxplan sources imported (and the
    commit as it was when they were imported)."""
    return provenance.metadata(cfg_d, seed) | {"jaxplan_source_sha256_16": _SOURCE_DIGEST,
                                               "git_commit": _GIT_COMMIT}


def config_dict(cfg: realtime.Config) -> dict:
    return provenance.to_jsonable(cfg)


def log(tag: str, msg: str) -> None:
    print(f"[{tag} {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def executed_jerk_rms(t, qddd, t_end) -> float:
    """S3 (eq. 13) of an executed motion: ``sum_j sqrt(1/T int_0^T qddd_j^2 dt)`` on samples."""
    keep = t <= t_end + 1e-12
    t, j = t[keep], qddd[keep]
    if t.size < 2:
        return float("nan")
    return float(np.sum(np.sqrt(np.trapezoid(j * j, t, axis=0) / (t[-1] - t[0]))))


def splice_jumps(trace) -> dict:
    """Largest jump of q, qd, qdd where a new plan was adopted (old plan vs new plan at t_k)."""
    f = trace.frames
    ev = np.flatnonzero(np.asarray(f.replanned) | np.asarray(f.fallback))
    out = {"q": 0.0, "qd": 0.0, "qdd": 0.0}
    for k in ev:
        if k == 0:
            continue
        tk = jnp.asarray([float(np.asarray(f.t)[k])])
        old = tr.Plan(jnp.asarray(f.plan_coeffs[k - 1]), jnp.asarray(f.plan_durations[k - 1]))
        new = tr.Plan(jnp.asarray(f.plan_coeffs[k]), jnp.asarray(f.plan_durations[k]))
        so = tr.sample(old, tk - f.plan_t0[k - 1])
        sn = tr.sample(new, tk - f.plan_t0[k])
        for name, a, b in zip(("q", "qd", "qdd"), so, sn):
            out[name] = max(out[name], float(np.max(np.abs(np.asarray(a) - np.asarray(b)))))
    return out


def mission_metrics(trace, scenario, *, sim_rate: float = 1000.0) -> dict:
    """Whole-mission numbers of one (unbatched) trace, MuJoCo check included."""
    f = trace.frames
    arrival = trace.arrival_time()
    t, q, qd, qdd, qddd = trace.executed(sim_rate)
    t_end = arrival if np.isfinite(arrival) else float(t[-1])
    rep = sim.validate(sim.Trajectory(t, q, qd, qdd, qddd), scenario, rate_hz=sim_rate)
    replanned = np.asarray(f.replanned)
    fallback = np.asarray(f.fallback)
    ev = np.flatnonzero(replanned | fallback)
    return {
        "arrived": bool(np.isfinite(arrival)),
        "S1_arrival_s": float(arrival),
        "S2_mujoco_energy_J": rep.energy_J,
        "S3_executed_jerk_rms": executed_jerk_rms(t, qddd, t_end),
        "mujoco_contacts": rep.contacts,
        "mujoco_contact_pairs": rep.contact_pairs,
        "mujoco_min_distance_m": rep.min_distance,
        "min_true_clearance_m": float(np.min(np.asarray(f.true_clearance))),
        "min_predicted_clearance_m": float(np.min(np.asarray(f.predicted_clearance))),
        "within_limits": rep.within_limits,
        "max_abs_qddd": rep.max_abs_qddd.tolist(),
        "replans": int(replanned.sum()),
        "fallbacks": int(fallback.sum()),
        "triggered_frames": int(np.asarray(f.triggered).sum()),
        "first_event_frame": int(ev[0]) if ev.size else None,
        "first_event_t": float(np.asarray(f.t)[ev[0]]) if ev.size else None,
        "splice_jump": splice_jumps(trace),
    }


def read_chunk(path: Path, cfg_dict: dict) -> dict | None:
    """A chunk written by an earlier run with the same config *and* the same jaxplan sources
    (:func:`source_digest`), or None (then it is recomputed): a code change invalidates chunks."""
    old = provenance.read_json(path)
    if old is None or old.get("provenance", {}).get("config") != provenance.to_jsonable(cfg_dict):
        return None
    if old["provenance"].get("jaxplan_source_sha256_16") != _SOURCE_DIGEST:
        return None
    return old


def command_line(name: str, args) -> str:
    """The full command that reproduces a result: every option written out (``--report-only``,
    which only re-reads chunks, is left out: the command shown recomputes what is missing)."""
    parts = [f"jaxplan {name}"]
    for k, v in sorted(vars(args).items()):
        if k in ("command", "_run", "report_only") or v is None or v is False:
            continue
        flag = "--" + k.replace("_", "-")
        parts.append(flag if v is True else f"{flag} {v}" if v != "" else f"{flag} ''")
    return " ".join(parts)


def mean_std(values) -> tuple[float, float, int]:
    v = np.asarray([np.nan if x is None else x for x in values], float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan"), 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size)


def fmt(m: float, s: float, digits: int = 2) -> str:
    if not np.isfinite(m):
        return "n/a"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


# ------------------------------------------------------------------ table 3 itself
def replan_problem_at(trace, scenario, cfg: realtime.Config, k: int, robot=None) -> planner.ReplanProblem:
    """The re-planning problem the loop solved at frame ``k``, rebuilt from the trace.

    Mirrors ``realtime._frame_step`` step 6: the template problem of the scenario
    (``realtime._template_problem``), the state at frame ``k``, the recorded forecast
    (``forecast_means``/``forecast_sigma`` on lead times ``linspace(0, horizon, horizon_points)``),
    the obstacle mask (obstacle seen by frame ``k`` and finite forecast) and the duration box
    ``realtime._duration_upper``. The caller checks the rebuild: ``evaluate(problem,
    chosen_x[k])`` must equal the recorded ``chosen_F[k]``.
    """
    robot = irb120(scenario.q_start.dtype) if robot is None else robot
    f = trace.frames
    dtype = robot.dtype
    template = realtime._template_problem(robot, scenario, cfg, scenario.num_obstacles)
    lead = jnp.linspace(0.0, cfg.horizon, cfg.horizon_points).astype(dtype)
    z = np.asarray(f.z[: k + 1])
    started = np.isfinite(z).all(axis=-1).any(axis=0)
    means = jnp.asarray(f.forecast_means[k], dtype)
    ok = started & np.asarray(scenario.obstacle_mask) & np.isfinite(np.asarray(means)).all(axis=(-2, -1))
    fc = planner.Forecast(times=lead, means=means, sigma=jnp.asarray(f.forecast_sigma[k], dtype),
                          radius=scenario.obstacle_radius.astype(dtype), mask=jnp.asarray(ok))
    q, qd, qdd = (jnp.asarray(x[k], dtype) for x in (f.q, f.qd, f.qdd))
    K = cfg.num_segments
    t_hi = realtime._duration_upper(robot, q, scenario.q_goal, cfg.t_min, K)
    upper = template.upper.at[-K:].set(t_hi)
    return dataclasses.replace(template, q0=q, qd0=qd, qdd0=qdd, qg=scenario.q_goal.astype(dtype),
                               forecast=fc, upper=upper)


def _nominal(scenario, cfg, robot, sim_rate) -> dict:
    plan = realtime.initial_plan(robot, scenario, cfg)
    rep = sim.validate(plan, scenario, rate_hz=sim_rate)
    return {"S1": float(plan.duration), "S2_mujoco": rep.energy_J, "S3": float(objectives.jerk_rms(plan)),
            "mujoco_contacts": rep.contacts, "mujoco_min_distance_m": rep.min_distance}


def seed_chunk(seed: int, cfg: realtime.Config, args) -> dict:
    robot = irb120(jnp.float64)
    sc = scenarios.paper_task(seed=seed, robot=robot)
    t0 = time.perf_counter()
    trace = realtime.run(jax.random.PRNGKey(seed), sc, cfg, robot=robot)
    jax.block_until_ready(trace.frames.t)
    wall = time.perf_counter() - t0
    out = {"seed": seed, "run_wall_s": wall, "mission": mission_metrics(trace, sc, sim_rate=args.sim_rate),
           "nominal": _nominal(sc, cfg, robot, args.sim_rate)}
    # the first frame that adopted an *optimised* plan (a fallback stop has no optimised plan)
    adopted = np.flatnonzero(np.asarray(trace.frames.replanned))
    k = int(adopted[0]) if adopted.size else None
    if k is None:
        out["table3"] = None
        return out
    f = trace.frames
    if hasattr(realtime, "problem_at"):  # the loop's own rebuild, where present
        problem = realtime.problem_at(trace, sc, cfg, k, robot=robot)
    else:
        problem = replan_problem_at(trace, sc, cfg, k, robot)
    x_ref, info = planner.reference_plan(problem)
    F_after, V_after = planner.evaluate(problem, jnp.asarray(f.chosen_x[k]))
    F_rec = np.asarray(f.chosen_F[k], float)
    out["table3"] = {
        "frame": k, "t": float(np.asarray(f.t)[k]), "fallback": bool(np.asarray(f.fallback)[k]),
        "before": dict(zip(OBJ, map(float, info["F"]))), "before_feasible": info["feasible"],
        "before_lift": info["lift"], "before_safety": info["safety"],
        "after": dict(zip(OBJ, map(float, np.asarray(F_after)))), "after_violation": float(V_after),
        "rebuild_error": float(np.max(np.abs(np.asarray(F_after) - F_rec))) if np.all(np.isfinite(F_rec)) else None,
    }
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_loop_arguments(p)
    p.add_argument("--out", default="results/table3", help="folder of the per-seed chunks and summary.json")
    p.add_argument("--md", default="results/table3.md", help="markdown summary to write ('' = none)")
    p.add_argument("--report-only", action="store_true", help="only summarise the chunks already there")


def summarise(chunks: list[dict]) -> dict:
    rows = [c["table3"] for c in chunks if c.get("table3")]
    ok = [r for r in rows if not r["fallback"]]
    s: dict = {"num_seeds": len(chunks), "num_with_replan": len(rows), "num_used": len(ok),
               "num_before_feasible": sum(r["before_feasible"] for r in ok)}
    for part in ("before", "after"):
        s[part] = {o: mean_std([r[part][o] for r in ok]) for o in OBJ}
    s["improvement_pct"] = {o: mean_std([100 * (r["before"][o] - r["after"][o]) / r["before"][o] for r in ok])
                            for o in OBJ}
    s["improvement_median_pct"] = {o: float(np.median([100 * (r["before"][o] - r["after"][o]) / r["before"][o]
                                                       for r in ok])) if ok else float("nan") for o in OBJ}
    s["improvement_of_means_pct"] = {o: 100 * (s["before"][o][0] - s["after"][o][0]) / s["before"][o][0]
                                     for o in OBJ}
    s["paper_improvement_pct"] = {o: 100 * (PAPER["before"][o] - PAPER["after"][o]) / PAPER["before"][o]
                                  for o in OBJ}
    s["rebuild_error_max"] = max((r["rebuild_error"] or 0.0) for r in rows) if rows else None
    m = [c["mission"] for c in chunks]
    s["mission"] = {key: mean_std([x[key] for x in m]) for key in
                    ("S1_arrival_s", "S2_mujoco_energy_J", "S3_executed_jerk_rms", "min_true_clearance_m",
                     "mujoco_min_distance_m", "replans", "fallbacks")}
    s["mission"]["contact_runs"] = sum(x["mujoco_contacts"] > 0 for x in m)
    s["mission"]["within_limits_runs"] = sum(bool(x["within_limits"]) for x in m)
    s["mission"]["arrived_runs"] = sum(bool(x["arrived"]) for x in m)
    s["mission"]["max_splice_jump"] = {k: max(x["splice_jump"][k] for x in m) for k in ("q", "qd", "qdd")}
    s["mission"]["max_abs_qddd"] = float(max(max(x["max_abs_qddd"]) for x in m))
    n = [c["nominal"] for c in chunks]
    s["nominal"] = {key: mean_std([x[key] for x in n]) for key in ("S1", "S2_mujoco", "S3", "mujoco_min_distance_m")}
    s["nominal"]["contact_runs"] = sum(x["mujoco_contacts"] > 0 for x in n)
    s["wall_s_per_run"] = mean_std([c["run_wall_s"] for c in chunks[1:]] or [chunks[0]["run_wall_s"]])
    return s


def markdown(s: dict, cmd: str, cfg: dict) -> str:
    b, a, imp = s["before"], s["after"], s["improvement_pct"]
    P, pimp = PAPER, s["paper_improvement_pct"]
    mi, no = s["mission"], s["nominal"]
    n = s["num_seeds"]
    lines = [
        "# Table 3: before vs after optimisation (paper task)", "",
        f"Command: `{cmd}`", "",
        f"Seeds: {n} (paper_task(seed=s), key PRNGKey(s)); {s['num_used']} runs adopted an optimised plan "
        "and are used below, each at its first frame whose re-plan found a feasible plan (fallback stops "
        f"before it have no optimised plan to compare). Optimiser R2SMMOPSO with {cfg['num_particles']} particles, "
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
        f"| after (R2SMMOPSO's chosen plan) | {fmt(*a['S1'][:2])} | {fmt(*a['S2'][:2])} | {fmt(*a['S3'][:2])} "
        f"| {P['after']['S1']} | {P['after']['S2']} | {P['after']['S3']} |",
        f"| improvement per seed (%) | {fmt(*imp['S1'][:2], 1)} | {fmt(*imp['S2'][:2], 1)} | {fmt(*imp['S3'][:2], 1)} "
        f"| {pimp['S1']:.1f} | {pimp['S2']:.1f} | {pimp['S3']:.1f} |",
        f"| median improvement per seed (%) | {s['improvement_median_pct']['S1']:.1f} | "
        f"{s['improvement_median_pct']['S2']:.1f} | {s['improvement_median_pct']['S3']:.1f} | | | |",
        f"| improvement of the means (%) | {s['improvement_of_means_pct']['S1']:.1f} | "
        f"{s['improvement_of_means_pct']['S2']:.1f} | {s['improvement_of_means_pct']['S3']:.1f} | | | |",
        "",
        f"The reference plan was feasible in {s['num_before_feasible']} of {s['num_used']} problems. "
        f"Rebuild check: the problem rebuilt from the trace scores the executed decision vector within "
        f"{s['rebuild_error_max']:.2e} of the objectives the loop recorded.", "",
        "## The executed whole mission (extra columns)", "",
        "| | S1 arrival (s) | S2 MuJoCo energy (J) | S3 RMS jerk (rad/s³) | runs with MuJoCo contacts | "
        "min distance (mm, MuJoCo) |",
        "|---|---|---|---|---|---|",
        f"| nominal plan, no avoidance | {fmt(*no['S1'][:2])} | {fmt(*no['S2_mujoco'][:2])} | {fmt(*no['S3'][:2])} "
        f"| {no['contact_runs']} / {n} | {fmt(no['mujoco_min_distance_m'][0] * 1e3, no['mujoco_min_distance_m'][1] * 1e3, 0)} |",
        f"| closed loop (KF + R2SMMOPSO) | {fmt(*mi['S1_arrival_s'][:2])} ({mi['arrived_runs']} / {n} arrived) | {fmt(*mi['S2_mujoco_energy_J'][:2])} "
        f"| {fmt(*mi['S3_executed_jerk_rms'][:2])} | {mi['contact_runs']} / {n} "
        f"| {fmt(mi['mujoco_min_distance_m'][0] * 1e3, mi['mujoco_min_distance_m'][1] * 1e3, 0)} |",
        "",
        f"Closed loop: arrived at the goal in {mi['arrived_runs']} / {n} runs; every 1 kHz sample within "
        f"Table 1/2 limits in {mi['within_limits_runs']} / {n} runs (max |qddd| over all runs and joints "
        f"{mi['max_abs_qddd']:.3f} rad/s³); re-plans per run {fmt(*mi['replans'][:2])}, fallback stops "
        f"{fmt(*mi['fallbacks'][:2])}; largest jump at a splice: q {mi['max_splice_jump']['q']:.1e} rad, "
        f"qd {mi['max_splice_jump']['qd']:.1e} rad/s, qdd {mi['max_splice_jump']['qdd']:.1e} rad/s²; "
        f"min true clearance (frame rate, envelope) {fmt(mi['min_true_clearance_m'][0] * 1e3, mi['min_true_clearance_m'][1] * 1e3, 0)} mm.",
        "",
    ]
    problems = []
    if mi["contact_runs"]:
        problems.append(f"MuJoCo found robot-obstacle contacts in {mi['contact_runs']} of {n} runs")
    if mi["within_limits_runs"] < n:
        problems.append(f"{n - mi['within_limits_runs']} of {n} runs left the Table 1/2 limits somewhere (1 kHz check)")
    if mi["arrived_runs"] < n:
        problems.append(f"{n - mi['arrived_runs']} of {n} runs did not reach the goal within the run")
    if problems:
        lines += ["**Not yet met (at these optimiser sizes and this version of the loop):** " + "; ".join(problems)
                  + ". Issue 6 asks for zero contacts and every sample within the limits over 20 seeds; these rows "
                  "are reported as measured, not tuned.", ""]
    return "\n".join(lines) + "\n"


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
  `jaxplan.planner.reference_plan` (first feasible lifted-via plan with a safety factor on the
  limit-derived durations), which is a stronger baseline in time than an arbitrary slow plan and
  weaker in jerk than a carefully smoothed one. The improvement percentages therefore measure
  R2SMMOPSO against that rule, with small optimiser sizes (see above).
* **The chosen plan.** After optimisation we execute the archive member nearest the ideal point
  (normalised Tchebycheff, equal weights), which trades the three objectives; the paper does not
  state its choice rule.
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


def run(args) -> int:
    enable_compile_cache()
    cfg = loop_config(args)
    cfg_d = config_dict(cfg)
    out = Path(args.out)
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    chunks = []
    for i, s in enumerate(seeds):
        path = out / f"seed_{s:03d}.json"
        chunk = read_chunk(path, cfg_d)
        if chunk is None:
            if args.report_only:
                continue
            t0 = time.perf_counter()
            chunk = seed_chunk(s, cfg, args)
            chunk["provenance"] = chunk_provenance(cfg_d, s)
            provenance.write_json(path, chunk)
            t3 = chunk["table3"]
            log("table3", f"seed {s} ({i + 1}/{len(seeds)}) {time.perf_counter() - t0:.0f} s: replans "
                f"{chunk['mission']['replans']}, contacts {chunk['mission']['mujoco_contacts']}, "
                + (f"before {t3['before']} after {t3['after']}" if t3 else "no re-plan"))
        else:
            log("table3", f"seed {s}: chunk present, skipped")
        chunks.append(chunk)
    if not chunks:
        raise ValueError(f"no chunks in {out} for seeds {seeds[0]}..{seeds[-1]} with this config")
    summary = summarise(chunks)
    cmd = command_line("table3", args)
    provenance.write_json(out / "summary.json", {"summary": summary, "paper": PAPER, "command": cmd,
                                                 "provenance": provenance.metadata(cfg_d, args.seed0)})
    if args.md:
        provenance.write_text(args.md, markdown(summary, cmd, cfg_d) + WHY + "\n" + per_seed_markdown(chunks))
    b, a, imp = summary["before"], summary["after"], summary["improvement_pct"]
    print(f"Table 3 over {summary['num_used']} seeds (mean ± std):")
    for o in OBJ:
        print(f"  {o}: before {fmt(*b[o][:2])}  after {fmt(*a[o][:2])}  improvement {fmt(*imp[o][:2], 1)} %"
              f"  (paper {PAPER['before'][o]} -> {PAPER['after'][o]}, {summary['paper_improvement_pct'][o]:.1f} %)")
    mi = summary["mission"]
    print(f"  mission: arrival {fmt(*mi['S1_arrival_s'][:2])} s, energy {fmt(*mi['S2_mujoco_energy_J'][:2])} J, "
          f"jerk {fmt(*mi['S3_executed_jerk_rms'][:2])}, contact runs {mi['contact_runs']}/{summary['num_seeds']}")
    return 0


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["table3", *sys.argv[1:]]))
