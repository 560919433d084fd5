"""Fig. 9: re-planning strategies compared on the same scenarios (paper task, same seeds).

Strategies (jaxplan.realtime.Config optimizer / prediction):

  kf+<optimiser>    Kalman forecast + each optimiser of jaxplan.moo.OPTIMIZERS (kf+r2smmopso
                    is the paper's strategy; then MMOPSO, MOPSO, NSGA-II)
  static+r2smmopso  no prediction: the obstacle held at its last measurement, + R2SMMOPSO

Every strategy runs paper_task(seed=s) with key PRNGKey(s) for the same seeds and the same
optimiser sizes. Per run: S1 (arrival time), S2 (MuJoCo energy, mj_inverse), S3 (RMS jerk of the
executed motion), MuJoCo robot-obstacle contacts and minimum distance, minimum true clearance
(envelope, every frame), re-plan and fallback counts, and the wall time of the jitted run
(the first run of a strategy in a process includes its compile and is left out of the
mean). Per-frame latency median/p95
comes from jaxplan.realtime.run_timed on --timed-seeds seeds per strategy (Python-driven frames,
its own compile). Chunks --out/<strategy>/seed_NNN.json are reused when their config, seed and
jaxplan sources match (resume). Writes --out/results.json, results.csv, fig9.png and --md.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax
import jax.numpy as jnp
import numpy as np

from experiments import _args, _chunks, plots
from experiments._log import Progress, log
from experiments._loop_study import (add_loop_arguments, check_loop_arguments, command_line, config_dict, fmt,
                                     fmt_mm, loop_config, mission_metrics, run_paper_task, start)
from jaxplan import metrics, moo, provenance, realtime, scenarios
from jaxplan.metrics import mean_std
from jaxplan.robot import irb120

# strategy -> (optimizer, prediction): every optimiser of the registry with the KF forecast, and
# the paper's optimiser without prediction
STRATEGIES = {f"kf+{name}": (name, "kf") for name in moo.OPTIMIZERS} | {"static+r2smmopso": ("r2smmopso", "static")}
METRICS = (  # key in a chunk's mission dict, label, scale
    ("S1_arrival_s", "S1 arrival time (s)", 1.0),
    ("S2_mujoco_energy_J", "S2 MuJoCo energy (J)", 1.0),
    ("S3_executed_jerk_rms", "S3 RMS jerk (rad/s³)", 1.0),
    ("collision", "MuJoCo collision rate", 1.0),
    ("min_true_clearance_m", "min true clearance (mm)", 1e3),
    ("mujoco_min_distance_m", "MuJoCo min distance (mm)", 1e3),
    ("replans", "re-plans per run", 1.0),
    ("fallbacks", "fallback stops per run", 1.0),
    ("ms_per_frame", "wall per frame, jitted run (ms)", 1.0),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_loop_arguments(p)
    p.add_argument("--strategies", default=",".join(STRATEGIES),
                   help=f"comma-separated subset of {list(STRATEGIES)}")
    p.add_argument("--timed-seeds", type=int, default=1,
                   help="seeds per strategy timed frame by frame with run_timed (0 = none)")
    p.add_argument("--out", default="results/fig9", help="output folder")
    p.add_argument("--md", default="results/fig9.md", help="markdown summary ('' = none)")
    p.add_argument("--report-only", action="store_true", help="only summarise the chunks already there")


def _strategies(arg: str) -> list[str]:
    names = [s for s in arg.split(",") if s]
    bad = [s for s in names if s not in STRATEGIES]
    if bad or not names:
        raise ValueError(f"--strategies must be a comma-separated subset of {list(STRATEGIES)}, got {arg!r}")
    return names


def _run_seed(seed: int, cfg, args, robot) -> dict:
    sc, trace, wall = run_paper_task(seed, cfg, robot)
    m = mission_metrics(trace, sc, sim_rate=args.sim_rate)
    m["collision"] = float(m["mujoco_contacts"] > 0)
    return {"seed": seed, "run_wall_s": wall, "mission": m}


def _timed(seed: int, cfg, robot) -> dict:
    sc = scenarios.paper_task(seed=seed, robot=robot)
    trace, timing = realtime.run_timed(jax.random.PRNGKey(seed), sc, cfg, robot=robot)
    decided = np.asarray(trace.frames.replanned) | np.asarray(trace.frames.fallback)
    lat = metrics.latency_ms(timing["latency_s"], decided)
    return {"seed": seed, "compile_s": float(timing["compile_s"]),
            "latency_ms": (np.asarray(timing["latency_s"]) * 1e3).tolist(),
            "median_ms": lat["median"], "p95_ms": lat["p95"], "max_ms": lat["max"],
            "replan_frame_median_ms": lat["replan_median"]}


def _strategy_runs(name: str, cfg, cfg_d: dict, seeds: list[int], args, robot, out: Path) -> list[dict]:
    """Phase 1 for one strategy: every seed's chunk (reused, or run and written)."""
    first_call = [True]  # the first run computed in this process includes the compile

    def compute(s):
        chunk = _run_seed(s, cfg, args, robot)
        chunk["includes_compile"], first_call[0] = first_call[0], False
        m = chunk["mission"]
        log("fig9", f"{name} seed {s}: {chunk['run_wall_s']:.0f} s, replans {m['replans']}, "
            f"fallbacks {m['fallbacks']}, contacts {m['mujoco_contacts']}, "
            f"min clearance {m['min_true_clearance_m'] * 1e3:.0f} mm, arrival {m['S1_arrival_s']:.2f} s")
        return chunk

    runs, progress = [], Progress(f"fig9 {name}", len(seeds), unit="seeds", quiet=args.report_only)
    for i, s in enumerate(seeds):
        path = out / name / f"seed_{s:03d}.json"
        chunk = (_chunks.load(path, cfg_d, s, tag="fig9") if args.report_only else
                 _chunks.load_or_compute(path, cfg_d, s, lambda: compute(s), tag="fig9", on_reuse=progress.skip))
        if chunk is not None:
            runs.append(chunk)
        progress(i + 1)
    return runs


