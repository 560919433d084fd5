"""CEC 2009 UF1-UF10 in PyTorch: the objective of EvoX's NSGA-II (``experiments/_evox_uf.py``).

The same definitions as ``experiments/_numpy_uf.py`` (Zhang et al., "Multiobjective optimization
test instances for the CEC 2009 special session and competition", CES-487, 2008), written with
torch tensors so that the peer runs on the GPU with no host round trip per generation.
:func:`evaluate` takes ``X (N, n)`` (``n >= 3``, ``n >= 5`` for UF8-UF10) on any device and
returns ``F (N, M)`` in ``X``'s dtype and device, M = 2 for UF1-UF7 and 3 for UF8-UF10. Checked
against stored ``pygmo.cec2009`` values in ``tests/test_torch_uf.py`` (skipped where torch is not
installed; run on the GPU machine by ``experiments/gpu/run.sh evox``).

``J`` sets as in the numpy port: two objectives, ``J1`` / ``J2`` the odd / even 1-based ``j`` in
``2..n``; three, ``J1`` / ``J2`` / ``J3`` the ``j`` in ``3..n`` with ``j - 1`` / ``j - 2`` / ``j``
a multiple of 3. The sets are float masks, so every sum is one masked reduction.
"""

from __future__ import annotations

import math

try:
    import torch
except ImportError:  # the module imports without torch (the test install has none); using it needs torch
    torch = None

__all__ = ["UFS", "bounds", "evaluate", "num_objectives"]

UFS = tuple(range(1, 11))
PI = math.pi


def num_objectives(k: int) -> int:
    """2 for UF1-UF7, 3 for UF8-UF10."""
    return 3 if k >= 8 else 2


def _check(k: int, n: int) -> None:
    if torch is None:
        raise ImportError("experiments._torch_uf needs PyTorch (pip install torch)")
    if k not in UFS:
        raise ValueError(f"UF number must be in 1..10, got {k}")
    need = 5 if k >= 8 else 3
    if n < need:
        raise ValueError(f"UF{k} needs n >= {need} decision variables, got {n}")


