"""Does the fallback stop stay inside the joint ranges? (``realtime.stop_plan``; a quick check.)

``python -m experiments.stop_range [--states N] [--seed S]``: N random states (default 300, numpy
seed 0), each with one joint (chosen at random) 0-0.3 rad below its upper limit and moving toward
it at 0.2 rad/s or more, the others anywhere in the middle half of their ranges at up to half of
Table 2's velocity and 0.3 of its acceleration. Each state's stop at ``limit_scale`` 0.9, side by
side: with two segments (one quintic, then a hold: the stop as it was before the range split) and
with three (joints that would overshoot their range stop sooner where they can). Dense samples
(2,000 per stop) give, per variant: how many stops leave a range, and by how much at most; how
many exceed 0.9 of Table 2's rates; the same for the states "with room" (the gap to the limit
above 1.5 times a rough jerk-limited stopping distance ``v^2 / 2a + v a / 2j`` of that joint at
0.9 of its limits), where a stop inside the range is physically possible. docs/design.md quotes
the printed lines.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan import realtime, trajectory

SCALE = 0.9


def states(robot, n: int, seed: int):
    """``n`` states ``(q, qd, qdd, room)`` toward an upper limit (module docstring)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    qd_max, qdd_max, qddd_max = (np.asarray(x) for x in (robot.qd_max, robot.qdd_max, robot.qddd_max))
    for _ in range(n):
        j = rng.integers(6)
        q = rng.uniform(lo, hi) * 0.5
        qd = rng.uniform(-1, 1, 6) * qd_max * 0.5
        qdd = rng.uniform(-1, 1, 6) * qdd_max * 0.3
        gap = rng.uniform(0.0, 0.3)
        q[j], qd[j] = hi[j] - gap, abs(qd[j]) + 0.2
        a, jm = SCALE * qdd_max[j], SCALE * qddd_max[j]
        yield q, qd, qdd, gap > 1.5 * (qd[j] ** 2 / (2 * a) + qd[j] * a / (2 * jm))


def check(robot, plan) -> tuple[float, float]:
    """``(largest excursion beyond a range (rad, <= 0 inside), largest rate / (0.9 Table 2))``."""
    t = jnp.linspace(0.0, float(plan.duration), 2000)
    q, qd, qdd, qddd = (np.asarray(x) for x in trajectory.sample(plan, t))
    over = np.max(np.maximum(q - np.asarray(robot.q_max), np.asarray(robot.q_min) - q))
    rate = max(np.max(np.abs(x) / (SCALE * np.asarray(m)))
               for x, m in ((qd, robot.qd_max), (qdd, robot.qdd_max), (qddd, robot.qddd_max)))
    return float(over), float(rate)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.states < 1:
        raise ValueError(f"--states must be >= 1, got {args.states}")
    jax.config.update("jax_enable_x64", True)
    robot = jaxplan.irb120(jnp.float64)
    make = jax.jit(realtime.stop_plan, static_argnums=4)
    res = {2: [], 3: []}
    room = []
    for q, qd, qdd, r in states(robot, args.states, args.seed):
        room.append(r)
        for k in res:
            res[k].append(check(robot, make(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd), k, SCALE)))
    room = np.asarray(room)
    for k, name in ((2, "one quintic (2 segments)"), (3, "range split (3 segments)")):
        over, rate = np.asarray(res[k]).T
        for label, m in (("all", np.ones_like(room)), ("with room", room)):
            out = over[m] > 1e-6
            print(f"{name:26s} {label:9s} {int(m.sum()):4d} states: {int(out.sum()):3d} leave a range "
                  f"(max {max(over[m].max(), 0.0):.4f} rad), {int((rate[m] > 1 + 1e-3).sum())} above 0.9 x Table 2's rates")


if __name__ == "__main__":
    main()
