"""Which contacts of a sweep were avoidable: ``jaxplan sweep --hindsight``'s columns as a table.

  python -m experiments.sweep_hindsight DIR/scenarios.csv [OTHER/scenarios.csv ...]

Prints, for the contact runs of one ``scenarios.csv`` written with ``--hindsight``, by cause
(robot- or obstacle-caused) and by whether a motion of the ``jaxplan.hindsight`` family from the
alarm's first frame kept clear of the true obstacle paths: the number of runs and the medians of
the warning (``alarm_s``), the obstacle's speed at contact, the MuJoCo minimum distance, the
bound and the plain stop's clearance; then how many were avoidable with a margin of 2 and 5 cm.
With more CSVs (other sweeps of the same scenarios, e.g. with a loop option on): for each, how
the first sweep's contact runs of each class ended there (no contact, obstacle- or
robot-caused), and how many of the first sweep's contact-free runs have a contact there.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

__all__ = ["load", "table", "outcomes", "main"]

_MEDIANS = (("alarm_s", "warning (s)", ".2f"), ("obstacle_speed", "obstacle speed (m/s)", ".2f"),
            ("min_distance_m", "MuJoCo min distance (m)", ".3f"), ("hindsight_clearance_m", "bound (m)", ".3f"),
            ("hindsight_stop_clearance_m", "plain stop (m)", ".3f"))


def _read(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def load(path, contact_only: bool = True) -> list[dict]:
    """The contact runs (every run: ``contact_only=False``) of a ``--hindsight`` scenarios.csv
    (ValueError if it has no such columns)."""
    rows = _read(path)
    if rows and "hindsight_clearance_m" not in rows[0]:
        raise ValueError(f"{path}: no hindsight columns (run jaxplan sweep with --hindsight)")
    return [r for r in rows if int(r["contacts"]) > 0 or not contact_only]


def _classes():
    for cause in ("robot", "obstacle"):
        for avoidable in ("True", "False"):
            yield cause, avoidable, f"{cause}-caused, {'avoidable' if avoidable == 'True' else 'not avoidable'} with hindsight"


def table(rows: list[dict]) -> str:
    """The markdown table and the margin counts (see the module)."""
    head = "| contact runs | runs | " + " | ".join(f"median {label}" for _, label, _ in _MEDIANS) + " |"
    lines = [head, "|" + "---|" * (2 + len(_MEDIANS))]
    for cause, avoidable, label in _classes():
        rs = [r for r in rows if r["cause"] == cause and r["hindsight_avoidable"] == avoidable]
        meds = [format(float(np.median([float(r[k]) for r in rs])), fmt) if rs else "--" for k, _, fmt in _MEDIANS]
        lines.append(f"| {label} | {len(rs)} | " + " | ".join(meds) + " |")
    bound = np.asarray([float(r["hindsight_clearance_m"]) for r in rows])
    lines += ["", f"Of {len(rows)} contact runs: {int(np.sum(bound > 0))} avoidable, {int(np.sum(bound > 0.02))} "
              f"with a margin over 2 cm, {int(np.sum(bound > 0.05))} over 5 cm; the plain stop kept clear in "
              f"{sum(1 for r in rows if float(r['hindsight_stop_clearance_m']) > 0)}."]
    return "\n".join(lines)


def outcomes(first: list[dict], other: list[dict], name: str) -> str:
    """How the runs of ``first`` (every row of a ``--hindsight`` sweep) ended in ``other`` (the
    rows of another sweep), over the scenario indices both hold: the contact runs by class, and
    the contact-free ones that gained a contact."""
    by = {int(r["index"]): r for r in other}
    mine = [r for r in first if int(r["index"]) in by]
    ends = ("none", "obstacle", "robot")
    lines = [f"In {name} ({len(mine)} shared scenarios):", "",
             "| contact runs of the first sweep | runs | no contact | obstacle-caused | robot-caused |",
             "|---|---|---|---|---|"]
    for cause, avoidable, label in _classes():
        rs = [r for r in mine if int(r["contacts"]) > 0 and r["cause"] == cause and r["hindsight_avoidable"] == avoidable]
        n = [sum(by[int(r["index"])]["cause"] == e for r in rs) for e in ends]
        lines.append(f"| {label} | {len(rs)} | " + " | ".join(map(str, n)) + " |")
    clean = [by[int(r["index"])]["cause"] for r in mine if int(r["contacts"]) == 0]
    lines += ["", f"Of the first sweep's {len(clean)} contact-free runs, {sum(c != 'none' for c in clean)} have a "
              f"contact in {name} ({clean.count('obstacle')} obstacle-caused, {clean.count('robot')} robot-caused)."]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or not all(Path(a).is_file() for a in argv):
        print("usage: python -m experiments.sweep_hindsight DIR/scenarios.csv (written with --hindsight) "
              "[OTHER/scenarios.csv ...]", file=sys.stderr)
        return 2
    print(table(load(argv[0])))
    first = load(argv[0], contact_only=False)
    for path in argv[1:]:
        print("\n" + outcomes(first, _read(path), Path(path).parent.name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
