"""``jaxplan sweep``: random scenarios through the loop, MuJoCo-checked; resume and outputs.

One tiny sweep (3 scenarios in chunks of 2: the last chunk is padded, so one compile), then a
rerun after one chunk is deleted (a run killed before it wrote that chunk) and the other
tampered with: the final files are byte-identical and nothing compiles again.
"""

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest

import jaxplan
from experiments import sweep

ARGS = ["--scenarios", "3", "--seed", "5", "--frames", "24", "--particles", "4", "--archive", "4",
        "--iterations", "2", "--chunk", "2", "--workers", "1", "--sim-rate", "100",
        "--set", "trigger_margin=0.06"]


def _args(out):
    p = argparse.ArgumentParser()
    sweep.add_arguments(p)
    return p.parse_args([*ARGS, "--out", str(out)])


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    assert sweep.run(_args(out)) == 0
    return out


def test_outputs_and_their_consistency(swept):
    summary = json.loads((swept / "summary.json").read_text())
    rows = list(csv.DictReader((swept / "scenarios.csv").open()))
    assert summary["scenarios"] == 3 and [int(r["index"]) for r in rows] == [0, 1, 2]
    for name in ("clearance_cdf.png", "arrival_ratio.png", "outcomes.png", "speed.json", "provenance.json"):
        assert (swept / name).stat().st_size > 0
    for r in rows:
        assert int(r["robot_caused_contacts"]) + int(r["obstacle_caused_contacts"]) == int(r["contacts"])
        assert (r["cause"] == "none") == (int(r["contacts"]) == 0)
        assert int(r["robot_caused_onsets"]) == 0 or r["cause"] == "robot"  # an onset is a contact sample
        assert (r["reason"] != "") or r["arrived_in_time"] == "True"
        assert (r["limit_excess"] == "") == (r["within_limits"] == "True")
        assert (r["alarm_s"] == "nan") == (int(r["contacts"]) == 0)
    k = summary["contact_runs"]["count"]
    assert k == sum(int(r["contacts"]) > 0 for r in rows)
    lo, hi = summary["contact_runs"]["ci95"]
    assert 0.0 <= lo <= k / 3 <= hi <= 1.0
    assert summary["robot_caused_contact_runs"]["count"] + summary["obstacle_caused_contact_runs"]["count"] == k
    assert summary["robot_caused_onset_runs"]["count"] <= summary["robot_caused_contact_runs"]["count"]
    closing = [float(r["max_approach_speed"]) for r in rows if r["cause"] == "robot"]
    qs = summary["robot_caused_approach_speed"]
    if closing:  # written to the CSV with 6 significant digits
        assert (qs["q00"], qs["q100"]) == pytest.approx((min(closing), max(closing)), rel=1e-5)
    else:
        assert (qs["q00"], qs["q100"]) == (None, None)
    speed = json.loads((swept / "speed.json").read_text())
    assert speed["scenario_frames"] == 2 * 2 * 24 and speed["scenario_frames_per_s"] > 0
    md = (swept / "summary.md").read_text()
    assert f"| runs with a MuJoCo robot-obstacle contact | {k} / 3 |" in md
    assert "--seed 5" in md and "--set trigger_margin=0.06" in md  # the command that reproduces it


def test_motion_models_column_is_the_sampler_s_draw(swept):
    """scenarios.csv's motion_models, written from the draw that made the scenarios, against the
    draw made again by ``python -m experiments.sweep_models`` (its labels are checked against
    the obstacles' paths in tests/test_sweep_models.py)."""
    from experiments import sweep_models

    rows = list(csv.DictReader((swept / "scenarios.csv").open()))
    again = sweep_models.models_of(5, [0, 1, 2])
    assert [tuple(r["motion_models"].split("+")) for r in rows] == [again[i] for i in (0, 1, 2)]
    assert [len(again[i]) for i in (0, 1, 2)] == [int(r["obstacles"]) for r in rows]


def test_sweep_models_reads_the_column(swept, monkeypatch, capsys):
    """Where the CSV has the column, the tool does not draw the scenarios again."""
    from experiments import sweep_models

    def no_redraw(*a, **k):
        raise AssertionError("drew the scenarios again")

    monkeypatch.setattr(sweep_models, "models_of", no_redraw)
    assert sweep_models.main([str(swept / "scenarios.csv"), "--seed", "5"]) == 0
    assert "| line | any obstacle |" in capsys.readouterr().out


