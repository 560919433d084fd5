"""The re-planning problem: decoding, evaluation against its parts and numpy geometry, batching,
NaN safety, the reference plan."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import objectives as ob
from jaxplan import planner as pl
from jaxplan import scenarios
from jaxplan import trajectory as tr
from planner_cases import EV_FULL, ROBOT, one_segment_problem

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
    problem = one_segment_problem(q0, qg)  # obstacles far from this move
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
        ev = EV_FULL(one_segment_problem(q0, qg, qddd0=qddd0, params=pl.ReplanParams(jerk_jump=jj)), np.array([T]))
        assert float(ev.kinds.jerk_jump) == 0.0
    tight = one_segment_problem(q0, qg, qddd0=qddd0, params=pl.ReplanParams(jerk_jump=0.25))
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
        one_segment_problem(q0, qg, qddd0=np.full(6, np.nan))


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
