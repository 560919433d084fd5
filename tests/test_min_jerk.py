"""The minimum-jerk via rule against numpy quadrature of the jerk, eq. (9)'s quintic through both
ends, finite-difference optimality and the parabola rule (which must fail where this one holds)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import min_jerk, planner
from jaxplan import trajectory as tr


def _jerk_quadrature(plan, n=4001):
    """``int qddd^2 dt`` summed over joints, by Simpson's rule on each segment (numpy)."""
    total = 0.0
    for c, h in zip(np.asarray(plan.coeffs), np.asarray(plan.durations)):
        t = np.linspace(0.0, h, n)
        jerk = 6 * c[:, 3] + 24 * c[:, 4] * t[:, None] + 60 * c[:, 5] * t[:, None] ** 2  # c (J, 6)
        w = np.ones(n)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0
        total += float(np.sum(w[:, None] * jerk ** 2) * (t[1] - t[0]) / 3.0)
    return total


def _moving_start(rng, J=6):
    return rng.uniform(-1, 1, J), rng.uniform(-0.5, 0.5, J), rng.uniform(-2, 2, J), rng.uniform(-1, 1, J)


def test_jerk_form_matches_quadrature():
    rng = np.random.default_rng(0)
    for h in (0.13, 0.9, 4.2):
        b = rng.normal(size=(6, 3))
        c = tr.quintic_coeffs(h, *b)  # (J=3 joints) boundary (p0, v0, a0, p1, v1, a1)
        plan = tr.Plan(coeffs=c[None], durations=jnp.asarray([h]))
        W = np.asarray(min_jerk.segment_jerk_form(h))
        assert np.allclose(W, W.T)
        assert np.isclose(np.einsum("ij,il,jl->", W, b, b), _jerk_quadrature(plan), rtol=1e-9)


@pytest.mark.parametrize("K", [2, 3, 5])
def test_vias_on_one_quintic_give_back_that_quintic(K):
    """The single quintic is the least-jerk curve between two states, so its own via points must
    reproduce it; the parabola rule does not (the test can fail)."""
    rng = np.random.default_rng(K)
    q0, qd0, qdd0, qg = _moving_start(rng)
    T = 1.7
    c = tr.quintic_coeffs(T, q0, qd0, qdd0, qg, np.zeros(6), np.zeros(6))
    durations = rng.uniform(0.5, 1.5, K)
    durations *= T / durations.sum()
    knots = np.cumsum(durations)[:-1]
    vias = np.stack([np.asarray(tr.quintic_eval(c, t)[0]) for t in knots])
    t = np.linspace(0.0, T, 97)
    want = np.stack([np.asarray(tr.quintic_eval(c, ti)[0]) for ti in t])
    for rule, ok in (("min_jerk", True), ("parabola", False)):
        plan = tr.through_vias(q0, qd0, qdd0, vias, qg, durations, rule=rule)
        got = np.asarray(tr.sample(plan, jnp.asarray(t))[0])
        assert np.allclose(got, want, atol=1e-9) == ok, rule


def test_local_optimum_against_perturbed_splines():
    """Any other via velocities and accelerations give more integrated squared jerk (numpy
    quadrature of splines built from the knots directly)."""
    rng = np.random.default_rng(3)
    q0, qd0, qdd0, qg = _moving_start(rng)
    vias = rng.uniform(-1, 1, (2, 6))
    durations = np.array([0.6, 1.1, 0.8])
    plan = tr.through_vias(q0, qd0, qdd0, vias, qg, durations, rule="min_jerk")
    _, qd, qdd, _ = tr.sample(plan, jnp.asarray(np.concatenate([[0.0], np.cumsum(durations)[:-1] + 1e-12])))
    q = np.concatenate([q0[None], vias, qg[None]])
    qd = np.concatenate([np.asarray(qd), np.zeros((1, 6))])
    qdd = np.concatenate([np.asarray(qdd), np.zeros((1, 6))])
    best = _jerk_quadrature(tr.from_knots(q, qd, qdd, durations))
    assert np.isclose(best, float(min_jerk.jerk_energy(q, qd, qdd, durations)), rtol=1e-8)
    for _ in range(20):
        k, which = rng.integers(1, 3), rng.integers(2)
        dqd, dqdd = qd.copy(), qdd.copy()
        (dqd if which == 0 else dqdd)[k] += rng.normal(scale=0.05, size=6)
        assert _jerk_quadrature(tr.from_knots(q, dqd, dqdd, durations)) > best
    parabola = tr.through_vias(q0, qd0, qdd0, vias, qg, durations)
    assert _jerk_quadrature(parabola) > best


