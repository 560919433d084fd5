"""Fig. 8 (and Fig. 5): joint q, qd, qdd, qddd of one closed-loop run of the paper's task.

Runs paper_task(seed=--seed) through jaxplan.realtime.run (KF + R2SMMOPSO, sizes as table3),
plays the executed motion in MuJoCo (jaxplan.sim.validate, 1 kHz) and draws:

  fig8.png  q, qd, qdd, qddd of every joint over time, Table 1/2 limits dashed, max |jerk| per
            joint beside the paper's 5.784 rad/s^3 (section 4.2);
  fig5.png  the original and the re-planned tool path, the arm's envelope capsules at a few
            instants, the obstacle's true path and sphere.

Also writes summary.json (max |q|, |qd|, |qdd|, |qddd| per joint, limit check, contacts,
re-plans, provenance) and trajectory.npz (t, q, qd, qdd, qddd at --sim-rate) into --out.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax.numpy as jnp
import numpy as np

from experiments import _args, plots
from experiments._log import log
from experiments._loop_study import (add_loop_arguments, check_loop_arguments, command_line, config_dict,
                                     loop_config, mission_metrics, run_paper_task, start)
from jaxplan import metrics, moo, provenance
from jaxplan.robot import irb120


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_loop_arguments(p, seeds=1)
    p.add_argument("--seed", type=int, default=0, help="paper task seed (obstacle direction/speed, noise)")
    p.add_argument("--out", default="results/fig8", help="output folder")


#: the files :func:`run` writes into --out
OUTPUTS = ("fig8.png", "fig5.png", "summary.json", "trajectory.npz")


def check_arguments(args) -> None:
    """Check every option before any work (compile, run).

    Raises:
        ValueError: naming the option, its value and what is allowed: the loop's options
            (:func:`experiments._loop_study.check_loop_arguments`), --seed an integer >= 0,
            --out a writable folder (not an existing file) in which none of :data:`OUTPUTS` is
            a folder.
    """
    check_loop_arguments(args)
    _args.nonneg_int("--seed", args.seed)
    out = _args.out_dir("--out", args.out)
    for name in OUTPUTS:
        _args.out_file("--out", out / name)


def run(args) -> int:
    check_arguments(args)
    start()
    cfg = loop_config(args)
    cfg_d = config_dict(cfg)
    robot = irb120(jnp.float64)
    log("fig8", f"running paper_task(seed={args.seed}) ({cfg.num_frames} frames; the first call compiles) ...")
    sc, trace, wall = run_paper_task(args.seed, cfg, robot)
    log("fig8", f"run + compile {wall:.0f} s; MuJoCo check ...")
    m = mission_metrics(trace, sc, sim_rate=args.sim_rate)
    t, q, qd, qdd, qddd = trace.executed(args.sim_rate)
    t_end = m["S1_arrival_s"] if m["arrived"] else float(t[-1])
    out = Path(args.out)
    cmd = command_line("fig8", args)
    title = (f"paper_task seed {args.seed}: KF + {moo.LABELS[cfg.optimizer]}, {m['replans']} re-plan(s), {m['fallbacks']} fallback(s), "
             + (f"arrival {t_end:.2f} s" if m["arrived"] else f"not at the goal by {t_end:.2f} s")
             + f", within limits: {m['within_limits']}, MuJoCo contact samples: {m['mujoco_contacts']}")
    plots.fig8(t, q, qd, qdd, qddd, robot, out / "fig8.png", title=title)
    plots.fig5(trace, sc, out / "fig5.png", robot=robot)
    max_abs = metrics.max_abs_per_joint(q=q, qd=qd, qdd=qdd, qddd=qddd)
    summary = {"command": cmd, "seed": args.seed, "max_abs_per_joint": max_abs,
               "max_jerk_per_joint": max_abs["qddd"], "max_jerk": float(np.max(max_abs["qddd"])),
               "paper_max_jerk": plots.PAPER_MAX_JERK,
               "limits": {"qd_max": np.asarray(robot.qd_max).tolist(), "qdd_max": np.asarray(robot.qdd_max).tolist(),
                          "qddd_max": np.asarray(robot.qddd_max).tolist()},
               "mission": m, "provenance": provenance.metadata(cfg_d, args.seed)}
    provenance.write_json(out / "summary.json", summary)
    provenance.write_npz(out / "trajectory.npz", t=t, q=q, qd=qd, qdd=qdd, qddd=qddd)
    jerk = ", ".join(f"{v:.3f}" for v in max_abs["qddd"])
    print(f"Fig. 8 (seed {args.seed}): max |jerk| per joint = [{jerk}] rad/s^3 (max {summary['max_jerk']:.3f}; "
          f"paper {plots.PAPER_MAX_JERK}); within limits: {m['within_limits']}; MuJoCo contacts {m['mujoco_contacts']}; "
          f"re-plans {m['replans']}; arrival {m['S1_arrival_s']:.2f} s")
    print(f"wrote {out / 'fig8.png'}, {out / 'fig5.png'}, {out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    from jaxplan.cli import main

    sys.exit(main(["fig8", *sys.argv[1:]]))
