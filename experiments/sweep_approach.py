"""How fast was the robot moving at its robot-caused contacts? A sweep's robot-caused runs by the
robot's closing speed, the warning they had and the obstacle's speed.

  python -m experiments.sweep_approach DIR/scenarios.csv [OTHER/scenarios.csv ...] [--names NAME ...]
                                       [--tols 0.005,0.01,0.02,0.05,0.1]

``jaxplan sweep`` calls a contact run robot-caused when, at some contact sample of the MuJoCo
playback, the robot's own motion closes the distance to the obstacle it touches faster than
:data:`jaxplan.sim.APPROACH_TOL` (5 mm/s); ``max_approach_speed`` is the largest such closing
speed over the run's contact samples. So a run is robot-caused at a tolerance ``tol`` exactly when
its ``max_approach_speed`` exceeds ``tol`` (for ``tol`` >= the sweep's own): the counts below are
read from the CSV, not computed again. Also, per sweep, the quantiles (0, 25, 50, 75, 100 %) over
its robot-caused runs of the robot's closing speed (m/s), of the warning before the first
contact (``alarm_s``, s) and of the fastest obstacle's speed then (m/s), and how many of them made
their first contact in a fallback stop (the ``reason`` column).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

__all__ = ["robot_caused_at", "table", "main"]

#: m/s: the closing-speed tolerances of the table (the first is jaxplan.sim.APPROACH_TOL)
DEFAULT_TOLS = (0.005, 0.01, 0.02, 0.05, 0.1)
_QUANTILES = (0.0, 0.25, 0.5, 0.75, 1.0)
_IN_FALLBACK = "contact (robot-caused) while stopped by the fallback"


def robot_caused_at(rows: list[dict], tol: float) -> int:
    """The runs that would be robot-caused with closing-speed tolerance ``tol`` (m/s; at least
    the sweep's own, :data:`jaxplan.sim.APPROACH_TOL`): robot-caused runs whose largest robot
    closing speed over their contact samples exceeds ``tol``."""
    return sum(1 for r in rows if r["cause"] == "robot" and float(r["max_approach_speed"]) > tol)


def _quantiles(rows: list[dict], column: str) -> str:
    v = np.array([float(r[column]) for r in rows], float)
    v = v[np.isfinite(v)]
    return " / ".join(f"{q:.3g}" for q in np.quantile(v, _QUANTILES)) if v.size else "-"


def table(sweeps: list[list[dict]], names: list[str], tols=DEFAULT_TOLS) -> str:
    """The markdown table: one column per sweep."""
    head = ["| of each sweep's runs | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    lines = [f"| runs | {' | '.join(str(len(s)) for s in sweeps)} |"]
    for tol in tols:
        lines.append(f"| robot-caused, closing faster than {tol * 1000:g} mm/s | "
                     + " | ".join(str(robot_caused_at(s, tol)) for s in sweeps) + " |")
    robot = [[r for r in s if r["cause"] == "robot"] for s in sweeps]
    lines.append("| ... of them first in a fallback stop (at the sweep's own tolerance) | "
                 + " | ".join(str(sum(r["reason"] == _IN_FALLBACK for r in s)) for s in robot) + " |")
    for column, label in (("max_approach_speed", "robot closing speed (m/s)"),
                          ("alarm_s", "warning before the first contact (s)"),
                          ("obstacle_speed", "obstacle speed then (m/s)")):
        lines.append(f"| {label}, quantiles 0/25/50/75/100 % | "
                     + " | ".join(_quantiles(s, column) for s in robot) + " |")
    return "\n".join(head + lines)


def _tols(text: str) -> tuple[float, ...]:
    try:
        tols = tuple(float(v) for v in text.split(","))
    except ValueError:
        tols = ()
    if not tols or not all(np.isfinite(t) and t > 0 for t in tols):
        raise ValueError(f"--tols must be comma-separated numbers > 0 (m/s), got {text!r}")
    return tols


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.sweep_approach", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("csv", nargs="+", help="scenarios.csv of jaxplan sweep (one or more)")
    p.add_argument("--names", nargs="+", help="a column name per CSV (default: the folder names)")
    p.add_argument("--tols", default=",".join(f"{t:g}" for t in DEFAULT_TOLS),
                   help="closing-speed tolerances, m/s, comma-separated")
    args = p.parse_args(argv)
    try:
        tols = _tols(args.tols)
        if args.names is not None and len(args.names) != len(args.csv):
            raise ValueError(f"--names needs one name per CSV ({len(args.csv)}), got {len(args.names)}")
        for c in args.csv:
            if not Path(c).is_file():
                raise ValueError(f"no such scenarios.csv: {c}")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    sweeps = []
    for c in args.csv:
        with open(c, newline="") as fh:
            sweeps.append(list(csv.DictReader(fh)))
    names = args.names or [Path(c).parent.name for c in args.csv]
    print(table(sweeps, names, tols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
