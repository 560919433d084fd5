"""Run the paper's task end to end: camera, Kalman prediction, R2SMMOPSO re-planning, MuJoCo check.

The IRB 120 moves from the paper's (24, 112, 14) mm to (-32, 553, -31) mm (in the work-object
frame of ``jaxplan.scenarios``) while a sphere crosses its nominal path mid-motion. Every camera
frame (30 Hz) the loop updates the Kalman filter, forecasts the obstacle, checks the remaining
plan and re-plans with R2SMMOPSO when the predicted clearance drops under the margin. The
executed motion is then played in MuJoCo with the obstacle on its true path (contacts, minimum
distance, limits at 1 kHz, torques).

Writes DIR/summary.json (S1/S2/S3 before and after optimisation, MuJoCo contacts, minimum true
clearance, re-plans, per-frame latency, maximum jerk per joint, compile time, provenance),
DIR/trajectory.npz (t, q at 200 Hz, true obstacle positions and radii), DIR/fig5.png (paths)
and DIR/fig8.png (joint q, qd, qdd, qddd with the limits), DIR/animation.gif (the run in two
views: the arm's envelope, the obstacle, its forecast tube, re-plans and fallbacks;
``experiments.animation``).

"Before optimisation" is the non-optimised reference plan (``jaxplan.planner.reference_plan``)
and "after" the plan R2SMMOPSO chose, both scored on the re-planning problem of the first
re-plan (same state, same forecast).
"""

from __future__ import annotations

import argparse
import sys
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="results/demo", help="output folder (default results/demo)")
    p.add_argument("--seed", type=int, default=0, help="scenario and run seed (default 0)")
    p.add_argument("--frames", type=int, default=300, help="camera frames at 30 Hz (default 300 = 10 s, the paper's Fig. 8 window)")
    p.add_argument("--particles", type=int, default=24, help="swarm size per re-plan (default 24)")
    p.add_argument("--iterations", type=int, default=16, help="optimiser iterations per re-plan (default 16)")
    from jaxplan import moo  # noqa: PLC0415

    p.add_argument("--optimizer", default="r2smmopso", choices=list(moo.OPTIMIZERS))
    p.add_argument("--latency-frames", type=int, default=1,
                   help="a re-plan's latency budget in camera frames (Config.replan_latency_frames, default 1): "
                        "the plan starts from the state at adoption, that many frames after the decision")
    p.add_argument("--prediction", default="kf", choices=["kf", "static"],
                   help="kf: Kalman forecast; static: obstacle assumed still at its last measurement")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-animation", action="store_true", help="skip animation.gif (experiments.animation)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


#: the files :func:`run` writes into --out (the figures and the animation unless skipped)
OUTPUTS = ("summary.json", "trajectory.npz", "fig5.png", "fig8.png", "animation.gif")


def check_arguments(args: argparse.Namespace) -> None:
    """Check every option before any work (compile, run, MuJoCo check).

    Raises:
        ValueError: naming the option, its value and what is allowed: --frames an integer >= 2,
            --particles and --iterations >= 1, --seed and --latency-frames >= 0; --out a writable folder (not an
            existing file, nor under one) in which none of :data:`OUTPUTS` is a folder.
    """
    from experiments import _args  # noqa: PLC0415
    from experiments._args import at_least  # noqa: PLC0415

    at_least("--frames", args.frames, 2)
    _args.positive_int("--particles", args.particles)
    _args.positive_int("--iterations", args.iterations)
    _args.nonneg_int("--seed", args.seed)
    _args.nonneg_int("--latency-frames", args.latency_frames)
    out = _args.out_dir("--out", args.out)
    for name in OUTPUTS:
        _args.out_file("--out", out / name)


