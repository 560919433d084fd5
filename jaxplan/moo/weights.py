"""Das-Dennis uniform weight vectors on the unit simplex (host-side numpy).

Das and Dennis (1998): all vectors ``k / H`` with non-negative integer ``k`` summing to ``H``; there
are ``C(H + m - 1, m - 1)`` of them. They are the weight vectors of the R2 indicator (eq. 16) and
of MMOPSO's decomposition-based pbest.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def das_dennis(n_partitions: int, n_obj: int) -> np.ndarray:
    """Das-Dennis weights.

    Args:
        n_partitions: ``H >= 1`` divisions of each axis (``H = 0`` gives the single centre point
            for ``m = 1`` only).
        n_obj: ``m >= 1`` objectives.

    Returns:
        ``(C(H+m-1, m-1), m)`` float64 array, rows summing to 1, lexicographic order.
    """
    if int(n_obj) < 1:
        raise ValueError(f"das_dennis: n_obj must be >= 1, got {n_obj}")
    if int(n_partitions) < 1:
        raise ValueError(f"das_dennis: n_partitions must be >= 1, got {n_partitions}")
    H, m = int(n_partitions), int(n_obj)
    if m == 1:
        return np.ones((1, 1))
    rows = []
    # stars and bars: choose m-1 bar positions among H+m-1 slots
    for bars in itertools.combinations(range(H + m - 1), m - 1):
        prev, k = -1, []
        for b in bars:
            k.append(b - prev - 1)
            prev = b
        k.append(H + m - 1 - prev - 1)
        rows.append(k)
    return np.asarray(rows[::-1], dtype=np.float64) / H


def num_das_dennis(n_partitions: int, n_obj: int) -> int:
    """``C(H + m - 1, m - 1)``, the number of Das-Dennis vectors."""
    return math.comb(int(n_partitions) + int(n_obj) - 1, int(n_obj) - 1)


def uniform_weights(n: int, n_obj: int) -> np.ndarray:
    """The Das-Dennis set with the largest ``H`` giving at most ``n`` vectors (PlatEMO's UniformPoint
    for the simplex lattice), at least ``H = 1``."""
    if int(n) < 1:
        raise ValueError(f"uniform_weights: n must be >= 1, got {n}")
    if int(n_obj) == 1:
        return np.ones((1, 1))
    H = 1
    while num_das_dennis(H + 1, n_obj) <= n:
        H += 1
    return das_dennis(H, n_obj)