def test_limit_excess_names_the_limits_a_run_left():
    robot = jaxplan.irb120()
    ok = {"q_in_range": True, "max_abs_qd": 0.5 * np.asarray(robot.qd_max), "max_abs_qdd": np.asarray(robot.qdd_max),
          "max_abs_qddd": np.zeros(6)}
    assert sweep.limit_excess(ok, robot) == ""  # at a limit is within it
    jerk = np.zeros(6)
    jerk[3] = 1.13 * float(robot.qddd_max[3])
    bad = ok | {"q_in_range": False, "max_abs_qddd": jerk}
    assert sweep.limit_excess(bad, robot) == "q out of range; qddd J4 1.13x"  # a report of before q_excess
    excess = np.zeros(6)
    excess[4] = 0.0612
    assert sweep.limit_excess(bad | {"q_excess": excess, "q_out_t": 3.2}, robot) == "q J5 +0.0612 rad at 3.20 s; qddd J4 1.13x"


def test_warning_before_the_first_contact_and_the_obstacle_speed():
    from types import SimpleNamespace as NS
    t = np.arange(10) / 30.0
    pred = np.array([0.3, 0.2, 0.01, 0.2, 0.1, 0.04, 0.0, -0.02, -0.1, -0.1])  # calm until frame 4
    f = NS(t=t, predicted_clearance=pred)
    v = np.zeros((100, 2, 3))
    v[:, 0, 0], v[:, 1, 1] = 0.5, 3.0  # the second obstacle is padding (masked): not counted
    sc = NS(truth_dt=0.01, obstacle_v=v, obstacle_mask=np.array([True, False]))
    rep = {"contacts": 4, "first_contact_t": 7.5 / 30.0}
    alarm, speed = sweep.warning(rep, f, sc, 30.0, 0.05)
    assert alarm == pytest.approx(7.5 / 30 - 5 / 30) and speed == pytest.approx(0.5)
    # an alarm from the first frame on: the whole time before the contact
    assert sweep.warning(rep, NS(t=t, predicted_clearance=pred - 1.0), sc, 30.0, 0.05)[0] == pytest.approx(7.5 / 30)
    # no frame before the contact raised one: no warning
    assert sweep.warning({"contacts": 1, "first_contact_t": 1.5 / 30}, f, sc, 30.0, 0.05)[0] == 0.0
    assert all(np.isnan(sweep.warning({"contacts": 0, "first_contact_t": float("nan")}, f, sc, 30.0, 0.05)))


def test_resume_after_a_lost_and_a_tampered_chunk_is_byte_identical(swept):
    before = {n: (swept / n).read_bytes() for n in ("summary.json", "summary.md", "scenarios.csv")}
    first, second = sorted((swept / "chunks").glob("chunk_*.json"))
    second.unlink()  # killed before this chunk was written (writes are atomic)
    data = json.loads(first.read_text())
    data["rows"][0]["contacts"] = 12345  # tampered: its checksum no longer holds
    first.write_text(json.dumps(data))
    assert sweep.run(_args(swept)) == 0
    after = {n: (swept / n).read_bytes() for n in before}
    assert after == before
    assert any((swept / "chunks" / "rejected").iterdir())
    assert json.loads((swept / "speed.json").read_text())["compile_s"] == 0.0  # nothing compiled again


def test_wilson_interval_against_the_closed_form():
    from experiments._sweep_report import wilson

    lo, hi = wilson(0, 200)
    assert lo == 0.0 and hi == pytest.approx(0.01884, abs=1e-4)  # the "rule of three"-like bound
    lo, hi = wilson(50, 100)
    assert np.isclose(lo, 0.4038, atol=1e-4) and np.isclose(hi, 0.5962, atol=1e-4)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # two more processes compile the loop (~3 min on 2 cores)