def run(args: argparse.Namespace) -> int:
    check_arguments(args)
    import jax

    jax.config.update("jax_enable_x64", True)

    import jaxplan
    from experiments._log import Progress, log
    from jaxplan import provenance, realtime, scenarios, sim

    out = args.out
    t_start = time.perf_counter()
    robot = jaxplan.irb120()
    scenario = scenarios.paper_task(seed=args.seed, robot=robot)
    config = realtime.Config(num_frames=args.frames, num_particles=args.particles,
                             archive_size=args.particles, num_iterations=args.iterations,
                             optimizer=args.optimizer, prediction=args.prediction,
                             replan_latency_frames=args.latency_frames)
    print(f"jaxplan demo: paper task, seed {args.seed}, {args.frames} frames at {config.frame_rate:g} Hz, "
          f"{args.optimizer} ({args.particles} particles x {args.iterations} iterations), prediction {args.prediction}",
          flush=True)
    log("demo", "compiling the frame step (once) ...")
    trace, timing = realtime.run_timed(jax.random.PRNGKey(args.seed), scenario, config, robot=robot,
                                       progress=Progress("demo", args.frames, unit="frames", quiet=args.quiet))
    first, before, after = _before_after(trace, scenario, config, robot)

    log("demo", "MuJoCo validation at 1 kHz ...")
    report = sim.validate(trace, scenario, robot=robot, rate_hz=1000.0)
    dense = trace.executed(1000.0)
    summary = _summary(args, trace, timing, report, dense, first, before, after)
    provenance.write_json(f"{out}/summary.json", summary)  # the numbers first: a figure may still fail
    _write_outputs(args, trace, scenario, robot, dense, summary)
    summary["wall_s"] = time.perf_counter() - t_start
    provenance.write_json(f"{out}/summary.json", summary)
    _print_report(args, summary, report, timing, first)
    return 0


def _before_after(trace, scenario, config, robot):
    """S1-S3 of the reference plan and of the chosen plan on the first re-plan's problem.

    Returns ``(frame, before, after)``: the first frame that adopted an optimised plan (else the
    first fallback stop, else None) and two dicts ``F``, ``feasible``, ``violation`` (None
    without a frame).
    """
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from jaxplan import metrics, planner, realtime  # noqa: PLC0415

    f = trace.frames
    decided = metrics.plan_switches(f.replanned, f.fallback)
    # The first frame that adopted an optimised plan (a fallback stop has none to compare).
    adopted = np.flatnonzero(np.asarray(f.replanned))
    first = int(adopted[0]) if adopted.size else (int(decided[0]) if decided.size else None)
    before = after = None
    if first is not None:
        problem = realtime.problem_at(trace, scenario, config, first, robot=robot)
        x_ref, info = planner.reference_plan(problem)
        F_before = np.asarray(info["F"], float)
        F_after, V_after = jax.jit(planner.evaluate)(problem, jnp.asarray(f.chosen_x[first]))
        before = {"F": F_before.tolist(), "feasible": info["feasible"], "violation": info["violation"]}
        after = {"F": np.asarray(F_after).tolist(), "feasible": bool(np.asarray(V_after) <= 0),
                 "violation": float(V_after)}
    return first, before, after


def _summary(args, trace, timing, report, dense, first, before, after) -> dict:
    """What summary.json records (``wall_s`` is filled in last)."""
    import numpy as np  # noqa: PLC0415

    from jaxplan import metrics, provenance  # noqa: PLC0415

    f = trace.frames
    t_dense, qddd_dense = dense[0], dense[4]
    arrival = metrics.arrival_time(f.plan_t0, f.plan_durations, f.at_goal)
    t_end = arrival if np.isfinite(arrival) else float(t_dense[-1])
    mission = {"S1_arrival_s": arrival, "S2_energy_J_mj_inverse": report.energy_J,
               "S3_jerk_rms": metrics.executed_jerk_rms(t_dense, qddd_dense, t_end)}
    replanned, fallback = np.asarray(f.replanned), np.asarray(f.fallback)

    def pair(i):
        return {"before": None if before is None else before["F"][i],
                "after": None if after is None else after["F"][i]}

    return {
        "S1": pair(0), "S2": pair(1), "S3": pair(2),
        "before_feasible": None if before is None else before["feasible"],
        "after_feasible": None if after is None else after["feasible"],
        "first_replan_frame": first,
        "mission": mission,
        "mujoco_contacts": report.contacts,
        "min_true_clearance_m": report.min_distance,
        "min_true_clearance_frames_m": float(np.min(np.asarray(f.true_clearance))),
        "replans": int(replanned.sum()),
        "fallbacks": int(fallback.sum()),
        "reached_goal": bool(np.asarray(f.at_goal)[-1]),
        "within_limits_dense": report.within_limits,
        "max_jerk_per_joint": report.max_abs_qddd.tolist(),
        "paper_max_jerk": 5.784,
        "latency_ms": metrics.latency_ms(timing["latency_s"], replanned | fallback,
                                         budget_s=args.latency_frames / trace.frame_rate,
                                         frame_period_s=1.0 / trace.frame_rate),
        "frame_rate_hz": trace.frame_rate,
        "replan_latency_frames": args.latency_frames,
        "compile_s": timing["compile_s"],
        "step_traced_from_disk": timing["traced_from_disk"],
        "wall_s": None,
        "validation": report.to_dict(),
        "meta": provenance.metadata({k: v for k, v in vars(args).items() if not k.startswith("_")},
                                    seed=args.seed),
    }