def bounds(k: int, n: int = 30, dtype=None, device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """The box of UFk, ``(lower (n,), upper (n,))`` in ``dtype`` (default float32) (see ``_numpy_uf.bounds``)."""
    _check(k, n)
    dtype = dtype or torch.float32
    width = {3: (0.0, 1.0), 4: (-2.0, 2.0)}.get(k, (-2.0, 2.0) if k >= 8 else (-1.0, 1.0))
    lo = torch.full((n,), width[0], dtype=dtype, device=device)
    hi = torch.full((n,), width[1], dtype=dtype, device=device)
    lo[0], hi[0] = 0.0, 1.0
    if k >= 8:
        lo[1], hi[1] = 0.0, 1.0
    return lo, hi


def _j(X: torch.Tensor) -> torch.Tensor:
    """The 1-based variable numbers ``(n,)`` in ``X``'s dtype."""
    return torch.arange(1, X.shape[1] + 1, dtype=X.dtype, device=X.device)


def _sets(X: torch.Tensor, m: int) -> torch.Tensor:
    """``(m, n)`` float masks of ``J1..Jm``."""
    j = torch.arange(1, X.shape[1] + 1, device=X.device)
    if m == 2:
        masks = [(j >= 2) & (j % 2 == 1), (j >= 2) & (j % 2 == 0)]
    else:
        masks = [(j >= 3) & ((j - r) % 3 == 0) for r in (1, 2, 0)]
    return torch.stack(masks).to(X.dtype)


def _mean2(terms: torch.Tensor, m: int) -> torch.Tensor:
    """``(N, m)``: column i is ``2 / |J_i| * sum_{j in J_i} terms[:, j]``."""
    S = _sets(terms, m)
    return 2.0 * (terms @ S.T) / S.sum(dim=1)


def _cos_mean(y: torch.Tensor) -> torch.Tensor:
    """UF3 / UF6: ``2 / |J| (4 sum y_j^2 - 2 prod cos(20 y_j pi / sqrt(j)) + 2)``."""
    S = _sets(y, 2)
    c = torch.cos(20.0 * y * PI / torch.sqrt(_j(y)))
    prod = torch.stack([torch.where(s.bool(), c, torch.ones_like(c)).prod(dim=1) for s in S], dim=1)
    return 2.0 * (4.0 * ((y ** 2) @ S.T) - 2.0 * prod + 2.0) / S.sum(dim=1)


def _shift2(X: torch.Tensor) -> torch.Tensor:
    """UF1, UF4-UF7: ``y_j = x_j - sin(6 pi x1 + j pi / n)``."""
    return X - torch.sin(6.0 * PI * X[:, :1] + _j(X) * PI / X.shape[1])


def _shift3(X: torch.Tensor) -> torch.Tensor:
    """UF8-UF10: ``y_j = x_j - 2 x2 sin(2 pi x1 + j pi / n)``."""
    return X - 2.0 * X[:, 1:2] * torch.sin(2.0 * PI * X[:, :1] + _j(X) * PI / X.shape[1])


def _pair(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.stack([a, b], dim=1)


def _uf1(X, x1):
    return _pair(x1, 1.0 - torch.sqrt(x1)) + _mean2(_shift2(X) ** 2, 2)


def _uf2(X, x1):
    n, j = X.shape[1], _j(X)
    theta = 6.0 * PI * x1[:, None] + j * PI / n
    amp = 0.3 * x1[:, None] ** 2 * torch.cos(24.0 * PI * x1[:, None] + 4.0 * j * PI / n) + 0.6 * x1[:, None]
    odd = (torch.arange(1, n + 1, device=X.device) % 2 == 1)
    y = X - amp * torch.where(odd, torch.cos(theta), torch.sin(theta))  # J1: cos, J2: sin
    return _pair(x1, 1.0 - torch.sqrt(x1)) + _mean2(y ** 2, 2)


def _uf3(X, x1):
    n = X.shape[1]
    power = 0.5 * (1.0 + 3.0 * (_j(X) - 2.0) / (n - 2.0))
    y = X - x1[:, None] ** power
    return _pair(x1, 1.0 - torch.sqrt(x1)) + _cos_mean(y)


def _uf4(X, x1):
    t = torch.abs(_shift2(X))
    return _pair(x1, 1.0 - x1 ** 2) + _mean2(t / (1.0 + torch.exp(2.0 * t)), 2)


def _uf5(X, x1, N=10, eps=0.1):
    y = _shift2(X)
    ripple = (0.5 / N + eps) * torch.abs(torch.sin(2.0 * N * PI * x1))
    return _pair(x1 + ripple, 1.0 - x1 + ripple) + _mean2(2.0 * y ** 2 - torch.cos(4.0 * PI * y) + 1.0, 2)


def _uf6(X, x1, N=2, eps=0.1):
    gap = torch.clamp(2.0 * (0.5 / N + eps) * torch.sin(2.0 * N * PI * x1), min=0.0)
    return _pair(x1 + gap, 1.0 - x1 + gap) + _cos_mean(_shift2(X))


def _uf7(X, x1):
    r = x1 ** 0.2
    return _pair(r, 1.0 - r) + _mean2(_shift2(X) ** 2, 2)


def _sphere(x1, x2):
    a, b = 0.5 * PI * x1, 0.5 * PI * x2
    return torch.stack([torch.cos(a) * torch.cos(b), torch.cos(a) * torch.sin(b), torch.sin(a)], dim=1)


def _uf8(X, x1):
    return _sphere(x1, X[:, 1]) + _mean2(_shift3(X) ** 2, 3)


def _uf9(X, x1, eps=0.1):
    x2 = X[:, 1]
    t = torch.clamp((1.0 + eps) * (1.0 - 4.0 * (2.0 * x1 - 1.0) ** 2), min=0.0)
    base = torch.stack([0.5 * (t + 2.0 * x1) * x2, 0.5 * (t - 2.0 * x1 + 2.0) * x2, 1.0 - x2], dim=1)
    return base + _mean2(_shift3(X) ** 2, 3)


def _uf10(X, x1):
    y = _shift3(X)
    return _sphere(x1, X[:, 1]) + _mean2(4.0 * y ** 2 - torch.cos(8.0 * PI * y) + 1.0, 3)


_FUNCTIONS = {1: _uf1, 2: _uf2, 3: _uf3, 4: _uf4, 5: _uf5, 6: _uf6, 7: _uf7, 8: _uf8, 9: _uf9, 10: _uf10}


def evaluate(k: int, X: torch.Tensor) -> torch.Tensor:
    """UFk at the rows of ``X (N, n)`` -> ``F (N, M)`` in ``X``'s dtype and device.

    Raises:
        ValueError: ``k`` not in 1..10, ``X`` not 2-D, or too few columns (3; 5 for UF8-UF10).
    """
    if X.ndim != 2:
        raise ValueError(f"X must be (N, n), got shape {tuple(X.shape)}")
    _check(k, X.shape[1])
    return _FUNCTIONS[k](X, X[:, 0])
