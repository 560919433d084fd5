"""Batch runs of the optimisers on UF1-UF10 for the UF studies (abc-study, uf-comparison, bench-moo).

A study runs one optimiser over (UF functions x seeds) as one jitted, vmapped call per objective
count (UF1-UF7 share one compile through :func:`jaxplan.moo.uf_family`, UF8-UF10 another), and
scores the final archives on the host with the PlatEMO HV normalisation (:func:`platemo_hv`) and
IGD against :func:`jaxplan.moo.uf_front`. Several configs (:func:`run_configs`) run one after
another through the same compiled call, so a config's numbers do not depend on which configs
share its chunk (a vmap over configs would change the batch width, and XLA's floating-point
results with it). pymoo's NSGA-II runs on the host, its objective our jitted JAX UF functions
(:func:`pymoo_nsga2_runs`) or a plain numpy port of them (:func:`pymoo_nsga2_numpy_runs`,
``experiments/_numpy_uf.py``); both share one runner and one scoring path.

This module is the computing code of the UF studies' chunks: its digest is part of every chunk
(``experiments/_chunks.py``, ``sources``), so changing it invalidates them.
"""

from __future__ import annotations

import functools
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from experiments import _numpy_uf
from jaxplan import moo
from jaxplan.moo import hypervolume_host, uf_family, uf_front

GROUPS = {2: tuple(range(1, 8)), 3: (8, 9, 10)}
UFS = tuple(range(1, 11))
FRONT_POINTS = 10_000
SOURCES = (__file__,)  # the chunks' computing code (its digest goes into every chunk)
NUMPY_SOURCES = SOURCES + (_numpy_uf.__file__,)  # ... of the chunks of pymoo_nsga2_numpy_runs


def groups(functions=UFS) -> dict[int, tuple[int, ...]]:
    """:data:`GROUPS` restricted to ``functions`` (objective count -> UF numbers), empty groups left out."""
    out = {m: tuple(k for k in ks if k in functions) for m, ks in GROUPS.items()}
    return {m: ks for m, ks in out.items() if ks}


def iterations(name: str, evaluations: int, num_particles: int, archive_size: int) -> int:
    """:func:`jaxplan.moo.iterations_for_budget`, checked for the CLI.

    Raises:
        ValueError: ``--evaluations`` below the initial swarm plus one iteration of ``name``.
    """
    need = num_particles + moo.optimizer(name).evaluations_per_iteration(num_particles, archive_size)
    if evaluations < need:
        raise ValueError(f"--evaluations must be an integer >= {need} for {name} with --num-particles "
                         f"{num_particles} and --archive-size {archive_size} (the initial swarm and one "
                         f"iteration), got {evaluations}")
    return moo.iterations_for_budget(name, evaluations, num_particles, archive_size)


@functools.cache
def front(k: int) -> np.ndarray:
    """``FRONT_POINTS`` points of UFk's true front (cached)."""
    return uf_front(k, FRONT_POINTS)


def platemo_hv(F: np.ndarray, k: int) -> float:
    """HV as PlatEMO's ``HV`` metric computes it: objectives scaled by
    ``(F - fmin) / (1.1 (fmax - fmin))`` with ``fmin = min(min F, 0)`` and ``fmax`` the true
    front's nadir, rows with any scaled value > 1 dropped, reference point ``(1, ..., 1)``."""
    F = np.asarray(F, np.float64)
    if len(F) == 0:
        return 0.0
    fmax = front(k).max(axis=0)
    fmin = np.minimum(F.min(axis=0), 0.0)
    S = (F - fmin) / ((fmax - fmin) * 1.1)
    S = S[np.all(S <= 1, axis=1)]
    return hypervolume_host(S, np.ones(F.shape[1])) if len(S) else 0.0


def igd_host(F: np.ndarray, k: int) -> float:
    """IGD of ``F`` against :func:`front` (``inf`` for an empty set)."""
    import moocore  # noqa: PLC0415

    F = np.asarray(F, np.float64)
    return float(moocore.igd(F, ref=front(k))) if len(F) else float("inf")