def _timed_runs(name: str, cfg, cfg_d: dict, seeds: list[int], args, robot, out: Path) -> list[dict]:
    """Phase 2 for one strategy: frame-by-frame timing on the first --timed-seeds seeds."""

    def compute(s):
        log("fig9", f"{name} seed {s}: run_timed (compiles the frame step) ...")
        chunk = _timed(s, cfg, robot)
        log("fig9", f"{name} seed {s}: latency median {chunk['median_ms']:.1f} ms, p95 {chunk['p95_ms']:.1f} ms")
        return chunk

    timed = []
    for s in seeds[: args.timed_seeds]:
        path = out / name / f"timed_{s:03d}.json"
        chunk = (_chunks.load(path, cfg_d, s, tag="fig9") if args.report_only else
                 _chunks.load_or_compute(path, cfg_d, s, lambda: compute(s), tag="fig9"))
        if chunk is not None:
            timed.append(chunk)
    return timed


def _write(args, names: list[str], seeds: list[int], results: dict, summary: dict) -> str:
    """results.json, results.csv, fig9.png and the markdown; returns the command line."""
    out = Path(args.out)
    args_all = argparse.Namespace(**(vars(args) | {"strategies": ",".join(results)}))
    cmd = command_line("fig9", args_all)
    provenance.write_json(out / "results.json", {"summary": summary, "command": cmd,
                                                 "provenance": provenance.metadata({"strategies": names, "args": vars(args)
                                                                                    | {"_run": None}}, args.seed0)})
    provenance.write_text(out / "results.csv", _csv(results))
    st = summary["strategies"]
    plots.bars(list(st), {label: ([st[n][key][0] * scale for n in st], [st[n][key][1] * scale for n in st])
                          for key, label, scale in METRICS},
               out / "fig9.png", title=f"strategies on paper_task, seeds {seeds[0]}..{seeds[-1]} (mean ± std)")
    if args.md:
        provenance.write_text(args.md, markdown(summary, cmd, results))
    return cmd


