"""``scenarios.sample_with_models`` and ``python -m experiments.sweep_models``.

The labels are checked against the obstacles' own paths: a ``line`` obstacle moves with constant
acceleration (its velocity is affine in time), the other three models do not.
"""

from __future__ import annotations

import csv

import jax
import numpy as np
import pytest

from experiments import sweep, sweep_models
from jaxplan import irb120, scenarios


def _affine_residual(t, v) -> float:
    """Largest residual (m/s) of the best affine fit of each velocity component over time."""
    A = np.stack([np.ones_like(t), t], axis=1)
    coef, *_ = np.linalg.lstsq(A, v, rcond=None)
    return float(np.max(np.abs(A @ coef - v)))


def test_labels_match_the_paths():
    key = jax.random.PRNGKey(11)
    sc, models = scenarios.sample_with_models(key, 6)
    plain = scenarios.sample(key, 6)
    assert all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in
               zip(jax.tree_util.tree_leaves(sc), jax.tree_util.tree_leaves(plain)))
    assert models.shape == (6, 3) and models.dtype.kind == "i"
    mask = np.asarray(sc.obstacle_mask)
    np.testing.assert_array_equal(models >= 0, mask)
    t = np.arange(np.asarray(sc.obstacle_v).shape[1]) * sc.truth_dt
    seen = set()
    for i, j in zip(*np.nonzero(mask)):
        name = scenarios.MOTION_NAMES[models[i, j]]
        seen.add(name)
        res = _affine_residual(t, np.asarray(sc.obstacle_v)[i, :, j])
        if name == "line":
            assert res < 1e-9, (i, j, res)
        else:
            assert res > 1e-3, (i, j, name, res)
    assert "line" in seen and len(seen) >= 2  # the draw exercises both branches of the check


def test_bad_arguments():
    with pytest.raises(ValueError, match="speed"):
        scenarios.sample_with_models(jax.random.PRNGKey(0), 2, speed=1.0)
    with pytest.raises(ValueError, match="n must be"):
        scenarios.sample_with_models(jax.random.PRNGKey(0), 0)


def _write(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_table_counts_the_runs(tmp_path, capsys):
    seed, idx = 7, [0, 1, 2, 3]
    models = sweep_models.models_of(seed, idx)
    robot = irb120(jax.numpy.float64)
    sc = sweep.scenario_batch(seed, idx, robot)
    np.testing.assert_array_equal([len(models[i]) for i in idx], np.asarray(sc.obstacle_mask).sum(axis=1))
    rows = [{"index": i, "obstacles": len(models[i]), "contacts": 3 * (i % 2), "cause": "robot" if i == 1 else "obstacle" if i == 3 else "none",
             "arrived": str(i == 0), "obstacles_leave": str(i < 2), "arrived_in_time": str(i == 0)} for i in idx]
    _write(tmp_path / "scenarios.csv", rows)
    assert sweep_models.main([str(tmp_path / "scenarios.csv"), "--seed", str(seed), "--names", "a"]) == 0
    out = capsys.readouterr().out
    for name in scenarios.MOTION_NAMES:
        line = next(s for s in out.splitlines() if s.startswith(f"| {name} | any obstacle |"))
        mine = [r for r in rows if name in models[r["index"]]]
        cells = [c.strip() for c in line.split("|")[3:-1]]
        leave = [r for r in mine if r["obstacles_leave"] == "True"]
        assert cells == [str(len(mine)), str(sum(r["contacts"] > 0 for r in mine)),
                         str(sum(r["cause"] == "robot" for r in mine)), str(sum(r["cause"] == "obstacle" for r in mine)),
                         str(sum(r["arrived"] == "True" for r in mine)),
                         f"{sum(r['arrived_in_time'] == 'True' for r in leave)} / {len(leave)}"], (name, line)


def test_refusals(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        sweep_models.main([str(tmp_path / "missing.csv"), "--seed", "1"])
    assert e.value.code == 2 and "no such file" in capsys.readouterr().err
    _write(tmp_path / "s.csv", [{"index": 0}])
    with pytest.raises(SystemExit) as e:
        sweep_models.main([str(tmp_path / "s.csv"), "--seed", "1", "--names", "a", "b"])
    assert e.value.code == 2 and "--names" in capsys.readouterr().err


def test_wrong_seed_is_refused(tmp_path, capsys):
    """A CSV's obstacle counts that the redraw does not reproduce (another --seed) exit 2."""
    models = sweep_models.models_of(7, range(6))
    rows = [{"index": i, "obstacles": len(models[i]), "contacts": 0, "cause": "none", "arrived": "True",
             "obstacles_leave": "False", "arrived_in_time": "False"} for i in range(6)]
    _write(tmp_path / "s.csv", rows)
    assert sweep_models.main([str(tmp_path / "s.csv"), "--seed", "7"]) == 0
    capsys.readouterr()
    other = sweep_models.models_of(8, range(6))
    assert any(len(other[i]) != len(models[i]) for i in range(6))  # else this case could not fail
    with pytest.raises(SystemExit) as e:
        sweep_models.main([str(tmp_path / "s.csv"), "--seed", "8"])
    assert e.value.code == 2 and "--seed" in capsys.readouterr().err


def test_table3_set_reaches_the_config():
    """``table3 --set`` gives the Config that realtime.Config builds from the same values."""
    import argparse
    import dataclasses

    from experiments import _loop_study, table3
    from jaxplan import realtime

    p = argparse.ArgumentParser()
    table3.add_arguments(p)
    args = p.parse_args(["--set", "choice_weights=2,1,1", "--set", "fallback_brake=true",
                         "--set", "replan.ssm_time=0.2"])
    cfg = _loop_study.loop_config(args)
    plain = _loop_study.loop_config(p.parse_args([]))
    want = dataclasses.replace(plain, choice_weights=(2.0, 1.0, 1.0), fallback_brake=True,
                               replan=dataclasses.replace(plain.replan, ssm_time=0.2))
    assert cfg == want and cfg != plain
    assert isinstance(want, realtime.Config)
    assert "--set choice_weights=2,1,1 --set fallback_brake=true" in _loop_study.command_line("table3", args)
