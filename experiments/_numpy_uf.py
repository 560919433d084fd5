"""CEC 2009 UF1-UF10 (unconstrained) in plain vectorised numpy: the objective of pymoo's NSGA-II
as a user without JAX would write it (``experiments/uf_study.py``, ``pymoo_nsga2_numpy_runs``).

Written from the definitions in Zhang, Zhou, Zhao, Suganthan, Liu and Tiwari, "Multiobjective
optimization test instances for the CEC 2009 special session and competition" (technical report
CES-487, 2008). :func:`evaluate` takes ``X (N, n)`` (``n >= 3``, ``n >= 5`` for UF8-UF10; 30 in
the protocol) and returns ``F (N, M)`` in float64, M = 2 for UF1-UF7 and 3 for UF8-UF10; no loop
over the points. :func:`bounds` gives the box. Checked against ``pygmo.cec2009`` and
``jaxplan.moo.uf`` in ``tests/test_numpy_uf.py``.

Indices ``j`` are the report's 1-based ones. Two objectives: ``J1`` / ``J2`` are the odd / even
``j`` in ``2..n``; three: ``J1`` / ``J2`` / ``J3`` the ``j`` in ``3..n`` with ``j - 1`` / ``j - 2``
/ ``j`` a multiple of 3. Column ``j`` of a per-variable term array belongs to variable ``j``;
columns outside every ``J`` are computed and never summed.
"""

from __future__ import annotations

import numpy as np

__all__ = ["UFS", "bounds", "evaluate", "num_objectives"]

UFS = tuple(range(1, 11))
PI = np.pi


def num_objectives(k: int) -> int:
    """2 for UF1-UF7, 3 for UF8-UF10."""
    return 3 if k >= 8 else 2


def _check(k: int, n: int) -> None:
    if k not in UFS:
        raise ValueError(f"UF number must be in 1..10, got {k}")
    need = 5 if k >= 8 else 3
    if n < need:
        raise ValueError(f"UF{k} needs n >= {need} decision variables, got {n}")


def bounds(k: int, n: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """The box of UFk as float64 ``(lower (n,), upper (n,))``.

    x1 in [0, 1] everywhere; the other variables in [-1, 1], except UF3 ([0, 1]), UF4 ([-2, 2])
    and UF8-UF10 (x2 in [0, 1], x3..xn in [-2, 2]).
    """
    _check(k, n)
    width = {3: (0.0, 1.0), 4: (-2.0, 2.0)}.get(k, (-2.0, 2.0) if k >= 8 else (-1.0, 1.0))
    lo, hi = np.full(n, width[0]), np.full(n, width[1])
    lo[0], hi[0] = 0.0, 1.0
    if k >= 8:
        lo[1], hi[1] = 0.0, 1.0
    return lo, hi


def _sets(n: int, m: int) -> list[np.ndarray]:
    """Boolean masks over the n variables: ``J1, J2`` (m = 2) or ``J1, J2, J3`` (m = 3)."""
    j = np.arange(1, n + 1)
    if m == 2:
        return [(j >= 2) & (j % 2 == 1), (j >= 2) & (j % 2 == 0)]
    return [(j >= 3) & ((j - r) % 3 == 0) for r in (1, 2, 0)]


def _mean2(terms: np.ndarray, m: int) -> np.ndarray:
    """``(N, m)``: column i is ``2 / |J_i| * sum_{j in J_i} terms[:, j]``."""
    return np.stack([2.0 * terms[:, s].sum(axis=1) / s.sum() for s in _sets(terms.shape[1], m)], axis=1)


def _cos_mean(y: np.ndarray) -> np.ndarray:
    """UF3 / UF6, two objectives: ``2 / |J| (4 sum y_j^2 - 2 prod cos(20 y_j pi / sqrt(j)) + 2)``."""
    n = y.shape[1]
    c = np.cos(20.0 * y * PI / np.sqrt(np.arange(1, n + 1)))
    return np.stack([2.0 * (4.0 * (y[:, s] ** 2).sum(axis=1) - 2.0 * c[:, s].prod(axis=1) + 2.0) / s.sum()
                     for s in _sets(n, 2)], axis=1)


def _shift2(X: np.ndarray) -> np.ndarray:
    """UF1, UF4-UF7: ``y_j = x_j - sin(6 pi x1 + j pi / n)``."""
    n = X.shape[1]
    return X - np.sin(6.0 * PI * X[:, :1] + np.arange(1, n + 1) * PI / n)


def _shift3(X: np.ndarray) -> np.ndarray:
    """UF8-UF10: ``y_j = x_j - 2 x2 sin(2 pi x1 + j pi / n)``."""
    n = X.shape[1]
    return X - 2.0 * X[:, 1:2] * np.sin(2.0 * PI * X[:, :1] + np.arange(1, n + 1) * PI / n)


def _pair(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a, b], axis=1)