def check_arguments(args) -> list[str]:
    """Check every option before any work (compile, runs); returns the strategies' names.

    Raises:
        ValueError: naming the option, its value and what is allowed: --strategies a
            comma-separated subset of :data:`STRATEGIES`, --timed-seeds an integer >= 0, the
            loop's options (:func:`experiments._loop_study.check_loop_arguments`); --out a
            writable folder (not an existing file) where results.json, results.csv, fig9.png
            are not folders; --md ('' = none) a file path in a writable folder.
    """
    names = _strategies(args.strategies)
    _args.nonneg_int("--timed-seeds", args.timed_seeds)
    check_loop_arguments(args)
    out = _args.out_dir("--out", args.out)
    for name in ("results.json", "results.csv", "fig9.png"):
        _args.out_file("--out", out / name)
    if args.md:
        _args.out_file("--md", args.md)
    return names


def run(args) -> int:
    names = check_arguments(args)
    start()
    robot = irb120(jnp.float64)
    out = Path(args.out)
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    cfgs = {n: loop_config(args, optimizer=STRATEGIES[n][0], prediction=STRATEGIES[n][1]) for n in names}
    results: dict = {n: {"runs": [], "timed": [], "config": config_dict(cfgs[n])} for n in names}
    # phase 1: every strategy on every seed (in the order given); phase 2: frame-by-frame timing
    for n in names:
        results[n]["runs"] = _strategy_runs(n, cfgs[n], results[n]["config"], seeds, args, robot, out)
    for n in names:
        results[n]["timed"] = _timed_runs(n, cfgs[n], results[n]["config"], seeds, args, robot, out)
    results = {n: results[n] for n in STRATEGIES if n in results}  # canonical order for tables/plots
    summary = summarise(results, seeds)
    _write(args, names, seeds, results, summary)
    for n, s in summary["strategies"].items():
        print(f"{n:18s} runs {s['n']:3d}  S1 {fmt(*s['S1_arrival_s'][:2])} s  S2 {fmt(*s['S2_mujoco_energy_J'][:2], 1)} J  "
              f"S3 {fmt(*s['S3_executed_jerk_rms'][:2])}  collisions {s['collision_runs']}/{s['n']}  "
              f"min clear {fmt_mm(s['min_true_clearance_m'])} mm  "
              f"replans {fmt(*s['replans'][:2], 1)}  latency median {s['latency_median_ms']} p95 {s['latency_p95_ms']} ms")
    return 0


def summarise(results: dict, seeds: list[int]) -> dict:
    out: dict = {"seeds": seeds, "strategies": {}}
    for name, r in results.items():
        frames = r["config"]["num_frames"]
        ms = [c["mission"] | {"ms_per_frame": np.nan if c.get("includes_compile") else
                              1e3 * c["run_wall_s"] / frames} for c in r["runs"]]
        s = {key: mean_std([m[key] for m in ms]) for key, _, _ in METRICS}
        s["n"] = len(ms)
        s["collision_runs"] = int(sum(m["mujoco_contacts"] > 0 for m in ms))
        s["within_limits_runs"] = int(sum(bool(m["within_limits"]) for m in ms))
        s["arrived_runs"] = int(sum(bool(m["arrived"]) for m in ms))
        lat = np.concatenate([np.asarray(t["latency_ms"]) for t in r["timed"]]) if r["timed"] else np.array([])
        s["latency_median_ms"] = float(np.median(lat)) if lat.size else None
        s["latency_p95_ms"] = float(np.percentile(lat, 95)) if lat.size else None
        s["latency_max_ms"] = float(lat.max()) if lat.size else None
        s["latency_seeds"] = [t["seed"] for t in r["timed"]]
        s["step_compile_s"] = [t["compile_s"] for t in r["timed"]]
        out["strategies"][name] = s
    # does prediction matter? per seed, static vs KF (R2SMMOPSO both)
    kf = {c["seed"]: c["mission"] for c in results.get("kf+r2smmopso", {}).get("runs", [])}
    st = {c["seed"]: c["mission"] for c in results.get("static+r2smmopso", {}).get("runs", [])}
    both = sorted(set(kf) & set(st))
    cases = []
    for s in both:
        a, b = kf[s], st[s]
        cases.append({"seed": s, "kf_min_clearance_mm": 1e3 * a["min_true_clearance_m"],
                      "static_min_clearance_mm": 1e3 * b["min_true_clearance_m"],
                      "kf_mujoco_min_distance_mm": 1e3 * a["mujoco_min_distance_m"],
                      "static_mujoco_min_distance_mm": 1e3 * b["mujoco_min_distance_m"],
                      "kf_contacts": a["mujoco_contacts"], "static_contacts": b["mujoco_contacts"],
                      "kf_replans": a["replans"], "static_replans": b["replans"],
                      "kf_first_replan_t": a["first_event_t"], "static_first_replan_t": b["first_event_t"]})
    out["prediction_cases"] = cases
    out["static_closer_seeds"] = [c["seed"] for c in cases
                                  if c["static_mujoco_min_distance_mm"] < c["kf_mujoco_min_distance_mm"]]
    out["static_collides_kf_not_seeds"] = [c["seed"] for c in cases if c["static_contacts"] > 0 and c["kf_contacts"] == 0]
    return out