def test_two_processes_write_the_same_sweep_as_one(swept, tmp_path):
    """``--num-processes 2`` (jax.distributed, two local CPU processes): each runs every other
    chunk, process 0 merges after the barrier; the summary and the CSV are those of one process."""
    import os
    import subprocess
    import sys

    out, port = tmp_path / "two", _free_port()
    cmd = [sys.executable, "-m", "jaxplan.cli", "sweep", *ARGS, "--out", str(out), "--coordinator",
           f"localhost:{port}", "--num-processes", "2"]
    procs = [subprocess.Popen([*cmd, "--process-id", str(i)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, env=dict(os.environ)) for i in (0, 1)]
    logs = [p.communicate(timeout=1200)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], "\n".join(x[-3000:] for x in logs)
    assert len(list((out / "chunks").glob("chunk_*.json"))) == 2
    for name in ("summary.json", "scenarios.csv"):
        assert (out / name).read_bytes() == (swept / name).read_bytes(), name
    assert not (out / "summary.json").exists() or "writes the summary" in logs[1]


def test_a_chunk_read_back_gives_the_rows_of_one_just_computed():
    """JSON stores NaN as null and inf as "inf": read back, a row is what the sweep computed
    (a reused chunk with a run that never arrived once broke the summary)."""
    row = {"arrival_s": float("nan"), "min_distance_m": float("inf"), "reason": "late arrival", "replans": 3}
    from jaxplan import provenance

    back = json.loads(json.dumps(provenance.to_jsonable({"rows": [row]}), allow_nan=False))
    got = sweep._decoded(back)["rows"][0]
    assert np.isnan(got["arrival_s"]) and got["min_distance_m"] == np.inf
    assert got["reason"] == "late arrival" and got["replans"] == 3


def test_sweep_compare_counts_the_shared_scenarios(tmp_path):
    """``experiments.sweep_compare`` over the committed held-out sweep and its first 10 rows with
    two changed: the counts are the hand tallies over the shared 10, the transitions name the
    changed rows; disjoint sweeps are refused."""
    from experiments import sweep_compare

    before = sweep_compare.read(Path(__file__).resolve().parents[1] / "results" / "sweep" / "scenarios.csv")
    after = {i: dict(before[i]) for i in range(10)}
    after[0] = {**after[0], "cause": "none", "contacts": "0", "robot_caused_contacts": "0"}
    after[1] = {**after[1], "fallback_frames": str(float(after[1]["fallback_frames"]) + 10.0)}
    text = sweep_compare.compare(before, after)
    contact_before = sum(int(before[i]["contacts"]) > 0 for i in range(10))
    contact_after = contact_before - (int(before[0]["contacts"]) > 0)
    assert "Over the 10 scenarios both sweeps ran (indices 0-9)" in text
    assert f"| runs with a MuJoCo robot-obstacle contact | {contact_before} | {contact_after} |" in text
    fb = [float(before[i]["fallback_frames"]) for i in range(10)]
    assert f"| fallback frames per run (mean) | {sum(fb) / 10:.1f} | {(sum(fb) + 10) / 10:.1f} |" in text
    assert f"{before[0]['cause']} -> none: 1" in text
    robot = [int(before[i]["robot_caused_contacts"]) for i in range(10)]
    assert (f"| robot-caused contact samples (200 Hz MuJoCo playback) (sum) | {sum(robot)} | "
            f"{sum(robot) - robot[0]} |") in text
    # row 0 lost its contact (and its robot-caused one, if it had one), nothing gained: p = 1
    lost_robot = int(before[0]["cause"] == "robot")
    assert f"robot-caused contact 0 gained / {lost_robot} lost (p = 1)" in text
    assert f"any contact 0 gained / {int(int(before[0]['contacts']) > 0)} lost (p = 1)" in text
    assert "goal reached 0 gained / 0 lost (p = 1)" in text
    with pytest.raises(ValueError, match="share no scenario index"):
        sweep_compare.compare(before, {999: after[0]})


def test_sweep_compare_many_columns_are_the_pairwise_ones(tmp_path, capsys):
    """Three sweeps side by side: every column and every sign-test line is what the two-sweep
    comparison of that sweep against the first gives; a wrong number of names is refused, and
    the command line takes three CSVs (and refuses one, or names of the wrong count)."""
    from experiments import sweep_compare

    base = sweep_compare.read(Path(__file__).resolve().parents[1] / "results" / "sweep" / "scenarios.csv")
    base = {i: base[i] for i in range(12)}
    one = {i: dict(r) for i, r in base.items()}
    one[0] = {**one[0], "cause": "none", "contacts": "0", "robot_caused_contacts": "0"}
    two = {i: dict(r) for i, r in base.items() if i != 11}  # the shared indices are 0-10
    two[2] = {**two[2], "arrived": "False" if two[2]["arrived"] == "True" else "True"}
    text = sweep_compare.compare_many([base, one, two], ["a", "b", "c"])
    assert "Over the 11 scenarios all 3 sweeps ran (indices 0-10)" in text
    shared = {i: base[i] for i in range(11)}
    for name, other in (("b", one), ("c", two)):
        pair = sweep_compare.compare(shared, {i: other[i] for i in range(11)}).splitlines()
        col = 2 if name == "b" else 3
        table = [line for line in text.splitlines() if line.startswith("| ") and "outcome" not in line]
        pair_rows = [line for line in pair if line.startswith("| ") and "outcome" not in line]
        assert [r.split(" | ")[col].strip(" |") for r in table] == [r.split(" | ")[2].strip(" |") for r in pair_rows]
        assert f"{name} against a: " + pair[-1] in text
    with pytest.raises(ValueError, match="one name each"):
        sweep_compare.compare_many([base, one], ["a"])
    paths = []
    for k, rows in enumerate((base, one, two)):
        path = tmp_path / f"s{k}" / "scenarios.csv"
        path.parent.mkdir()
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(base[0]))
            w.writeheader()
            w.writerows(rows.values())
        paths.append(str(path))
    assert sweep_compare.main(paths) == 0
    assert "| outcome | s0 | s1 | s2 |" in capsys.readouterr().out
    for bad in ([paths[0]], [*paths, "--names", "x", "y"]):
        with pytest.raises(SystemExit) as exc:
            sweep_compare.main(bad)
        assert exc.value.code == 2
