"""CEC 2009 unconstrained test problems UF1-UF10 (Zhang et al., 2008 technical report CES-487).

Pure JAX objective functions of one decision vector ``x (n,)`` (``n >= 3``; 30 in the protocol,
``n >= 5`` for the 3-objective UF8-UF10), and their true Pareto fronts for IGD/HV.
Checked against ``pygmo.cec2009`` in ``tests/test_moo_toolkit.py`` (and through the numpy port in ``tests/test_numpy_uf.py``). Indices ``j`` below are the
report's 1-based ones; ``J1``/``J2`` are the odd/even ``j`` in ``2..n`` (2 objectives) and
``J1``/``J2``/``J3`` the ``j`` in ``3..n`` with ``j - 1``, ``j - 2``, ``j`` divisible by 3.
"""

from __future__ import annotations

import numpy as np
import jax.numpy as jnp
from jax import lax

from jaxplan.moo.problem import Problem
from jaxplan.moo.weights import das_dennis, num_das_dennis

_PI = np.pi


def _j(x):
    n = x.shape[-1]
    return n, jnp.arange(1, n + 1, dtype=x.dtype)


def _masks2(n):
    j = np.arange(1, n + 1)
    J1 = (j >= 2) & (j % 2 == 1)
    J2 = (j >= 2) & (j % 2 == 0)
    return J1, J2


def _masks3(n):
    j = np.arange(1, n + 1)
    J1 = (j >= 3) & ((j - 1) % 3 == 0)
    J2 = (j >= 3) & ((j - 2) % 3 == 0)
    J3 = (j >= 3) & (j % 3 == 0)
    return J1, J2, J3


def _mean_over(mask, values):
    """``2/|J| sum_{j in J} values_j``."""
    return 2.0 * jnp.sum(jnp.where(mask, values, 0)) / mask.sum()


def _cos_term(mask, y, j):
    """UF3/UF6: ``2/|J| (4 sum y_j^2 - 2 prod cos(20 y_j pi / sqrt(j)) + 2)``."""
    prod = jnp.prod(jnp.where(mask, jnp.cos(20 * y * _PI / jnp.sqrt(j)), 1))
    return 2.0 / mask.sum() * (4 * jnp.sum(jnp.where(mask, y ** 2, 0)) - 2 * prod + 2)


def _uf1(x):
    n, j = _j(x)
    J1, J2 = _masks2(n)
    y = x - jnp.sin(6 * _PI * x[0] + j * _PI / n)
    return jnp.stack([x[0] + _mean_over(J1, y ** 2), 1 - jnp.sqrt(x[0]) + _mean_over(J2, y ** 2)])


def _uf2(x):
    n, j = _j(x)
    J1, J2 = _masks2(n)
    x1 = x[0]
    amp = 0.3 * x1 ** 2 * jnp.cos(24 * _PI * x1 + 4 * j * _PI / n) + 0.6 * x1
    ang = 6 * _PI * x1 + j * _PI / n
    y = jnp.where(J1, x - amp * jnp.cos(ang), x - amp * jnp.sin(ang))
    return jnp.stack([x1 + _mean_over(J1, y ** 2), 1 - jnp.sqrt(x1) + _mean_over(J2, y ** 2)])


def _uf3(x):
    n, j = _j(x)
    J1, J2 = _masks2(n)
    x1 = x[0]
    y = x - x1 ** (0.5 * (1.0 + 3.0 * (j - 2) / (n - 2)))
    return jnp.stack([x1 + _cos_term(J1, y, j), 1 - jnp.sqrt(x1) + _cos_term(J2, y, j)])


def _uf4(x):
    n, j = _j(x)
    J1, J2 = _masks2(n)
    y = x - jnp.sin(6 * _PI * x[0] + j * _PI / n)
    h = jnp.abs(y) / (1 + jnp.exp(2 * jnp.abs(y)))
    return jnp.stack([x[0] + _mean_over(J1, h), 1 - x[0] ** 2 + _mean_over(J2, h)])


def _uf5(x):
    n, j = _j(x)
    J1, J2 = _masks2(n)
    N, eps = 10.0, 0.1
    y = x - jnp.sin(6 * _PI * x[0] + j * _PI / n)
    h = 2 * y ** 2 - jnp.cos(4 * _PI * y) + 1
    g = (1 / (2 * N) + eps) * jnp.abs(jnp.sin(2 * N * _PI * x[0]))
    return jnp.stack([x[0] + g + _mean_over(J1, h), 1 - x[0] + g + _mean_over(J2, h)])


