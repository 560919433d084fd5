"""``python -m experiments.sweep_approach``: robot-caused runs by the robot's closing speed.

Checked against the MuJoCo check's own classification (``jaxplan.sim.APPROACH_TOL``) on a
committed sweep, and on hand-made rows where the answer is known."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from experiments import sweep_approach
from jaxplan import sim

_CSV = Path(__file__).resolve().parents[1] / "results" / "sweep_gpu_h200_check6000_default" / "scenarios.csv"


def _row(cause: str, speed: float, reason: str = "") -> dict:
    return {"cause": cause, "max_approach_speed": str(speed), "reason": reason,
            "alarm_s": "0.4", "obstacle_speed": "1.0"}


def test_at_the_sweeps_tolerance_the_count_is_the_sweeps_own():
    with open(_CSV, newline="") as fh:
        rows = list(csv.DictReader(fh))
    robot = sum(r["cause"] == "robot" for r in rows)
    assert robot > 0
    assert sweep_approach.robot_caused_at(rows, sim.APPROACH_TOL) == robot
    counts = [sweep_approach.robot_caused_at(rows, t) for t in sweep_approach.DEFAULT_TOLS]
    assert counts == sorted(counts, reverse=True) and counts[-1] < robot


def test_counts_and_table_on_known_rows(tmp_path, capsys):
    rows = [_row("robot", 0.007, sweep_approach._IN_FALLBACK), _row("robot", 0.03), _row("obstacle", 0.2),
            _row("none", 0.0)]
    assert [sweep_approach.robot_caused_at(rows, t) for t in (0.005, 0.01, 0.05)] == [2, 1, 0]
    text = sweep_approach.table([rows], ["a"], (0.005, 0.01))
    assert "| robot-caused, closing faster than 10 mm/s | 1 |" in text
    assert "| ... of them first in a fallback stop (at the sweep's own tolerance) | 1 |" in text
    path = tmp_path / "s" / "scenarios.csv"
    path.parent.mkdir()
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    assert sweep_approach.main([str(path), "--tols", "0.005,0.01"]) == 0
    assert "| runs | 4 |" in capsys.readouterr().out


@pytest.mark.parametrize("argv, says", [(["--tols", "0,1"], "--tols"), (["--tols", "a"], "--tols"),
                                        (["--names", "x", "y"], "--names")])
def test_bad_arguments_exit_2(argv, says, capsys):
    assert sweep_approach.main([str(_CSV)] + argv) == 2
    assert says in capsys.readouterr().err
