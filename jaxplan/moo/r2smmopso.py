"""R2SMMOPSO: MMOPSO with R2-indicator archive selection (eq. 16), cosine inertia weight
(eq. 17) and Gaussian mutation (eq. 18): section 3.2.3 of the paper.

Structure: MMOPSO as PlatEMO implements it (:mod:`jaxplan.moo._mmopso_core`: PBI pbest from
the archive per weight vector, random gbest from the archive, the two search strategies, SBX +
polynomial-mutation search on the archive). The paper's changes:

* **Inertia weight, eq. (17)**: ``w(t) = a cos(pi c t / GEN) + b`` with ``t`` the 0-based
  iteration and ``GEN = num_iterations``; ``a, b, c`` are traced params (a study vmaps over
  them without re-compiling). With ``(0.25, 0.65, 2)`` it goes 0.9 -> 0.4 -> 0.9. The same
  ``w`` is used by every particle (MMOPSO draws ``w ~ U(0.1, 0.5)`` per particle instead).
* **Archive selection by R2 contribution** instead of crowding distance
  (:func:`jaxplan.moo.pareto_archive.update_r2`).
* **Gaussian mutation, eq. (18)**: the paper says it is used "to initialize the particles" while
  writing eq. (18) with each iteration's pbest and gbest; both readings are options (below).

Choices the paper leaves open (each is a param):

* *When mutation fires*: the paper says "we choose the Gaussian mutation strategy to initialize
  the particles" but gives eq. (18) in terms of each iteration's pbest and gbest. ``mutation =
  "every_iteration"`` (default): per particle and iteration with probability ``mutation_rate``
  (default 0.1), replacing that particle's PSO move; the velocity is reversed (``v <- -v``,
  eq. 18); ``mutation_rate = 0`` turns it off. ``mutation = "initialisation"`` (the printed
  reading): every particle is placed by eq. (18) at the first iteration (iteration 0, once the
  initial swarm has given pbest and gbest) and never again.
* *Velocity update*: ``velocity_update = "mmopso"`` (default) is MMOPSO's either/or of the pbest
  and gbest terms (probability ``p_pbest``) with pbest taken from the archive (PBI);
  ``"eq14"`` is eq. (14) as printed, ``w v + C1 r1 (pbest - x) + C2 r2 (gbest - x)``, with the
  same leaders.
* *Weighting in R2, eq. (16)*: the printed form divides by the weights,
  ``max_i |f_i - z*_i| / w_i``; ``r2_weighting = "w"`` (default) multiplies,
  ``max_i w_i |f_i - z*_i|``, the usual weighted Tchebycheff of the R2 literature (with
  ``1 / w`` a corner weight (1, 0, 0) ranks by the *other* objectives). ``r2_weighting =
  "inverse_w"`` is the printed form, with weights below :data:`R2_EPS` raised to it (so a zero
  weight gives a finite, very large factor ``1 / R2_EPS``).
* *Mean of eq. (18)*: ``mutation_form = "midpoint"`` (default, ``(x_pb + x_gb)/2``;
  docs/design.md, "Reading the paper": the printed minus sign is a typo) or ``"printed"``
  (``(x_gb - x_pb)/2``). Std ``|x_gb - x_pb|`` per variable. ``x_pb``/``x_gb`` are the
  particle's pbest/gbest of this iteration.
* *Reference point of R2*: the running ideal point over feasible evaluations (or the archive's
  minimum while nothing is feasible), no offset.
* *Normalisation*: ``normalise = True`` (default) scales objectives by (nadir of the
  non-dominated candidates - ideal) before computing R2 contributions; objectives of a robot plan
  (s, J, rad/s^3) need it. ``normalise = False`` uses raw ``|f - z*|``.
* *Truncation*: ``greedy = True`` (default) removes the smallest contributor one at a time and
  recomputes (computed several rows per step where that gives the same rows,
  :func:`jaxplan.moo.pareto_archive.update_r2`); ``False`` keeps the largest contributions in
  one shot.
* *Weight vectors*: Das-Dennis with at most ``num_particles`` vectors, or ``weights``; the same
  set serves the PBI pbest and R2.
* *Learning factors*: ``C1, C2 ~ U(c_low, c_high)`` per particle as MMOPSO (1.5, 2).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from jaxplan._pytree import static_field
from jaxplan.moo import _common, _mmopso_core
from jaxplan.moo._mmopso_core import State
from jaxplan.moo.pareto_archive import update_r2
from jaxplan.moo.problem import Problem

__all__ = ["Params", "State", "init", "step", "run", "inertia", "r2_weight_vectors", "evaluations_per_iteration",
           "R2_EPS", "R2_WEIGHTINGS", "VELOCITY_UPDATES", "MUTATIONS"]

_MUTATION_FORMS = ("midpoint", "printed")
R2_WEIGHTINGS = ("w", "inverse_w")  #: ``Params.r2_weighting`` values (eq. (16) as used / as printed)
VELOCITY_UPDATES = ("mmopso", "eq14")  #: ``Params.velocity_update`` values
MUTATIONS = ("every_iteration", "initialisation")  #: ``Params.mutation`` values
R2_EPS = 1e-6  #: smallest weight of ``r2_weighting="inverse_w"`` (a zero weight -> 1 / R2_EPS)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Params:
    """R2SMMOPSO parameters (traced unless marked static).

    Attributes:
        a, b, c: inertia coefficients of eq. (17).
        c_low, c_high: range of the learning factors C1, C2 (MMOPSO: 1.5, 2).
        p_pbest: probability of the pbest (convergence) strategy, else gbest (MMOPSO: 0.7).
        mutation_rate: per-particle probability of the Gaussian mutation of eq. (18).
        pbi_theta: PBI penalty for the pbest choice (MMOPSO: 5).
        eta_c, p_c, eta_m, p_m: SBX / polynomial mutation of the archive search (PlatEMO: 20, 1, 20, 1).
        weights: ``(K, m)`` weight vectors or None (Das-Dennis, ``K <= num_particles``).
        mutation_form: "midpoint" or "printed" (static), see the module docstring.
        normalise: normalise objectives for R2 contributions (static).
        greedy: greedy R2 truncation (static).
        r2_weighting: "w" (default) or "inverse_w" (eq. (16) as printed) (static).
        velocity_update: "mmopso" (default) or "eq14" (eq. (14) as printed) (static).
        mutation: "every_iteration" (default) or "initialisation" (static).
    """

    a: Any = 0.25
    b: Any = 0.65
    c: Any = 2.0
    c_low: Any = 1.5
    c_high: Any = 2.0
    p_pbest: Any = 0.7
    mutation_rate: Any = 0.1
    pbi_theta: Any = 5.0
    eta_c: Any = 20.0
    p_c: Any = 1.0
    eta_m: Any = 20.0
    p_m: Any = 1.0
    weights: Any = None
    mutation_form: str = static_field("midpoint")
    normalise: bool = static_field(True)
    greedy: bool = static_field(True)
    r2_weighting: str = static_field("w")
    velocity_update: str = static_field("mmopso")
    mutation: str = static_field("every_iteration")

    def __post_init__(self):
        for name, allowed in (("mutation_form", _MUTATION_FORMS), ("r2_weighting", R2_WEIGHTINGS),
                              ("velocity_update", VELOCITY_UPDATES), ("mutation", MUTATIONS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"r2smmopso.Params.{name} must be one of {allowed}, "
                                 f"got {getattr(self, name)!r}")
        for name in ("a", "b", "c"):
            _common.check_range("r2smmopso.Params", name, getattr(self, name))
        for name in ("c_low", "c_high", "pbi_theta", "eta_c", "eta_m", "p_m"):
            _common.check_range("r2smmopso.Params", name, getattr(self, name), lo=0)
        for name in ("p_pbest", "mutation_rate", "p_c"):
            _common.check_range("r2smmopso.Params", name, getattr(self, name), lo=0, hi=1)


def inertia(params: Params, iteration, num_iterations, dtype=None):
    """Eq. (17): ``w(t) = a cos(pi c t / GEN) + b``, a scalar of ``dtype`` (default: JAX's
    default float, float64 under x64; ``step`` passes the swarm's dtype)."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    t = jnp.asarray(iteration, dtype) / jnp.maximum(jnp.asarray(num_iterations, dtype), 1)
    return (params.a * jnp.cos(jnp.pi * params.c * t) + params.b).astype(dtype)


def r2_weight_vectors(params: Params, W):
    """The weights R2 selection multiplies by: ``W`` (``r2_weighting="w"``) or ``1 / max(W,
    R2_EPS)`` (``"inverse_w"``, eq. (16) as printed). ``W``: ``(K, m)``."""
    if params.r2_weighting == "inverse_w":
        return 1.0 / jnp.maximum(W, jnp.asarray(R2_EPS, W.dtype))
    return W


def _selector(params: Params, W, archive_size: int):
    W_r2 = r2_weight_vectors(params, W)

    def select(key, cand, z):
        del key
        return update_r2(cand, archive_size, W_r2, z, params.normalise, params.greedy)
    return select


def init(key, problem: Problem, params: Params, *, num_particles: int, archive_size: int,
         num_iterations: int = 100, x0=None, x0_valid=None) -> State:
    """Initial swarm (random, or warm-started from ``x0``) and archive.

    Args:
        key: PRNG key.
        problem: the problem.
        params: :class:`Params`.
        num_particles, archive_size: static sizes (>= 1).
        num_iterations: ``GEN`` of eq. (17) (static).
        x0: optional ``(k, n)`` warm start, e.g. the previous archive's ``X``.
        x0_valid: optional ``(k,)`` mask of usable rows, e.g. the previous archive's ``valid``.

    Returns:
        :class:`State` (``velocity = 0``).
    """
    W = _common.weights_for(params.weights, problem, num_particles, _common.dtype_of(problem))
    return _mmopso_core.init(key, problem, _selector(params, W, archive_size),
                             num_particles=num_particles, archive_size=archive_size,
                             num_iterations=num_iterations, x0=x0, x0_valid=x0_valid)


def step(key, state: State, problem: Problem, params: Params):
    """One R2SMMOPSO iteration -> ``(state, Trace row)``."""
    P = state.x.shape[0]
    W = _common.weights_for(params.weights, problem, P, state.x.dtype)
    select = _selector(params, W, state.archive.valid.shape[0])
    spec = _mmopso_core.CoreSpec(
        weights=W, inertia=inertia(params, state.iteration, state.num_iterations, state.x.dtype),
        c_low=params.c_low, c_high=params.c_high, p_pbest=params.p_pbest,
        pbi_theta=params.pbi_theta, eta_c=params.eta_c, p_c=params.p_c, eta_m=params.eta_m,
        p_m=params.p_m, mutation_rate=params.mutation_rate, mutation_form=params.mutation_form,
        velocity_update=params.velocity_update, mutation=params.mutation)
    return _mmopso_core.step(key, state, problem, select, spec)


run = _common.make_run(init, step, "R2SMMOPSO")


def evaluations_per_iteration(num_particles: int, archive_size: int) -> int:
    """Objective evaluations of one ``step``: the swarm plus one archive child per archive slot."""
    return int(num_particles) + int(archive_size)
