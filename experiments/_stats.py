"""Significance tests the studies share (scipy.stats): Holm's correction, per-function rank-sum
verdicts, Friedman ranks over functions.

The rule of the UF studies (``jaxplan uf-comparison``, ``jaxplan abc-study``): per function, two
methods are compared by Wilcoxon's rank-sum test (two-sided) on their per-run HVs; the p-values
of one comparison over the functions are Holm-corrected; a difference counts (+ or -) only at
Holm p < :data:`ALPHA`. Functions whose best mean HV is below :data:`LOW_HV` (no method reaches
the front's box: HV differences there are noise) are reported but not counted ("n/c"). The
Friedman test ranks the methods by mean HV on each counted function (1 = best).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ALPHA", "LOW_HV", "holm", "rank_sum_verdicts", "friedman", "best_verdicts"]

ALPHA = 0.05
LOW_HV = 0.01


def holm(pvalues):
    """Holm's step-down adjusted p-values (same order as given; NaN stays NaN)."""
    p = np.asarray(pvalues, float)
    out = np.full_like(p, np.nan)
    idx = [i for i in np.argsort(p) if np.isfinite(p[i])]
    k, running = len(idx), 0.0
    for rank, i in enumerate(idx):
        running = max(running, min(1.0, (k - rank) * p[i]))
        out[i] = running
    return out


def _rank_sum_p(a, b) -> float:
    from scipy.stats import ranksums  # noqa: PLC0415

    a, b = np.asarray(a, float), np.asarray(b, float)
    if np.all(a == a[0]) and np.all(b == a[0]):
        return 1.0  # identical constant samples: nothing to test (scipy would give NaN)
    return float(ranksums(a, b).pvalue)


def rank_sum_verdicts(a: dict, b: dict, counted: dict) -> dict:
    """Method A against method B, function by function.

    Args:
        a, b: ``{function: per-run HVs}`` (the same functions).
        counted: ``{function: bool}``, False for the functions left out (best mean HV < LOW_HV).

    Returns:
        ``{"per_function": {function: {"p", "p_holm", "verdict"}}, "wins", "losses", "ties",
        "not_counted"}``; verdict "+" (A larger, Holm p < ALPHA), "-", "=" or "n/c".
    """
    keys = list(a)
    use = [k for k in keys if counted[k]]
    p = {k: _rank_sum_p(a[k], b[k]) for k in keys}
    adj = dict(zip(use, holm([p[k] for k in use])))
    out: dict = {"per_function": {}, "wins": 0, "losses": 0, "ties": 0, "not_counted": len(keys) - len(use)}
    for k in keys:
        if not counted[k]:
            verdict = "n/c"
        elif adj[k] < ALPHA:
            verdict = "+" if np.mean(a[k]) > np.mean(b[k]) else "-"
        else:
            verdict = "="
        out["wins"] += verdict == "+"
        out["losses"] += verdict == "-"
        out["ties"] += verdict == "="
        out["per_function"][k] = {"p": p[k], "p_holm": adj.get(k, float("nan")), "verdict": verdict}
    return out


def friedman(means, counted) -> dict:
    """Friedman's test of ``means (methods, functions)`` over the counted functions.

    Returns ``{"p", "mean_rank": [per method], "functions": n}`` (rank 1 = largest mean HV; ties
    share the mean rank); ``p`` is NaN with fewer than 3 methods or 2 counted functions.
    """
    from scipy.stats import friedmanchisquare, rankdata  # noqa: PLC0415

    M = np.asarray(means, float)[:, np.asarray(counted, bool)]
    n_methods, n_fun = M.shape
    if n_fun == 0:
        return {"p": float("nan"), "mean_rank": [float("nan")] * n_methods, "functions": 0}
    ranks = np.mean([rankdata(-M[:, j]) for j in range(n_fun)], axis=0)
    p = float("nan")
    if n_methods >= 3 and n_fun >= 2 and np.ptp(M) > 0:
        p = float(friedmanchisquare(*M).pvalue)
    return {"p": p, "mean_rank": ranks.tolist(), "functions": int(n_fun)}


def best_verdicts(samples: dict, functions: list) -> dict:
    """Per function, is the best method (largest mean HV) significantly better than every other?

    Args:
        samples: ``{method: {function: per-run HVs}}``.
        functions: the functions, in order.

    Returns:
        ``{function: {"best", "significant", "p_holm_max", "counted"}}``: ``significant`` when the
        best method beats each other method by the rank-sum test at Holm p < ALPHA (Holm over the
        other methods); ``counted`` False where the best mean HV < LOW_HV.
    """
    out = {}
    names = list(samples)
    for k in functions:
        means = {n: float(np.mean(samples[n][k])) for n in names}
        best = max(means, key=means.get)
        others = [n for n in names if n != best]
        adj = holm([_rank_sum_p(samples[best][k], samples[n][k]) for n in others])
        counted = means[best] >= LOW_HV
        worst_p = float(np.max(adj)) if len(adj) else float("nan")
        out[k] = {"best": best, "significant": bool(counted and len(adj) and worst_p < ALPHA),
                  "p_holm_max": worst_p, "counted": bool(counted)}
    return out
