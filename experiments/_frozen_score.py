"""Scoring of the frozen-problem comparison (``jaxplan frozen``): normalised archive hypervolume
and the paired significance tests.

Hypervolume (moocore's exact ``hypervolume``, via :func:`jaxplan.moo.hypervolume_host`), per
problem: every feasible archive member of every optimiser, variant and run on that problem is
pooled; its non-dominated set gives the ideal (minimum) and nadir (maximum) of each objective; each
run's feasible archive is normalised to ``(F - ideal) / (nadir - ideal)`` and measured against
the reference point ``(1.1, 1.1, 1.1)``. A run without a feasible member scores 0. A problem on
which no run found anything feasible has no front to compare against and is left out (counted).

Tests (scipy.stats), on the per-problem median over runs (the runs of one problem are not
independent samples of the problem population):

* Friedman's test over the optimisers of one variant (are they all alike?), and their mean ranks;
* Wilcoxon's signed-rank test (two-sided), R2SMMOPSO against each other optimiser, paired by
  problem, with Holm's correction over those comparisons;
* the ablation: each optimiser with against without the structured seeds, Wilcoxon paired by
  problem (Holm over the optimisers).
"""

from __future__ import annotations

import numpy as np

from experiments._stats import holm
from jaxplan import moo

__all__ = ["REF", "normalised_hypervolumes", "chosen_objectives", "paired_test", "compare"]

REF = 1.1  # reference point of the normalised objectives (each)


def _pooled_front(F, ok):
    """Non-dominated rows of ``F[ok]`` (``(n, m)``), by the quadratic test (n is small)."""
    P = F[ok]
    if not len(P):
        return P
    le = np.all(P[:, None, :] <= P[None, :, :], axis=-1)
    lt = np.any(P[:, None, :] < P[None, :, :], axis=-1)
    dominated = np.any(le & lt, axis=0)  # row j is dominated by some row i
    return P[~dominated]


def normalised_hypervolumes(F, V, valid):
    """Hypervolume of every run's feasible archive, normalised per problem.

    Args:
        F: ``(M, N, R, A, 3)`` archive objectives of M methods (optimiser x variant), N problems,
            R runs, archive size A. V: ``(M, N, R, A)`` violations. valid: ``(M, N, R, A)`` mask.

    Returns:
        ``(hv (M, N, R), solvable (N,) bool)``; ``hv`` is NaN on problems that are not solvable
        (no feasible member in any run of any method).
    """
    F, V, valid = np.asarray(F, float), np.asarray(V, float), np.asarray(valid, bool)
    ok = valid & (V <= 0) & np.all(np.isfinite(F), axis=-1)
    M, N, R = ok.shape[:3]
    hv = np.full((M, N, R), np.nan)
    solvable = np.zeros(N, bool)
    ref = np.full(F.shape[-1], REF)
    for n in range(N):
        front = _pooled_front(F[:, n].reshape(-1, F.shape[-1]), ok[:, n].reshape(-1))
        if not len(front):
            continue
        solvable[n] = True
        lo, hi = front.min(axis=0), front.max(axis=0)
        span = np.where(hi > lo, hi - lo, 1.0)
        for m in range(M):
            for r in range(R):
                hv[m, n, r] = moo.hypervolume_host((F[m, n, r] - lo) / span, ref, ok[m, n, r])
    return hv, solvable


def chosen_objectives(F, V, valid):
    """The objectives of the plan each run would execute: the feasible archive member nearest the
    ideal point by the loop's rule (``jaxplan.planner.choose``: objectives normalised over the
    run's feasible members, smallest max), a numpy mirror.

    Args:
        F: ``(..., A, 3)``. V: ``(..., A)``. valid: ``(..., A)``.

    Returns:
        ``(..., 3)``, NaN where a run has no feasible member.
    """
    F, V, valid = np.asarray(F, float), np.asarray(V, float), np.asarray(valid, bool)
    ok = valid & (V <= 0) & np.all(np.isfinite(F), axis=-1)
    lo = np.min(np.where(ok[..., None], F, np.inf), axis=-2, keepdims=True)
    hi = np.max(np.where(ok[..., None], F, -np.inf), axis=-2, keepdims=True)
    lo = np.where(np.isfinite(lo), lo, 0.0)
    span = np.where(hi > lo, hi - lo, 1.0)
    score = np.where(ok, np.max((np.where(ok[..., None], F, lo) - lo) / span, axis=-1), np.inf)
    i = np.argmin(score, axis=-1)
    out = np.take_along_axis(F, i[..., None, None], axis=-2)[..., 0, :]
    return np.where(np.any(ok, axis=-1)[..., None], out, np.nan)