def _uf1(X, x1):
    return _pair(x1, 1.0 - np.sqrt(x1)) + _mean2(_shift2(X) ** 2, 2)


def _uf2(X, x1):
    n = X.shape[1]
    j = np.arange(1, n + 1)
    theta = 6.0 * PI * x1[:, None] + j * PI / n
    amp = 0.3 * x1[:, None] ** 2 * np.cos(24.0 * PI * x1[:, None] + 4.0 * j * PI / n) + 0.6 * x1[:, None]
    y = X - amp * np.where(j % 2 == 1, np.cos(theta), np.sin(theta))  # J1: cos, J2: sin
    return _pair(x1, 1.0 - np.sqrt(x1)) + _mean2(y ** 2, 2)


def _uf3(X, x1):
    n = X.shape[1]
    power = 0.5 * (1.0 + 3.0 * (np.arange(1, n + 1) - 2.0) / (n - 2.0))
    y = X - x1[:, None] ** power
    return _pair(x1, 1.0 - np.sqrt(x1)) + _cos_mean(y)


def _uf4(X, x1):
    t = np.abs(_shift2(X))
    return _pair(x1, 1.0 - x1 ** 2) + _mean2(t / (1.0 + np.exp(2.0 * t)), 2)


def _uf5(X, x1, N=10, eps=0.1):
    y = _shift2(X)
    ripple = (0.5 / N + eps) * np.abs(np.sin(2.0 * N * PI * x1))
    return _pair(x1 + ripple, 1.0 - x1 + ripple) + _mean2(2.0 * y ** 2 - np.cos(4.0 * PI * y) + 1.0, 2)


def _uf6(X, x1, N=2, eps=0.1):
    gap = np.maximum(0.0, 2.0 * (0.5 / N + eps) * np.sin(2.0 * N * PI * x1))
    return _pair(x1 + gap, 1.0 - x1 + gap) + _cos_mean(_shift2(X))


def _uf7(X, x1):
    r = x1 ** 0.2
    return _pair(r, 1.0 - r) + _mean2(_shift2(X) ** 2, 2)


def _sphere(x1, x2):
    a, b = 0.5 * PI * x1, 0.5 * PI * x2
    return np.stack([np.cos(a) * np.cos(b), np.cos(a) * np.sin(b), np.sin(a)], axis=1)


def _uf8(X, x1):
    return _sphere(x1, X[:, 1]) + _mean2(_shift3(X) ** 2, 3)


def _uf9(X, x1, eps=0.1):
    x2 = X[:, 1]
    t = np.maximum(0.0, (1.0 + eps) * (1.0 - 4.0 * (2.0 * x1 - 1.0) ** 2))
    base = np.stack([0.5 * (t + 2.0 * x1) * x2, 0.5 * (t - 2.0 * x1 + 2.0) * x2, 1.0 - x2], axis=1)
    return base + _mean2(_shift3(X) ** 2, 3)


def _uf10(X, x1):
    y = _shift3(X)
    return _sphere(x1, X[:, 1]) + _mean2(4.0 * y ** 2 - np.cos(8.0 * PI * y) + 1.0, 3)


_FUNCTIONS = {1: _uf1, 2: _uf2, 3: _uf3, 4: _uf4, 5: _uf5, 6: _uf6, 7: _uf7, 8: _uf8, 9: _uf9, 10: _uf10}


def evaluate(k: int, X) -> np.ndarray:
    """UFk at the rows of ``X (N, n)`` -> ``F (N, M)`` float64 (M = :func:`num_objectives`).

    Raises:
        ValueError: ``k`` not in 1..10, ``X`` not 2-D, or too few columns (3; 5 for UF8-UF10).
    """
    X = np.asarray(X, np.float64)
    if X.ndim != 2:
        raise ValueError(f"X must be (N, n), got shape {X.shape}")
    _check(k, X.shape[1])
    return _FUNCTIONS[k](X, X[:, 0])
