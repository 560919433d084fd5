"""The re-planning problem: decoding, evaluation against its parts and numpy geometry, batching,
NaN safety, the reference plan."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import objectives as ob
from jaxplan import planner as pl
from jaxplan import scenarios
from jaxplan import trajectory as tr
from jaxplan.envelope import Obstacles
from jaxplan.robot import dh_frames_numpy

ROBOT = jaxplan.irb120()
EV_FULL = jax.jit(pl.evaluate_full)
EV_PARTICLES = pl.evaluate_batch  # the jitted function reference_plan uses: one compile for both
NUM_PARTICLES = 48  # = reference_plan's default candidate count


@pytest.fixture(scope="module")
def example():
    return scenarios.example_problem(ROBOT)


def _random_x(problem, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(problem.lower), np.asarray(problem.upper)
    return lo + rng.uniform(size=(n, lo.size)) * (hi - lo)


def test_bounds_and_decode(example):
    lo, hi = pl.bounds(example)
    assert lo.shape == hi.shape == (15,) and example.num_vars == 15
    np.testing.assert_allclose(lo[:12], np.tile(ROBOT.q_min, 2))
    np.testing.assert_allclose(hi[:12], np.tile(ROBOT.q_max, 2))
    assert np.all(lo[12:] == 0.1) and np.all(hi[12:] > lo[12:])
    x = _random_x(example, 1, 0)[0]
    plan = pl.decode(example, x)
    np.testing.assert_allclose(plan.durations, x[12:])
    beg = tr.quintic_eval(plan.coeffs, 0.0)
    end = tr.quintic_eval(plan.coeffs, plan.durations[:, None])
    np.testing.assert_allclose(beg[0][0], example.q0, atol=1e-12)
    np.testing.assert_allclose(end[0][:2], x[:12].reshape(2, 6), atol=1e-10)
    np.testing.assert_allclose(end[0][2], example.qg, atol=1e-10)
    np.testing.assert_allclose(end[1][2], 0.0, atol=1e-10)


def test_evaluate_matches_its_parts_and_jit_equals_eager(example):
    x = _random_x(example, 1, 1)[0]
    ev = EV_FULL(example, x)
    plan = pl.decode(example, x)
    np.testing.assert_allclose(ev.F[0], np.sum(x[12:]), rtol=1e-14)
    np.testing.assert_allclose(ev.F[2], ob.jerk_rms(plan), rtol=1e-12)
    assert float(ev.F[1]) > 0  # S2 itself is checked against mj_inverse in test_objectives
    assert float(ev.violation) == pytest.approx(float(sum(jax.tree_util.tree_leaves(ev.kinds))))
    eager = pl.evaluate_full(example, x)  # un-jitted (MJX eager: slow, once)
    for a, b in zip(jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(ev)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)


# --- clearance against an independent numpy computation ------------------------------------------

def _np_capsule_point(a, b, r, c):
    ab = b - a
    denom = ab @ ab
    u = 0.0 if denom == 0 else np.clip((c - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(a + u * ab - c) - r


def _np_clearance(q, spheres):
    """Min over the envelope's capsules of the distance to spheres [(centre, radius)], numpy."""
    frames = dh_frames_numpy(*(np.asarray(getattr(ROBOT, n)) for n in
                               ("dh_d", "dh_a", "dh_alpha", "theta_offset")), q)
    best = np.inf
    for k, f in enumerate(ROBOT.capsule_frame):
        R, p = frames[f][:3, :3], frames[f][:3, 3]
        a = R @ np.asarray(ROBOT.capsule_a[k]) + p
        b = R @ np.asarray(ROBOT.capsule_b[k]) + p
        for c, rs in spheres:
            best = min(best, _np_capsule_point(a, b, float(ROBOT.capsule_radius[k]), c) - rs)
    return best


C0, V_OBS = np.array([0.45, -0.25, 0.45]), np.array([-0.05, 0.1, 0.0])  # moving, linear
SIGMA_AXES = np.array([0.01, 0.03, 0.02])  # std per axis -> sigma = 0.03 (the largest)
STATIC_C, STATIC_R, MOVING_R = np.array([0.2, 0.35, 0.25]), 0.06, 0.04


