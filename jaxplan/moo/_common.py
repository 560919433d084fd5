"""Pieces every optimiser of :mod:`jaxplan.moo` shares: host checks, warm-start initial positions,
the ideal point, the per-iteration trace and the ``lax.scan`` driver ``run``."""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxplan._pytree import concrete_or_none
from jaxplan.moo.indicators import r2_indicator
from jaxplan.moo.pareto_archive import Archive
from jaxplan.moo.problem import Problem, check_problem, evaluate
from jaxplan.moo.weights import uniform_weights


class Trace(NamedTuple):
    """One row per iteration (stacked by ``run`` to ``(num_iterations,)`` each).

    Attributes:
        archive_count: number of valid archive members.
        r2: R2 (eq. 16) of the archive with the optimiser's weights and the current ideal point,
            on raw objectives.
        evaluations: cumulative objective evaluations so far (init included).
        inertia: mean inertia weight used this iteration (NaN for NSGA-II).
        feasible: whether the archive holds feasible members.
    """

    archive_count: jax.Array
    r2: jax.Array
    evaluations: jax.Array
    inertia: jax.Array
    feasible: jax.Array


def check_sizes(num_particles, archive_size, num_iterations=1) -> None:
    """Host checks of the shape-defining counts; raises ValueError."""
    for name, v in (("num_particles", num_particles), ("archive_size", archive_size),
                    ("num_iterations", num_iterations)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
            raise ValueError(f"{name} must be a Python int (static), got {type(v).__name__}")
        lo = 0 if name == "num_iterations" else 1
        if int(v) < lo:
            raise ValueError(f"{name} must be >= {lo}, got {v}")


def check_range(owner: str, name: str, value, lo=-np.inf, hi=np.inf) -> None:
    """ValueError if a concrete ``value`` is not finite in ``[lo, hi]`` (traced values pass)."""
    arr = concrete_or_none(value)
    if arr is None:
        return
    if not np.all(np.isfinite(arr)) or np.any(arr < lo) or np.any(arr > hi):
        raise ValueError(f"{owner}.{name} must be finite and in [{lo}, {hi}], got {value}")


def weights_for(weights, problem: Problem, num_particles: int, dtype) -> jax.Array:
    """The ``(K, m)`` weight vectors: the given ones (checked) or Das-Dennis with ``K <= P``."""
    m = problem.num_objectives
    if weights is None:
        return jnp.asarray(uniform_weights(num_particles, m), dtype)
    shape = jnp.shape(weights)
    if len(shape) != 2 or shape[1] != m or shape[0] < 1:
        raise ValueError(f"weights must have shape (K, {m}) for a {m}-objective problem, got {shape}")
    w = concrete_or_none(weights)
    if w is not None and (np.any(w < 0) or np.any(w.sum(axis=1) <= 0)):
        raise ValueError("weights must be non-negative with a positive sum in every row")
    return jnp.asarray(weights, dtype)


def dtype_of(problem: Problem):
    """The floating dtype of a problem (that of its bounds)."""
    return jnp.result_type(problem.lower)


def initial_positions(key, problem: Problem, num_particles: int, x0=None, x0_valid=None):
    """Random uniform particles, the first ones replaced by a warm start.

    Args:
        key: PRNG key.
        problem: the problem (bounds).
        num_particles: ``P``.
        x0: optional ``(k, n)`` warm-start solutions (e.g. the previous archive's ``x``); clipped
            to the bounds. Row ``i < P`` becomes particle ``i``; rows beyond ``P`` only enter the
            initial archive.
        x0_valid: optional ``(k,)`` mask of usable ``x0`` rows (e.g. the previous archive's
            ``valid``); invalid rows are replaced by random ones / ignored.

    Returns:
        ``X (P, n)``, and ``(x_extra (k - P, n), valid_extra)`` or None.
    """
    check_problem(problem)
    dt = dtype_of(problem)
    lo, hi = jnp.asarray(problem.lower, dt), jnp.asarray(problem.upper, dt)
    n = lo.shape[0]
    X = lo + (hi - lo) * jax.random.uniform(key, (num_particles, n), dt)
    if x0 is None:
        return X, None
    if len(jnp.shape(x0)) != 2 or jnp.shape(x0)[1] != n:
        raise ValueError(f"warm start x0 must have shape (k, {n}), got {jnp.shape(x0)}")
    x0 = jnp.clip(jnp.asarray(x0, dt), lo, hi)
    k = x0.shape[0]
    v0 = jnp.ones((k,), bool) if x0_valid is None else jnp.asarray(x0_valid, bool)
    if v0.shape != (k,):
        raise ValueError(f"warm start x0_valid must have shape ({k},), got {v0.shape}")
    kk = min(k, num_particles)
    X = X.at[:kk].set(jnp.where(v0[:kk, None], x0[:kk], X[:kk]))
    extra = (x0[num_particles:], v0[num_particles:]) if k > num_particles else None
    return X, extra


def evaluated_candidates(problem: Problem, X, extra) -> tuple[Archive, jax.Array]:
    """Evaluate ``X`` (and warm-start extras) -> candidate set and number of evaluations.

    One call of the objective for both (an expensive objective is traced once here)."""
    valid = jnp.ones(X.shape[:1], bool)
    n_eval = jnp.asarray(X.shape[0], jnp.int32)
    if extra is not None:
        xe, ve = extra
        X = jnp.concatenate([X, xe])
        valid = jnp.concatenate([valid, ve])
        n_eval = n_eval + jnp.sum(ve).astype(jnp.int32)
    F, V = evaluate(problem, X)
    return Archive(X, F, V, valid), n_eval


def pad(cand: Archive, size: int) -> Archive:
    """Append invalid rows so ``cand`` has at least ``size`` rows."""
    C = cand.valid.shape[0]
    if C >= size:
        return cand
    extra = size - C
    return Archive(
        jnp.concatenate([cand.x, jnp.zeros((extra, cand.x.shape[1]), cand.x.dtype)]),
        jnp.concatenate([cand.f, jnp.full((extra, cand.f.shape[1]), jnp.inf, cand.f.dtype)]),
        jnp.concatenate([cand.violation, jnp.full((extra,), jnp.inf, cand.violation.dtype)]),
        jnp.concatenate([cand.valid, jnp.zeros((extra,), bool)]))


def update_ideal(ideal, F, V, valid):
    """Running ideal point over feasible evaluations: ``min(ideal, min of feasible valid F)``."""
    ok = valid & (V <= 0)
    Ff = jnp.where(ok[:, None] & jnp.isfinite(F), F, jnp.inf)
    return jnp.minimum(ideal, jnp.min(Ff, axis=0))


def ideal_used(ideal, archive: Archive):
    """The reference point used: the feasible ideal where known, else the archive's minimum
    (least-violating members), else 0."""
    Fa = jnp.where(archive.valid[:, None] & jnp.isfinite(archive.f), archive.f, jnp.inf)
    amin = jnp.min(Fa, axis=0)
    z = jnp.where(jnp.isfinite(ideal), ideal, amin)
    return jnp.where(jnp.isfinite(z), z, 0)


def trace_row(state, weights, inertia) -> Trace:
    """The :class:`Trace` row of ``state`` after an iteration with these weights and inertia."""
    A = state.archive
    z = ideal_used(state.ideal, A)
    return Trace(
        archive_count=jnp.sum(A.valid).astype(jnp.int32),
        r2=r2_indicator(A.f, weights, z, A.valid),
        evaluations=state.evaluations,
        inertia=jnp.asarray(inertia, A.f.dtype).mean(),
        feasible=jnp.any(A.valid & (A.violation <= 0)),
    )


def archive(state) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The non-dominated archive of any optimiser's state: ``(X (A, n), F (A, m), valid (A,))``.

    Padded rows have ``valid = False``; the violation is ``state.archive.violation``. With a
    batch axis (vmapped run) every output has it too.
    """
    A = state.archive
    return A.x, A.f, A.valid


def make_run(init: Callable, step: Callable, module_doc: str) -> Callable:
    """Build ``run(key, problem, params, *, num_particles, archive_size, num_iterations, x0=None,
    x0_valid=None) -> (state, trace)`` from an optimiser's ``init`` and ``step``."""

    def run(key, problem: Problem, params: Any, *, num_particles: int, archive_size: int,
            num_iterations: int, x0=None, x0_valid=None):
        check_sizes(num_particles, archive_size, num_iterations)
        key_init, key_loop = jax.random.split(key)
        state = init(key_init, problem, params, num_particles=num_particles,
                     archive_size=archive_size, num_iterations=num_iterations, x0=x0,
                     x0_valid=x0_valid)

        def body(s, k):
            return step(k, s, problem, params)

        return lax.scan(body, state, jax.random.split(key_loop, num_iterations))

    run.__doc__ = f"""Run {module_doc}: ``init`` then ``num_iterations`` ``step`` s in a ``lax.scan``.

    Not jitted (jit at the boundary with the three sizes static); vmappable over ``key``,
    ``params`` leaves and ``problem`` leaves (see :class:`jaxplan.moo.Problem`).

    Args:
        key: PRNG key.
        problem: the :class:`jaxplan.moo.Problem`.
        params: this module's ``Params``.
        num_particles: swarm / population size ``P`` (static, >= 1).
        archive_size: archive size ``A`` (static, >= 1).
        num_iterations: iterations (static, >= 0).
        x0, x0_valid: optional warm start (see ``init``).

    Returns:
        ``(state, trace)``: the final state (``jaxplan.moo.archive(state)`` gives the archive) and
        a :class:`jaxplan.moo.Trace` with a leading ``(num_iterations,)`` axis.
    """
    return run
