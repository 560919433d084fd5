"""R2SMMOPSO and the baselines: reproducibility, vmap == loop, no re-compile for a/b/c, warm start,
vmap over problems with data, constraint handling, float32, bad input, archive truncation
against numpy references. Tiny sizes: compile time dominates."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import moo
from jaxplan.moo import mmopso, mopso, nsga2, pareto_archive, r2smmopso
from jaxplan.moo.variation import gaussian_mutation

SIZES = dict(num_particles=8, archive_size=6, num_iterations=4)
PROB = moo.uf(1, n_var=6)
MODULES = [r2smmopso, mmopso, mopso, nsga2]


@functools.cache
def _run(mod):
    return jax.jit(functools.partial(mod.run, **SIZES))


@functools.cache
def _run_seeds(mod):
    return jax.jit(jax.vmap(functools.partial(mod.run, **SIZES), in_axes=(0, None, None)))


def _equal(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__.split(".")[-1])
def test_run_reproducible_and_archive_consistent(mod):
    st1, tr1 = _run(mod)(jax.random.key(0), PROB, mod.Params())
    st2, tr2 = _run(mod)(jax.random.key(0), PROB, mod.Params())
    _equal((st1, tr1), (st2, tr2))
    X, F, valid = moo.archive(st1)
    assert X.shape == (6, 6) and F.shape == (6, 2) and valid.shape == (6,)
    assert valid.any() and np.all(np.asarray(valid)[: int(valid.sum())])  # valid rows first
    np.testing.assert_array_equal(moo.non_dominated(F, None, valid), valid)
    Fx, _ = moo.evaluate(PROB, X)
    np.testing.assert_allclose(np.asarray(Fx)[np.asarray(valid)], np.asarray(F)[np.asarray(valid)])
    assert np.all((X >= PROB.lower) & (X <= PROB.upper))
    assert tr1.evaluations.shape == (4,)
    ev = np.asarray(tr1.evaluations)
    assert np.all(np.diff(ev) > 0) and int(st1.evaluations) == ev[-1]
    if mod in (mopso, nsga2):
        assert ev[-1] == 8 + 4 * 8
    else:
        assert ev[-1] == 8 + 4 * (8 + 6)
    st3, _ = _run(mod)(jax.random.key(1), PROB, mod.Params())
    assert not np.array_equal(np.asarray(st3.archive.x), np.asarray(st1.archive.x))


# MMOPSO shares R2SMMOPSO's core and the run driver; leaving it out saves a compile
@pytest.mark.parametrize("mod", [r2smmopso, mopso, nsga2], ids=lambda m: m.__name__.split(".")[-1])
def test_vmap_over_seeds_equals_loop(mod):
    keys = jax.random.split(jax.random.key(3), 3)
    st_b, tr_b = _run_seeds(mod)(keys, PROB, mod.Params())
    for i in range(3):
        st_i, tr_i = _run(mod)(keys[i], PROB, mod.Params())
        leaves_b = jax.tree.leaves((st_b, tr_b))
        for x, y in zip(leaves_b, jax.tree.leaves((st_i, tr_i))):
            np.testing.assert_allclose(np.asarray(x)[i], np.asarray(y), rtol=1e-12, atol=1e-12)


def test_abc_are_traced_no_recompile_and_matter():
    run = _run_seeds(r2smmopso)
    keys = jax.random.split(jax.random.key(3), 3)
    base, _ = run(keys, PROB, r2smmopso.Params())
    n = run._cache_size()
    other, tr = run(keys, PROB, r2smmopso.Params(a=0.1, b=0.5, c=1.0))
    assert run._cache_size() == n
    assert not np.array_equal(np.asarray(base.archive.x), np.asarray(other.archive.x))
    # eq. (17) drives the trace's inertia: w(t) = 0.1 cos(pi t / 4) + 0.5
    np.testing.assert_allclose(tr.inertia[0], 0.1 * np.cos(np.pi * np.arange(4) / 4) + 0.5)


def test_inertia_eq17_default_schedule():
    p = r2smmopso.Params()
    w = [r2smmopso.inertia(p, t, 100) for t in (0, 50, 100)]
    assert all(wi.dtype == jnp.float64 for wi in w)  # x64: the default float, not float32
    np.testing.assert_allclose(np.asarray(w), [0.9, 0.4, 0.9], rtol=0, atol=1e-12)
    w32 = r2smmopso.inertia(p, 50, 100, jnp.float32)
    assert w32.dtype == jnp.float32 and abs(float(w32) - 0.4) < 1e-6


def test_float32_run_keeps_dtype():
    p32 = moo.uf(8, n_var=6, dtype=jnp.float32)
    st, tr = jax.jit(functools.partial(r2smmopso.run, **SIZES))(jax.random.key(0), p32, r2smmopso.Params())
    X, F, valid = moo.archive(st)
    assert X.dtype == jnp.float32 and F.dtype == jnp.float32 and tr.r2.dtype == jnp.float32
    assert np.all(np.isfinite(np.asarray(F)[np.asarray(valid)]))


def _shifted_constrained(x, data):
    """x in [0,1]^4: f = (x0, 1 - x0 + sum x[1:]^2) + data, feasible iff x0 >= 0.5."""
    f = jnp.stack([x[0], 1 - x[0] + jnp.sum(x[1:] ** 2)]) + data
    return f, jnp.maximum(0.5 - x[0], 0.0)


def test_vmap_over_problems_with_data_and_constraints():
    prob = moo.Problem(fn=_shifted_constrained, lower=jnp.zeros(4), upper=jnp.ones(4),
                       num_objectives=2, data=jnp.zeros(2))
    shifts = jnp.array([[0.0, 0.0], [1.0, -1.0], [2.0, 0.5]])
    run = functools.partial(r2smmopso.run, **SIZES)
    key = jax.random.key(5)
    batched = jax.jit(jax.vmap(lambda d: run(key, dataclasses.replace(prob, data=d), r2smmopso.Params())))
    st_b, _ = batched(shifts)
    single = jax.jit(run)
    for i in range(3):
        st_i, _ = single(key, dataclasses.replace(prob, data=shifts[i]), r2smmopso.Params())
        np.testing.assert_allclose(st_b.archive.f[i], st_i.archive.f, rtol=1e-12)
        valid = np.asarray(st_i.archive.valid)
        # feasible first: once a feasible point exists the archive holds feasible points only
        assert np.all(np.asarray(st_i.archive.violation)[valid] == 0)
        assert np.all(np.asarray(st_i.archive.x)[valid, 0] >= 0.5)
        # the shift moves the objectives by exactly `data`
        Fx, _ = moo.evaluate(dataclasses.replace(prob, data=jnp.zeros(2)), st_i.archive.x)
        np.testing.assert_allclose(np.asarray(Fx)[valid] + np.asarray(shifts[i]),
                                   np.asarray(st_i.archive.f)[valid], rtol=1e-12)


def test_warm_start_from_previous_archive():
    st, _ = _run(r2smmopso)(jax.random.key(0), PROB, r2smmopso.Params())
    X, F, valid = moo.archive(st)
    init = jax.jit(functools.partial(r2smmopso.init, num_particles=4, archive_size=6, num_iterations=4))
    st0 = init(jax.random.key(9), PROB, r2smmopso.Params(), x0=X, x0_valid=valid)
    v = np.asarray(valid)
    np.testing.assert_array_equal(np.asarray(st0.x)[:4][v[:4]], np.asarray(X)[:4][v[:4]])
    assert int(st0.evaluations) == 4 + int(v[4:].sum())
    # every previous archive member is still non-dominated: the warm archive keeps them all
    np.testing.assert_allclose(
        np.sort(np.asarray(st0.archive.f)[np.asarray(st0.archive.valid)], axis=0),
        np.sort(np.asarray(F)[v], axis=0))


def test_bad_params_raise_on_host():
    run = functools.partial(r2smmopso.run, jax.random.key(0), PROB)
    with pytest.raises(ValueError, match="num_particles"):
        run(r2smmopso.Params(), num_particles=0, archive_size=4, num_iterations=2)
    with pytest.raises(ValueError, match="archive_size"):
        run(r2smmopso.Params(), num_particles=4, archive_size=-1, num_iterations=2)
    with pytest.raises(ValueError, match="weights"):
        run(r2smmopso.Params(weights=np.ones((5, 3)) / 3), num_particles=4, archive_size=4,
            num_iterations=2)
    with pytest.raises(ValueError, match="x0"):
        run(r2smmopso.Params(), num_particles=4, archive_size=4, num_iterations=2, x0=np.zeros((3, 5)))
    with pytest.raises(ValueError, match="p_pbest"):
        r2smmopso.Params(p_pbest=1.5)
    with pytest.raises(ValueError, match="mutation_form"):
        r2smmopso.Params(mutation_form="minus")
    with pytest.raises(ValueError):
        mmopso.Params(w_low=-1.0)
    with pytest.raises(ValueError):
        nsga2.run(jax.random.key(0), PROB, nsga2.Params(), num_particles=4, archive_size=0,
                  num_iterations=1)
    with pytest.raises(ValueError, match="lower > upper"):
        moo.Problem(fn=moo.uf(1).fn, lower=jnp.ones(6), upper=jnp.zeros(6), num_objectives=2)


@pytest.mark.parametrize("form", ["midpoint", "printed"])
def test_gaussian_mutation_eq18_moments(form):
    pb = jnp.full((200_000, 2), jnp.array([0.2, -1.0]))
    gb = jnp.full((200_000, 2), jnp.array([0.6, 1.0]))
    x = np.asarray(gaussian_mutation(jax.random.key(0), pb, gb, form))
    mean = (np.array([0.2, -1.0]) + [0.6, 1.0]) / 2 if form == "midpoint" else (np.array([0.6, 1.0]) - [0.2, -1.0]) / 2
    np.testing.assert_allclose(x.mean(0), mean, atol=0.01)
    np.testing.assert_allclose(x.std(0), [0.4, 2.0], rtol=0.01)


def _r2_numpy(F, W):
    T = np.max(W[None] * np.abs(F[:, None, :]), axis=-1)
    return T.min(0).mean()


def test_r2_truncation_matches_numpy_greedy():
    rng = np.random.default_rng(0)
    W = moo.das_dennis(9, 2)
    C, size = 24, 7
    for _ in range(4):
        x = rng.uniform(size=C)
        F = np.stack([x, 1 - np.sqrt(x) + 0.05 * rng.uniform(size=C)], 1)
        cand = pareto_archive.Archive(jnp.asarray(F), jnp.asarray(F), jnp.zeros(C), jnp.ones(C, bool))
        z = F.min(0)
        got = jax.jit(pareto_archive.update_r2, static_argnums=(1, 4, 5))(cand, size, W, z, False, True)
        # numpy: non-dominated, then greedy removal of the smallest R2 contributor
        nd = np.asarray(moo.non_dominated(F))
        alive = list(np.flatnonzero(nd))
        while len(alive) > size:
            base = _r2_numpy(F[alive] - z, W)
            contrib = [_r2_numpy(np.delete(F[alive], i, 0) - z, W) - base for i in range(len(alive))]
            alive.pop(int(np.argmin(contrib)))
        kept = np.asarray(got.f)[np.asarray(got.valid)]
        assert len(kept) == min(size, nd.sum())
        np.testing.assert_allclose(_r2_numpy(kept - z, W), _r2_numpy(F[alive] - z, W), rtol=1e-12)
        eager = pareto_archive.update_r2(cand, size, W, z, False, True)
        np.testing.assert_array_equal(eager.valid, got.valid)
        np.testing.assert_allclose(eager.f, got.f)


def test_crowding_truncation_keeps_most_isolated():
    from pymoo.operators.survival.rank_and_crowding.metrics import calc_crowding_distance

    rng = np.random.default_rng(1)
    x = rng.uniform(size=20)
    F = np.stack([x, 1 - x], 1)
    cand = pareto_archive.Archive(jnp.asarray(F), jnp.asarray(F), jnp.zeros(20), jnp.ones(20, bool))
    got = pareto_archive.update_crowding(cand, 8)
    cd = calc_crowding_distance(F)
    expect = np.sort(F[np.argsort(-cd, kind="stable")[:8]], axis=0)
    np.testing.assert_allclose(np.sort(np.asarray(got.f), axis=0), expect)
