"""The planner's clearance: per obstacle and per capsule against numpy distances, the speed and
separation allowance, and the start's escape check."""

import dataclasses

import jax
import numpy as np
import pytest

import jaxplan
from jaxplan import planner as pl
from jaxplan import trajectory as tr
from jaxplan.envelope import Obstacles
from jaxplan.robot import dh_frames_numpy
from planner_cases import (C0, EV_FULL, MOVING_R, ROBOT, SIGMA_AXES, STATIC_C, STATIC_R, V_OBS, np_clearance,
                           np_pair_clearances, np_ssm_clearance, one_segment_problem)


# Slow (its own compile of the clearance at many configurations); the whole evaluation, clearance
# kinds included, is also compared with an independent numpy implementation in
# tests/test_numpy_baseline.py, which CI runs.
@pytest.mark.slow
def test_clearance_moving_static_and_inflated_obstacles_match_numpy():
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    qg = np.array([0.8, 0.7, 0.3, 0.0, 0.6, 0.8])
    k = 2.0
    problem = pl.replace_params(one_segment_problem(q0, qg), k_sigma=k, margin=0.3)
    x = np.array([3.0])
    ev = EV_FULL(problem, x)
    plan = pl.decode(problem, x)
    s = np.arange(1, problem.num_samples + 1) / problem.num_samples
    t, (q, _, _, _) = tr.sample_normalised(plan, s)
    t, q = np.asarray(t).reshape(-1), np.asarray(q).reshape(-1, 6)
    r_inflated = MOVING_R + k * SIGMA_AXES.max()
    ref = min(np_clearance(q[i], [(C0 + t[i] * V_OBS, r_inflated), (STATIC_C, STATIC_R)])
              for i in range(t.size))
    np.testing.assert_allclose(ev.min_clearance, ref, atol=1e-9)
    assert ref < 0.3  # not vacuous: the margin is violated by a known amount
    # and the geometry functions of the foundation agree at the same samples
    direct = min(float(jaxplan.clearance(ROBOT, q[i], Obstacles.spheres(
        np.stack([C0 + t[i] * V_OBS, STATIC_C]), np.array([r_inflated, STATIC_R]))))
        for i in range(t.size))
    np.testing.assert_allclose(ev.min_clearance, direct, atol=1e-9)
    np.testing.assert_allclose(ev.kinds.clearance, (0.3 - ref) / 0.05, atol=1e-8)
    self_ref = np.min(np.asarray(jaxplan.envelope.self_clearance(ROBOT, q)))
    np.testing.assert_allclose(ev.min_self_clearance, self_ref, atol=1e-12)
    # no inflation: every distance grows by exactly k sigma for the moving obstacle
    ev0 = EV_FULL(pl.replace_params(problem, k_sigma=0.0), x)
    ref0 = min(np_clearance(q[i], [(C0 + t[i] * V_OBS, MOVING_R), (STATIC_C, STATIC_R)])
               for i in range(t.size))
    np.testing.assert_allclose(ev0.min_clearance, ref0, atol=1e-9)


def test_obstacle_clearances_are_per_obstacle_and_their_minimum_is_clearance_at():
    """One column per obstacle (the moving one, then the static one), each against the numpy
    capsule-sphere distance to that obstacle alone; their minimum is ``clearance_at``'s."""
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    problem = pl.replace_params(one_segment_problem(q0, q0), k_sigma=0.0)
    rng = np.random.default_rng(0)
    q = q0 + rng.uniform(-0.5, 0.5, (3, 6))
    t = np.array([0.0, 1.5, 4.0])
    per = np.asarray(jax.jit(pl.obstacle_clearances)(problem, q, t))
    assert per.shape == (3, 2)
    for i in range(3):
        np.testing.assert_allclose(per[i, 0], np_clearance(q[i], [(C0 + t[i] * V_OBS, MOVING_R)]), atol=1e-9)
        np.testing.assert_allclose(per[i, 1], np_clearance(q[i], [(STATIC_C, STATIC_R)]), atol=1e-9)
    d_obs, _ = jax.jit(pl.clearance_at)(problem, q, t)
    np.testing.assert_array_equal(np.asarray(d_obs), per.min(axis=1))
    pairs = np.asarray(jax.jit(pl.obstacle_clearances, static_argnames="per_capsule")(problem, q, t, per_capsule=True))
    assert pairs.shape == (3, len(ROBOT.capsule_frame), 2)
    np.testing.assert_array_equal(pairs.min(axis=1), per)


