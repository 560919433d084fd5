"""The frozen-problem comparison (``jaxplan frozen``): its hypervolume normalisation and tests
against hand-computed values and statsmodels, and the stored problems' round trip."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import _frozen_score as score
from experiments import frozen
from jaxplan import planner, realtime, scenarios
from jaxplan.robot import irb120


@pytest.fixture(scope="module")
def robot():
    return irb120(jnp.float64)


def _arrays(points: dict, M: int, N: int, A: int):
    """(F, V, valid) of shape (M, N, 1, A, 3) from ``{(m, n): [(f, violation), ...]}``."""
    F = np.full((M, N, 1, A, 3), np.nan)
    V = np.ones((M, N, 1, A))
    valid = np.zeros((M, N, 1, A), bool)
    for (m, n), rows in points.items():
        for a, (f, v) in enumerate(rows):
            F[m, n, 0, a], V[m, n, 0, a], valid[m, n, 0, a] = f, v, True
    return F, V, valid


def test_hypervolume_single_point_front_and_infeasible_rows():
    # problem 0: method 0 holds the only front point; method 1 a dominated point and an
    # infeasible one at the ideal (which must neither count nor move the normalisation);
    # problem 1: nothing feasible anywhere
    F, V, valid = _arrays({(0, 0): [((1.0, 1.0, 1.0), 0.0)],
                           (1, 0): [((2.0, 2.0, 2.0), 0.0), ((0.0, 0.0, 0.0), 0.5)],
                           (0, 1): [((1.0, 2.0, 3.0), 1.0)]}, M=2, N=2, A=2)
    hv, solvable = score.normalised_hypervolumes(F, V, valid)
    assert solvable.tolist() == [True, False]
    # one-point front: span 0 -> 1, the front point sits at 0, the dominated one at 1
    np.testing.assert_allclose(hv[0, 0, 0], 1.1 ** 3)
    np.testing.assert_allclose(hv[1, 0, 0], 0.1 ** 3)
    assert np.all(np.isnan(hv[:, 1]))


def test_hypervolume_two_point_front_by_hand():
    # front (0, 10, 5), (10, 0, 5): normalised (0, 1, 0), (1, 0, 0); the union of the two boxes to
    # (1.1, 1.1, 1.1) is 1.1 * (0.1 * 1.1 + 0.1 * 1.1 - 0.1 * 0.1)
    F, V, valid = _arrays({(0, 0): [((0.0, 10.0, 5.0), 0.0), ((10.0, 0.0, 5.0), 0.0)],
                           (1, 0): [((10.0, 0.0, 5.0), 0.0)]}, M=2, N=1, A=2)
    hv, _ = score.normalised_hypervolumes(F, V, valid)
    np.testing.assert_allclose(hv[0, 0, 0], 1.1 * (0.11 + 0.11 - 0.01))
    np.testing.assert_allclose(hv[1, 0, 0], 1.1 * 0.1 * 1.1)


def test_paired_test_counts_and_ties():
    t = score.paired_test([1, 2, 3, 4, 5, 6], [0, 0, 0, 0, 0, 7])
    assert (t["wins"], t["losses"], t["ties"]) == (5, 1, 0) and 0 < t["p"] < 1
    assert score.paired_test([1, 1], [1, 1])["p"] == 1.0
    assert np.isnan(score.paired_test([1], [0])["p"])


def test_compare_ranks_and_ablation():
    rng = np.random.default_rng(0)
    N, R = 12, 3
    base = rng.uniform(0.2, 0.4, (N, R))
    # variant-major: seeded (a, b), unseeded (a, b); a beats b on every problem, seeded beats unseeded
    hv = np.stack([base + 0.5, base + 0.3, base + 0.1, base])
    out = score.compare(hv, np.ones(N, bool), ["r2smmopso", "mopso"], ["seeded", "unseeded"])
    seeded = out["per_method"]["seeded"]
    assert seeded["r2smmopso"]["mean_rank"] == 1.0 and seeded["mopso"]["mean_rank"] == 2.0
    t = out["tests"]["seeded"]["r2smmopso_vs_mopso"]
    assert t["wins"] == N and t["p_holm"] < 0.01
    assert all(a["wins"] == N for a in out["ablation"].values())


def test_stored_problems_round_trip(robot):
    """Two problems (one padded from 1 to 3 obstacles, no static obstacles: an empty leaf) survive
    the JSON list round trip with their shapes, dtypes and values; padding keeps every field."""
    p1 = realtime.template_problem(robot, scenarios.paper_task(seed=0, robot=robot), realtime.Config(num_frames=10))
    padded = frozen._pad_obstacles(p1, 3)
    p3 = dataclasses.replace(padded, q0=padded.q0 + 0.1, forecast=dataclasses.replace(
        padded.forecast, mask=jnp.array([True, False, True]), radius=jnp.array([0.05, 0.0, 0.07]),
        means=padded.forecast.means + jnp.arange(3.0)[:, None, None]))
    assert padded.forecast.num == 3 and not bool(np.any(np.asarray(padded.forecast.mask)[1:]))
    np.testing.assert_array_equal(padded.forecast.means[1:], np.repeat(p1.forecast.means[:1], 2, 0))
    stacked = planner.stack_problems([p3, padded])
    back = frozen.from_leaves(json.loads(json.dumps(frozen.to_leaves(stacked))), p3, 2)
    for a, b in zip(jax.tree_util.tree_leaves(dataclasses.replace(stacked, robot=None)),
                    jax.tree_util.tree_leaves(dataclasses.replace(back, robot=None))):
        assert np.shape(a) == np.shape(b) and np.asarray(a).dtype == np.asarray(b).dtype
        np.testing.assert_array_equal(a, b)
    assert back.robot is p3.robot and back.num_segments == p3.num_segments
    with pytest.raises(ValueError, match="leaves"):
        frozen.from_leaves(frozen.to_leaves(stacked)[:-1], p3, 2)


def test_chosen_objectives_mirror_planner_choose():
    """The numpy mirror picks the member :func:`jaxplan.planner.choose` picks, run by run."""
    rng = np.random.default_rng(5)
    F = rng.uniform(0, 10, (6, 8, 3))
    V = np.where(rng.uniform(size=(6, 8)) < 0.4, 0.3, 0.0)
    valid = rng.uniform(size=(6, 8)) < 0.9
    V[5] = 1.0  # a run with nothing feasible
    got = score.chosen_objectives(F, V, valid)
    for r in range(5):
        i, any_ok = planner.choose(jnp.asarray(F[r]), jnp.asarray(V[r]), jnp.asarray(valid[r]))
        assert bool(any_ok)
        np.testing.assert_array_equal(got[r], F[r, int(i)])
    assert np.all(np.isnan(got[5]))
