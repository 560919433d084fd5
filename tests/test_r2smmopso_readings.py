"""R2SMMOPSO's printed readings of the paper as options (``r2smmopso.Params``): eq. (16) with
``1 / w_i``, eq. (14)'s summed velocity update, eq. (18)'s mutation only to initialise the swarm.

References: a numpy loop of eq. (16) as printed (greedy truncation), and the other modes of the
same step with the same random draws (the step's keys do not depend on the mode)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import moo
from jaxplan.moo import r2smmopso
from jaxplan.moo.pareto_archive import update_r2


def _r2(F, W, z, printed):
    """Eq. (16), numpy loop: mean over w of min over a of max_i of |f_i(a) - z_i| / w_i (as printed)
    or w_i |f_i(a) - z_i| (the default reading)."""
    total = 0.0
    for w in W:
        scale = [1.0 / max(wi, r2smmopso.R2_EPS) if printed else wi for wi in w]
        total += min(max(scale[i] * abs(f[i] - z[i]) for i in range(len(z))) for f in F)
    return total / len(W)


def _greedy(F, W, z, size, printed):
    """Indices kept by removing, one at a time, the member whose removal raises eq. (16) least."""
    alive = list(range(len(F)))
    while len(alive) > size:
        base = _r2(F[alive], W, z, printed)
        gains = [_r2(F[[a for a in alive if a != r]], W, z, printed) - base for r in alive]
        alive.pop(int(np.argmin(gains)))
    return sorted(alive)


def _kept(F, W, reading):
    n = len(F)
    cand = moo.Archive(x=jnp.asarray(F), f=jnp.asarray(F), violation=jnp.zeros(n), valid=jnp.ones(n, bool))
    params = r2smmopso.Params(r2_weighting=reading, normalise=False)
    kept = update_r2(cand, 6, r2smmopso.r2_weight_vectors(params, jnp.asarray(W)), jnp.zeros(3), normalise=False)
    return sorted(int(np.flatnonzero(np.all(np.isclose(F, row), axis=1))[0]) for row in np.asarray(kept.f))


def test_r2_weightings_match_eq16_numpy_loops():
    W = moo.das_dennis(3, 3)  # includes the corner weights (zeros)
    differ = 0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        # mutually non-dominated points (on the unit sphere's positive octant)
        F = np.abs(rng.normal(size=(12, 3)))
        F /= np.linalg.norm(F, axis=1, keepdims=True)
        printed, default = _kept(F, W, "inverse_w"), _kept(F, W, "w")
        assert printed == _greedy(F, W, np.zeros(3), 6, printed=True)
        assert default == _greedy(F, W, np.zeros(3), 6, printed=False)
        differ += printed != default
    assert differ  # the two readings are different rules


_step = jax.jit(r2smmopso.step)  # one compile per set of static options (not one per call)


def _problem():
    """Two objectives on a box far wider than any move (no clipping)."""
    def fn(x):
        return jnp.stack([jnp.sum(x ** 2), jnp.sum((x - 1.0) ** 2)]), jnp.zeros((), x.dtype)
    return moo.Problem(fn=fn, lower=-100.0 * jnp.ones(4), upper=100.0 * jnp.ones(4), num_objectives=2)


def _state(problem, velocity=True):
    # the swarm starts near the origin (warm start), so no move reaches the box's faces
    x0 = jax.random.uniform(jax.random.PRNGKey(4), (8, 4), minval=-1.0, maxval=2.0)
    st = r2smmopso.init(jax.random.PRNGKey(0), problem, r2smmopso.Params(), num_particles=8, archive_size=8,
                        num_iterations=5, x0=x0)
    if velocity:
        st = dataclasses.replace(st, velocity=jax.random.normal(jax.random.PRNGKey(5), st.x.shape))
    return st


def test_eq14_is_the_sum_of_both_mmopso_strategies():
    problem, key = _problem(), jax.random.PRNGKey(1)
    st = _state(problem)

    def x_after(**kw):
        return np.asarray(_step(key, st, problem, r2smmopso.Params(mutation_rate=0.0, **kw))[0].x)

    x, v = np.asarray(st.x), np.asarray(st.velocity)
    w = float(_step(key, st, problem, r2smmopso.Params())[1].inertia)  # the w the step used
    x_pb, x_gb = x_after(p_pbest=1.0), x_after(p_pbest=0.0)  # w v + pbest term; w v + gbest term
    assert np.all(np.abs(x_pb) < 50) and np.all(np.abs(x_gb) < 50)  # nothing clipped
    np.testing.assert_allclose(x_after(velocity_update="eq14"), x_pb + x_gb - x - w * v, rtol=1e-12, atol=1e-12)
    assert not np.allclose(x_pb, x_gb)


def test_mutation_only_at_initialisation():
    problem, key = _problem(), jax.random.PRNGKey(2)
    st0 = _state(problem, velocity=False)
    init = r2smmopso.Params(mutation="initialisation", mutation_rate=0.1)
    # iteration 0: every particle is placed by eq. (18), whatever mutation_rate says
    a = _step(key, st0, problem, init)[0]
    b = _step(key, st0, problem, r2smmopso.Params(mutation_rate=1.0))[0]
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.allclose(a.x, _step(key, st0, problem, r2smmopso.Params(mutation_rate=0.0))[0].x)
    # later iterations: never
    c = _step(key, a, problem, dataclasses.replace(init, mutation_rate=1.0))[0]
    d = _step(key, a, problem, r2smmopso.Params(mutation_rate=0.0))[0]
    np.testing.assert_array_equal(c.x, d.x)


@pytest.mark.parametrize("field", ["r2_weighting", "velocity_update", "mutation"])
def test_unknown_reading_is_rejected(field):
    with pytest.raises(ValueError, match=f"r2smmopso.Params.{field} must be one of"):
        r2smmopso.Params(**{field: "printed?"})


def test_defaults_unchanged():
    p = r2smmopso.Params()
    assert (p.r2_weighting, p.velocity_update, p.mutation) == ("w", "mmopso", "every_iteration")
