"""Index reductions for the optimisers' small matrices, written to vectorise on the CPU.

XLA's CPU ``argmin`` over a non-minor axis is a variadic (value, index) reduce, and its sort
does not vectorise either; on the ``(candidates, weights)`` matrices of an archive update both
took most of the selection's time. These give the same indices as ``jnp.argmin`` and a stable
``jnp.argsort`` (tested against them) from plain element-wise operations and reductions:

* :func:`argmin_rows` - first row attaining the minimum of each column;
* :func:`argmax_last` - first index attaining the maximum along the last axis;
* :func:`descending_order` - the kept rows by descending score (stable), then the others;
* :func:`ascending_ranks` - each kept row's position among the kept rows by ascending key.

On a GPU the plain ``jnp.argmin`` / ``jnp.argsort`` are faster (a batched sort is one kernel
there, and the pairwise form costs ``O(C^2)``: the UF study at the CEC budget ran slower on an
H100 with the pairwise forms), so each function picks its form per platform when it is lowered
(``lax.platform_dependent``); the indices are the same either way.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax

__all__ = ["argmax_last", "argmin_rows", "ascending_ranks", "descending_order"]


def _argmin_rows_vectorised(X):
    m = jnp.min(X, axis=0)
    rows = jnp.arange(X.shape[0]).reshape((-1,) + (1,) * (X.ndim - 1))
    return jnp.min(jnp.where(X == m[None], rows, X.shape[0]), axis=0).astype(jnp.int32), m


def _argmin_rows_plain(X):
    return jnp.argmin(X, axis=0).astype(jnp.int32), jnp.min(X, axis=0)


def argmin_rows(X):
    """``(jnp.argmin(X, axis=0), jnp.min(X, axis=0))`` for NaN-free ``X (R, ...)``; int32 indices.

    The index is the first row attaining the minimum, as ``jnp.argmin``; callers replace NaN
    first (``jnp.argmin`` would return the first NaN, the CPU form the first row equal to the
    minimum).
    """
    return lax.platform_dependent(X, cpu=_argmin_rows_vectorised, default=_argmin_rows_plain)


def _argmax_last_vectorised(X):
    m = jnp.max(X, axis=-1, keepdims=True)
    idx = jnp.arange(X.shape[-1], dtype=jnp.int32)
    return jnp.min(jnp.where(X == m, idx, X.shape[-1]), axis=-1).astype(jnp.int32)


def argmax_last(X):
    """``jnp.argmax(X, axis=-1)`` for NaN-free ``X (..., C)``, int32: the first index attaining
    the maximum (0 where every entry is ``-inf``, as ``jnp.argmax``).

    On the CPU a max and a min over the last axis (an R2SMMOPSO iteration's two random row
    draws, :func:`jaxplan.moo.variation.random_member`, spent most of their time in the
    variadic argmax reduce); elsewhere ``jnp.argmax``.
    """
    return lax.platform_dependent(
        X, cpu=_argmax_last_vectorised, default=lambda x: jnp.argmax(x, axis=-1).astype(jnp.int32))


def _sort_key(score, keep):
    key = -jnp.where(keep, score, -jnp.inf)
    return jnp.where(jnp.isnan(key), jnp.inf, key)


def _order_pairwise(key, n: int):
    C = key.shape[0]
    i = jnp.arange(C)
    before = (key[None, :] < key[:, None]) | ((key[None, :] == key[:, None]) & (i[None, :] < i[:, None]))
    rank = jnp.sum(before, axis=1)  # a permutation of 0..C-1
    k = i[:n]
    return jnp.sum(jnp.where(rank[None, :] == k[:, None], i[None, :], 0), axis=1).astype(jnp.int32)


def descending_order(score, keep, size: int | None = None):
    """Indices of the kept rows by descending score (ties by index), then the other rows.

    ``jnp.argsort(-where(keep, score, -inf), stable=True)[:size]``; on the CPU from pairwise
    comparisons (a row's rank is the number of rows before it): ``O(C^2)`` work that vectorises,
    for the ``C <= a few hundred`` candidates of an archive update. NaN scores rank with ``-inf``.

    Args:
        score: ``(C,)``.
        keep: ``(C,)`` bool.
        size: how many leading indices to return (static; None: all ``C``).

    Returns:
        ``(min(size, C),)`` int32.
    """
    key = _sort_key(score, keep)
    n = key.shape[0] if size is None else min(size, key.shape[0])
    return lax.platform_dependent(
        key, cpu=lambda k: _order_pairwise(k, n),
        default=lambda k: jnp.argsort(k, stable=True)[:n].astype(jnp.int32))


def _ranks_pairwise(key, keep):
    C = key.shape[0]
    i = jnp.arange(C)
    before = keep[None, :] & ((key[None, :] < key[:, None])
                              | ((key[None, :] == key[:, None]) & (i[None, :] < i[:, None])))
    return jnp.where(keep, jnp.sum(before, axis=1), C).astype(jnp.int32)


def _ranks_sorted(key, keep):
    C = key.shape[0]
    order = jnp.lexsort((jnp.where(keep, key, 0), ~keep))  # kept rows first, by key, ties by index
    ranks = jnp.zeros((C,), jnp.int32).at[order].set(jnp.arange(C, dtype=jnp.int32))
    return jnp.where(keep, ranks, C).astype(jnp.int32)


def ascending_ranks(key, keep):
    """Each kept row's position among the kept rows by ascending ``key`` (ties by index); ``C``
    for the other rows. The kept rows' ranks are a permutation of ``0 .. sum(keep) - 1``.

    On the CPU from pairwise comparisons (``O(C^2)``), elsewhere from a stable sort.

    Args:
        key: ``(C,)``, NaN-free on the kept rows.
        keep: ``(C,)`` bool.

    Returns:
        ``(C,)`` int32.
    """
    return lax.platform_dependent(key, keep, cpu=_ranks_pairwise, default=_ranks_sorted)
