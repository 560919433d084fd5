"""Sweeps compared on the scenarios they share (same seed, e.g. a full run and a shorter
rerun after a change): ``python -m experiments.sweep_compare BEFORE/scenarios.csv
AFTER/scenarios.csv [MORE/scenarios.csv ...] [--names N1 N2 ...]``.

Prints a markdown table of the outcome counts over the shared scenario indices (contact runs by
cause, goal reached, in time where the obstacles leave, runs outside a limit, fallback frames
and re-plans per run, the robot-caused contact samples summed over the runs), the run-by-run
transitions of the contact cause, and paired two-sided sign tests on the runs that gained or lost a robot-caused
contact, any contact, or the goal. With more than two sweeps: one column per sweep (headed by
``--names``, default each CSV's folder name) and the sign tests of every later sweep against the
first; no transitions.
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
    shared = _shared([before, after], "the two")
    rows = [f"Over the {len(shared)} scenarios both sweeps ran (indices {shared[0]}-{shared[-1]}):", "",
            *_table([before, after], ["before", "after"], shared)]
    moves = collections.Counter((before[i]["cause"], after[i]["cause"]) for i in shared)
    rows += ["", "Contact cause, run by run (before -> after): "
             + ", ".join(f"{b} -> {a}: {n}" for (b, a), n in sorted(moves.items())), "", _sign_tests(before, after, shared)]
    return "\n".join(rows) + "\n"


def compare_many(sweeps: list[dict[int, dict]], names: list[str]) -> str:
    """Two or more sweeps side by side over the indices all of them hold: one column per sweep,
    headed by ``names``, and the paired sign tests of every later sweep against the first.

    Raises:
        ValueError: fewer than two sweeps, not one name per sweep, or no index they all hold.
    """
    if len(sweeps) < 2 or len(names) != len(sweeps):
        raise ValueError(f"need two or more sweeps and one name each, got {len(sweeps)} sweeps and {len(names)} names")
    shared = _shared(sweeps, f"the {len(sweeps)}")
    rows = [f"Over the {len(shared)} scenarios all {len(sweeps)} sweeps ran (indices {shared[0]}-{shared[-1]}):",
            "", *_table(sweeps, names, shared), ""]
    rows += [f"{name} against {names[0]}: " + _sign_tests(sweeps[0], s, shared) for name, s in zip(names[1:], sweeps[1:])]
    return "\n".join(rows) + "\n"


def _shared(sweeps: list[dict], what: str) -> list[int]:
    shared = sorted(set.intersection(*(set(s) for s in sweeps)))
    if not shared:
        raise ValueError(f"{what} scenarios.csv share no scenario index (different --scenarios ranges?)")
    return shared


def _table(sweeps: list[dict], names: list[str], shared: list[int]) -> list[str]:
    """The markdown table's lines: one column per sweep."""
    rows = ["| outcome | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for label, rule in COUNTS:
        rows.append(f"| {label} | " + " | ".join(str(sum(map(rule, (s[i] for i in shared)))) for s in sweeps) + " |")
    for label, key in MEANS:
        rows.append(f"| {label} (mean) | " + " | ".join(
            f"{sum(float(s[i][key]) for i in shared) / len(shared):.1f}" for s in sweeps) + " |")
    for label, key in SUMS:
        rows.append(f"| {label} (sum) | " + " | ".join(str(sum(int(s[i][key]) for i in shared)) for s in sweeps) + " |")
    return rows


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
    p.add_argument("csv", type=Path, nargs="+", metavar="SCENARIOS_CSV",
                   help="two or more sweeps' scenarios.csv, the first the one the others are compared with")
    p.add_argument("--names", nargs="+", default=None,
                   help="column names, one per CSV (more than two CSVs; default: each CSV's folder name)")
    args = p.parse_args(argv)
    if len(args.csv) < 2:
        p.error(f"need two or more scenarios.csv, got {len(args.csv)}")
    for path in args.csv:
        if not path.is_file():
            p.error(f"{path}: no such file (a sweep's scenarios.csv)")
    if args.names is not None and len(args.names) != len(args.csv):
        p.error(f"--names needs one name per CSV ({len(args.csv)}), got {len(args.names)}")
    sweeps = [read(path) for path in args.csv]
    if len(sweeps) == 2 and args.names is None:
        print(compare(*sweeps), end="")
    else:
        print(compare_many(sweeps, args.names or [path.parent.name for path in args.csv]), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
