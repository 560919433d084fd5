"""Solving one re-planning problem: an optimiser of :mod:`jaxplan.moo` over :func:`evaluate`,
then the choice of the plan to execute.

:func:`solve` wraps the problem in a :class:`jaxplan.moo.Problem` whose objective is
:func:`jaxplan.planner.evaluate` (the one evaluation function), runs the optimiser named by
``optimizer`` (:data:`jaxplan.moo.OPTIMIZERS`), picks the archive member to execute with
:func:`choose` and decodes it. It is pure: jit it with the optimiser name and the three sizes
static (:data:`solve_jit` is exactly that), vmap it over keys and over a stack of problems
(:func:`jaxplan.planner.problem_axes`)::

    sol = planner.solve_jit(key, problem, num_particles=64, archive_size=64, num_iterations=50)
    batch = jax.vmap(lambda k, p: planner.solve(k, p, num_particles=64, archive_size=64,
                                                num_iterations=50),
                     in_axes=(0, planner.problem_axes(problems)))(keys, problems)
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import moo
from jaxplan import trajectory as tr
from jaxplan.planner.evaluate import fitness
from jaxplan.planner.problem import ReplanProblem, decode

Array = jax.Array

__all__ = ["choose", "Solution", "solve", "solve_jit"]

_STATIC = ("optimizer", "num_particles", "archive_size", "num_iterations")


def choose(F, V, valid, weights=None):
    """The archive member to execute: feasible, nearest the ideal point.

    Objectives are normalised to [0, 1] over the feasible members (ideal -> 0, nadir -> 1); the
    member with the smallest weighted Tchebycheff distance ``max_i w_i f_i`` wins (equal weights
    by default).

    Args:
        F: ``(A, m)`` objectives. V: ``(A,)`` violations. valid: ``(A,)`` archive mask.
        weights: ``(m,)`` or None.

    Returns:
        ``(index (), any_feasible ())``.
    """
    ok = valid & (V <= 0) & jnp.all(jnp.isfinite(F), axis=-1)
    big = jnp.finfo(F.dtype).max
    lo = jnp.min(jnp.where(ok[:, None], F, big), axis=0)
    hi = jnp.max(jnp.where(ok[:, None], F, -big), axis=0)
    span = jnp.where(hi > lo, hi - lo, 1.0)
    Fn = (jnp.where(ok[:, None], F, lo) - lo) / span
    w = jnp.ones(F.shape[-1], F.dtype) if weights is None else jnp.asarray(weights, F.dtype)
    score = jnp.where(ok, jnp.max(w * Fn, axis=-1), jnp.inf)
    return jnp.argmin(score), jnp.any(ok)


class Solution(NamedTuple):
    """What :func:`solve` returns (a pytree; with a leading axis under vmap).

    Attributes:
        plan: the chosen :class:`jaxplan.trajectory.Plan` (from the problem's state to the goal
            at rest).
        x: ``(D,)`` its decision vector.
        F: ``(3,)`` its objectives (S1 s, S2 J, S3 rad/s^3).
        feasible: ``()`` bool, whether the archive held a feasible member (then ``x`` is one:
            its violation is 0); if not, ``x`` is the archive's first row.
        archive: ``(X (A, D), F (A, 3), V (A,), valid (A,))``, the optimiser's final archive
            (padding rows have ``valid = False``).
    """

    plan: tr.Plan
    x: Array
    F: Array
    feasible: Array
    archive: tuple[Array, Array, Array, Array]


def _check(optimizer, num_particles, archive_size, num_iterations, params, weights):
    """Host-side checks (before anything is traced); returns the optimiser module."""
    opt = moo.optimizer(optimizer)
    for name, v, lo in (("num_particles", num_particles, 1), ("archive_size", archive_size, 1),
                        ("num_iterations", num_iterations, 0)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or int(v) < lo:
            raise ValueError(f"{name} must be an int >= {lo} (static), got {v!r}")
    if params is not None and not isinstance(params, opt.Params):
        raise ValueError(f"params must be a jaxplan.moo.{optimizer}.Params for optimizer "
                         f"{optimizer!r}, got {type(params).__name__}")
    if weights is not None and jnp.shape(jnp.asarray(weights)) != (3,):
        raise ValueError(f"weights must have shape (3,) (one per objective), got "
                         f"{jnp.shape(jnp.asarray(weights))}")
    return opt


def solve(key, problem: ReplanProblem, *, optimizer: str = "r2smmopso", num_particles: int,
          archive_size: int, num_iterations: int, x0=None, x0_valid=None, params: Any = None,
          weights=None) -> Solution:
    """Plan: run ``optimizer`` on the problem and choose the plan to execute.

    Pure and jittable with ``optimizer`` and the three sizes static (see :data:`solve_jit`);
    vmappable over ``key``, over the problem's leaves (:func:`jaxplan.planner.problem_axes`),
    ``x0`` and ``params``. Same numbers as the hand wiring: ``jaxplan.moo.Problem(fn=evaluate
    of the problem)``, ``moo.optimizer(optimizer).run``, :func:`choose`, :func:`decode`.

    Args:
        key: PRNG key.
        problem: the :class:`jaxplan.planner.ReplanProblem`.
        optimizer: a name of :data:`jaxplan.moo.OPTIMIZERS` (static).
        num_particles: swarm / population size (static, >= 1).
        archive_size: archive size (static, >= 1).
        num_iterations: iterations (static, >= 0).
        x0, x0_valid: optional warm start ``(k, D)`` and its ``(k,)`` mask (e.g. seeds, the
            previous archive), see the optimiser's ``init``.
        params: the optimiser's ``Params`` (default: its defaults).
        weights: ``(3,)`` weights of the choice (:func:`choose`), default equal.

    Returns:
        :class:`Solution`.

    Raises:
        ValueError: for an unknown optimiser, a size that is not an int in range, ``params`` of
            another optimiser or weights of the wrong shape (on the host, before tracing).
    """
    opt = _check(optimizer, num_particles, archive_size, num_iterations, params, weights)
    mproblem = moo.Problem(fn=fitness, lower=problem.lower, upper=problem.upper,
                           num_objectives=3, data=problem)
    params = opt.Params() if params is None else params
    state, _ = opt.run(key, mproblem, params, num_particles=num_particles,
                       archive_size=archive_size, num_iterations=num_iterations, x0=x0,
                       x0_valid=x0_valid)
    X, F, valid = moo.archive(state)
    V = state.archive.violation
    i, feasible = choose(F, V, valid, weights)
    x = X[i]
    return Solution(plan=decode(problem, x), x=x, F=F[i], feasible=feasible,
                    archive=(X, F, V, valid))


#: :func:`solve` jitted with ``optimizer``, ``num_particles``, ``archive_size`` and
#: ``num_iterations`` static: a new key, problem numbers or warm start of the same shapes reuse
#: the compiled program.
solve_jit = jax.jit(solve, static_argnames=_STATIC)