def paired_test(a, b) -> dict:
    """Wilcoxon signed-rank test of paired samples ``a`` vs ``b`` (two-sided).

    Returns ``{"p", "median_diff", "wins", "losses", "ties"}``; ``p`` is 1.0 when every pair
    ties (nothing to test) and NaN with fewer than 2 pairs.
    """
    from scipy.stats import wilcoxon  # noqa: PLC0415

    a, b = np.asarray(a, float), np.asarray(b, float)
    d = a - b
    wins, losses = int(np.sum(d > 0)), int(np.sum(d < 0))
    out = {"median_diff": float(np.median(d)) if d.size else float("nan"), "wins": wins,
           "losses": losses, "ties": int(d.size - wins - losses)}
    if d.size < 2:
        return out | {"p": float("nan")}
    if wins + losses == 0:
        return out | {"p": 1.0}
    return out | {"p": float(wilcoxon(a, b, zero_method="wilcox").pvalue)}


def _ranks(per_problem):
    """Mean rank of each method (1 = largest HV; ties share the mean rank) over problems."""
    from scipy.stats import rankdata  # noqa: PLC0415

    return np.mean([rankdata(-row) for row in per_problem.T], axis=0)


def compare(hv, solvable, optimizers: list[str], variants: list[str], reference: str = "r2smmopso") -> dict:
    """The comparison's numbers.

    Args:
        hv: ``(len(variants) * len(optimizers), N, R)`` from :func:`normalised_hypervolumes`, the
            methods ordered variant-major (``variants[0]`` x every optimiser, then the next).
        solvable: ``(N,)``.
        optimizers, variants: the names (``variants`` e.g. ``["seeded", "unseeded"]``).
        reference: the optimiser the others are tested against.

    Returns:
        ``{"problems", "solvable", "per_method": {variant: {optimizer: {...}}}, "tests": {variant:
        {...}}, "ablation": {optimizer: {...}}}`` (JSON-able).
    """
    from scipy.stats import friedmanchisquare  # noqa: PLC0415

    O = len(optimizers)
    med = np.median(hv[:, solvable], axis=-1)  # (M, n): per-problem medians over runs
    out: dict = {"problems": int(hv.shape[1]), "solvable": int(solvable.sum()), "per_method": {},
                 "tests": {}, "ablation": {}}
    for v, variant in enumerate(variants):
        block = med[v * O:(v + 1) * O]  # (O, n)
        ranks = _ranks(block) if block.shape[1] else np.full(O, np.nan)
        out["per_method"][variant] = {
            name: {"hv_mean": float(np.mean(block[i])) if block.shape[1] else float("nan"),
                   "hv_std": float(np.std(block[i], ddof=1)) if block.shape[1] > 1 else float("nan"),
                   "hv_median": float(np.median(block[i])) if block.shape[1] else float("nan"),
                   "mean_rank": float(ranks[i]),
                   "zero_hv_runs": int(np.sum(hv[v * O + i, solvable] == 0)),
                   "runs": int(hv[v * O + i, solvable].size)}
            for i, name in enumerate(optimizers)}
        tests: dict = {}
        if O >= 3 and block.shape[1] >= 2 and np.ptp(block) > 0:
            tests["friedman_p"] = float(friedmanchisquare(*block).pvalue)
        if reference in optimizers:
            r = optimizers.index(reference)
            others = [i for i in range(O) if i != r]
            pairs = [paired_test(block[r], block[i]) for i in others]
            for i, t, p in zip(others, pairs, holm([t["p"] for t in pairs])):
                tests[f"{reference}_vs_{optimizers[i]}"] = t | {"p_holm": float(p)}
        out["tests"][variant] = tests
    if len(variants) == 2:
        pairs = [paired_test(med[i], med[O + i]) for i in range(O)]
        for name, t, p in zip(optimizers, pairs, holm([t["p"] for t in pairs])):
            out["ablation"][name] = t | {"p_holm": float(p)}
    return out
