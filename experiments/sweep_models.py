"""A sweep's outcomes by the obstacles' motion models.

  python -m experiments.sweep_models DIR/scenarios.csv [OTHER/scenarios.csv ...] --seed S [--float32]
                                     [--names NAME ...]

``jaxplan sweep`` draws each obstacle's motion from one of four models (``line``,
``min_jerk_reach``, ``sinusoidal``, ``random_smooth``; :data:`jaxplan.scenarios.MOTION_NAMES`),
and ``scenarios.csv`` says which in its ``motion_models`` column; for a CSV written before the
column, this draws them again (:func:`jaxplan.scenarios.sample_with_models` with the sweep's
scenario rule, scenario ``i`` of seed ``S`` from ``fold_in(PRNGKey(S), i)``; ``--float32`` for a
sweep run with ``--float32``, whose draws are made with the float32 robot). It prints, per model, the runs with at least one
obstacle of that model and the runs whose only obstacle has it: how many there are, with a
MuJoCo contact (robot- / obstacle-caused), reaching the goal, and in time where the obstacles
leave. With several CSVs of the same scenarios (other loop settings), one column group each.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

__all__ = ["models_of", "table", "main"]

_COUNTS = (("runs", lambda r: True), ("contact", lambda r: int(r["contacts"]) > 0),
           ("robot", lambda r: r["cause"] == "robot"), ("obstacle", lambda r: r["cause"] == "obstacle"),
           ("goal", lambda r: r["arrived"] == "True"),
           ("in time / leave", None))


def models_of(seed: int, indices, float32: bool = False) -> dict[int, tuple[str, ...]]:
    """Scenario index -> the motion-model names of its obstacles (the sweep's draw of each)."""
    import jaxplan  # noqa: F401, PLC0415  (sets XLA flags before jax)
    import jax  # noqa: PLC0415

    from jaxplan import irb120, scenarios  # noqa: PLC0415

    if not float32:
        jax.config.update("jax_enable_x64", True)
    robot = irb120(jax.numpy.float32 if float32 else jax.numpy.float64)
    base = jax.random.PRNGKey(seed)
    out = {}
    for i in indices:
        m = scenarios.sample_with_models(jax.random.fold_in(base, int(i)), 1, robot=robot)[1][0]
        out[int(i)] = tuple(scenarios.MOTION_NAMES[j] for j in m if j >= 0)
    return out


def _cells(rows: list[dict]) -> list[str]:
    cells = [str(sum(1 for r in rows if f(r))) for _, f in _COUNTS[:-1]]
    leave = [r for r in rows if r["obstacles_leave"] == "True"]
    return cells + [f"{sum(r['arrived_in_time'] == 'True' for r in leave)} / {len(leave)}"]


def table(sweeps: list[list[dict]], names: list[str], models: dict[int, tuple[str, ...]]) -> str:
    """The markdown table: per model, runs with an obstacle of it (``any``) and runs whose one
    obstacle has it (``only``), the counts of :data:`_COUNTS` for each sweep."""
    from jaxplan.scenarios import MOTION_NAMES  # noqa: PLC0415

    head = "| model | runs with | " + " | ".join(f"{n}: {c}" for n in names for c, _ in _COUNTS) + " |"
    lines = [head, "|" + "---|" * (2 + len(names) * len(_COUNTS))]
    for name in MOTION_NAMES:
        for label, keep in (("any obstacle", lambda ms: name in ms), ("its only obstacle", lambda ms: ms == (name,))):
            cells = []
            for rows in sweeps:
                cells += _cells([r for r in rows if keep(models[int(r["index"])])])
            lines.append(f"| {name} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _read(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.sweep_models", description=__doc__.split("\n\n")[0])
    p.add_argument("csv", nargs="+", type=Path, help="scenarios.csv of sweeps of the same scenarios")
    p.add_argument("--seed", type=int, required=True, help="the sweeps' --seed")
    p.add_argument("--float32", action="store_true", help="the sweeps ran with --float32")
    p.add_argument("--names", nargs="+", help="a column name per CSV (default: each CSV's folder)")
    args = p.parse_args(argv)
    missing = [str(c) for c in args.csv if not c.is_file()]
    if missing:
        p.error(f"no such file: {', '.join(missing)} (a sweep's scenarios.csv)")
    if args.names is not None and len(args.names) != len(args.csv):
        p.error(f"--names needs one name per CSV: {len(args.csv)} CSVs, {len(args.names)} names")
    sweeps = [_read(c) for c in args.csv]
    indices = sorted({int(r["index"]) for rows in sweeps for r in rows})
    if all("motion_models" in rows[0] for rows in sweeps if rows):  # the sweep wrote them
        models = {int(r["index"]): tuple(r["motion_models"].split("+")) for rows in sweeps for r in rows}
    else:
        models = models_of(args.seed, indices, args.float32)
        wrong = [i for rows in sweeps for r in rows if len(models[i := int(r["index"])]) != int(r["obstacles"])]
        if wrong:  # the draw is not the sweep's: another seed, or float32 against float64
            p.error(f"the scenarios drawn with --seed {args.seed}{' --float32' if args.float32 else ''} do not have "
                    f"the CSV's obstacle counts (first at index {wrong[0]}): give the sweep's --seed and --float32")
    counts = np.bincount([len(m) for m in models.values()])
    print(f"{len(indices)} scenarios of seed {args.seed}; obstacles per scenario: "
          + ", ".join(f"{k}: {c}" for k, c in enumerate(counts) if c) + "\n")
    print(table(sweeps, args.names or [c.parent.name for c in args.csv], models))
    return 0


if __name__ == "__main__":
    sys.exit(main())