def _uf6(x):
    n, j = _j(x)
    J1, J2 = _masks2(n)
    N, eps = 2.0, 0.1
    y = x - jnp.sin(6 * _PI * x[0] + j * _PI / n)
    g = jnp.maximum(0, 2 * (1 / (2 * N) + eps) * jnp.sin(2 * N * _PI * x[0]))
    return jnp.stack([x[0] + g + _cos_term(J1, y, j), 1 - x[0] + g + _cos_term(J2, y, j)])


def _uf7(x):
    n, j = _j(x)
    J1, J2 = _masks2(n)
    y = x - jnp.sin(6 * _PI * x[0] + j * _PI / n)
    r = x[0] ** 0.2
    return jnp.stack([r + _mean_over(J1, y ** 2), 1 - r + _mean_over(J2, y ** 2)])


def _uf8_10_y(x, j, n):
    return x - 2 * x[1] * jnp.sin(2 * _PI * x[0] + j * _PI / n)


def _uf8(x):
    n, j = _j(x)
    J1, J2, J3 = _masks3(n)
    y2 = _uf8_10_y(x, j, n) ** 2
    a, b = 0.5 * x[0] * _PI, 0.5 * x[1] * _PI
    return jnp.stack([jnp.cos(a) * jnp.cos(b) + _mean_over(J1, y2),
                      jnp.cos(a) * jnp.sin(b) + _mean_over(J2, y2),
                      jnp.sin(a) + _mean_over(J3, y2)])


def _uf9(x):
    n, j = _j(x)
    J1, J2, J3 = _masks3(n)
    eps = 0.1
    y2 = _uf8_10_y(x, j, n) ** 2
    t = jnp.maximum(0, (1 + eps) * (1 - 4 * (2 * x[0] - 1) ** 2))
    return jnp.stack([0.5 * (t + 2 * x[0]) * x[1] + _mean_over(J1, y2),
                      0.5 * (t - 2 * x[0] + 2) * x[1] + _mean_over(J2, y2),
                      1 - x[1] + _mean_over(J3, y2)])


def _uf10(x):
    n, j = _j(x)
    J1, J2, J3 = _masks3(n)
    y = _uf8_10_y(x, j, n)
    h = 4 * y ** 2 - jnp.cos(8 * _PI * y) + 1
    a, b = 0.5 * x[0] * _PI, 0.5 * x[1] * _PI
    return jnp.stack([jnp.cos(a) * jnp.cos(b) + _mean_over(J1, h),
                      jnp.cos(a) * jnp.sin(b) + _mean_over(J2, h),
                      jnp.sin(a) + _mean_over(J3, h)])


_FNS = {1: _uf1, 2: _uf2, 3: _uf3, 4: _uf4, 5: _uf5, 6: _uf6, 7: _uf7, 8: _uf8, 9: _uf9, 10: _uf10}