def _one_segment_problem(q0, qg, **kwargs):
    """K = 1 with a moving obstacle (13-point forecast with covariances) and a static sphere."""
    times = np.linspace(0.0, 6.0, 13)
    covs = np.broadcast_to(np.diag(SIGMA_AXES**2), (13, 3, 3))
    fc = pl.make_forecast(times, C0 + times[:, None] * V_OBS, MOVING_R, covs=covs)
    static = Obstacles.spheres(STATIC_C[None], np.array([STATIC_R]))
    return pl.make_problem(ROBOT, q0, qg, num_segments=1, t_max=10.0, forecast=fc, static=static,
                           **kwargs)


# Slow (its own compile of the clearance at many configurations); the whole evaluation, clearance
# kinds included, is also compared with an independent numpy implementation in
# tests/test_numpy_baseline.py, which CI runs.
@pytest.mark.slow
def test_clearance_moving_static_and_inflated_obstacles_match_numpy():
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    qg = np.array([0.8, 0.7, 0.3, 0.0, 0.6, 0.8])
    k = 2.0
    problem = pl.replace_params(_one_segment_problem(q0, qg), k_sigma=k, margin=0.3)
    x = np.array([3.0])
    ev = EV_FULL(problem, x)
    plan = pl.decode(problem, x)
    s = np.arange(1, problem.num_samples + 1) / problem.num_samples
    t, (q, _, _, _) = tr.sample_normalised(plan, s)
    t, q = np.asarray(t).reshape(-1), np.asarray(q).reshape(-1, 6)
    r_inflated = MOVING_R + k * SIGMA_AXES.max()
    ref = min(_np_clearance(q[i], [(C0 + t[i] * V_OBS, r_inflated), (STATIC_C, STATIC_R)])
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
    ref0 = min(_np_clearance(q[i], [(C0 + t[i] * V_OBS, MOVING_R), (STATIC_C, STATIC_R)])
               for i in range(t.size))
    np.testing.assert_allclose(ev0.min_clearance, ref0, atol=1e-9)


def test_obstacle_clearances_are_per_obstacle_and_their_minimum_is_clearance_at():
    """One column per obstacle (the moving one, then the static one), each against the numpy
    capsule-sphere distance to that obstacle alone; their minimum is ``clearance_at``'s."""
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    problem = pl.replace_params(_one_segment_problem(q0, q0), k_sigma=0.0)
    rng = np.random.default_rng(0)
    q = q0 + rng.uniform(-0.5, 0.5, (3, 6))
    t = np.array([0.0, 1.5, 4.0])
    per = np.asarray(jax.jit(pl.obstacle_clearances)(problem, q, t))
    assert per.shape == (3, 2)
    for i in range(3):
        np.testing.assert_allclose(per[i, 0], _np_clearance(q[i], [(C0 + t[i] * V_OBS, MOVING_R)]), atol=1e-9)
        np.testing.assert_allclose(per[i, 1], _np_clearance(q[i], [(STATIC_C, STATIC_R)]), atol=1e-9)
    d_obs, _ = jax.jit(pl.clearance_at)(problem, q, t)
    np.testing.assert_array_equal(np.asarray(d_obs), per.min(axis=1))
    pairs = np.asarray(jax.jit(pl.obstacle_clearances, static_argnames="per_capsule")(problem, q, t, per_capsule=True))
    assert pairs.shape == (3, len(ROBOT.capsule_frame), 2)
    np.testing.assert_array_equal(pairs.min(axis=1), per)


def _np_ssm_clearance(q, qd, spheres, tau, h=1e-6):
    """min over capsule-sphere pairs of d - tau max(closing, 0), closing by a numpy central
    difference of the pair's distance along qd (the spheres held still)."""
    frames = [dh_frames_numpy(*(np.asarray(getattr(ROBOT, n)) for n in
                                ("dh_d", "dh_a", "dh_alpha", "theta_offset")), qq) for qq in (q, q + h * qd, q - h * qd)]
    best = np.inf
    for k, f in enumerate(ROBOT.capsule_frame):
        ends = [(fr[f][:3, :3] @ np.asarray(ROBOT.capsule_a[k]) + fr[f][:3, 3],
                 fr[f][:3, :3] @ np.asarray(ROBOT.capsule_b[k]) + fr[f][:3, 3]) for fr in frames]
        rk = float(ROBOT.capsule_radius[k])
        for c, rs in spheres:
            d0, dp, dm = (_np_capsule_point(a, b, rk, c) - rs for a, b in ends)
            closing = -(dp - dm) / (2 * h)
            best = min(best, d0 - tau * max(closing, 0.0))
    return best


def test_ssm_clearance_subtracts_the_closing_allowance_per_pair():
    """``ssm_clearance``: each capsule-obstacle pair's distance less ``ssm_time`` times the
    robot's closing speed on it, against a numpy central difference; 0 s = ``clearance_at``; in
    ``evaluate``, the clearance violation of a plan grows with ``ssm_time`` by the same rule."""
    q0 = np.array([-0.4, 0.4, 0.5, 0.0, 0.6, -0.4])
    problem = pl.replace_params(_one_segment_problem(q0, q0), k_sigma=0.0, ssm_time=0.3)
    rng = np.random.default_rng(1)
    q = q0 + rng.uniform(-0.5, 0.5, (4, 6))
    qd = rng.uniform(-1.0, 1.0, (4, 6))
    t = np.array([0.0, 1.0, 2.5, 4.0])
    got = np.asarray(jax.jit(pl.ssm_clearance)(problem, q, qd, t))
    for i in range(4):
        spheres = [(C0 + t[i] * V_OBS, MOVING_R), (STATIC_C, STATIC_R)]
        np.testing.assert_allclose(got[i], _np_ssm_clearance(q[i], qd[i], spheres, 0.3), atol=1e-7)
        assert got[i] <= _np_clearance(q[i], spheres) + 1e-12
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
    problem = pl.replace_params(_one_segment_problem(q0, qg), k_sigma=0.0, margin=0.3)
    x = np.array([3.0])
    plan = pl.decode(problem, x)
    s = np.arange(1, problem.num_samples + 1) / problem.num_samples
    t, (q, qd, _, _) = tr.sample_normalised(plan, s)
    t, q, qd = np.asarray(t).reshape(-1), np.asarray(q).reshape(-1, 6), np.asarray(qd).reshape(-1, 6)
    base = EV_FULL(problem, x)
    for tau in (0.0, 0.5):
        ev = EV_FULL(pl.replace_params(problem, ssm_time=tau), x)
        ref = min(_np_ssm_clearance(q[i], qd[i], [(C0 + t[i] * V_OBS, MOVING_R), (STATIC_C, STATIC_R)], tau)
                  for i in range(t.size))
        np.testing.assert_allclose(ev.kinds.clearance, max(0.0, 0.3 - ref) / 0.05, atol=1e-6)
        np.testing.assert_allclose(ev.min_clearance, base.min_clearance, atol=1e-12)  # reported unchanged
    assert float(EV_FULL(pl.replace_params(problem, ssm_time=0.5), x).kinds.clearance) > float(base.kinds.clearance)


def test_straight_line_collides_reference_plan_avoids(example):
    x_line = pl.straight_line_x(example)
    ev_line = EV_FULL(example, x_line)
    assert float(ev_line.kinds.clearance) > 0 and float(ev_line.min_clearance) < 0
    x_ref, info = pl.reference_plan(example)
    ev_ref = EV_FULL(example, x_ref)
    assert info["feasible"] and float(ev_ref.violation) == 0.0
    assert float(ev_ref.min_clearance) >= float(example.params.margin)
    assert info["lift"] > 0


# --- limits through evaluate ---------------------------------------------------------------------

def test_known_velocity_violation_and_zero_inside_limits():
    T = 2.0
    h = 1.2 * float(ROBOT.qd_max[0]) * T / 1.875  # rest-to-rest peak velocity = 1.2 qd_max
    q0, qg = np.zeros(6), np.zeros(6)
    q0[0], qg[0] = -h / 2, h / 2
    problem = _one_segment_problem(q0, qg)  # obstacles far from this move
    ev = EV_FULL(problem, np.array([T]))
    np.testing.assert_allclose(ev.kinds.velocity, 0.2, atol=1e-9)
    for kind in ("position", "acceleration", "jerk", "clearance", "self_collision", "bounds", "jerk_jump"):
        assert float(getattr(ev.kinds, kind)) == 0.0, kind
    np.testing.assert_allclose(ev.violation, 0.2, atol=1e-9)
    ok = EV_FULL(problem, np.array([1.3 * T]))  # slower: inside every limit
    assert float(ok.violation) == 0.0
    # a limit scale of 1.2 makes the first plan just feasible (traced: no recompile)
    relaxed = pl.replace_params(problem, limit_scale=1.2)
    assert float(EV_FULL(relaxed, np.array([T])).kinds.velocity) < 1e-9
    # outside the box: clipped and flagged by the known amount
    out = EV_FULL(problem, np.array([12.0]))
    width = 10.0 - 0.1
    np.testing.assert_allclose(out.kinds.bounds, 2.0 / width, rtol=1e-12)
    np.testing.assert_allclose(out.F[0], 10.0)


def test_jerk_jump_at_the_start_is_counted_against_the_executing_jerk():
    """A rest-to-rest quintic of height h over T starts with jerk 60 h / T^3 (by hand); the
    violation is how far its jump from ``qddd0`` exceeds ``jerk_jump`` times Table 2's jerk."""
    T = 2.0
    h = 0.4
    q0, qg = np.zeros(6), np.zeros(6)
    q0[0], qg[0] = -h / 2, h / 2
    start = 60.0 * h / T**3  # 3 rad/s^3
    qddd0 = np.zeros(6)
    qddd0[0] = -0.5 * float(ROBOT.qddd_max[0])
    # the default (inf) is off; 2 never binds on a plan within the limits from a state within them
    for jj in (float("inf"), 2.0):
        ev = EV_FULL(_one_segment_problem(q0, qg, qddd0=qddd0, params=pl.ReplanParams(jerk_jump=jj)), np.array([T]))
        assert float(ev.kinds.jerk_jump) == 0.0
    tight = _one_segment_problem(q0, qg, qddd0=qddd0, params=pl.ReplanParams(jerk_jump=0.25))
    ev = EV_FULL(tight, np.array([T]))
    want = (start - qddd0[0]) / float(ROBOT.qddd_max[0]) - 0.25
    np.testing.assert_allclose(ev.kinds.jerk_jump, want, rtol=1e-9)
    assert float(ev.violation) >= want
    # the same jump allowed: feasible; traced (replace_params: no new compile)
    loose = pl.replace_params(tight, jerk_jump=want + 0.25 + 1e-9)
    assert float(EV_FULL(loose, np.array([T])).kinds.jerk_jump) == 0.0
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="jerk_jump"):
            pl.ReplanParams(jerk_jump=bad)
    with pytest.raises(ValueError, match="qddd0"):
        _one_segment_problem(q0, qg, qddd0=np.full(6, np.nan))


