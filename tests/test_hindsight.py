"""``jaxplan.hindsight.escape_bound``: could a limit-respecting motion have kept clear?

The escape it finds is replayed in MuJoCo (``sim.validate``: its own collision geometry and
distances, Table 2 on finite differences) with the obstacle on its true path; the plain stop of
the same state is hit. An obstacle already inside the arm leaves nothing avoidable; a state
beyond the limits leaves no valid candidate. And ``jaxplan sweep --hindsight``'s columns.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from experiments import _sweep_hindsight
from jaxplan import hindsight, sim, trajectory
from crossing_cases import crossing as _crossing


_bound = jax.jit(lambda robot, sc, q, t0, qd=None: hindsight.escape_bound(
    robot, sc, q, jnp.zeros_like(q) if qd is None else qd, jnp.zeros_like(q), t0))  # one compile per dtype


@pytest.fixture(scope="module")
def bound():
    return _bound


def test_the_escape_keeps_clear_in_mujoco_where_the_stop_is_hit(bound):
    robot, sc = _crossing()
    e = bound(robot, sc, sc.q_start, 0.0)
    assert float(e.stop_clearance) < 0 < float(e.clearance)
    assert int(e.index) > 0
    # replay the escape in MuJoCo from t0 = 0, at 1 kHz over the window
    t = np.linspace(0.0, hindsight.WINDOW, 2501)
    q, qd, qdd, qddd = (np.asarray(x) for x in trajectory.sample(e.plan, jnp.asarray(t)))
    rep = sim.validate(sim.Trajectory(t, q, qd, qdd, qddd), sc, robot=robot)
    assert rep.contacts == 0 and rep.min_distance > 0
    assert rep.within_limits
    # and Table 2 on finite differences of the positions alone
    dt = t[1] - t[0]
    fd_v = np.gradient(q, dt, axis=0)
    fd_a = np.gradient(fd_v, dt, axis=0)
    assert np.all(np.abs(fd_v) <= np.asarray(robot.qd_max) * 1.001)
    assert np.all(np.abs(fd_a[2:-2]) <= np.asarray(robot.qdd_max) * 1.01)
    # the plain stop, replayed the same way, is hit
    rest = np.broadcast_to(np.asarray(sc.q_start), q.shape)
    zero = np.zeros_like(q)
    assert sim.validate(sim.Trajectory(t, rest, zero, zero, zero), sc, robot=robot).contacts > 0


def test_nothing_is_avoidable_with_the_obstacle_already_inside(bound):
    robot, sc = _crossing(speed=0.0, radius=0.12)  # resting on the tool from the start
    e = bound(robot, sc, sc.q_start, 0.5)
    assert float(e.clearance) < 0 and float(e.stop_clearance) < 0


def test_a_state_beyond_the_limits_leaves_no_valid_candidate(bound):
    robot, sc = _crossing()
    e = bound(robot, sc, sc.q_start, 0.0, 3.0 * robot.qd_max)
    assert not bool(jnp.any(e.valid)) and float(e.clearance) == -np.inf


def test_the_best_is_the_largest_valid_clearance(bound):
    robot, sc = _crossing(speed=0.4)
    e = bound(robot, sc, sc.q_start, 0.0)
    assert float(e.clearance) >= float(e.stop_clearance)
    assert bool(e.valid[int(e.index)])


@pytest.mark.slow  # a float32 compile of the family (about 14 s here)
def test_float32_finds_the_same_bound(bound):
    robot, sc = _crossing(speed=0.4)
    e = bound(robot, sc, sc.q_start, 0.0)
    robot32, sc32 = _crossing(speed=0.4, dtype=jnp.float32)
    e32 = bound(robot32, sc32, sc32.q_start, jnp.float32(0.0))
    assert e32.clearance.dtype == jnp.float32
    assert abs(float(e32.clearance) - float(e.clearance)) < 2e-3


class _Frames:
    """The trace fields ``annotate`` reads, for a robot resting at ``q`` for ``n`` frames."""

    def __init__(self, q, n, pred):
        self.q, self.qd, self.qdd = (np.broadcast_to(x, (n, 6)) for x in (q, 0 * q, 0 * q))
        self.t = np.arange(n) / 30.0
        self.predicted_clearance = pred


def test_sweep_columns_from_the_alarms_first_frame():
    robot, sc = _crossing()
    n = 45
    pred = np.where(np.arange(n) < 6, 0.2, -0.1)  # calm until frame 5: the alarm starts at frame 6
    trace = type("T", (), {"frames": _Frames(np.asarray(sc.q_start), n, pred)})()
    host_sc = jax.tree_util.tree_map(np.asarray, sc)
    rows = [{"contacts": 3, "cause": "obstacle"}, {"contacts": 0, "cause": "none"}]
    reports = [{"contacts": 3, "first_contact_t": 1.0}, {"contacts": 0, "first_contact_t": float("nan")}]
    cfg = jaxplan.realtime.Config()
    _sweep_hindsight.annotate(rows, [(trace, host_sc), (trace, host_sc)], reports, cfg, _Pool())
    direct = _bound(robot, sc, sc.q_start, 6 / 30.0)
    assert rows[0]["hindsight_clearance_m"] == pytest.approx(float(direct.clearance), abs=1e-9)
    assert rows[0]["hindsight_avoidable"] is True
    assert np.isnan(rows[1]["hindsight_clearance_m"]) and rows[1]["hindsight_avoidable"] is False
    s = _sweep_hindsight.summarise(rows)
    assert s["contact_runs"] == {"runs": 1, "avoidable": 1, "plain_stop_avoidable": 0}
    assert s["obstacle_caused"]["avoidable"] == 1 and s["robot_caused"]["runs"] == 0


class _Pool:
    map = staticmethod(lambda fn, jobs: [fn(j) for j in jobs])


def test_the_table_counts_what_the_sweep_summarised():
    """``experiments.sweep_hindsight`` on the committed held-out CSV agrees with the sweep's own
    summary.json (written by another function from the rows before they became CSV)."""
    import json
    from pathlib import Path

    from experiments import sweep_hindsight

    folder = Path(__file__).resolve().parents[1] / "results" / "sweep_gpu_h200_hindsight"
    rows = sweep_hindsight.load(folder / "scenarios.csv")
    s = json.loads((folder / "summary.json").read_text())["hindsight"]
    text = sweep_hindsight.table(rows)
    assert f"Of {s['contact_runs']['runs']} contact runs: {s['contact_runs']['avoidable']} avoidable" in text
    assert f"| robot-caused, avoidable with hindsight | {s['robot_caused']['avoidable']} |" in text
    assert f"| obstacle-caused, not avoidable with hindsight | {s['obstacle_caused']['runs'] - s['obstacle_caused']['avoidable']} |" in text
    with pytest.raises(ValueError, match="--hindsight"):
        sweep_hindsight.load(folder.parent / "sweep_gpu_h200_brake_off" / "scenarios.csv")


def test_outcomes_in_another_sweep_agree_with_the_run_by_run_transitions(capsys):
    """``sweep_hindsight.outcomes`` (the default's contact runs by hindsight class, as they ended
    in the escape arm) against ``experiments.sweep_compare``'s transition counts of the same two
    committed CSVs, computed by other code from the same rows."""
    import collections
    import re
    from pathlib import Path

    from experiments import sweep_compare, sweep_hindsight

    res = Path(__file__).resolve().parents[1] / "results"
    first, other = res / "sweep_gpu_h200_hindsight" / "scenarios.csv", res / "sweep_gpu_h200_escape" / "scenarios.csv"
    text = sweep_hindsight.outcomes(sweep_hindsight.load(first, contact_only=False),
                                    list(sweep_compare.read(other).values()), "escape")
    a, b = sweep_compare.read(first), sweep_compare.read(other)
    moves = collections.Counter((a[i]["cause"], b[i]["cause"]) for i in a)
    for cause in ("robot", "obstacle"):
        rows = [re.findall(r"\d+", line) for line in text.splitlines() if line.startswith(f"| {cause}-caused")]
        assert len(rows) == 2
        for k, end in enumerate(("none", "obstacle", "robot")):
            assert sum(int(r[k + 1]) for r in rows) == moves[(cause, end)]
    new = moves[("none", "obstacle")] + moves[("none", "robot")]
    assert (f"Of the first sweep's {sum(moves[('none', e)] for e in ('none', 'obstacle', 'robot'))} contact-free runs, "
            f"{new} have a contact in escape") in text
    assert sweep_hindsight.main([str(first), str(other)]) == 0
    assert "In sweep_gpu_h200_escape (1024 shared scenarios)" in capsys.readouterr().out
    assert sweep_hindsight.main([str(first), str(res / "missing.csv")]) == 2


def test_the_table_command_rejects_bad_arguments(tmp_path, capsys):
    from experiments import sweep_hindsight

    assert sweep_hindsight.main([]) == 2
    assert sweep_hindsight.main([str(tmp_path / "missing.csv")]) == 2
    assert "usage" in capsys.readouterr().err
