"""The studies' significance rules (``experiments/_stats.py``): Holm against statsmodels,
rank-sum verdicts and Friedman ranks on samples whose answer is known."""

from __future__ import annotations

import numpy as np

from experiments import _stats


def test_holm_matches_statsmodels():
    from statsmodels.stats.multitest import multipletests

    for seed in range(3):
        p = np.random.default_rng(seed).uniform(0, 0.2, 7)
        np.testing.assert_allclose(_stats.holm(p), multipletests(p, method="holm")[1])


def test_rank_sum_verdicts_signs_ties_and_not_counted():
    rng = np.random.default_rng(0)
    a = {1: rng.normal(0.6, 0.01, 20), 2: rng.normal(0.5, 0.01, 20), 3: rng.normal(0.3, 0.05, 20), 4: np.zeros(20)}
    b = {1: rng.normal(0.4, 0.01, 20), 2: rng.normal(0.7, 0.01, 20), 3: rng.normal(0.3, 0.05, 20), 4: np.zeros(20)}
    v = _stats.rank_sum_verdicts(a, b, {1: True, 2: True, 3: True, 4: False})
    assert [v["per_function"][k]["verdict"] for k in (1, 2, 3, 4)] == ["+", "-", "=", "n/c"]
    assert (v["wins"], v["losses"], v["ties"], v["not_counted"]) == (1, 1, 1, 1)
    # Holm over the three counted functions: never below the raw p-value
    assert all(v["per_function"][k]["p_holm"] >= v["per_function"][k]["p"] for k in (1, 2, 3))
    # identical constant samples: p = 1, a tie
    same = _stats.rank_sum_verdicts({1: np.ones(5)}, {1: np.ones(5)}, {1: True})
    assert same["per_function"][1]["verdict"] == "=" and same["per_function"][1]["p"] == 1.0


def test_friedman_mean_ranks_by_hand():
    means = np.array([[0.9, 0.8, 0.7, 0.0], [0.5, 0.9, 0.6, 0.0], [0.1, 0.2, 0.3, 0.0]])
    fr = _stats.friedman(means, [True, True, True, False])
    # ranks per counted function: (1, 2, 3), (2, 1, 3), (1, 2, 3)
    np.testing.assert_allclose(fr["mean_rank"], [4 / 3, 5 / 3, 3.0])
    assert fr["functions"] == 3 and 0 < fr["p"] < 1


def test_best_verdicts():
    rng = np.random.default_rng(1)
    samples = {"a": {1: rng.normal(0.9, 0.01, 20), 2: rng.normal(0.5, 0.05, 20), 3: np.full(20, 0.001)},
               "b": {1: rng.normal(0.5, 0.01, 20), 2: rng.normal(0.5, 0.05, 20), 3: np.zeros(20)},
               "c": {1: rng.normal(0.4, 0.01, 20), 2: rng.normal(0.5, 0.05, 20), 3: np.zeros(20)}}
    v = _stats.best_verdicts(samples, [1, 2, 3])
    assert v[1]["best"] == "a" and v[1]["significant"] and v[1]["counted"]
    assert not v[2]["significant"]
    assert not v[3]["counted"] and not v[3]["significant"]