# --- batching, NaN safety, recompiles, float32 ---------------------------------------------------

def _edge_cases(problem):
    lo, hi = np.asarray(problem.lower), np.asarray(problem.upper)
    q0, qg = np.asarray(problem.q0), np.asarray(problem.qg)
    coincident = np.concatenate([q0, q0, lo[12:]])  # vias on the start, shortest durations
    at_goal = np.concatenate([qg, qg, hi[12:]])
    X = np.stack([lo, hi, coincident, at_goal])
    return np.concatenate([X, _random_x(problem, NUM_PARTICLES - 4, 3)])


@pytest.mark.slow  # its own compile of the vmapped objective (~1 min): not in the CI command
def test_vmap_over_particles_and_problems_equals_loops(example):
    X = _edge_cases(example)
    F, V = EV_PARTICLES(example, X)
    for i in range(8):
        ev = EV_FULL(example, X[i])
        np.testing.assert_allclose(F[i], ev.F, rtol=1e-12)
        np.testing.assert_allclose(V[i], ev.violation, rtol=1e-12, atol=1e-15)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(V))
    # a second problem: zero-length move (goal = start) with a different obstacle
    still = pl.make_problem(ROBOT, example.q0, example.q0, forecast=example.forecast,
                            t_max=float(example.upper[-1]))
    batch = pl.stack_problems([example, still])
    Xb = np.stack([X[:4], _edge_cases(still)[:4]])
    both = jax.jit(jax.vmap(jax.vmap(pl.evaluate, in_axes=(None, 0)),
                            in_axes=(pl.problem_axes(batch), 0)))
    Fb, Vb = both(batch, Xb)
    for j, prob in enumerate((example, still)):
        for i in range(4):
            F1, V1 = EV_FULL(prob, Xb[j, i]).F, EV_FULL(prob, Xb[j, i]).violation
            np.testing.assert_allclose(Fb[j, i], F1, rtol=1e-12)
            np.testing.assert_allclose(Vb[j, i], V1, rtol=1e-12, atol=1e-15)
    assert np.all(np.isfinite(Fb)) and np.all(np.isfinite(Vb))
    Fc, Vc = jax.jit(pl.evaluate_problems)(batch, Xb)  # chunked over problems: same numbers
    np.testing.assert_allclose(Fc, Fb, rtol=1e-12)
    np.testing.assert_allclose(Vc, Vb, rtol=1e-12, atol=1e-15)
    # the hold (x = all vias at q0 of a zero move) costs no energy and no jerk
    np.testing.assert_allclose(Fb[1, 2, 1:], 0.0, atol=1e-12)