def _write_outputs(args, trace, scenario, robot, dense, summary) -> None:
    """Write the run's files into ``args.out``: trajectory.npz and the figures (summary.json is
    written before them and again, with the wall time, after them, by :func:`run`)."""
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from jaxplan import provenance, scenarios  # noqa: PLC0415

    out = args.out
    t_dense, q_dense, qd_dense, qdd_dense, qddd_dense = dense
    t100 = np.arange(0.0, t_dense[-1] + 1e-9, 1.0 / 200.0)
    idx = np.minimum(np.round(t100 * 1000.0).astype(int), t_dense.shape[0] - 1)
    p_obs = np.asarray(scenarios.obstacle_state(scenario, jnp.asarray(t100))[0])
    provenance.write_npz(f"{out}/trajectory.npz", t=t100, q=q_dense[idx], qd=qd_dense[idx],
                         obstacle_pos=p_obs, obstacle_radius=np.asarray(scenario.obstacle_radius))
    if not args.no_figures:
        from experiments import plots

        plots.fig5(trace, scenario, f"{out}/fig5.png", robot=robot)
        plots.fig8(t_dense, q_dense, qd_dense, qdd_dense, qddd_dense, robot, f"{out}/fig8.png")
    if not getattr(args, "no_animation", False):
        from experiments import animation  # noqa: PLC0415

        try:
            animation.write_animation(trace, scenario, f"{out}/animation.gif", robot=robot)
        except ValueError as err:  # too large even at the smallest dpi: the run's numbers stand
            from experiments._log import log  # noqa: PLC0415

            log("demo", f"animation.gif not written: {err}")


def _print_report(args, summary, report, timing, first) -> None:
    """The run's numbers on stdout."""
    import numpy as np  # noqa: PLC0415

    out = args.out

    def fmt(v, spec=".3f"):
        return "-" if v is None else format(v, spec)

    rows = [
        ("", "before", "after"),
        ("S1 time (s)", fmt(summary["S1"]["before"]), fmt(summary["S1"]["after"])),
        ("S2 energy (J)", fmt(summary["S2"]["before"]), fmt(summary["S2"]["after"])),
        ("S3 jerk (rad/s^3)", fmt(summary["S3"]["before"]), fmt(summary["S3"]["after"])),
    ]
    print("\n  first optimised re-plan (frame {}): reference plan vs chosen plan".format(first))
    for r in rows:
        print(f"    {r[0]:<20}{r[1]:>10}{r[2]:>10}")
    print(f"  mission: arrival {fmt(summary['mission']['S1_arrival_s'], '.2f')} s, energy {report.energy_J:.2f} J "
          f"(mj_inverse), S3 {fmt(summary['mission']['S3_jerk_rms'])}")
    print(f"  MuJoCo contacts {report.contacts}, min true clearance {report.min_distance:.4f} m, "
          f"within limits (1 kHz): {report.within_limits}")
    print(f"  re-plans {summary['replans']}, fallbacks {summary['fallbacks']}, reached goal {summary['reached_goal']}")
    print(f"  max |jerk| per joint {np.round(report.max_abs_qddd, 2).tolist()} rad/s^3 (paper: < 5.784)")
    lat = summary["latency_ms"]
    print(f"  achieved frame time: median {lat['median']:.2f} ms, p95 {lat['p95']:.1f} ms, max {lat['max']:.1f} ms "
          f"({lat['frames_over_period']}/{len(timing['latency_s'])} frames over the {1000 / summary['frame_rate_hz']:.1f} ms "
          f"camera period); compile {timing['compile_s']:.1f} s (apart"
          + ("; traced step loaded from the cache)" if timing["traced_from_disk"] else ")"))
    print(f"  re-plans over their latency budget ({args.latency_frames} frame(s) = {lat['budget_ms']:.1f} ms):"
          f" {lat['overruns']}/{lat['decisions']}")
    print(f"  wrote {out}/summary.json, trajectory.npz" + ("" if args.no_figures else ", fig5.png, fig8.png")
          + ("" if getattr(args, "no_animation", False) else ", animation.gif")
          + f" in {summary['wall_s']:.0f} s")


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["demo", *sys.argv[1:]]))
