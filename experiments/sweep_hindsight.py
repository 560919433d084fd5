"""Which contacts of a sweep were avoidable: ``jaxplan sweep --hindsight``'s columns as a table.

  python -m experiments.sweep_hindsight DIR/scenarios.csv

Prints, for the contact runs of one ``scenarios.csv`` written with ``--hindsight``, by cause
(robot- or obstacle-caused) and by whether a motion of the ``jaxplan.hindsight`` family from the
alarm's first frame kept clear of the true obstacle paths: the number of runs and the medians of
the warning (``alarm_s``), the obstacle's speed at contact, the MuJoCo minimum distance, the
bound and the plain stop's clearance; then how many were avoidable with a margin of 2 and 5 cm.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

__all__ = ["load", "table", "main"]

_MEDIANS = (("alarm_s", "warning (s)", ".2f"), ("obstacle_speed", "obstacle speed (m/s)", ".2f"),
            ("min_distance_m", "MuJoCo min distance (m)", ".3f"), ("hindsight_clearance_m", "bound (m)", ".3f"),
            ("hindsight_stop_clearance_m", "plain stop (m)", ".3f"))


def load(path) -> list[dict]:
    """The contact runs of a ``--hindsight`` scenarios.csv (ValueError if it has no such columns)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and "hindsight_clearance_m" not in rows[0]:
        raise ValueError(f"{path}: no hindsight columns (run jaxplan sweep with --hindsight)")
    return [r for r in rows if int(r["contacts"]) > 0]


def table(rows: list[dict]) -> str:
    """The markdown table and the margin counts (see the module)."""
    head = "| contact runs | runs | " + " | ".join(f"median {label}" for _, label, _ in _MEDIANS) + " |"
    lines = [head, "|" + "---|" * (2 + len(_MEDIANS))]
    for cause in ("robot", "obstacle"):
        for avoidable in ("True", "False"):
            rs = [r for r in rows if r["cause"] == cause and r["hindsight_avoidable"] == avoidable]
            meds = [format(float(np.median([float(r[k]) for r in rs])), fmt) if rs else "--" for k, _, fmt in _MEDIANS]
            label = f"{cause}-caused, {'avoidable' if avoidable == 'True' else 'not avoidable'} with hindsight"
            lines.append(f"| {label} | {len(rs)} | " + " | ".join(meds) + " |")
    bound = np.asarray([float(r["hindsight_clearance_m"]) for r in rows])
    lines += ["", f"Of {len(rows)} contact runs: {int(np.sum(bound > 0))} avoidable, {int(np.sum(bound > 0.02))} "
              f"with a margin over 2 cm, {int(np.sum(bound > 0.05))} over 5 cm; the plain stop kept clear in "
              f"{sum(1 for r in rows if float(r['hindsight_stop_clearance_m']) > 0)}."]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or not Path(argv[0]).is_file():
        print("usage: python -m experiments.sweep_hindsight DIR/scenarios.csv (written with --hindsight)", file=sys.stderr)
        return 2
    print(table(load(argv[0])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
