"""Two sweeps compared on the scenarios they share (same seed, e.g. a full run and a shorter
rerun after a change): ``python -m experiments.sweep_compare BEFORE/scenarios.csv
AFTER/scenarios.csv``.

Prints a markdown table of the outcome counts over the shared scenario indices (contact runs by
cause, goal reached, in time where the obstacles leave, runs outside a limit, fallback frames
and re-plans per run, the robot-caused contact samples summed over the runs), the run-by-run
transitions of the contact cause, and paired two-sided sign tests on the runs that gained or lost a robot-caused
contact, any contact, or the goal.
"""

from __future__ import annotations

import argparse
import collections
import csv
from pathlib import Path

#: (label, rule over one scenarios.csv row) of the table's count rows
COUNTS = (
    ("runs with a MuJoCo robot-obstacle contact", lambda r: int(r["contacts"]) > 0),
    ("... robot-caused", lambda r: r["cause"] == "robot"),
    ("... ... a contact began robot-caused", lambda r: int(r["robot_caused_onsets"]) > 0),
    ("... obstacle-caused", lambda r: r["cause"] == "obstacle"),
    ("goal reached within the run", lambda r: r["arrived"] == "True"),
    ("obstacles leave the workspace in time", lambda r: r["obstacles_leave"] == "True"),
    ("... goal reached in time", lambda r: r["obstacles_leave"] == "True" and r["arrived_in_time"] == "True"),
    ("runs outside a Table 1/2 limit", lambda r: r["within_limits"] == "False"),
)
MEANS = (("fallback frames per run", "fallback_frames"), ("re-plans per run", "replans"))
#: (label, scenarios.csv column) of the table's sum rows
SUMS = (("robot-caused contact samples (200 Hz MuJoCo playback)", "robot_caused_contacts"),)
#: (label, rule over one row) of the paired sign tests: runs that gained the outcome against runs that lost it
PAIRED = (("robot-caused contact", lambda r: r["cause"] == "robot"),
          ("any contact", lambda r: int(r["contacts"]) > 0),
          ("goal reached", lambda r: r["arrived"] == "True"))


def read(path) -> dict[int, dict]:
    """A sweep's ``scenarios.csv`` as ``{scenario index: row}``."""
    with open(path, newline="") as fh:
        return {int(r["index"]): r for r in csv.DictReader(fh)}


def compare(before: dict[int, dict], after: dict[int, dict]) -> str:
    """The markdown comparison over the indices both hold.

    Raises:
        ValueError: the two share no scenario index.
    """
    shared = sorted(set(before) & set(after))
    if not shared:
        raise ValueError("the two scenarios.csv share no scenario index (different --scenarios ranges?)")
    rows = [f"Over the {len(shared)} scenarios both sweeps ran (indices {shared[0]}-{shared[-1]}):", "",
            "| outcome | before | after |", "|---|---|---|"]
    for label, rule in COUNTS:
        rows.append(f"| {label} | {sum(map(rule, (before[i] for i in shared)))} | "
                    f"{sum(map(rule, (after[i] for i in shared)))} |")
    for label, key in MEANS:
        b, a = (sum(float(s[i][key]) for i in shared) / len(shared) for s in (before, after))
        rows.append(f"| {label} (mean) | {b:.1f} | {a:.1f} |")
    for label, key in SUMS:
        rows.append(f"| {label} (sum) | {sum(int(before[i][key]) for i in shared)} | "
                    f"{sum(int(after[i][key]) for i in shared)} |")
    moves = collections.Counter((before[i]["cause"], after[i]["cause"]) for i in shared)
    rows += ["", "Contact cause, run by run (before -> after): "
             + ", ".join(f"{b} -> {a}: {n}" for (b, a), n in sorted(moves.items())), "", _sign_tests(before, after, shared)]
    return "\n".join(rows) + "\n"


def _sign_tests(before: dict, after: dict, shared: list) -> str:
    """Paired two-sided sign tests (``scipy.stats.binomtest``, p = 1/2) on the runs whose outcome
    changed: for each of :data:`PAIRED`, the runs that gained it against those that lost it."""
    from scipy.stats import binomtest  # noqa: PLC0415

    parts = []
    for label, rule in PAIRED:
        gained = sum(rule(after[i]) and not rule(before[i]) for i in shared)
        lost = sum(rule(before[i]) and not rule(after[i]) for i in shared)
        p = binomtest(gained, gained + lost).pvalue if gained + lost else 1.0
        parts.append(f"{label} {gained} gained / {lost} lost (p = {p:.2g})")
    return "Paired sign tests (two-sided, on the runs that changed): " + "; ".join(parts)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.sweep_compare", description=__doc__.split("\n\n")[0])
    p.add_argument("before", type=Path, help="the first sweep's scenarios.csv")
    p.add_argument("after", type=Path, help="the second sweep's scenarios.csv")
    args = p.parse_args(argv)
    for path in (args.before, args.after):
        if not path.is_file():
            p.error(f"{path}: no such file (a sweep's scenarios.csv)")
    print(compare(read(args.before), read(args.after)), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
