"""Quality indicators: R2 (eq. 16) and each member's R2 contribution, IGD, hypervolume.

R2 (eq. (16) of the paper, as docs/design.md, "Reading the paper", reads it; the paper prints
``1/omega_i`` and puts ``min`` and ``max`` over the wrong sets):

    R2(A, W, z*) = 1/|W| sum_{w in W} min_{a in A} max_i w_i |f_i(a) - z*_i|

i.e. the mean over weight vectors of the best weighted Tchebycheff value (smaller is better). The
R2 *contribution* of a member ``a`` is ``R2(A \\ {a}) - R2(A)``: for every weight vector for
which ``a`` is the unique best member it is the gap to the second-best, summed and divided by
``|W|``; a member that is nobody's best contributes 0.

Hypervolume: :func:`hypervolume` is an exact, jittable JAX implementation for 2 and 3 objectives
(2-D: sweep; 3-D: slicing along f3 with an exact 2-D area per slice, O(C^2 log C)). For any number
of objectives on the host use :func:`hypervolume_host`, which calls ``moocore.hypervolume``
(exact; WFG/HV3D+ algorithms). The studies of ``experiments/`` report :func:`hypervolume_host`
values; the tests check both agree.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan.moo.reductions import argmin_rows


def _valid(F, valid):
    F = jnp.asarray(F)
    if valid is None:
        return jnp.ones(F.shape[:1], bool)
    return jnp.asarray(valid, bool)


def tchebycheff_matrix(F, W, z):
    """``T[a, w] = max_i W[w, i] |F[a, i] - z_i|``: ``(A, m), (K, m), (m,) -> (A, K)``."""
    F = jnp.asarray(F)
    W = jnp.asarray(W, F.dtype)
    z = jnp.asarray(z, F.dtype)
    T = None
    for i in range(F.shape[-1]):  # static loop over objectives: cheaper than a 3-D reduction
        Ti = W[None, :, i] * jnp.abs(F[:, i] - z[i])[:, None]
        T = Ti if T is None else jnp.maximum(T, Ti)
    return T


def r2_indicator(F, W, z, valid=None):
    """R2 indicator of eq. (16) (smaller is better).

    Args:
        F: ``(A, m)`` objectives of the set.
        W: ``(K, m)`` weight vectors (e.g. :func:`jaxplan.moo.das_dennis`).
        z: ``(m,)`` reference (ideal) point ``z*``.
        valid: ``(A,)`` mask or None.

    Returns:
        scalar; ``inf`` if no row is valid.
    """
    valid = _valid(F, valid)
    T = jnp.where(valid[:, None], tchebycheff_matrix(F, W, z), jnp.inf)
    return jnp.mean(jnp.min(T, axis=0))


def r2_contributions_from_matrix(T, alive):
    """R2 contribution of each alive row given the Tchebycheff matrix ``T (A, K)``.

    Returns ``(A,)``: ``R2(A \\ {a}) - R2(A)`` for alive rows (``inf`` for the only alive row of a
    weight), ``-inf`` for dead rows.
    """
    contrib, _ = r2_contributions_and_involved(T, alive)
    return contrib


def r2_contributions_and_involved(T, alive):
    """:func:`r2_contributions_from_matrix` and ``involved (A,)``: whether a row is the best or
    second-best alive row of some weight (removing an uninvolved row changes no contribution).
    NaN entries of ``T`` count as ``inf`` (the worst value); ties go to the first row."""
    contrib, involved, _, _ = r2_top_two(T, alive)
    return contrib, involved


def r2_top_two(T, alive):
    """:func:`r2_contributions_and_involved` and each weight's best and second-best row.

    Args:
        T: ``(A, K)`` Tchebycheff values (NaN counts as ``inf``).
        alive: ``(A,)`` bool.

    Returns:
        ``contrib (A,)`` (``-inf`` for dead rows), ``involved (A,)`` bool, ``best (K,)`` and
        ``second (K,)`` int32: the first row attaining each column's smallest alive value, and the
        first attaining the smallest among the others (a weight with fewer than two finite
        alive values points at the first row of the all-``inf`` rest, which may be dead or the
        best row itself).
    """
    A, K = T.shape
    rows = jnp.arange(A)[:, None]
    Tm = jnp.where(alive[:, None] & ~jnp.isnan(T), T, jnp.inf)
    best_idx, best = argmin_rows(Tm)
    is_best = rows == best_idx[None, :]
    T2 = jnp.where(is_best, jnp.inf, Tm)
    second_idx, second = argmin_rows(T2)
    gain = jnp.where(jnp.isfinite(best), second - jnp.where(jnp.isfinite(best), best, 0), 0)
    contrib = jnp.sum(jnp.where(is_best, gain[None, :], 0), axis=1) / K
    involved = jnp.any(is_best | (rows == second_idx[None, :]), axis=1)
    return jnp.where(alive, contrib, -jnp.inf), involved, best_idx, second_idx


def r2_contributions(F, W, z, valid=None):
    """Each member's R2 contribution ``R2(A \\ {a}) - R2(A)`` (eq. 16); ``(A,)``, ``-inf`` where invalid."""
    valid = _valid(F, valid)
    return r2_contributions_from_matrix(tchebycheff_matrix(F, W, z), valid)