def _csv(results: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    keys = ["S1_arrival_s", "S2_mujoco_energy_J", "S3_executed_jerk_rms", "mujoco_contacts", "mujoco_min_distance_m",
            "min_true_clearance_m", "replans", "fallbacks", "arrived", "within_limits", "first_event_t"]
    w.writerow(["strategy", "seed", *keys, "run_wall_s", "includes_compile"])
    for name, r in results.items():
        for c in r["runs"]:
            w.writerow([name, c["seed"], *(c["mission"][k] for k in keys), c["run_wall_s"], c.get("includes_compile")])
    return buf.getvalue()


def _markdown_table(summary: dict, cmd: str, results: dict) -> list[str]:
    seeds = summary["seeds"]
    anycfg = next(iter(results.values()))["config"]
    L = ["# Fig. 9: strategies compared (paper task, same seeds)", "",
         f"Command: `{cmd}`", "",
         f"Seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}), paper_task(seed=s), key PRNGKey(s), the same for every "
         f"strategy. Sizes: {anycfg['num_particles']} particles, archive {anycfg['archive_size']}, "
         f"{anycfg['num_iterations']} iterations per re-plan, {anycfg['num_frames']} frames at 30 Hz. "
         "Mean ± std over seeds. Figure: `results/fig9/fig9.png`; per-run numbers: `results/fig9/results.csv`.", "",
         "| strategy | runs | S1 arrival (s) | S2 MuJoCo energy (J) | S3 RMS jerk (rad/s³) | collision runs "
         "| min true clearance (mm) | MuJoCo min distance (mm) | re-plans | fallbacks | latency median / p95 (ms) "
         "| mean wall per frame (ms) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n, s in summary["strategies"].items():
        lat = ("n/a" if s["latency_median_ms"] is None else
               f"{s['latency_median_ms']:.1f} / {s['latency_p95_ms']:.1f}")
        L.append(f"| {n} | {s['n']} | {fmt(*s['S1_arrival_s'][:2])} | {fmt(*s['S2_mujoco_energy_J'][:2], 1)} "
                 f"| {fmt(*s['S3_executed_jerk_rms'][:2])} | {s['collision_runs']} / {s['n']} "
                 f"| {fmt_mm(s['min_true_clearance_m'])} | {fmt_mm(s['mujoco_min_distance_m'])} "
                 f"| {fmt(*s['replans'][:2], 1)} | {fmt(*s['fallbacks'][:2], 1)} | {lat} "
                 f"| {fmt(*s['ms_per_frame'][:2], 0)} |")
    timed = {n: s["latency_seeds"] for n, s in summary["strategies"].items() if s["latency_seeds"]}
    L += ["", "Latency: the median / p95 column is the per-frame wall time of `jaxplan.realtime.run_timed` "
          "(the jitted frame step driven from Python, compile excluded) on seed(s) "
          + (", ".join(f"{n}: {v}" for n, v in timed.items()) if timed else "none (n/a: not run)")
          + "; the median is over all frames (most frames only check the plan), p95 catches the re-plan frames. "
          "The mean wall per frame (`ms_per_frame`) is the wall time of the whole jitted run divided by its "
          "frames, MuJoCo check excluded (a mean over frames; the first run of each strategy in a process, which "
          "compiles, is left out). "
          "Timings were taken on a shared 2-core CPU under heavy load from other jobs: they are inflated and "
          "only roughly comparable with each other; regenerate on a quiet machine before quoting them.", ""]
    return L


def _markdown_versions(summary: dict, results: dict) -> list[str]:
    digests = {n: sorted({c.get("provenance", {}).get("jaxplan_source_sha256_16", "not recorded") for c in r["runs"]})
               for n, r in results.items()}
    commits = sorted({c.get("provenance", {}).get("git_commit") or "?" for r in results.values() for c in r["runs"]})
    all_digests = sorted({d for ds in digests.values() for d in ds})
    if len(all_digests) == 1:
        L = [f"Code version: every run used the same jaxplan sources (digest {all_digests[0]}); git commit(s) "
             f"recorded {commits}.", ""]
    else:
        L = ["Code versions: the strategies were run while the library was changing; "
             f"git commits {commits}; jaxplan source digests per strategy {digests}. Rerun the command above on one "
             "version before comparing strategies closely.", ""]
    kf = {n: st for n, st in summary["strategies"].items() if n.startswith("kf+")}
    bad = [f"{n}: {st['collision_runs']} / {st['n']} runs with MuJoCo contacts" for n, st in kf.items()
           if st["collision_runs"]]
    late = [f"{n}: {st['n'] - st['arrived_runs']} / {st['n']}" for n, st in kf.items() if st["arrived_runs"] < st["n"]]
    if bad:
        L += ["**Not yet met:** issue 6 asks for zero contacts with the KF strategies; measured (not tuned): "
              + "; ".join(bad) + ".", ""]
    if late:
        L += ["KF runs that did not reach the goal within the run: " + "; ".join(late) + ".", ""]
    return L


def _markdown_prediction(summary: dict) -> list[str]:
    L = ["## Does the prediction matter? (KF vs static, both R2SMMOPSO)", ""]
    cases = summary["prediction_cases"]
    if not cases:
        return L
    L += ["| seed | KF min clearance (mm) | static min clearance (mm) | KF MuJoCo min dist (mm) | "
          "static MuJoCo min dist (mm) | KF contacts | static contacts | KF first re-plan (s) | static first re-plan (s) |",
          "|---|---|---|---|---|---|---|---|---|"]
    for c in cases:
        ft = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        L.append(f"| {c['seed']} | {c['kf_min_clearance_mm']:.0f} | {c['static_min_clearance_mm']:.0f} | "
                 f"{c['kf_mujoco_min_distance_mm']:.0f} | {c['static_mujoco_min_distance_mm']:.0f} | "
                 f"{c['kf_contacts']} | {c['static_contacts']} | {ft(c['kf_first_replan_t'])} | "
                 f"{ft(c['static_first_replan_t'])} |")
    kf_t = [c["kf_first_replan_t"] for c in cases if c["kf_first_replan_t"] is not None]
    st_t = [c["static_first_replan_t"] for c in cases if c["static_first_replan_t"] is not None]
    L += ["", f"First plan change (re-plan or fallback): KF at {fmt(*mean_std(kf_t)[:2])} s, static at "
          f"{fmt(*mean_std(st_t)[:2])} s after the start -- both from the predicted-clearance trigger "
          "(no hard-coded frame); the KF forecast sees the obstacle coming, the static hold only once it is close."]
    L += ["", f"Static comes closer than KF (MuJoCo min distance) on seeds {summary['static_closer_seeds']} "
          f"({len(summary['static_closer_seeds'])} of {len(cases)}); static collides while KF does not on seeds "
          f"{summary['static_collides_kf_not_seeds']}.", ""]
    return L


def markdown(summary: dict, cmd: str, results: dict) -> str:
    """The strategy table, the code versions, what is not met and the KF-vs-static cases (markdown)."""
    return "\n".join(_markdown_table(summary, cmd, results) + _markdown_versions(summary, results)
                     + _markdown_prediction(summary)) + "\n"


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["fig9", *sys.argv[1:]]))
