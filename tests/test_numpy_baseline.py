"""The numpy + C MuJoCo baseline (experiments/_numpy_baseline.py) against jaxplan's evaluation.

One problem: the example problem with a static capsule obstacle (and a masked one), its
obstacle given a moving, uncertain forecast (k_sigma > 0; times held beyond the forecast grid)
next to a masked forecast obstacle, and a self margin; so every part of the evaluation is
compared. One jit compile of ``vmap(evaluate_full)``; 7 plans.
"""

import dataclasses

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxplan  # noqa: E402
from experiments import _numpy_baseline as nb  # noqa: E402
from jaxplan import dynamics, planner, scenarios  # noqa: E402
from jaxplan.envelope import Obstacles  # noqa: E402

ROBOT = jaxplan.irb120()
RTOL = 1e-6
# S2 can differ by ~1e-5 on a few plans in a hundred (the sign of the rounding noise of the
# velocity at the plan's rest end picks abs_integral's rule on the last pair); not on these 7.


def _problem():
    static = Obstacles.capsules([[0.30, -0.15, 0.0], [0.37, 0.06, 0.21]],
                                [[0.30, -0.15, 0.5], [0.37, 0.06, 0.21]], [0.03, 0.3],
                                mask=[True, False])  # the masked one would touch every plan
    params = planner.ReplanParams(margin=0.02, k_sigma=2.0, self_margin=0.01, jerk_jump=0.5)
    base = scenarios.example_problem(ROBOT, static=static, params=params)
    centre = np.asarray(base.forecast.means)[0, 0]
    times = np.array([0.0, 1.5, 3.0])  # plans last 1.5 to 13 s: held beyond 3 s
    path = centre + np.outer(times / 3.0, [0.0, 0.12, 0.05])  # (G, 3)
    means = np.stack([path, np.broadcast_to(centre, path.shape)])  # second: masked
    covs = (np.array([0.0, 1.0, 2.0])[:, None, None] * 1e-4 * np.eye(3)) + np.zeros((2, 3, 1, 1))
    fc = planner.make_forecast(times, means, [0.05, 0.4], covs=covs, mask=[True, False],
                               dtype=ROBOT.dtype)
    qddd0 = jnp.asarray([3.0, -2.0, 0.0, 1.0, -4.0, 0.5], ROBOT.dtype)  # rad/s^3: an executing jerk
    return dataclasses.replace(base, forecast=fc, qddd0=qddd0)


@pytest.fixture(scope="module")
def case():
    problem = _problem()
    lo, hi = np.asarray(problem.lower), np.asarray(problem.upper)
    rng = np.random.default_rng(3)
    X = np.concatenate([lo + rng.uniform(size=(6, lo.size)) * (hi - lo), [0.5 * (lo + hi)]])
    plans = jax.jit(jax.vmap(planner.decode, (None, 0)))(problem, X)
    ev = jax.jit(jax.vmap(planner.evaluate_full, (None, 0)))(problem, X)
    hp = nb.host_problem(problem)
    return problem, hp, plans, ev


def _close(a, b):
    return np.allclose(np.asarray(a), np.asarray(b), rtol=RTOL, atol=RTOL)


def test_baseline_equals_evaluate(case):
    problem, hp, plans, ev = case
    assert plans.coeffs.shape == (7, 3, 6, 6) and plans.durations.shape == (7, 3)
    F, V = nb.evaluate_plans(problem, plans.coeffs, plans.durations)  # from the problem itself
    assert F.shape == (7, 3) and V.shape == (7,)
    np.testing.assert_allclose(F, ev.F, rtol=RTOL)
    np.testing.assert_allclose(V, ev.violation, rtol=RTOL, atol=RTOL)
    full = nb.evaluate_plans_full(hp, plans.coeffs, plans.durations)
    for kind, v in full["kinds"].items():
        np.testing.assert_allclose(v, getattr(ev.kinds, kind), rtol=RTOL, atol=RTOL, err_msg=kind)
    np.testing.assert_allclose(full["min_clearance"], ev.min_clearance, rtol=RTOL, atol=RTOL)
    np.testing.assert_allclose(full["min_self_clearance"], ev.min_self_clearance, rtol=RTOL, atol=RTOL)


def test_the_comparison_can_fail(case):
    """Every part matters on these plans: drop one and the baseline leaves the tolerance."""
    _, hp, plans, ev = case
    kinds = ev.kinds
    assert np.any(np.asarray(ev.violation) > 0)
    for k in ("position", "velocity", "clearance", "self_collision", "jerk_jump", "escape"):
        assert np.any(np.asarray(getattr(kinds, k)) > 0), k
    # the executing jerk counts: without it the jump kind differs
    still = nb.evaluate_plans_full(dataclasses.replace(hp, qddd0=np.zeros(6)), plans.coeffs, plans.durations)
    assert not _close(still["kinds"]["jerk_jump"], kinds.jerk_jump)
    # the start's escape counts: turned off, the kind differs
    off = nb.evaluate_plans_full(dataclasses.replace(hp, escape_tol=np.inf), plans.coeffs, plans.durations)
    assert not _close(off["kinds"]["escape"], kinds.escape)
    none = np.zeros(0, int)
    broken = {
        "no self pairs": dict(self_i=none, self_j=none),
        "no static obstacles": dict(st_mask=np.zeros_like(hp.st_mask)),
        "static mask ignored": dict(st_mask=np.ones_like(hp.st_mask)),
        "forecast mask ignored": dict(fc_mask=np.ones_like(hp.fc_mask)),
        "no sigma inflation": dict(k_sigma=0.0),
        "forecast not moving": dict(fc_means=np.broadcast_to(hp.fc_means[:1], hp.fc_means.shape)),
    }
    for what, change in broken.items():
        out = nb.evaluate_plans_full(dataclasses.replace(hp, **change), plans.coeffs, plans.durations)
        assert not _close(out["min_clearance"], ev.min_clearance) or \
            not _close(out["min_self_clearance"], ev.min_self_clearance), what
    # S2 with the joint-limit constraint forces of the plain MuJoCo model (plans leave the ranges)
    m = dynamics.mj_model(ROBOT)
    with pytest.raises(ValueError, match="mjDSBL_CONSTRAINT"):
        nb.evaluate_plans(hp, plans.coeffs, plans.durations, mj=(m, mujoco.MjData(m)))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    F, _ = nb.evaluate_plans(hp, plans.coeffs, plans.durations, mj=(m, mujoco.MjData(m)))
    np.testing.assert_allclose(F, ev.F, rtol=RTOL)