def test_ssm_clearance_subtracts_the_closing_allowance_per_pair():
    """``ssm_clearance``: each capsule-obstacle pair's distance less ``ssm_time`` times the
    robot's closing speed on it, against a numpy central difference; 0 s = ``clearance_at``; in
    ``evaluate``, the clearance violation of a plan grows with ``ssm_time`` by the same rule."""
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    problem = pl.replace_params(one_segment_problem(q0, q0), k_sigma=0.0, ssm_time=0.3)
    rng = np.random.default_rng(1)
    q = q0 + rng.uniform(-0.5, 0.5, (4, 6))
    qd = rng.uniform(-1.0, 1.0, (4, 6))
    t = np.array([0.0, 1.0, 2.5, 4.0])
    got = np.asarray(jax.jit(pl.ssm_clearance)(problem, q, qd, t))
    for i in range(4):
        spheres = [(C0 + t[i] * V_OBS, MOVING_R), (STATIC_C, STATIC_R)]
        np.testing.assert_allclose(got[i], np_ssm_clearance(q[i], qd[i], spheres, 0.3), atol=1e-7)
        assert got[i] <= np_clearance(q[i], spheres) + 1e-12
    off = pl.replace_params(problem, ssm_time=0.0)
    np.testing.assert_allclose(np.asarray(jax.jit(pl.ssm_clearance)(off, q, qd, t)),
                               np.asarray(jax.jit(pl.clearance_at)(off, q, t)[0]), atol=1e-12)
    # not vacuous: some pair closes, and the allowance moves the minimum
    assert (got < np.asarray(jax.jit(pl.clearance_at)(off, q, t)[0]) - 1e-3).any()


def test_evaluate_counts_the_ssm_allowance():
    """A one-segment move toward the static sphere: with ``ssm_time`` the clearance violation is
    ``max(0, margin - min(d - ssm_time closing)) / length_scale`` over the clearance samples."""
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    qg = np.array([0.8, 0.7, 0.3, 0.0, 0.6, 0.8])
    problem = pl.replace_params(one_segment_problem(q0, qg), k_sigma=0.0, margin=0.3)
    x = np.array([3.0])
    plan = pl.decode(problem, x)
    s = np.arange(1, problem.num_samples + 1) / problem.num_samples
    t, (q, qd, _, _) = tr.sample_normalised(plan, s)
    t, q, qd = np.asarray(t).reshape(-1), np.asarray(q).reshape(-1, 6), np.asarray(qd).reshape(-1, 6)
    base = EV_FULL(problem, x)
    for tau in (0.0, 0.5):
        ev = EV_FULL(pl.replace_params(problem, ssm_time=tau), x)
        ref = min(np_ssm_clearance(q[i], qd[i], [(C0 + t[i] * V_OBS, MOVING_R), (STATIC_C, STATIC_R)], tau)
                  for i in range(t.size))
        np.testing.assert_allclose(ev.kinds.clearance, max(0.0, 0.3 - ref) / 0.05, atol=1e-6)
        np.testing.assert_allclose(ev.min_clearance, base.min_clearance, atol=1e-12)  # reported unchanged
    assert float(EV_FULL(pl.replace_params(problem, ssm_time=0.5), x).kinds.clearance) > float(base.kinds.clearance)


def test_escape_a_plan_may_not_close_in_at_its_start():
    """``escape``: a plan that starts inside the margin of an obstacle (a sphere just ahead of the
    tool) may not close on it over the first ESCAPE_FRACTIONS of its first segment; the same
    plan with the sphere just behind the tool leaves it: 0. Against numpy distances per
    capsule-obstacle pair; ``escape_tol = inf`` is off."""
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    qg = np.array([0.8, 0.7, 0.3, 0.0, 0.6, 0.8])
    x, T, rs = np.array([2.0]), 2.0, 0.05
    s = np.asarray(pl.ESCAPE_FRACTIONS)
    probe = one_segment_problem(q0, qg)
    q = np.asarray(tr.quintic_eval(pl.decode(probe, x).coeffs[0][None], (T * s)[:, None])[0])  # (E, 6)
    tip = [np.asarray(dh_frames_numpy(*(np.asarray(getattr(ROBOT, n)) for n in
                                        ("dh_d", "dh_a", "dh_alpha", "theta_offset")), qq)[-1][:3, 3]) for qq in q]
    u = (tip[-1] - tip[0]) / np.linalg.norm(tip[-1] - tip[0])  # where the flange goes first
    far = pl.make_forecast(np.linspace(0.0, 6.0, 13), np.full((13, 3), 5.0), MOVING_R)  # same shapes
    margin, tol, ls = 0.02, 1e-4, 0.05
    got = {}
    for side in (1.0, -1.0):
        c = tip[0] + side * u * (rs + 0.06)
        problem = dataclasses.replace(probe, forecast=far, static=Obstacles.spheres(c[None], np.array([rs])))
        ev = EV_FULL(pl.replace_params(problem, k_sigma=0.0, margin=margin), x)
        d = np.stack([np_pair_clearances(qq, [(c, rs)]) for qq in q])  # (E, C, 1)
        assert d[0].min() < margin  # the plan starts inside the margin
        want = np.max(np.maximum(np.minimum(margin, d[0]) - tol - d[1:], 0.0)) / ls
        np.testing.assert_allclose(float(ev.kinds.escape), want, atol=1e-9)
        got[side] = want
        off = EV_FULL(pl.replace_params(problem, k_sigma=0.0, margin=margin, escape_tol=np.inf), x)
        assert float(off.kinds.escape) == 0.0
    assert got[1.0] > 1e-3 and got[-1.0] == 0.0  # ahead: it closes in; behind: it leaves
    for bad in (-1e-3, float("nan")):
        with pytest.raises(ValueError, match="escape_tol"):
            pl.ReplanParams(escape_tol=bad)

