"""The bounded external archive: a padded set of non-dominated solutions and three ways to
truncate it when more than ``size`` candidates are non-dominated.

* :func:`update_crowding` - MMOPSO / PlatEMO ``UpdateArchive``: keep the non-dominated
  candidates, sort by crowding distance (descending, one shot), keep the first ``size``.
* :func:`update_r2` - R2SMMOPSO: keep the non-dominated candidates; while more than ``size``
  remain, drop the one with the smallest R2 contribution (eq. 16) and recompute (greedy, as in
  R2-EMOA); the kept members are sorted by contribution, descending. Objectives are normalised
  by the running ideal point ``z`` and the candidates' nadir unless ``normalise=False``; the R2
  reference point is the running ideal point (0 after normalisation).
* :func:`update_grid` - Coello-style MOPSO: adaptive hypergrid with ``div`` cells per objective;
  while too many remain, drop a random member of the most crowded cell.

Constraint handling comes from :func:`jaxplan.moo.dominance.non_dominated` (feasible first, then
lower violation), so an archive holds either only feasible members, or, while nothing feasible is
known, only the least-violating ones. Exact duplicates (same objectives and violation) are
dropped (the first copy is kept). Valid members always come first; ``valid`` marks them.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import lax

from jaxplan.moo.dominance import crowding_distance, first_of_duplicates, non_dominated
from jaxplan.moo.indicators import r2_contributions_from_matrix, r2_top_two, tchebycheff_matrix
from jaxplan.moo.reductions import ascending_ranks, descending_order


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Archive:
    """A padded set of solutions.

    Attributes:
        x: ``(A, n)`` decision vectors.
        f: ``(A, m)`` objectives.
        violation: ``(A,)`` total constraint violation (0 = feasible).
        valid: ``(A,)`` bool; valid rows come first.
    """

    x: jax.Array
    f: jax.Array
    violation: jax.Array
    valid: jax.Array

    @property
    def count(self):
        return jnp.sum(self.valid)


def concat(*archives: Archive) -> Archive:
    """Stack archives / candidate sets along the first axis."""
    return jax.tree.map(lambda *a: jnp.concatenate(a, axis=0), *archives)


def take(cand: Archive, order, size: int, keep) -> Archive:
    """Rows ``order[:size]`` of ``cand`` with validity ``keep[order[:size]]``."""
    idx = order[:size]
    out = jax.tree.map(lambda a: a[idx], cand)
    return dataclasses.replace(out, valid=keep[idx])


def candidates_nd(cand: Archive):
    """Non-dominated, de-duplicated valid candidates: ``(C,)`` bool."""
    nd = non_dominated(cand.f, cand.violation, cand.valid)
    return nd & first_of_duplicates(cand.f, cand.violation, nd)


def update_crowding(cand: Archive, size: int) -> Archive:
    """Non-dominated candidates sorted by crowding distance (descending), first ``size`` kept."""
    nd = candidates_nd(cand)
    crowd = crowding_distance(cand.f, jnp.where(nd, 0, 1), nd)
    return take(cand, descending_order(crowd, nd, size), size, nd)


def normalised(F, keep, z, normalise: bool):
    """``(F - z) / (nadir - z)`` with the nadir of the kept rows (per objective, 1 where flat)."""
    Fz = F - z[None, :]
    if not normalise:
        return Fz
    Ff = jnp.where(keep[:, None] & jnp.isfinite(F), Fz, -jnp.inf)
    span = jnp.max(Ff, axis=0)
    ok = jnp.isfinite(span) & (span > 0)
    return Fz / jnp.where(ok, span, 1)[None, :]


def _smallest_in_a_row(c, alive, best, second, need):
    """The rows one-at-a-time removal of the smallest contribution would drop next, all at once.

    Removing a row changes only the contributions of the rows that share a weight with it as
    best and second best, and only upwards. So while the ascending order of ``c`` (ties by
    index) reaches no weight whose best *and* second best it has both passed, each next row is
    still the smallest: drop the longest such prefix, at least one row and at most ``need``.
    Exactly the rows successive ``argmin`` s would drop (``tests/test_r2_truncation.py``).

    Args:
        c: ``(C,)`` contributions (any value on dead rows).
        alive: ``(C,)`` bool, with no uninvolved rows.
        best, second: ``(K,)`` each weight's best and second-best row (:func:`r2_top_two`).
        need: how many rows are to go (>= 1).

    Returns:
        ``(C,)`` bool, the rows to drop.
    """
    C = alive.shape[0]
    rank = ascending_ranks(jnp.where(alive, c, jnp.inf), alive)  # dead rows: C
    closes = jnp.where(best == second, C, jnp.maximum(rank[best], rank[second]))
    count = jnp.clip(jnp.min(closes), 1, need)
    return alive & (rank < count)


def update_r2(cand: Archive, size: int, W, z, normalise: bool = True, greedy: bool = True) -> Archive:
    """Truncate by R2 contribution (eq. 16).

    Args:
        cand: ``C`` candidates.
        size: archive size ``A`` (static).
        W: ``(K, m)`` weight vectors.
        z: ``(m,)`` ideal point (reference point of R2).
        normalise: normalise objectives by ideal and the non-dominated candidates' nadir.
        greedy: remove one member at a time and recompute contributions (True), or keep the
            ``size`` largest contributions in one shot (False).

    Returns:
        Archive of ``size`` rows sorted by R2 contribution, descending.
    """
    nd = candidates_nd(cand)
    Fn = normalised(cand.f, nd, z, normalise)
    T = tchebycheff_matrix(Fn, W, jnp.zeros_like(z))
    T = jnp.where(jnp.isnan(T), jnp.inf, T)
    alive = nd
    if greedy:
        def cond(alive):
            return jnp.sum(alive) > size

        def body(alive):
            # Rows that are no weight's best or second-best have contribution 0 and removing
            # them changes no other contribution: drop as many as needed at once. Otherwise
            # drop the smallest contributors, as many at once as one-at-a-time removal would
            # pick in a row (:func:`_smallest_in_a_row`). Same result as one-at-a-time greedy
            # removal up to the order of ties.
            c, involved, best, second = r2_top_two(T, alive)
            neutral = alive & ~involved
            need = jnp.sum(alive) - size
            drop_neutral = neutral & (jnp.cumsum(neutral) <= need)
            drop = jnp.where(jnp.any(neutral), drop_neutral, _smallest_in_a_row(c, alive, best, second, need))
            return alive & ~drop

        alive = lax.while_loop(cond, body, alive)
    contrib = r2_contributions_from_matrix(T, alive)
    return take(cand, descending_order(contrib, alive, size), size, alive)


def grid_cells(F, keep, div: int):
    """Hypergrid cell of each row: ``(C, m)`` int32 in ``0..div-1`` over the kept rows' range."""
    Ff = jnp.where(keep[:, None], F, jnp.nan)
    lo, hi = jnp.nanmin(Ff, axis=0), jnp.nanmax(Ff, axis=0)
    span = hi - lo
    ok = jnp.isfinite(span) & (span > 0)
    u = (F - lo) / jnp.where(ok, span, 1)
    u = jnp.where(ok & jnp.isfinite(u), u, 0)
    return jnp.clip(jnp.floor(u * div), 0, div - 1).astype(jnp.int32)