def batch_runner(module: Any, num_particles: int, archive_size: int, num_iterations: int,
                 param_axes: Any, over_problems: bool = True):
    """``f(keys (S,), family Problem (K leaves), params (with axis 0 where param_axes says))``
    -> (state, trace) with leading axes (configs?, K, S); jitted once. ``over_problems=False``:
    ``f(keys, problem, params)`` for one problem (no ``K`` axis; ``uf_family((k,))`` would still
    switch over every UF of its objective count, and under vmap run them all)."""
    run = functools.partial(module.run, num_particles=num_particles, archive_size=archive_size,
                            num_iterations=num_iterations)
    f = jax.vmap(run, in_axes=(0, None, None))        # seeds
    if over_problems:
        f = jax.vmap(f, in_axes=(None, 0, None))      # problems of the family
    if param_axes is not None:
        f = jax.vmap(f, in_axes=(None, None, param_axes))  # configs
    return jax.jit(f)


def score(F: np.ndarray, valid: np.ndarray, ks) -> tuple[np.ndarray, np.ndarray]:
    """HV and IGD of final archives ``F (..., K, S, A, m)`` -> two ``(..., K, S)`` arrays."""
    lead = F.shape[:-2]
    hv, ig = np.zeros(lead), np.zeros(lead)
    for idx in np.ndindex(*lead):
        k = ks[idx[-2]]
        pts = F[idx][valid[idx]]
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        hv[idx], ig[idx] = platemo_hv(pts, k), igd_host(pts, k)
    return hv, ig


def run_uf(module: Any, params: Any, seeds, *, num_particles: int, archive_size: int,
           num_iterations: int, dtype=jnp.float32, param_axes: Any = None, runner_cache=None,
           functions=UFS, archives: dict | None = None):
    """Run ``module`` on UF1-UF10 (or ``functions``) for every seed (and config, if ``param_axes``).

    ``archives``: a dict that receives ``k -> (..., S, A, m)`` float64, the final archives'
    objectives (rows not in the archive NaN), from which anyone can recompute the HV.

    Returns:
        dict ``k -> {"hv": (..., S), "igd": (..., S), "evaluations": (..., S)}`` and the wall time
        per objective group ``{"m2": {...}, "m3": {...}}`` (compile and run apart).
    """
    keys = jax.vmap(jax.random.key)(jnp.asarray(seeds, jnp.uint32))
    out, timing = {}, {}
    for m, ks in groups(functions).items():
        fam = uf_family(ks, dtype=dtype)
        cache_key = (module.__name__, ks, len(seeds), num_particles, archive_size, num_iterations, str(dtype),
                     param_axes is None, bool(jax.config.jax_enable_x64))
        f = None if runner_cache is None else runner_cache.get(cache_key)
        t0 = time.perf_counter()
        if f is None:
            f = batch_runner(module, num_particles, archive_size, num_iterations, param_axes)
            f = f.lower(keys, fam, params).compile()
            if runner_cache is not None:
                runner_cache[cache_key] = f
        t1 = time.perf_counter()
        state, trace = f(keys, fam, params)
        jax.block_until_ready(state)
        t2 = time.perf_counter()
        F = np.asarray(state.archive.f)
        valid = np.asarray(state.archive.valid)
        ev = np.asarray(state.evaluations)
        hv, ig = score(F, valid, ks)
        for i, k in enumerate(ks):
            if archives is not None:
                archives[k] = np.where(valid[..., i, :, :, None], F[..., i, :, :, :], np.nan).astype(np.float64)
            out[k] = {"hv": hv[..., i, :], "igd": ig[..., i, :], "evaluations": ev[..., i, :]}
        timing[f"m{m}"] = {"compile_s": t1 - t0, "run_s": t2 - t1,
                           "evaluations": int(ev.sum())}
    return out, timing


