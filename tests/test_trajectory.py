"""Quintic segments and piecewise plans against eq. (10) solved by numpy, finite differences and
hand-built limit cases."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxplan
from jaxplan import trajectory as tr


def _eq10_numpy(t_o, t_f, state_o, state_f):
    """Eq. (10) as printed: invert the 6x6 matrix in absolute times (numpy, one joint)."""
    def rows(t):
        return [
            [1, t, t**2, t**3, t**4, t**5],
            [0, 1, 2 * t, 3 * t**2, 4 * t**3, 5 * t**4],
            [0, 0, 2, 6 * t, 12 * t**2, 20 * t**3],
        ]
    M = np.array(rows(t_o) + rows(t_f), dtype=np.float64)
    return np.linalg.solve(M, np.concatenate([state_o, state_f]))


def _random_states(rng, n, J=6):
    T = rng.uniform(0.2, 5.0, size=n)
    s0 = rng.uniform(-2, 2, size=(3, n, J))
    sf = rng.uniform(-2, 2, size=(3, n, J))
    return T, s0, sf


def test_quintic_boundary_conditions_1e10():
    rng = np.random.default_rng(0)
    T, s0, sf = _random_states(rng, 500)
    c = tr.quintic_coeffs(T, *s0, *sf)
    assert c.shape == (500, 6, 6)
    at0 = tr.quintic_eval(c, 0.0)
    atT = tr.quintic_eval(c, T[:, None])
    for i in range(3):
        np.testing.assert_allclose(at0[i], s0[i], rtol=0, atol=1e-10)
        np.testing.assert_allclose(atT[i], sf[i], rtol=0, atol=1e-10)


def test_quintic_matches_eq10_matrix_inverse():
    rng = np.random.default_rng(1)
    for _ in range(20):
        t_o = rng.uniform(0, 3)
        T = rng.uniform(0.3, 3)
        so, sf = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        a_abs = _eq10_numpy(t_o, t_o + T, so, sf)
        c = np.asarray(tr.quintic_coeffs(T, *so, *sf))
        # local-time polynomial shifted to absolute time == eq. (10) solution
        tt = np.linspace(t_o, t_o + T, 7)
        ref = np.polynomial.polynomial.polyval(tt, a_abs)
        got = np.polynomial.polynomial.polyval(tt - t_o, c)
        np.testing.assert_allclose(got, ref, atol=1e-8)


def test_quintic_eval_derivatives_match_numpy_polyder():
    rng = np.random.default_rng(2)
    c = rng.normal(size=(4, 6))
    t = rng.uniform(0, 2, size=(4,))
    got = tr.quintic_eval(c, t)
    P = np.polynomial.polynomial
    for k in range(4):
        ref = [P.polyval(t[i], P.polyder(c[i], k)) if k else P.polyval(t[i], c[i]) for i in range(4)]
        np.testing.assert_allclose(got[k], ref, rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    T=st.floats(0.05, 20.0),
    states=st.lists(st.floats(-10.0, 10.0), min_size=6, max_size=6),
)
def test_quintic_bcs_property(T, states):
    c = tr.quintic_coeffs(T, *states)
    q0 = tr.quintic_eval(c, 0.0)[:3]
    qT = tr.quintic_eval(c, T)[:3]
    scale = 1.0 + max(abs(v) for v in states)
    np.testing.assert_allclose(np.array(q0), states[:3], atol=1e-10 * scale)
    np.testing.assert_allclose(np.array(qT), states[3:], atol=1e-9 * scale)


def test_quintic_coeffs_duration_broadcasting():
    rng = np.random.default_rng(3)
    T, s0, sf = _random_states(rng, 3)
    rows = tr.quintic_coeffs(T, *s0, *sf)  # T (3,) against q (3, 6): one per row
    loop = np.stack([tr.quintic_coeffs(T[i], *s0[:, i], *sf[:, i]) for i in range(3)])
    np.testing.assert_allclose(rows, loop, rtol=1e-14)


def _plan(rng, K=3, J=6, moving_start=True, dtype=np.float64):
    q0 = rng.uniform(-1, 1, J)
    qd0 = rng.uniform(-0.5, 0.5, J) if moving_start else np.zeros(J)
    qdd0 = rng.uniform(-1, 1, J) if moving_start else np.zeros(J)
    vias = rng.uniform(-1, 1, (K - 1, J))
    qg = rng.uniform(-1, 1, J)
    T = rng.uniform(0.5, 2.0, K)
    args = [np.asarray(a, dtype) for a in (q0, qd0, qdd0, vias, qg, T)]
    return tr.through_vias(*args), args


def test_plan_start_goal_and_c2_at_vias():
    rng = np.random.default_rng(4)
    plan, (q0, qd0, qdd0, vias, qg, T) = _plan(rng, K=4)
    end = tr.quintic_eval(plan.coeffs, plan.durations[:, None])  # each segment at its end
    beg = tr.quintic_eval(plan.coeffs, 0.0)  # each segment at its start
    for i in range(3):  # q, qd, qdd continuous at every via
        np.testing.assert_allclose(end[i][:-1], beg[i][1:], atol=1e-10)
    np.testing.assert_allclose(beg[0][0], q0, atol=1e-12)
    np.testing.assert_allclose(beg[1][0], qd0, atol=1e-12)
    np.testing.assert_allclose(beg[2][0], qdd0, atol=1e-12)
    np.testing.assert_allclose(end[0][:-1], vias, atol=1e-10)
    np.testing.assert_allclose(end[0][-1], qg, atol=1e-10)
    np.testing.assert_allclose(end[1][-1], 0.0, atol=1e-10)
    np.testing.assert_allclose(end[2][-1], 0.0, atol=1e-10)
    # and the same through sample() at absolute times just either side of each via
    knots = np.cumsum(T)[:-1]
    eps = 1e-7
    lo, hi = tr.sample(plan, knots - eps), tr.sample(plan, knots + eps)
    for i in range(3):
        np.testing.assert_allclose(lo[i], hi[i], atol=1e-4)


def test_via_derivatives_exact_on_a_parabola():
    rng = np.random.default_rng(5)
    a, b, c = rng.normal(size=(3, 6))
    T_in, T_out = 0.7, 1.9
    f = lambda t: a + b * t + c * t**2  # noqa: E731
    qd, qdd = tr.via_derivatives(f(-T_in), f(0.0), f(T_out), T_in, T_out)
    np.testing.assert_allclose(qd, b, rtol=1e-12)
    np.testing.assert_allclose(qdd, 2 * c, rtol=1e-12)


def test_derivatives_match_finite_differences():
    rng = np.random.default_rng(6)
    plan, _ = _plan(rng)
    h = 1e-5
    t = np.linspace(0.01, float(plan.duration) - 0.01, 301)
    t = t[np.min(np.abs(t[:, None] - np.cumsum(plan.durations)[None, :]), axis=1) > 2 * h]
    q, qd, qdd, qddd = tr.sample(plan, t)
    qp, qdp, qddp, _ = tr.sample(plan, t + h)
    qm, qdm, qddm, _ = tr.sample(plan, t - h)
    np.testing.assert_allclose((qddp - qddm) / (2 * h), qddd, atol=1e-5)
    np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd, atol=1e-6)
    np.testing.assert_allclose((qp - qm) / (2 * h), qd, atol=1e-7)


def test_sample_absolute_equals_normalised_and_holds_outside():
    rng = np.random.default_rng(7)
    plan, (_, _, _, _, qg, _) = _plan(rng)
    s = np.linspace(0, 1, 9)[1:-1]
    t, states = tr.sample_normalised(plan, s)
    got = tr.sample(plan, t.reshape(-1))
    for a, b in zip(got, states):
        np.testing.assert_allclose(a, np.asarray(b).reshape(-1, 6), atol=1e-12)
    q, qd, qdd, qddd = tr.sample(plan, np.array([-1.0, float(plan.duration) + 1.0]))
    np.testing.assert_allclose(q[1], qg, atol=1e-10)
    np.testing.assert_allclose(q[0], plan.coeffs[0, :, 0])
    assert np.all(np.asarray(qd) == 0) and np.all(np.asarray(qddd) == 0)


def test_sample_jit_vmap_and_no_recompile():
    rng = np.random.default_rng(8)
    plans = [_plan(rng)[1] for _ in range(3)]
    stacked = [np.stack(a) for a in zip(*plans)]
    t = np.linspace(0, 3, 11)

    def one(q0, qd0, qdd0, vias, qg, T):
        return tr.sample(tr.through_vias(q0, qd0, qdd0, vias, qg, T), t)

    f = jax.jit(jax.vmap(one))
    batched = f(*stacked)
    for i, args in enumerate(plans):
        eager = one(*args)
        for a, b in zip(batched, eager):
            np.testing.assert_allclose(a[i], b, rtol=1e-12, atol=1e-12)
    f(*[a + 0.1 for a in stacked])
    assert f._cache_size() == 1


def test_float32_kept():
    rng = np.random.default_rng(9)
    plan, _ = _plan(rng, dtype=np.float32)
    assert plan.coeffs.dtype == jnp.float32
    out = tr.sample(plan, np.linspace(0, 2, 5, dtype=np.float32))
    assert all(o.dtype == jnp.float32 for o in out)
    plan64, _ = _plan(np.random.default_rng(9))
    ref = tr.sample(plan64, np.linspace(0, 2, 5))
    np.testing.assert_allclose(out[0], ref[0], atol=1e-4)


def test_zero_move_and_coincident_vias_are_finite():
    z = np.zeros(6)
    q = np.full(6, 0.3)
    plan = tr.through_vias(q, z, z, np.stack([q, q]), q, np.array([1.0, 1.0, 1.0]))
    out = tr.sample(plan, np.linspace(0, 3, 7))
    np.testing.assert_allclose(out[0], np.broadcast_to(q, (7, 6)))
    for o in out[1:]:
        np.testing.assert_array_equal(o, 0.0)


# --- limits -------------------------------------------------------------------------------------

ROBOT = jaxplan.irb120()


def _rest_to_rest(j, q_start, q_end, T):
    q0 = np.zeros(6)
    qg = np.zeros(6)
    q0[j], qg[j] = q_start, q_end
    return tr.through_vias(q0, np.zeros(6), np.zeros(6), np.zeros((0, 6)), qg, np.array([T]))


def _dense_violations(plan, scale=1.0):
    t = np.linspace(0, float(plan.duration), 2001)  # includes the mid point of the segment
    return tr.limit_violations(ROBOT, *tr.sample(plan, t), scale=scale)


def test_velocity_violation_of_known_amount():
    T = 2.0
    h = 1.2 * float(ROBOT.qd_max[0]) * T / 1.875  # peak velocity 15/8 h/T = 1.2 qd_max
    v = _dense_violations(_rest_to_rest(0, -h / 2, h / 2, T))
    np.testing.assert_allclose(v.velocity, 0.2, atol=1e-9)
    assert v.position == 0 and v.acceleration == 0 and v.jerk == 0
    # with the limits scaled by 1.2 the same plan just meets the velocity limit
    assert _dense_violations(_rest_to_rest(0, -h / 2, h / 2, T), scale=1.2).velocity < 1e-9


def test_position_violation_of_known_amount():
    j, over = 2, 0.05
    q_max = float(ROBOT.q_max[j])
    v = _dense_violations(_rest_to_rest(j, 0.0, q_max + over, 20.0))
    span = float(ROBOT.q_max[j] - ROBOT.q_min[j])
    np.testing.assert_allclose(v.position, over / span, rtol=1e-9)
    assert v.velocity == 0 and v.acceleration == 0 and v.jerk == 0


def test_rest_to_rest_time_meets_the_binding_limit():
    rng = np.random.default_rng(10)
    for _ in range(5):
        dq = rng.uniform(-2, 2, 6)
        T = float(tr.rest_to_rest_time(ROBOT, dq))
        plan = tr.through_vias(np.zeros(6), np.zeros(6), np.zeros(6), np.zeros((0, 6)), dq,
                               np.array([T]))
        t = np.linspace(0, T, 4001)
        q, qd, qdd, qddd = tr.sample(plan, t)
        ratios = [np.max(np.abs(x) / lim) for x, lim in
                  ((qd, ROBOT.qd_max), (qdd, ROBOT.qdd_max), (qddd, ROBOT.qddd_max))]
        assert max(ratios) == pytest.approx(1.0, abs=1e-5)
        v = tr.limit_violations(ROBOT, q, qd, qdd, qddd, scale=1.0 + 1e-4)
        assert v.velocity == 0 and v.acceleration == 0 and v.jerk == 0
