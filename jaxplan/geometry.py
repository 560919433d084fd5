"""Signed distances between spheres and capsules, and robust segment closest points.

Layer 2 (docs/design.md, "Layers"): imports nothing from jaxplan. The paper's section 2.2
("segment sphere envelope"): the paper reduces collision checks to sphere-sphere (2.2.1), cylinder-cylinder
(2.2.2) and sphere-cylinder (2.2.3) relations and prints no formula for them (only Figs. 1-3). We
read its "cylinder" as a capsule -- the set of points within radius r of a segment, the "segment"
of Fig. 3(b) -- because that is what a segment-plus-radius test measures, and it makes every
distance exact: the signed distance of two capsules is the distance between their segments minus
both radii, negative when they overlap (then its magnitude is the penetration depth along the
segments' closest-point direction, as ``mujoco.mj_geomDistance`` reports it). A sphere is a
zero-length capsule.

Every function here is written for ONE pair: points are ``(3,)`` arrays in metres, radii are
scalars in metres, and results are scalars. Batch with ``jax.vmap`` outside, e.g.
``jax.vmap(capsule_capsule, in_axes=(0, 0, 0, None, None, None))`` for many capsules against one.
Inputs with other shapes raise ``ValueError`` while tracing (shapes are static, so this costs
nothing at run time); values are never checked (NaN in gives NaN out).

Numerics, for use inside optimisers under ``jit``/``vmap`` on CPU and GPU:
    * branch-free: every case is computed and selected with ``jnp.where``; no ``lax.cond``, no
      solves, only scalar arithmetic on the three coordinates;
    * divisions are guarded with a double ``where`` (the divisor is replaced by 1 where it is
      degenerate, and the result is then discarded), so no NaN appears in values or gradients,
      at zero-length segments, parallel segments, or coincident points;
    * the line-line step uses ``|d1 x d2|^2`` as its denominator rather than ``|d1|^2 |d2|^2 -
      (d1.d2)^2`` (which cancels catastrophically for near-parallel segments), so the distance
      error stays at rounding level for every angle;
    * the distance functions treat the closest-point parameters as constants for
      differentiation (``lax.stop_gradient``). By Danskin's theorem the gradient of a minimum
      over (s, t) equals the gradient at the minimiser with (s, t) held fixed, so this is the
      exact gradient wherever the distance is differentiable (and a valid one-sided choice
      where it is not: parallel segments, distance 0), and the backward pass never goes
      through the divisions;
    * the dtype of the inputs is kept (float32 in -> float32 out); tolerances come from
      ``jnp.finfo`` of that dtype.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

Array = jax.Array

__all__ = [
    "safe_norm",
    "closest_point_segment",
    "segment_segment",
    "sphere_sphere",
    "capsule_sphere",
    "capsule_capsule",
]


# --------------------------------------------------------------------------------------------
# Small helpers (scalar arithmetic on the three components; fuses well under vmap)
# --------------------------------------------------------------------------------------------


def _check(name: str, x, shape: tuple[int, ...]) -> None:
    if jnp.shape(x) != shape:
        raise ValueError(
            f"jaxplan.geometry: {name} must have shape {shape} (one pair; batch with jax.vmap), "
            f"got shape {jnp.shape(x)}"
        )


def _xyz(x: Array) -> list[Array]:
    """The three components of ``x (..., 3)`` (``lax.index_in_dim``: the same slices as ``x[k]``,
    much cheaper to trace under several vmaps)."""
    return [lax.index_in_dim(x, k, axis=-1, keepdims=False) for k in range(3)]


def _dot(x: Array, y: Array) -> Array:
    (x0, x1, x2), (y0, y1, y2) = _xyz(x), _xyz(y)
    return x0 * y0 + x1 * y1 + x2 * y2


def _cross(x: Array, y: Array) -> Array:
    (x0, x1, x2), (y0, y1, y2) = _xyz(x), _xyz(y)
    return jnp.stack([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0])


def _tols(x: Array) -> tuple[float, float]:
    """(eps^2, floor) of x's floating dtype: relative and absolute degeneracy thresholds.

    ``floor = sqrt(tiny)`` keeps every guarded divisor large enough that its reciprocal and the
    derivative of the reciprocal stay finite.
    """
    info = jnp.finfo(x.dtype)
    return float(info.eps) ** 2, float(info.tiny) ** 0.5


def _safe_div(num: Array, den: Array, ok: Array) -> Array:
    """num / den where ok, else 0; the double where keeps NaN out of the gradient."""
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def _as_float(*xs):
    """Promote the arguments to one common floating dtype (float32 stays float32)."""
    dtype = jnp.result_type(*xs, float)
    return tuple(jnp.asarray(x, dtype) for x in xs)


def safe_norm(x: Array, axis: int = -1) -> Array:
    """Euclidean norm with a finite gradient at the zero vector.

    Args:
        x: ``(..., n)`` array (any unit).
        axis: axis reduced.

    Returns:
        ``(...)`` the norm; its gradient is ``x / |x|`` for ``x != 0`` and 0 at ``x = 0``
        (a subgradient), never NaN. Double ``where``: the square root only ever sees a
        positive argument. NaN in gives NaN out.
    """
    n = x.shape[axis]
    if 0 < n <= 4:  # a few components: a plain sum (elementwise, fuses; a reduction would not)
        parts = [lax.index_in_dim(x, k, axis=axis, keepdims=False) for k in range(n)]
        sq = parts[0] * parts[0]
        for p in parts[1:]:
            sq = sq + p * p
    else:
        sq = jnp.sum(x * x, axis=axis)
    ok = sq != 0  # NaN passes through as NaN
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


# --------------------------------------------------------------------------------------------
# Closest points
# --------------------------------------------------------------------------------------------


def closest_point_segment(p: Array, a: Array, b: Array) -> tuple[Array, Array]:
    """Closest point to ``p`` on the segment ``a``-``b`` (one point, one segment).

    Args:
        p: ``(3,)`` query point (m).
        a, b: ``(3,)`` segment end points (m); ``a == b`` (a point) is allowed.

    Returns:
        ``(t, point)``: ``t`` scalar in [0, 1] and ``point = a + t (b - a)``, ``(3,)`` (m).
        A zero-length segment (``|b - a|^2 <= eps^2 (|b - a|^2 + |p - a|^2)``) gives ``t = 0``.
        Gradients are finite everywhere. Batch with ``jax.vmap``.
    """
    _check("p", p, (3,))
    _check("a", a, (3,))
    _check("b", b, (3,))
    p, a, b = _as_float(p, a, b)
    eps2, floor = _tols(p)
    d = b - a
    w = p - a
    e = _dot(d, d)
    ok = e > eps2 * (e + _dot(w, w)) + floor
    t = jnp.clip(_safe_div(_dot(w, d), e, ok), 0.0, 1.0)
    return t, a + t * d


def segment_segment(
    a1: Array, b1: Array, a2: Array, b2: Array
) -> tuple[Array, Array, Array, Array]:
    """Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9).

    Minimises ``|a1 + s (b1 - a1) - a2 - t (b2 - a2)|`` over ``s, t`` in [0, 1]. Branch-free
    version of Ericson's clamping scheme: the line-line solution ``s0`` (0 for parallel or
    zero-length segments), then ``t = clamp(t*(s0))`` and ``s = clamp(s*(t))``, where ``t*`` and
    ``s*`` are the unconstrained optimal parameters of one segment given a point of the other.
    This is exact for crossing, skew, parallel, collinear-overlapping, and zero-length
    segments; for parallel segments (many minimisers) it returns one minimising pair.

    Thresholds, relative to the dtype's ``eps`` and translation invariant: segment i is a point
    when ``|d_i|^2 <= eps^2 (|d1|^2 + |d2|^2 + |a1 - a2|^2)``; the pair is parallel when
    ``|d1 x d2|^2 <= eps^2 |d1|^2 |d2|^2``.

    Args:
        a1, b1: ``(3,)`` end points of segment 1 (m).
        a2, b2: ``(3,)`` end points of segment 2 (m).

    Returns:
        ``(s, t, c1, c2)``: scalars in [0, 1] and the closest points ``c1 = a1 + s (b1 - a1)``,
        ``c2 = a2 + t (b2 - a2)``, ``(3,)`` (m). Gradients of all four are finite everywhere
        (they can be large for nearly parallel segments, where the minimiser moves fast).
        Batch with ``jax.vmap``.
    """
    for name, x in (("a1", a1), ("b1", b1), ("a2", a2), ("b2", b2)):
        _check(name, x, (3,))
    a1, b1, a2, b2 = _as_float(a1, b1, a2, b2)
    eps2, floor = _tols(a1)
    d1 = b1 - a1
    d2 = b2 - a2
    r = a1 - a2
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    b = _dot(d1, d2)
    c = _dot(d1, r)
    f = _dot(d2, r)
    scale = a + e + _dot(r, r)
    ok1 = a > eps2 * scale + floor  # segment 1 has length
    ok2 = e > eps2 * scale + floor  # segment 2 has length
    # Line-line step. n = d1 x d2; s0 = ((a2 - a1) x d2) . n / |n|^2 (same as (b f - c e) /
    # (a e - b^2) in exact arithmetic, but without the cancellation of a e - b^2).
    n = _cross(d1, d2)
    den = _dot(n, n)
    skew = ok1 & ok2 & (den > eps2 * a * e + floor)
    s0 = jnp.clip(_safe_div(_dot(_cross(-r, d2), n), den, skew), 0.0, 1.0)
    # Best t for the point s0 of segment 1, then the best s for that t.
    t = jnp.clip(_safe_div(b * s0 + f, e, ok2), 0.0, 1.0)
    s = jnp.clip(_safe_div(b * t - c, a, ok1), 0.0, 1.0)
    return s, t, a1 + s * d1, a2 + t * d2


# --------------------------------------------------------------------------------------------
# Signed distances (public contract: names and argument order are fixed)
# --------------------------------------------------------------------------------------------


def sphere_sphere(c1: Array, r1: Array, c2: Array, r2: Array) -> Array:
    """Signed distance between two spheres (paper 2.2.1, Fig. 1).

    Args:
        c1, c2: ``(3,)`` centres (m).
        r1, r2: scalar radii (m), >= 0.

    Returns:
        Scalar ``|c1 - c2| - r1 - r2`` (m); negative = penetration depth. One pair: batch with
        ``jax.vmap``. Gradient finite at coincident centres (0 for the centres there).
    """
    _check("c1", c1, (3,))
    _check("c2", c2, (3,))
    _check("r1", r1, ())
    _check("r2", r2, ())
    c1, r1, c2, r2 = _as_float(c1, r1, c2, r2)
    return safe_norm(c1 - c2) - r1 - r2


def capsule_sphere(a: Array, b: Array, r: Array, c: Array, rs: Array) -> Array:
    """Signed distance between a capsule and a sphere (paper 2.2.3, Fig. 3(b)).

    Args:
        a, b: ``(3,)`` end points of the capsule's segment (m); ``a == b`` is a sphere.
        r: scalar capsule radius (m), >= 0.
        c: ``(3,)`` sphere centre (m).
        rs: scalar sphere radius (m), >= 0.

    Returns:
        Scalar signed distance (m): distance from ``c`` to the segment minus ``r + rs``;
        negative = penetration depth. One pair: batch with ``jax.vmap``. Gradients finite
        everywhere (see the module docstring for how they are taken).
    """
    for name, x in (("a", a), ("b", b), ("c", c)):
        _check(name, x, (3,))
    _check("r", r, ())
    _check("rs", rs, ())
    a, b, r, c, rs = _as_float(a, b, r, c, rs)
    t, _ = closest_point_segment(c, a, b)
    t = lax.stop_gradient(t)  # Danskin: exact gradient of the minimum
    return safe_norm(a + t * (b - a) - c) - r - rs


def capsule_capsule(
    a1: Array, b1: Array, r1: Array, a2: Array, b2: Array, r2: Array
) -> Array:
    """Signed distance between two capsules (paper 2.2.2, Fig. 2, with capsules for cylinders).

    Args:
        a1, b1: ``(3,)`` end points of capsule 1's segment (m); equal end points = a sphere.
        r1: scalar radius of capsule 1 (m), >= 0.
        a2, b2: ``(3,)`` end points of capsule 2's segment (m).
        r2: scalar radius of capsule 2 (m), >= 0.

    Returns:
        Scalar signed distance (m): segment-segment distance minus ``r1 + r2``; negative =
        penetration depth. One pair: batch with ``jax.vmap``. Gradients finite everywhere,
        including zero-length, parallel, collinear and intersecting segments.
    """
    _check("r1", r1, ())
    _check("r2", r2, ())
    a1, b1, r1, a2, b2, r2 = _as_float(a1, b1, r1, a2, b2, r2)
    s, t, _, _ = segment_segment(a1, b1, a2, b2)
    s = lax.stop_gradient(s)  # Danskin: exact gradient of the minimum
    t = lax.stop_gradient(t)
    return safe_norm(a1 + s * (b1 - a1) - a2 - t * (b2 - a2)) - r1 - r2
