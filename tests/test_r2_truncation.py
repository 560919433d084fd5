"""The greedy R2 truncation of R2SMMOPSO's archive (eq. 16) against a numpy loop that removes one
row at a time: the uninvolved rows (no weight's best or second best) first, by index, then the
smallest contributor (``np.argmin``). ``update_r2`` drops several rows per step where that loop
would pick them in a row; the kept rows and their order must be the same, ties included. Values
are multiples of powers of two, so every sum is exact (in float32 too) and numpy's order of summation cannot
decide a tie."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings, strategies as st

from jaxplan.moo import pareto_archive
from jaxplan.moo.indicators import tchebycheff_matrix
from jaxplan.moo.reductions import ascending_ranks


def _top_two(T, alive):
    K = T.shape[1]
    Tm = np.where(alive[:, None] & ~np.isnan(T), T, np.inf)
    b = np.argmin(Tm, axis=0)
    T2 = Tm.copy()
    T2[b, np.arange(K)] = np.inf
    s = np.argmin(T2, axis=0)
    best, second = Tm[b, np.arange(K)], T2[s, np.arange(K)]
    gain = np.where(np.isfinite(best), second - np.where(np.isfinite(best), best, 0), 0)
    is_best = np.arange(len(alive))[:, None] == b[None, :]
    contrib = np.where(is_best, gain[None, :], 0).sum(axis=1) / K
    involved = (is_best | (np.arange(len(alive))[:, None] == s[None, :])).any(axis=1)
    return np.where(alive, contrib, -np.inf), involved


def _one_at_a_time(T, size):
    alive = np.ones(T.shape[0], bool)
    while alive.sum() > size:
        c, involved = _top_two(T, alive)
        neutral = np.flatnonzero(alive & ~involved)
        if len(neutral):
            alive[neutral[:alive.sum() - size]] = False
        else:
            alive[np.argmin(np.where(alive, c, np.inf))] = False
    c, _ = _top_two(T, alive)
    return np.argsort(-np.where(alive, c, -np.inf), kind="stable")[:size]


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10 ** 6), st.integers(2, 60), st.sampled_from([8, 32]))
def test_update_r2_keeps_what_one_at_a_time_removal_keeps(seed, size, divisions):
    rng = np.random.default_rng(seed)
    C = 80
    i = np.sort(rng.choice(256, C, replace=False))  # a front: distinct, mutually non-dominated
    F = np.stack([i / 256, (255 - i) / 256 * rng.choice([1.0, 0.5])], axis=1)
    w = np.arange(divisions + 1) / divisions
    W = np.stack([w, 1 - w], axis=1)
    cand = pareto_archive.Archive(jnp.asarray(i[:, None] * 1.0), jnp.asarray(F), jnp.zeros(C), jnp.ones(C, bool))
    got = jax.jit(pareto_archive.update_r2, static_argnums=(1, 4, 5))(cand, size, W, np.zeros(2), False, True)
    T = np.asarray(tchebycheff_matrix(jnp.asarray(F), jnp.asarray(W), jnp.zeros(2)))
    want = _one_at_a_time(T, size)
    np.testing.assert_array_equal(np.asarray(got.x)[:, 0], i[want])
    assert np.asarray(got.valid).all()


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10 ** 6))
def test_ascending_ranks_are_the_inverse_of_a_stable_argsort(seed):
    rng = np.random.default_rng(seed)
    key = rng.integers(0, 5, 30).astype(np.float32)
    key[rng.uniform(size=30) < 0.2] = np.inf
    keep = rng.uniform(size=30) < 0.7
    got = np.asarray(jax.jit(ascending_ranks)(jnp.asarray(key), jnp.asarray(keep)))
    order = np.flatnonzero(keep)[np.argsort(key[keep], kind="stable")]
    want = np.full(30, 30)
    want[order] = np.arange(len(order))
    np.testing.assert_array_equal(got, want)
