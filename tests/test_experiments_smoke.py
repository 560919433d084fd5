"""Smoke tests of the paper-reproduction helpers and figures (no closed-loop run: no big compile)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from experiments import _loop_study, plots
from jaxplan import metrics, objectives, realtime, scenarios
from jaxplan import trajectory as tr
from jaxplan.robot import irb120


@pytest.fixture(scope="module")
def robot():
    return irb120(jnp.float64)


@pytest.fixture(scope="module")
def scenario(robot):
    return scenarios.paper_task(seed=0, robot=robot)


def _fake_trace(robot, scenario, num_frames=30, replan_at=10):
    """A Trace whose frames follow the initial plan, then (from ``replan_at``) a re-plan that
    starts from the state at that frame (so the splice is continuous by construction)."""
    cfg = realtime.Config(num_frames=num_frames)
    plan0 = realtime.initial_plan(robot, scenario, cfg)
    t = np.arange(num_frames) / cfg.frame_rate
    tk = t[replan_at]
    q, qd, qdd, _ = (x[0] for x in tr.sample(plan0, jnp.asarray([tk])))
    via = (0.5 * (q + scenario.q_goal) + jnp.asarray([0, -0.2, -0.3, 0, 0, 0]))[None]
    plan1 = tr.through_vias(q, qd, qdd, jnp.concatenate([via, via + 0.01]), scenario.q_goal,
                            jnp.asarray([0.8, 0.1, 0.8]))
    use1 = t >= tk
    coeffs = np.where(use1[:, None, None, None], np.asarray(plan1.coeffs), np.asarray(plan0.coeffs))
    durs = np.where(use1[:, None], np.asarray(plan1.durations), np.asarray(plan0.durations))
    t0 = np.where(use1, tk, 0.0)
    states = [np.stack([np.asarray(tr.sample(plan1 if u else plan0, jnp.asarray([ti - t0i]))[d][0])
                        for ti, u, t0i in zip(t, use1, t0)]) for d in range(3)]
    n, O = num_frames, scenario.num_obstacles
    fields = {name: np.zeros((n,)) for name in realtime.Frame._fields}
    fields.update(t=t, q=states[0], qd=states[1], qdd=states[2], plan_coeffs=coeffs, plan_durations=durs,
                  plan_t0=t0, replanned=t == tk, adopted=t == tk, fallback=np.zeros(n, bool), triggered=t == tk,
                  true_clearance=np.linspace(0.3, 0.05, n), at_goal=np.zeros(n, bool),
                  z=np.zeros((n, O, 3)))
    frames = realtime.Frame(**{k: jnp.asarray(v) for k, v in fields.items()})
    return realtime.Trace(frames=frames, latency_s=jnp.full((n,), jnp.nan), frame_rate=cfg.frame_rate), plan0


def test_executed_jerk_rms_matches_exact_s3(robot, scenario):
    """Quadrature of the sampled jerk (ours) vs objectives.jerk_rms (exact polynomial integral)."""
    plan = realtime.initial_plan(robot, scenario, realtime.Config())
    t = np.arange(0.0, float(plan.duration) + 1e-9, 1e-3)
    t[-1] = float(plan.duration)
    qddd = np.asarray(tr.sample(plan, jnp.asarray(t))[3])
    ours = metrics.executed_jerk_rms(t, qddd, float(plan.duration))
    # jerk jumps at the vias: trapezoid error O(jump * dt) -> 1e-3 relative at 1 kHz
    assert ours == pytest.approx(float(objectives.jerk_rms(plan)), rel=1e-3)


def test_mean_std_and_fmt():
    m, s, n = metrics.mean_std([1.0, None, 3.0, float("nan")])
    assert (m, n) == (2.0, 2) and s == pytest.approx(np.std([1.0, 3.0], ddof=1))
    assert _loop_study.fmt(float("nan"), 0.0) == "n/a"


def test_splice_continuous_and_jump_detected(robot, scenario):
    trace, _ = _fake_trace(robot, scenario)
    j = metrics.splice_jumps(trace.frames)
    assert max(j.values()) < 1e-9
    # move the new plan's start time: now q/qd/qdd jump and the check must see it
    f = trace.frames
    bad = f._replace(plan_t0=jnp.where(f.plan_t0 > 0, f.plan_t0 + 0.1, f.plan_t0))
    j2 = metrics.splice_jumps(bad)
    assert max(j2.values()) > 1e-3


def test_plan_before_is_pre_replan_plan(robot, scenario):
    trace, plan0 = _fake_trace(robot, scenario)
    assert plots.first_event(trace) == 10
    before, t0 = plots.plan_before(trace)
    assert t0 == 0.0
    np.testing.assert_allclose(np.asarray(before.coeffs), np.asarray(plan0.coeffs))


def test_figures_written(tmp_path, robot, scenario):
    trace, _ = _fake_trace(robot, scenario)
    p5 = plots.fig5(trace, scenario, tmp_path / "fig5.png", robot=robot, num_instants=2, rate_hz=30.0)
    t, q, qd, qdd, qddd = trace.executed(100.0)
    p8 = plots.fig8(t, q, qd, qdd, qddd, robot, tmp_path / "fig8.png")
    p9 = plots.bars(["a", "b"], {"m": ([1.0, float("nan")], [0.1, 0.2])}, tmp_path / "bars.png")
    for p in (p5, p8, p9):
        assert p.exists() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