def igd(F, front, valid=None):
    """Inverted generational distance: mean over true-front points of the Euclidean distance to
    the nearest valid member of ``F``.

    Args:
        F: ``(A, m)`` approximation set.
        front: ``(R, m)`` reference points of the true front.
        valid: ``(A,)`` or None.

    Returns:
        scalar (``inf`` if no row is valid).
    """
    valid = _valid(F, valid)
    F = jnp.asarray(F)
    front = jnp.asarray(front, F.dtype)
    d2 = jnp.sum((front[:, None, :] - F[None, :, :]) ** 2, axis=-1)
    d2 = jnp.where(valid[None, :], d2, jnp.inf)
    dmin = jnp.min(d2, axis=1)
    return jnp.mean(jnp.sqrt(dmin))


def _hv2d(F, ref, keep):
    """Exact 2-D dominated area of the kept rows w.r.t. ``ref`` (rows not below ref ignored)."""
    inside = keep & jnp.all(F < ref[None, :], axis=-1)
    P = jnp.where(inside[:, None], F, ref[None, :])
    order = jnp.argsort(P[:, 0])
    x, y = P[order, 0], P[order, 1]
    y_best = jax.lax.cummin(y)
    x_next = jnp.concatenate([x[1:], ref[:1]])
    return jnp.sum((x_next - x) * (ref[1] - y_best))


def hypervolume(F, ref, valid=None):
    """Exact hypervolume dominated by the valid rows of ``F`` and bounded by ``ref`` (minimisation).

    Rows not strictly better than ``ref`` in every objective add nothing. Jittable and vmappable;
    2 and 3 objectives only (use :func:`hypervolume_host` otherwise).

    Args:
        F: ``(A, m)``, ``m`` in {2, 3}.
        ref: ``(m,)`` reference point.
        valid: ``(A,)`` or None.

    Returns:
        scalar of F's dtype.
    """
    F = jnp.asarray(F)
    valid = _valid(F, valid)
    ref = jnp.asarray(ref, F.dtype)
    m = F.shape[-1]
    if m == 2:
        return _hv2d(F, ref, valid)
    if m != 3:
        raise ValueError(f"hypervolume: exact JAX version supports 2 or 3 objectives, got {m}; "
                         "use hypervolume_host (moocore) for more")
    inside = valid & jnp.all(F < ref[None, :], axis=-1)
    z = jnp.where(inside, F[:, 2], ref[2])
    order = jnp.argsort(z)
    Fs, zs, ins = F[order], z[order], inside[order]
    z_next = jnp.concatenate([zs[1:], ref[2:3]])
    A = F.shape[0]
    prefix = jnp.arange(A)[None, :] <= jnp.arange(A)[:, None]  # [i, j]: j in the first i+1
    areas = jax.vmap(lambda keep: _hv2d(Fs[:, :2], ref[:2], keep & ins))(prefix)
    return jnp.sum(areas * (z_next - zs))


def hypervolume_host(F, ref, valid=None) -> float:
    """Exact hypervolume on the host with ``moocore.hypervolume`` (any number of objectives).

    Rows that are invalid or not strictly better than ``ref`` in every objective are dropped first.
    """
    import moocore  # noqa: PLC0415

    F = np.asarray(F, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    keep = np.ones(len(F), bool) if valid is None else np.array(valid, bool)
    keep = keep & np.all(F < ref[None, :], axis=1)
    if not keep.any():
        return 0.0
    return float(moocore.hypervolume(F[keep], ref=ref))