def uf_bounds(k: int, n_var: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds of UFk as float64 numpy arrays ``(n,)``."""
    _check(k, n_var)
    lo, hi = np.full(n_var, -1.0), np.ones(n_var)
    if k == 3:
        lo[:] = 0.0
    elif k == 4:
        lo[:], hi[:] = -2.0, 2.0
    elif k >= 8:
        lo[:], hi[:] = -2.0, 2.0
        lo[1] = 0.0
        hi[1] = 1.0
    lo[0], hi[0] = 0.0, 1.0
    return lo, hi


def _check(k, n_var):
    if int(k) not in _FNS:
        raise ValueError(f"uf: k must be in 1..10, got {k}")
    need = 5 if k >= 8 else 3
    if int(n_var) < need:
        raise ValueError(f"uf: UF{k} needs n_var >= {need}, got {n_var}")


def uf(k: int, n_var: int = 30, dtype=None) -> Problem:
    """The CEC 2009 problem UFk as a :class:`Problem` (2 objectives for k <= 7, 3 for k >= 8).

    Args:
        k: 1..10.
        n_var: number of decision variables (30 in the CEC 2009 protocol).
        dtype: bounds dtype (default: JAX's default float, float64 under x64).

    Returns:
        Problem with ``fn(x) -> f`` (unconstrained). The same ``fn`` object is returned for every
        call with the same ``k``, so jit caches are shared.
    """
    _check(k, n_var)
    lo, hi = uf_bounds(k, n_var)
    dt = dtype or jnp.result_type(float)
    return Problem(fn=_FNS[int(k)], lower=jnp.asarray(lo, dt), upper=jnp.asarray(hi, dt),
                   num_objectives=3 if k >= 8 else 2)


def uf_front(k: int, n: int = 1000) -> np.ndarray:
    """About ``n`` points of UFk's true Pareto front (float64 ``(R, m)``), as PlatEMO samples them.

    UF1-3: f2 = 1 - sqrt(f1); UF4: f2 = 1 - f1^2; UF5: the 21 points f1 = i/20, f2 = 1 - f1;
    UF6: f2 = 1 - f1 on {0} U [1/4, 1/2] U [3/4, 1]; UF7: f2 = 1 - f1; UF8, UF10: the unit sphere's
    positive octant (Das-Dennis directions, normalised); UF9: the plane f1 + f2 + f3 = 1 without
    (1 - f3)/4 < f1 < 3(1 - f3)/4.
    """
    if int(k) not in _FNS:
        raise ValueError(f"uf_front: k must be in 1..10, got {k}")
    if int(n) < 2:
        raise ValueError(f"uf_front: n must be >= 2, got {n}")
    if k <= 7:
        f1 = np.linspace(0.0, 1.0, n)
        if k in (1, 2, 3):
            return np.stack([f1, 1 - np.sqrt(f1)], 1)
        if k == 4:
            return np.stack([f1, 1 - f1 ** 2], 1)
        if k == 5:
            f1 = np.arange(21) / 20.0
            return np.stack([f1, 1 - f1], 1)
        if k == 6:
            keep = ~(((f1 > 0) & (f1 < 0.25)) | ((f1 > 0.5) & (f1 < 0.75)))
            f1 = f1[keep]
            return np.stack([f1, 1 - f1], 1)
        return np.stack([f1, 1 - f1], 1)
    H = 1
    while num_das_dennis(H + 1, 3) <= n:
        H += 1
    W = das_dennis(H, 3)
    if k == 9:
        keep = ~((W[:, 0] > (1 - W[:, 2]) / 4 + 1e-12) & (W[:, 0] < 3 * (1 - W[:, 2]) / 4 - 1e-12))
        return W[keep]
    return W / np.linalg.norm(W, axis=1, keepdims=True)


def _family_fn(m):
    ks = [k for k in _FNS if (3 if k >= 8 else 2) == m]

    def cast(f):  # every branch in x's dtype (lax.switch needs one output type; with x64 on,
        return lambda x: f(x).astype(x.dtype)  # a float64 constant would promote a float32 branch)

    def fn(x, data):
        return lax.switch(data - ks[0], [cast(_FNS[k]) for k in ks], x)

    return fn


_FAMILY = {2: _family_fn(2), 3: _family_fn(3)}


def uf_family(ks, n_var: int = 30, dtype=None) -> Problem:
    """A batch of UF problems with the same objective count as ONE problem pytree.

    ``fn(x, data)`` dispatches on ``data`` (the UF number) with ``lax.switch`` over every UF of
    the objective count (UF1-UF7 or UF8-UF10, whatever ``ks`` holds), so a whole study compiles
    once; under vmap every branch is evaluated and the right one selected. That is not free: on a
    2-core CPU the paper's a/b/c study batch through the two families ran at 0.6x the speed of
    one call per ``uf(k)`` (``jaxplan bench-uf --dispatch``, results/bench/uf_cpu_family.json
    against uf_cpu.json); for speed, run each ``uf(k)`` on its own.

    Args:
        ks: UF numbers, all in 1..7 or all in 8..10.
        n_var: decision variables.
        dtype: bounds dtype.

    Returns:
        Problem whose leaves have a leading ``(len(ks),)`` axis: vmap a run over it with
        ``in_axes=0`` for the problem.
    """
    ks = [int(k) for k in ks]
    ms = {3 if k >= 8 else 2 for k in ks}
    if not ks or len(ms) != 1:
        raise ValueError(f"uf_family: ks must be non-empty and all 2- or all 3-objective, got {ks}")
    for k in ks:
        _check(k, n_var)
    m = ms.pop()
    lo = np.stack([uf_bounds(k, n_var)[0] for k in ks])
    hi = np.stack([uf_bounds(k, n_var)[1] for k in ks])
    dt = dtype or jnp.result_type(float)
    return Problem(fn=_FAMILY[m], lower=jnp.asarray(lo, dt), upper=jnp.asarray(hi, dt),
                   num_objectives=m, data=jnp.asarray(ks, jnp.int32))
