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
import time
from pathlib import Path

import jaxplan  # noqa: F401  (sets XLA flags before jax)
import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from experiments import plots  # noqa: E402
from experiments.table3 import (add_loop_arguments, command_line, config_dict, enable_compile_cache,  # noqa: E402
                                log, loop_config, mission_metrics)
from jaxplan import provenance, realtime, scenarios  # noqa: E402
from jaxplan.robot import irb120  # noqa: E402


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_loop_arguments(p, seeds=1)
    p.add_argument("--seed", type=int, default=0, help="paper task seed (obstacle direction/speed, noise)")
    p.add_argument("--out", default="results/fig8", help="output folder")


def run(args) -> int:
    enable_compile_cache()
    cfg = loop_config(args)
    cfg_d = config_dict(cfg)
    robot = irb120(jnp.float64)
    sc = scenarios.paper_task(seed=args.seed, robot=robot)
    log("fig8", f"running paper_task(seed={args.seed}) ({cfg.num_frames} frames; the first call compiles) ...")
    t0 = time.perf_counter()
    trace = realtime.run(jax.random.PRNGKey(args.seed), sc, cfg, robot=robot)
    jax.block_until_ready(trace.frames.t)
    log("fig8", f"run + compile {time.perf_counter() - t0:.0f} s; MuJoCo check ...")
    m = mission_metrics(trace, sc, sim_rate=args.sim_rate)
    t, q, qd, qdd, qddd = trace.executed(args.sim_rate)
    t_end = m["S1_arrival_s"] if m["arrived"] else float(t[-1])
    out = Path(args.out)
    cmd = command_line("fig8", args)
    title = (f"paper_task seed {args.seed}: KF + R2SMMOPSO, {m['replans']} re-plan(s), {m['fallbacks']} fallback(s), "
             + (f"arrival {t_end:.2f} s" if m["arrived"] else f"not at the goal by {t_end:.2f} s")
             + f", within limits: {m['within_limits']}, MuJoCo contact samples: {m['mujoco_contacts']}")
    plots.fig8(t, q, qd, qdd, qddd, robot, out / "fig8.png", title=title)
    plots.fig5(trace, sc, out / "fig5.png", robot=robot)
    max_abs = {name: np.abs(x).max(axis=0).tolist() for name, x in
               (("q", q), ("qd", qd), ("qdd", qdd), ("qddd", qddd))}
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
