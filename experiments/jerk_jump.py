"""What ``planner.ReplanParams.jerk_jump`` does in the closed loop (no MuJoCo; a quick check).

``python -m experiments.jerk_jump``: 4 paper-task seeds (20-23, not Table 3's) and 4 random
scenarios (``scenarios.sample(PRNGKey(1003), 4)``, development seed), the loop's default
``realtime.Config`` over 360 frames in float64, at ``jerk_jump`` = inf (off, the default), 1.0 and
0.5. Per run: arrival (s, NaN = not within the run), frames in a fallback stop, the largest jerk
jump at a plan switch (``metrics.jerk_jumps``, rad/s^3), the largest executed |jerk| (500 Hz
resampling, rad/s^3) and the smallest true clearance at frame rate (m). One compile per scenario
kind: the bound is traced. Prints one line per (kind, bound); docs/design.md quotes them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan import metrics, planner, realtime, scenarios

BOUNDS = (float("inf"), 1.0, 0.5)


def rows(robot, batch, key, bound: float) -> np.ndarray:
    """``(n, 5)``: arrival, fallback frames, largest jerk jump, largest |jerk|, min clearance."""
    params = planner.ReplanParams(margin=0.05, k_sigma=2.0, limit_scale=0.9, jerk_jump=bound)
    traces = realtime.run_batch(key, batch, realtime.Config(num_frames=360, replan=params), robot=robot)
    out = []
    for i in range(batch.q_start.shape[0]):
        trace = jax.tree.map(lambda x, i=i: x[i], traces)
        f = jax.tree.map(np.asarray, trace.frames)
        qddd = trace.executed(rate_hz=500.0)[4]
        out.append((trace.arrival_time(), f.fallback.sum(), metrics.jerk_jumps(f), np.abs(qddd).max(),
                    f.true_clearance.min()))
    return np.asarray(out, float)


def main() -> None:
    jax.config.update("jax_enable_x64", True)
    robot = jaxplan.irb120(jnp.float64)
    paper = jax.tree.map(lambda *x: jnp.stack(x), *[scenarios.paper_task(seed=s, robot=robot) for s in (20, 21, 22, 23)])
    kinds = {"paper task 20-23": (paper, jax.random.PRNGKey(20)),
             "random 1003": (scenarios.sample(jax.random.PRNGKey(1003), 4, robot=robot), jax.random.PRNGKey(1))}
    for name, (batch, key) in kinds.items():
        for bound in BOUNDS:
            r = rows(robot, batch, key, bound)
            print(f"{name}, jerk_jump={bound}: arrival {np.round(r[:, 0], 2)}  fallback frames "
                  f"{r[:, 1].astype(int)}  largest jerk jump {np.round(r[:, 2], 1)}  largest |jerk| "
                  f"{np.round(r[:, 3], 1)}  min clearance {np.round(r[:, 4], 3)}", flush=True)


if __name__ == "__main__":
    main()
