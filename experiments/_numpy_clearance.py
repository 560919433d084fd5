"""The clearance part of the numpy + C MuJoCo baseline (:mod:`experiments._numpy_baseline`).

Numpy standard-DH FK, the capsule envelope, the forecast spheres interpolated linearly at each
sample's absolute time (held beyond the grid), radii inflated by ``k_sigma * sigma``;
capsule-sphere and capsule-capsule distances (``jaxplan.geometry``'s branch-free closest points
and degeneracy thresholds); masks. Float64; ``hp`` is the baseline's ``HostProblem``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["capsules_world", "forecast_at", "capsule_sphere", "capsule_capsule", "pair_clearances", "clearances"]

_F = np.float64
_EPS2 = float(np.finfo(_F).eps) ** 2  # geometry's relative degeneracy threshold (float64)
_FLOOR = float(np.finfo(_F).tiny) ** 0.5  # and its absolute one


def capsules_world(hp, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Envelope end points ``a, b (..., C, 3)`` (m, base frame) at ``q (..., 6)``: standard DH FK."""
    R = np.broadcast_to(np.eye(3), q.shape[:-1] + (3, 3))
    p = np.zeros(q.shape[:-1] + (3,))
    Rs, ps = [R], [p]
    ca, sa = np.cos(hp.dh_alpha), np.sin(hp.dh_alpha)
    for i in range(q.shape[-1]):
        th = q[..., i] + hp.theta_offset[i]
        ct, st = np.cos(th), np.sin(th)
        zero = np.zeros_like(ct)
        A = np.stack([np.stack([ct, -st * ca[i], st * sa[i]], -1),
                      np.stack([st, ct * ca[i], -ct * sa[i]], -1),
                      np.stack([zero, zero + sa[i], zero + ca[i]], -1)], -2)
        t = np.stack([hp.dh_a[i] * ct, hp.dh_a[i] * st, zero + hp.dh_d[i]], -1)
        p = np.einsum("...ij,...j->...i", R, t) + p
        R = R @ A
        Rs.append(R)
        ps.append(p)
    Rc = np.stack(Rs, -3)[..., hp.cap_frame, :, :]  # (..., C, 3, 3)
    pc = np.stack(ps, -2)[..., hp.cap_frame, :]  # (..., C, 3)
    a = np.einsum("...cij,cj->...ci", Rc, hp.cap_a) + pc
    b = np.einsum("...cij,cj->...ci", Rc, hp.cap_b) + pc
    return a, b


def forecast_at(hp, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forecast centres ``(..., O, 3)`` and inflated radii ``(..., O)`` at absolute times ``t (...)``.

    Linear interpolation in time (as ``jnp.interp``), held beyond the grid's ends; radius
    ``r + k_sigma * sigma(t)``.
    """
    times = hp.fc_times  # (G >= 2,): host_problem doubles a one-point grid
    i = np.clip(np.searchsorted(times, t, side="right"), 1, times.size - 1)
    w = ((t - times[i - 1]) / (times[i] - times[i - 1]))[..., None]
    w = np.where(t[..., None] < times[0], 0.0, np.where(t[..., None] > times[-1], 1.0, w))
    sigma = hp.fc_sigma[i - 1] + w * (hp.fc_sigma[i] - hp.fc_sigma[i - 1])
    centres = hp.fc_means[i - 1] + w[..., None] * (hp.fc_means[i] - hp.fc_means[i - 1])
    return centres, hp.fc_radius + hp.k_sigma * sigma


def _dot(x, y):
    return np.sum(x * y, axis=-1)


def _safe_div(num, den, ok):
    return np.where(ok, num / np.where(ok, den, 1.0), 0.0)


def capsule_sphere(a, b, r, c, rs) -> np.ndarray:
    """Signed distances (m) of capsules ``a, b (..., 3), r (...)`` to spheres ``c (..., 3), rs (...)``
    (all broadcast): point-segment distance minus both radii (``geometry.capsule_sphere``)."""
    d, w = b - a, c - a
    e = _dot(d, d)
    ok = e > _EPS2 * (e + _dot(w, w)) + _FLOOR
    t = np.clip(_safe_div(_dot(w, d), e, ok), 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * d - c, axis=-1) - r - rs


def capsule_capsule(a1, b1, r1, a2, b2, r2) -> np.ndarray:
    """Signed distances (m) between capsules (all broadcast, points ``(..., 3)``): segment-segment
    distance minus both radii (``geometry.capsule_capsule``, Ericson's clamping, branch-free)."""
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    scale = a + e + _dot(r, r)
    ok1 = a > _EPS2 * scale + _FLOOR
    ok2 = e > _EPS2 * scale + _FLOOR
    n = np.cross(d1, d2)
    den = _dot(n, n)
    skew = ok1 & ok2 & (den > _EPS2 * a * e + _FLOOR)
    s0 = np.clip(_safe_div(_dot(np.cross(-r, d2), n), den, skew), 0.0, 1.0)
    t = np.clip(_safe_div(b * s0 + f, e, ok2), 0.0, 1.0)
    s = np.clip(_safe_div(b * t - c, a, ok1), 0.0, 1.0)
    gap = a1 + s[..., None] * d1 - a2 - t[..., None] * d2
    return np.linalg.norm(gap, axis=-1) - r1 - r2


def pair_clearances(hp, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(N, M, C, O + S)`` (m): every capsule at samples ``q (N, M, 6), t (N, M)`` against the
    forecast spheres at the sample's time, then the static capsules; +inf where masked."""
    a, b = capsules_world(hp, q)  # (N, M, C, 3)
    A, B, R = a[..., :, None, :], b[..., :, None, :], hp.cap_r[:, None]
    centres, radii = forecast_at(hp, t)  # (N, M, O, 3), (N, M, O)
    d_mov = capsule_sphere(A, B, R, centres[..., None, :, :], radii[..., None, :])  # (N, M, C, O)
    d_st = capsule_capsule(A, B, R, hp.st_a, hp.st_b, hp.st_r)  # (N, M, C, S)
    return np.concatenate([np.where(hp.fc_mask, d_mov, np.inf), np.where(hp.st_mask, d_st, np.inf)], axis=-1)


def clearances(hp, q: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(min_obs (N,), min_self (N,))`` (m) over samples ``q (N, M, 6), t (N, M)``: the forecast
    spheres at each sample's time and the static capsules, masked; +inf where none (no self pair)."""
    N = q.shape[0]
    min_obs = np.min(pair_clearances(hp, q, t).reshape(N, -1), axis=-1, initial=np.inf)
    a, b = capsules_world(hp, q)
    i, j = hp.self_i, hp.self_j
    d_self = capsule_capsule(a[..., i, :], b[..., i, :], hp.cap_r[i], a[..., j, :], b[..., j, :], hp.cap_r[j])
    return min_obs, np.min(d_self.reshape(N, -1), axis=-1, initial=np.inf)