def run_configs(module: Any, configs: list, seeds, **kwargs):
    """:func:`run_uf` for each of ``configs`` (``module.Params``) in turn, through one compiled call
    (``runner_cache``, no vmap over configs): a config's numbers are the same whatever the others.
    ``archives=`` a dict: it receives ``k -> (C, S, A, m)``, the final archives (as :func:`run_uf`).

    Returns:
        dict ``k -> {"hv": (C, S), "igd": (C, S), "evaluations": (C, S)}`` and the timing of
        :func:`run_uf` summed over the configs.
    """
    kwargs.setdefault("runner_cache", {})
    archives = kwargs.pop("archives", None)
    outs, timing, kept = [], {}, []
    for params in configs:
        kept.append({})
        out, t = run_uf(module, params, seeds, param_axes=None, archives=kept[-1], **kwargs)
        outs.append(out)
        for g, v in t.items():
            timing[g] = {n: timing.get(g, {}).get(n, 0) + x for n, x in v.items()}
    stacked = {k: {key: np.stack([o[k][key] for o in outs]) for key in outs[0][k]} for k in outs[0]}
    if archives is not None:  # k -> (C, S, A, m)
        archives.update({k: np.stack([a[k] for a in kept]) for k in kept[0]})
    return stacked, timing


def pad_sets(sets: list) -> np.ndarray:
    """Point sets ``(n_i, m)`` stacked as ``(len(sets), max n_i, m)`` float64, NaN-padded."""
    n = max([len(x) for x in sets] + [1])
    m = next((np.shape(x)[1] for x in sets if np.ndim(x) == 2), 1)
    out = np.full((len(sets), n, m), np.nan)
    for i, x in enumerate(sets):
        out[i, :len(x)] = x
    return out


def _pymoo_minimize(k: int, seeds, evaluations: int, pop: int, objective, lo, hi, num_objectives: int,
                    archives: list | None = None):
    """pymoo NSGA-II (pop ``pop``, its defaults) on UFk for each seed, ``objective(X (N, n) float64)
    -> F (N, m) float64`` called once per generation; each final set scored by :func:`platemo_hv`
    and :func:`igd_host`. Returns (hv, igd, evaluations, wall seconds of the optimiser runs only)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2  # noqa: PLC0415
    from pymoo.core.problem import Problem as PymooProblem  # noqa: PLC0415
    from pymoo.optimize import minimize  # noqa: PLC0415

    class UF(PymooProblem):
        def __init__(self):
            super().__init__(n_var=len(lo), n_obj=num_objectives, xl=lo, xu=hi, elementwise=False)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = objective(x)

    front(k)  # the true front for IGD, outside the timing
    hv, ig, ev, wall = [], [], [], 0.0
    for s in seeds:
        t0 = time.perf_counter()
        res = minimize(UF(), NSGA2(pop_size=pop), ("n_eval", evaluations), seed=int(s), verbose=False)
        wall += time.perf_counter() - t0
        F = np.atleast_2d(res.F)
        if archives is not None:
            archives.append(np.asarray(F, np.float64))
        hv.append(platemo_hv(F, k))
        ig.append(igd_host(F, k))
        ev.append(int(res.algorithm.evaluator.n_eval))
    return hv, ig, ev, wall


def pymoo_nsga2_runs(k: int, seeds, evaluations: int, pop: int, archives: list | None = None):
    """pymoo NSGA-II on UFk for each seed, its objective jaxplan's UFk (``jax.jit(jax.vmap)``, JAX's
    default float) handed to pymoo as float64 -> (hv, igd, evaluations, wall seconds)."""
    p = moo.uf(k)
    f = jax.jit(jax.vmap(p.fn))
    lo, hi = np.asarray(p.lower), np.asarray(p.upper)
    f(jnp.asarray(np.tile(lo, (pop, 1))))  # compile the objective outside the timing
    return _pymoo_minimize(k, seeds, evaluations, pop,
                           lambda x: np.asarray(f(jnp.asarray(x, p.lower.dtype)), np.float64),
                           lo, hi, p.num_objectives, archives)


def pymoo_nsga2_numpy_runs(k: int, seeds, evaluations: int, pop: int, archives: list | None = None):
    """:func:`pymoo_nsga2_runs` with the plain numpy UFk (``experiments/_numpy_uf.py``, float64)
    as the objective: no JAX in the loop."""
    lo, hi = _numpy_uf.bounds(k)
    return _pymoo_minimize(k, seeds, evaluations, pop, functools.partial(_numpy_uf.evaluate, k),
                           lo, hi, _numpy_uf.num_objectives(k), archives)
