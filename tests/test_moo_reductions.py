"""The optimisers' fast index reductions and random row draw against the JAX functions they
replace: ``jnp.argmin``, ``jnp.argmax``, a stable ``jnp.argsort`` and ``jax.random.categorical`` (same indices,
ties and masks included), and the property that makes the draw exact: JAX's Gumbel map
``-log(-log u)`` is strictly increasing on every float32 value of ``u``."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings, strategies as st

from jaxplan import moo
from jaxplan.moo.reductions import argmax_last, argmin_rows, descending_order
from jaxplan.moo.variation import random_member


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10 ** 6))
def test_argmin_rows_is_jnp_argmin_with_ties_and_inf(seed):
    rng = np.random.default_rng(seed)
    X = rng.integers(0, 4, (30, 7)).astype(np.float32)  # many ties
    X[rng.uniform(size=X.shape) < 0.3] = np.inf
    X[:, 0] = np.inf  # a column with no finite entry
    idx, m = jax.jit(argmin_rows)(jnp.asarray(X))
    np.testing.assert_array_equal(idx, np.argmin(X, axis=0))
    np.testing.assert_array_equal(m, X.min(axis=0))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10 ** 6))
def test_argmax_last_is_jnp_argmax_with_ties_and_minus_inf(seed):
    rng = np.random.default_rng(seed)
    X = rng.integers(0, 4, (3, 6, 9)).astype(np.float32)  # many ties
    X[rng.uniform(size=X.shape) < 0.3] = -np.inf
    X[0, 0, :] = -np.inf  # a row with no finite entry: index 0, as jnp.argmax
    got = jax.jit(argmax_last)(jnp.asarray(X))
    assert got.dtype == jnp.int32
    np.testing.assert_array_equal(got, np.argmax(X, axis=-1))
    np.testing.assert_array_equal(argmax_last(jnp.asarray(X[1, 2])), np.argmax(X[1, 2]))  # eager, 1-D


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10 ** 6), st.sampled_from([None, 5, 40]))
def test_descending_order_is_a_stable_argsort(seed, size):
    rng = np.random.default_rng(seed)
    score = rng.integers(0, 5, 30).astype(np.float64)
    score[rng.uniform(size=30) < 0.2] = np.inf
    keep = rng.uniform(size=30) < 0.7
    got = jax.jit(descending_order, static_argnums=2)(jnp.asarray(score), jnp.asarray(keep), size)
    want = np.argsort(-np.where(keep, score, -np.inf), kind="stable")[:size]
    np.testing.assert_array_equal(got, want)
    assert sorted(np.asarray(jax.jit(descending_order)(jnp.asarray(score), jnp.asarray(keep)))) == list(range(30))


def test_gumbel_map_is_strictly_increasing_on_every_float32_uniform():
    """Every u that ``jax.random.uniform(..., float32, minval=tiny, maxval=1)`` can return, as
    JAX builds it (23 random mantissa bits), mapped by categorical's Gumbel noise: no two equal."""
    mant = jnp.arange(2 ** 23, dtype=jnp.uint32)
    f = jax.lax.bitcast_convert_type(mant | jnp.uint32(0x3F800000), jnp.float32) - 1.0
    tiny = jnp.finfo(jnp.float32).tiny
    u = jnp.maximum(tiny, f * (1.0 - tiny) + tiny)
    g = np.asarray(-jnp.log(-jnp.log(u)))
    assert np.all(np.diff(np.asarray(u)) > 0) and np.all(np.diff(g) > 0)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2 ** 31 - 1), st.integers(0, 12))
def test_random_member_is_jax_categorical(seed, n_valid):
    key = jax.random.key(seed)
    valid = jnp.arange(12) < n_valid
    got = jax.jit(random_member, static_argnums=2)(key, valid, (40,))
    want = jax.random.categorical(key, jnp.where(valid, 0.0, -jnp.inf), shape=(40,))
    np.testing.assert_array_equal(got, want)
    scattered = jax.random.permutation(jax.random.key(seed + 1), valid)  # valid rows anywhere
    got = random_member(key, scattered, (3, 5))
    np.testing.assert_array_equal(got, jax.random.categorical(key, jnp.where(scattered, 0.0, -jnp.inf), shape=(3, 5)))
    if n_valid:
        assert bool(jnp.all(scattered[got]))


def test_random_member_is_jax_categorical_in_float64():
    with jax.enable_x64(True):
        for seed in range(5):
            key = jax.random.key(seed)
            valid = jnp.arange(50) < 10 + seed
            want = jax.random.categorical(key, jnp.where(valid, 0.0, -jnp.inf), shape=(200,))
            np.testing.assert_array_equal(random_member(key, valid, (200,)), want)


def test_r2_contributions_count_a_nan_row_as_the_worst():
    """A member with a NaN objective is nobody's best: it contributes 0, and the others
    contribute what they would without it (the brute force of eq. 16 on the rest)."""
    rng = np.random.default_rng(3)
    F = rng.uniform(0, 1, (9, 2))
    W, z = moo.das_dennis(7, 2), np.zeros(2)
    with_nan = F.copy()
    with_nan[4, 1] = np.nan
    got = np.asarray(moo.r2_contributions(with_nan, W, z))
    want = np.asarray(moo.r2_contributions(np.delete(F, 4, 0), W, z))
    assert got[4] == 0
    np.testing.assert_allclose(np.delete(got, 4), want, atol=1e-12)