def grid_crowding(F, keep, div: int):
    """Number of kept rows sharing each row's hypergrid cell: ``(C,)`` (0 for rows not kept)."""
    cells = grid_cells(F, keep, div)
    same = jnp.all(cells[:, None, :] == cells[None, :, :], axis=-1)
    return jnp.where(keep, jnp.sum(same & keep[None, :], axis=1), 0)


def update_grid(key, cand: Archive, size: int, div: int = 10) -> Archive:
    """Truncate by hypergrid crowding: repeatedly drop a random member of the most crowded cell."""
    nd = candidates_nd(cand)
    cells = grid_cells(cand.f, nd, div)
    same = jnp.all(cells[:, None, :] == cells[None, :, :], axis=-1)

    def cond(carry):
        alive, _ = carry
        return jnp.sum(alive) > size

    def body(carry):
        alive, i = carry
        count = jnp.where(alive, jnp.sum(same & alive[None, :], axis=1), 0)
        crowded = alive & (count == jnp.max(count))
        g = jax.random.gumbel(jax.random.fold_in(key, i), alive.shape)
        victim = jnp.argmax(jnp.where(crowded, g, -jnp.inf))
        return alive.at[victim].set(False), i + 1

    alive, _ = lax.while_loop(cond, body, (nd, jnp.int32(0)))
    order = jnp.argsort(~alive, stable=True)
    return take(cand, order, size, alive)