def test_plan_is_continuous_and_meets_the_ends():
    rng = np.random.default_rng(4)
    q0, qd0, qdd0, qg = _moving_start(rng)
    durations = np.array([0.5, 0.7, 0.4])
    plan = tr.through_vias(q0, qd0, qdd0, rng.uniform(-1, 1, (2, 6)), qg, durations, rule="min_jerk")
    ends = np.cumsum(durations)
    left = tr.sample(plan, jnp.asarray(ends[:-1] - 1e-9))
    right = tr.sample(plan, jnp.asarray(ends[:-1] + 1e-9))
    for a, b in zip(left[:3], right[:3]):
        assert np.allclose(a, b, atol=1e-6)
    start, goal = tr.sample(plan, jnp.asarray([0.0])), tr.sample(plan, jnp.asarray([ends[-1]]))
    for got, want in zip(start[:3], (q0, qd0, qdd0)):
        assert np.allclose(got[0], want, atol=1e-12)
    for got, want in zip(goal[:3], (qg, 0.0, 0.0)):
        assert np.allclose(got[0], want, atol=1e-9)


def test_float32_jit_and_vmap():
    rng = np.random.default_rng(5)
    q0, qd0, qdd0, qg = (np.asarray(v) for v in _moving_start(rng))
    vias = rng.uniform(-1, 1, (4, 2, 6))
    durations = rng.uniform(0.3, 1.2, (4, 3))

    def build(v, d):
        return tr.through_vias(q0, qd0, qdd0, v, qg, d, rule="min_jerk").coeffs

    eager = np.stack([np.asarray(build(vias[i], durations[i])) for i in range(4)])
    batched = jax.jit(jax.vmap(build))(vias, durations)
    assert np.allclose(batched, eager, atol=1e-10)
    f = np.float32
    f32 = jax.jit(lambda v, d: tr.through_vias(q0.astype(f), qd0.astype(f), qdd0.astype(f), v, qg.astype(f), d,
                                               rule="min_jerk").coeffs)(vias[0].astype(f), durations[0].astype(f))
    assert f32.dtype == jnp.float32
    assert np.allclose(f32, eager[0], atol=2e-4 * np.abs(eager[0]).max())


def test_decode_follows_the_problem_rule():
    robot = jaxplan.irb120()
    q0, qg = np.zeros(6), np.full(6, 0.3)
    x = np.concatenate([np.full(6, 0.1), np.full(6, 0.2), [0.5, 0.6, 0.5]])
    plans = {rule: planner.decode(planner.make_problem(robot, q0, qg, via_rule=rule), x)
             for rule in tr.VIA_RULES}
    want = tr.through_vias(q0, np.zeros(6), np.zeros(6), x[:12].reshape(2, 6), qg, x[12:], rule="min_jerk")
    assert np.allclose(plans["min_jerk"].coeffs, want.coeffs)
    assert not np.allclose(plans["min_jerk"].coeffs, plans["parabola"].coeffs)


def test_loop_config_carries_the_rule():
    """Config.via_rule reaches the loop's problems and its initial plan, which stays within the
    limits it was scaled to under either rule."""
    from jaxplan import realtime, scenarios
    robot = jaxplan.irb120()
    scenario = scenarios.paper_task(robot=robot)
    for rule in tr.VIA_RULES:
        config = realtime.Config(via_rule=rule)
        assert realtime.template_problem(robot, scenario, config).via_rule == rule
        plan = realtime.initial_plan(robot, scenario, config)
        t = jnp.linspace(0.0, float(plan.duration), 301)
        lim = tr.limit_violations(robot, *tr.sample(plan, t), scale=config.replan.limit_scale)
        assert max(float(lim.velocity), float(lim.acceleration), float(lim.jerk)) <= 1e-6, rule
        assert np.allclose(tr.sample(plan, t[-1:])[0][0], scenario.q_goal, atol=1e-9)