def test_no_recompile_and_nan_input_flagged(example):
    X = _random_x(example, NUM_PARTICLES, 4)
    X[1, 3] = np.nan
    X[2, 0] = 1e3  # far outside the box: clipped, flagged
    F, V = EV_PARTICLES(example, X)
    EV_FULL(example, X[0])
    size, size_full = EV_PARTICLES._cache_size(), EV_FULL._cache_size()
    assert np.isinf(V[1]) and V[2] > 100 and np.all(np.isfinite(F[2]))
    moved = pl.replace_params(dataclasses.replace(example, q0=example.q0 + 0.01), margin=0.05)
    EV_PARTICLES(moved, X + 0.01)
    EV_FULL(moved, X[0])
    assert EV_PARTICLES._cache_size() == size and EV_FULL._cache_size() == size_full


def test_float32_problem(example):
    p64 = example
    p32 = jax.tree_util.tree_map(
        lambda a: a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a, p64)
    assert p32.q0.dtype == jnp.float32 and p32.robot.dtype == jnp.float32
    x = _random_x(p64, 1, 5)[0]
    ev32 = EV_FULL(p32, x.astype(np.float32))
    ev64 = EV_FULL(p64, x)
    assert ev32.F.dtype == jnp.float32 and ev32.violation.dtype == jnp.float32
    np.testing.assert_allclose(ev32.F, ev64.F, rtol=2e-3)
    np.testing.assert_allclose(ev32.min_clearance, ev64.min_clearance, atol=1e-4)


def test_bad_input_raises():
    q = np.zeros(6)
    with pytest.raises(ValueError, match="q0"):
        pl.make_problem(ROBOT, np.zeros(5), q)
    with pytest.raises(ValueError, match="t_min"):
        pl.make_problem(ROBOT, q, q, t_min=0.0)
    with pytest.raises(ValueError, match="num_segments"):
        pl.make_problem(ROBOT, q, q, num_segments=0)
    with pytest.raises(ValueError, match="strictly increasing"):
        pl.make_forecast([0.0, 0.0], np.zeros((1, 2, 3)), 0.1)
    with pytest.raises(ValueError, match="covs"):
        pl.make_forecast([0.0], np.zeros((1, 1, 3)), 0.1, covs=np.zeros((1, 1, 2, 2)))
