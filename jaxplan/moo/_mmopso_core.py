"""The MMOPSO skeleton shared by :mod:`jaxplan.moo.mmopso` and :mod:`jaxplan.moo.r2smmopso`.

One iteration (PlatEMO's MMOPSO main loop):

1. pbest of weight vector ``k``: the archive member with the smallest PBI value
   ``d1 + theta d2`` w.r.t. the unit weight vector and the ideal point; particle ``i`` uses
   weight ``i mod K``. gbest: a uniformly random archive member per particle.
2. velocity: ``w v + C1 r1 (pbest - x)`` with probability ``p_pbest`` (convergence search), else
   ``w v + C2 r2 (gbest - x)`` (diversity search); ``r1, r2 ~ U(0, 1)`` and
   ``C1, C2 ~ U(c_low, c_high)`` per particle. Optional Gaussian mutation (eq. 18).
   Positions are clipped to the bounds (velocities kept, as PlatEMO).
3. archive update with the particles (``select``).
4. evolutionary search on the archive: member ``i`` is paired with a random member of the
   better half of the (sorted) archive, one SBX child + polynomial mutation each; archive update.
   One child per archive *slot*: an empty slot's first parent is a random member (PlatEMO makes
   one child per member; with fixed shapes we compute all slots anyway, so we use them). Every
   iteration therefore costs exactly ``P + A`` evaluations, and budgets match other algorithms.

Left out from PlatEMO: the initial ``Classification`` step that re-draws random solutions for
empty sub-regions (it only re-initialises; we start from the random/warm-start swarm).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp

from jaxplan._precision import mm
from jaxplan._pytree import static_field
from jaxplan.moo import _common
from jaxplan.moo.pareto_archive import Archive, concat
from jaxplan.moo.problem import Problem, evaluate
from jaxplan.moo.reductions import argmin_rows
from jaxplan.moo.variation import ga_half, gaussian_mutation, random_member


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    """State of MMOPSO / R2SMMOPSO.

    Attributes:
        x, velocity: ``(P, n)`` particle positions and velocities.
        f, violation: ``(P, m)``, ``(P,)`` the particles' objectives and total violation.
        archive: the external archive (``A`` rows, sorted by the selection score).
        ideal: ``(m,)`` running ideal point over feasible evaluations (``inf`` until one is seen).
        iteration: int32, iterations done.
        num_iterations: int32, the planned ``GEN`` (eq. 17).
        evaluations: int32, objective evaluations used.
    """

    x: jax.Array
    velocity: jax.Array
    f: jax.Array
    violation: jax.Array
    archive: Archive
    ideal: jax.Array
    iteration: jax.Array
    num_iterations: jax.Array
    evaluations: jax.Array


Select = Callable[[jax.Array, Archive, jax.Array], Archive]  # (key, candidates, z) -> archive


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CoreSpec:
    """The settings of one :func:`step`, built by :mod:`jaxplan.moo.mmopso` and
    :mod:`jaxplan.moo.r2smmopso` from their ``Params`` (numbers traced unless marked static).

    Attributes:
        weights: ``(K, m)`` weight vectors of the PBI pbest choice (and the trace's R2).
        inertia: inertia weight, a scalar or ``(P, 1)`` (eq. (17) for R2SMMOPSO).
        c_low, c_high: range of the learning factors C1, C2.
        p_pbest: probability of the pbest (convergence) strategy, else gbest.
        pbi_theta: PBI penalty.
        eta_c, p_c, eta_m, p_m: SBX / polynomial mutation of the archive search.
        mutation_rate: per-particle probability of the Gaussian mutation of eq. (18), or None
            for no mutation (MMOPSO).
        mutation_form: mean of eq. (18), "midpoint" or "printed" (static).
        velocity_update: "mmopso" (static, default): ``w v`` plus *either* the pbest *or* the
            gbest term (probability ``p_pbest``), MMOPSO's two search strategies; "eq14": ``w v
            + C1 r1 (pbest - x) + C2 r2 (gbest - x)``, the summed update of eq. (14) as printed
            (``p_pbest`` unused).
        mutation: "every_iteration" (static, default): eq. (18) replaces a particle's move with
            probability ``mutation_rate`` at every iteration; "initialisation": every particle is
            moved by eq. (18) at the first iteration (iteration 0) and never again
            (``mutation_rate`` unused) -- the paper's "Gaussian mutation ... to initialize the
            particles". Ignored when ``mutation_rate`` is None.
    """

    weights: jax.Array
    inertia: Any
    c_low: Any
    c_high: Any
    p_pbest: Any
    pbi_theta: Any
    eta_c: Any
    p_c: Any
    eta_m: Any
    p_m: Any
    mutation_rate: Any = None
    mutation_form: str = static_field("midpoint")
    velocity_update: str = static_field("mmopso")
    mutation: str = static_field("every_iteration")


def init(key, problem: Problem, select: Select, *, num_particles: int, archive_size: int,
         num_iterations: int, x0=None, x0_valid=None) -> State:
    _common.check_sizes(num_particles, archive_size, num_iterations)
    k_x, k_sel = jax.random.split(key)
    X, extra = _common.initial_positions(k_x, problem, num_particles, x0, x0_valid)
    cand, n_eval = _common.evaluated_candidates(problem, X, extra)
    m = problem.num_objectives
    ideal = _common.update_ideal(jnp.full((m,), jnp.inf, X.dtype), cand.f, cand.violation, cand.valid)
    cand = _common.pad(cand, archive_size)
    arch = select(k_sel, cand, _common.ideal_used(ideal, cand))
    P = num_particles
    return State(x=X, velocity=jnp.zeros_like(X), f=cand.f[:P], violation=cand.violation[:P],
                 archive=arch, ideal=ideal, iteration=jnp.int32(0),
                 num_iterations=jnp.int32(num_iterations), evaluations=n_eval)


def pbi_pbest(archive: Archive, W, z, theta):
    """Index of each weight vector's pbest in the archive: argmin of PBI ``d1 + theta d2``.

    Args:
        archive: ``A`` rows.
        W: ``(K, m)`` weights (normalised to unit length here).
        z: ``(m,)`` ideal point.
        theta: PBI penalty (5 in PlatEMO).

    Returns:
        ``(K,)`` int.
    """
    Wn = W / jnp.linalg.norm(W, axis=1, keepdims=True)
    Fz = archive.f - z[None, :]
    d1 = mm(Fz, Wn.T)
    d2 = jnp.sqrt(jnp.maximum(jnp.sum(Fz ** 2, axis=1, keepdims=True) - d1 ** 2, 0))
    pbi = d1 + theta * d2
    pbi = jnp.where(archive.valid[:, None] & ~jnp.isnan(pbi), pbi, jnp.inf)
    return argmin_rows(pbi)[0]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Phase:
    """What :func:`step`'s two phases (swarm move, archive search) carry between them."""

    archive: Archive
    ideal: jax.Array
    x: jax.Array  # (P, n) the moved swarm
    velocity: jax.Array  # (P, n)
    f: jax.Array  # (P, m) the swarm's objectives
    violation: jax.Array  # (P,)
    child: jax.Array  # (A, n) the archive's children


def _rows(X, B):
    """``X`` padded to ``B`` rows (copies of row 0; their evaluations are dropped)."""
    return X if X.shape[0] == B else jnp.concatenate([X, jnp.broadcast_to(X[:1], (B - X.shape[0],) + X.shape[1:])])


def step(key, state: State, problem: Problem, select: Select, spec: CoreSpec):  # long: the four stages share keys
    """One MMOPSO iteration with the settings ``spec`` -> ``(state, trace_row)``.

    The swarm's move and the archive search each need one batch of evaluations, the second
    after the first has updated the archive. Both run through one call site of the objective (a
    two-step ``lax.scan`` whose phases pick their rows with ``lax.switch``, rows padded to
    ``max(P, A)``), so an expensive objective (MJX dynamics) is traced and compiled once per
    step, not twice; the numbers are those of the two calls in sequence.
    """
    P, n = state.x.shape
    size = state.archive.valid.shape[0]
    B = max(P, size)
    dt = state.x.dtype
    lo, hi = jnp.asarray(problem.lower, dt), jnp.asarray(problem.upper, dt)
    keys = jax.random.split(key, 11)
    z0 = _common.ideal_used(state.ideal, state.archive)

    def move(c: _Phase):
        """1-2. leaders, velocity and position -> the swarm's rows."""
        A = c.archive
        pidx = pbi_pbest(A, spec.weights, z0, spec.pbi_theta)[jnp.arange(P) % spec.weights.shape[0]]
        gidx = random_member(keys[0], A.valid, (P,))
        PB, GB = A.x[pidx], A.x[gidx]
        r1 = jax.random.uniform(keys[1], (P, 1), dt)
        r2 = jax.random.uniform(keys[2], (P, 1), dt)
        C1 = jax.random.uniform(keys[3], (P, 1), dt, spec.c_low, spec.c_high)
        C2 = jax.random.uniform(keys[4], (P, 1), dt, spec.c_low, spec.c_high)
        use_pbest = jax.random.uniform(keys[5], (P, 1), dt) < spec.p_pbest
        inertia = jnp.asarray(spec.inertia, dt)
        to_pb, to_gb = C1 * r1 * (PB - state.x), C2 * r2 * (GB - state.x)
        if spec.velocity_update == "eq14":
            vel = inertia * state.velocity + to_pb + to_gb
        else:
            vel = inertia * state.velocity + jnp.where(use_pbest, to_pb, to_gb)
        x_new = state.x + vel
        if spec.mutation_rate is not None:
            if spec.mutation == "initialisation":
                mutate = jnp.broadcast_to(state.iteration == 0, (P, 1))
            else:
                mutate = jax.random.uniform(keys[6], (P, 1), dt) < spec.mutation_rate
            x_new = jnp.where(mutate, gaussian_mutation(keys[7], PB, GB, spec.mutation_form), x_new)
            vel = jnp.where(mutate, -state.velocity, vel)
        x_new = jnp.clip(x_new, lo, hi)
        return dataclasses.replace(c, x=x_new, velocity=vel), _rows(x_new, B)

    def moved(c: _Phase, F, V):
        """3. archive update with the swarm."""
        ones = jnp.ones((P,), bool)
        F, V = F[:P], V[:P]
        ideal = _common.update_ideal(c.ideal, F, V, ones)
        A = select(keys[8], concat(c.archive, Archive(c.x, F, V, ones)), _common.ideal_used(ideal, c.archive))
        return dataclasses.replace(c, archive=A, ideal=ideal, f=F, violation=V)

    def search(c: _Phase):
        """4. evolutionary search on the archive -> one child per archive slot."""
        A = c.archive
        n_valid = jnp.sum(A.valid)
        half = jnp.maximum((n_valid + 1) // 2, 1)
        k_mate, k_fill = jax.random.split(keys[9])
        u = jax.random.uniform(k_mate, (size,), dt)
        mate = jnp.minimum(jnp.floor(u * half).astype(jnp.int32), half - 1)
        first = jnp.where(A.valid, jnp.arange(size), random_member(k_fill, A.valid, (size,)))
        child = ga_half(keys[10], A.x[first], A.x[mate], lo, hi, spec.eta_c, spec.p_c, spec.eta_m, spec.p_m)
        return dataclasses.replace(c, child=child), _rows(child, B)

    def searched(c: _Phase, F, V):
        all_ = jnp.ones((size,), bool)
        Fc, Vc = F[:size], V[:size]
        ideal = _common.update_ideal(c.ideal, Fc, Vc, all_)
        k_sel2 = jax.random.fold_in(keys[8], 1)
        A = select(k_sel2, concat(c.archive, Archive(c.child, Fc, Vc, all_)), _common.ideal_used(ideal, c.archive))
        return dataclasses.replace(c, archive=A, ideal=ideal)

    def phase(c: _Phase, which):
        c, X = jax.lax.switch(which, (move, search), c)
        F, V = evaluate(problem, X)  # the one call site of the objective
        return jax.lax.switch(which, (moved, searched), c, F, V), None

    m = problem.num_objectives
    start = _Phase(archive=state.archive, ideal=state.ideal, x=state.x, velocity=state.velocity,
                   f=jnp.zeros((P, m), dt), violation=jnp.zeros((P,), dt), child=jnp.zeros((size, n), dt))
    c, _ = jax.lax.scan(phase, start, jnp.arange(2))
    new = State(x=c.x, velocity=c.velocity, f=c.f, violation=c.violation, archive=c.archive, ideal=c.ideal,
                iteration=state.iteration + 1, num_iterations=state.num_iterations,
                evaluations=state.evaluations + P + size)
    return new, _common.trace_row(new, spec.weights, jnp.asarray(spec.inertia, dt))
