"""Tests of jaxplan.geometry against MuJoCo's C collision code, brute force and properties.

References: ``mujoco.mj_geomDistance`` (the C library's capsule/sphere distances, signed) on
> 10,000 pairs; dense numpy sampling of the segment parameters; constructions whose distance is
known by geometry (touching capsules along a common perpendicular); hypothesis properties.
"""

import jaxplan  # noqa: F401  (sets the XLA flag before jax starts)

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxplan import geometry as g

TOL = 1e-7  # m, float64 agreement with MuJoCo (the bar)

# One-pair functions jitted once and batched with vmap, as the envelope uses them.
cc_batch = jax.jit(jax.vmap(g.capsule_capsule))
cs_batch = jax.jit(jax.vmap(g.capsule_sphere))
ss_batch = jax.jit(jax.vmap(g.sphere_sphere))
seg_batch = jax.jit(jax.vmap(g.segment_segment))
pt_batch = jax.jit(jax.vmap(g.closest_point_segment))
cc_one = jax.jit(g.capsule_capsule)
cs_one = jax.jit(g.capsule_sphere)
ss_one = jax.jit(g.sphere_sphere)


# --------------------------------------------------------------------------------------------
# Pair generators (numpy, float64)
# --------------------------------------------------------------------------------------------


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _perp_unit(rng, nrm):
    """Random unit vectors orthogonal to the unit rows of nrm."""
    v = rng.normal(size=nrm.shape)
    v -= np.sum(v * nrm, axis=1, keepdims=True) * nrm
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _radii(rng, n, hi=0.3):
    return rng.uniform(0.0, hi, n), rng.uniform(0.0, hi, n)


def pairs_generic(rng, n):
    a1 = rng.normal(size=(n, 3)) * 0.5
    a2 = rng.normal(size=(n, 3)) * 0.5
    b1 = a1 + rng.normal(size=(n, 3)) * 0.4
    b2 = a2 + rng.normal(size=(n, 3)) * 0.4
    r1, r2 = _radii(rng, n)
    return a1, b1, r1, a2, b2, r2


def pairs_parallel(rng, n):
    """Parallel and anti-parallel; a third collinear (overlapping or disjoint); a third exact."""
    a1 = rng.normal(size=(n, 3)) * 0.5
    d1 = rng.normal(size=(n, 3)) * 0.4
    lam = rng.uniform(-2.0, 2.0, (n, 1))
    off = rng.normal(size=(n, 3)) * 0.3
    k = n // 3
    off[:k] = d1[:k] * rng.uniform(-2.5, 1.5, (k, 1))  # collinear
    # Exactly representable: dyadic coordinates, lambda a power of two.
    e = slice(n - k, n)
    a1[e] = np.round(a1[e] * 8) / 8
    d1[e] = np.round(d1[e] * 8) / 8 + 0.125
    off[e] = np.round(off[e] * 8) / 8
    lam[e] = rng.choice([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0], (k, 1))
    a2 = a1 + off
    r1, r2 = _radii(rng, n)
    return a1, a1 + d1, r1, a2, a2 + lam * d1, r2


def pairs_near_parallel(rng, n):
    a1, b1, r1, a2, _, r2 = pairs_parallel(rng, n)
    d1 = b1 - a1
    ang = 10.0 ** rng.uniform(-9, -3, (n, 1))
    d2 = d1 * rng.uniform(0.3, 1.5, (n, 1)) + ang * np.linalg.norm(d1, axis=1, keepdims=True) * _unit(rng, n)
    return a1, b1, r1, a2, a2 + d2, r2


def pairs_crossing(rng, n):
    """Segments through a common point (distance 0); a fifth share an end point instead."""
    x = rng.normal(size=(n, 3)) * 0.5
    u1, u2 = _unit(rng, n), _unit(rng, n)
    l1, l2 = rng.uniform(0.05, 0.8, (n, 1)), rng.uniform(0.05, 0.8, (n, 1))
    s, t = rng.uniform(0.0, 1.0, (n, 1)), rng.uniform(0.0, 1.0, (n, 1))
    k = n // 5
    s[:k] = 1.0
    t[:k] = 0.0
    a1 = x - s * l1 * u1
    a2 = x - t * l2 * u2
    r1, r2 = _radii(rng, n)
    return a1, a1 + l1 * u1, r1, a2, a2 + l2 * u2, r2


def pairs_touching(rng, n, scale=1.0):
    """Skew segments whose closest points are interior, at a known distance h along the common
    perpendicular; radii summing to scale * h (scale 1: touching, > 1: overlapping).

    Returns the pair and the exact signed distance (1 - scale) * h.
    """
    p = rng.normal(size=(n, 3)) * 0.5
    nrm = _unit(rng, n)
    u1, u2 = _perp_unit(rng, nrm), _perp_unit(rng, nrm)
    h = rng.uniform(0.01, 0.5, (n, 1))
    l1, l2 = rng.uniform(0.1, 0.8, (n, 1)), rng.uniform(0.1, 0.8, (n, 1))
    s, t = rng.uniform(0.1, 0.9, (n, 1)), rng.uniform(0.1, 0.9, (n, 1))
    a1 = p - s * l1 * u1
    q = p + h * nrm
    a2 = q - t * l2 * u2
    w = rng.uniform(0.0, 1.0, n)
    r1 = scale * h[:, 0] * w
    r2 = scale * h[:, 0] * (1.0 - w)
    return (a1, a1 + l1 * u1, r1, a2, a2 + l2 * u2, r2), (1.0 - scale) * h[:, 0]


def pairs_deep(rng, n):
    """Heavy overlap: large radii, close segments."""
    a1, b1, _, a2, b2, _ = pairs_generic(rng, n)
    a2 = a1 + (a2 - a1) * 0.2
    b2 = a2 + (b2 - a2)
    r1, r2 = _radii(rng, n, hi=0.8)
    return a1, b1, r1, a2, b2, r2


def pairs_zero_length(rng, n):
    """A third: segment 1 a point; a third: segment 2 a point; a third: both points."""
    a1, b1, r1, a2, b2, r2 = pairs_generic(rng, n)
    k = n // 3
    b1[:k] = a1[:k]
    b2[k : 2 * k] = a2[k : 2 * k]
    b1[2 * k :] = a1[2 * k :]
    b2[2 * k :] = a2[2 * k :]
    return a1, b1, r1, a2, b2, r2


# --------------------------------------------------------------------------------------------
# MuJoCo reference
# --------------------------------------------------------------------------------------------

_MJCF = """
<mujoco>
  <worldbody>
    <body mocap="true"><geom type="capsule" size="0.1 0.2"/></body>
    <body mocap="true"><geom type="capsule" size="0.1 0.2"/></body>
    <body mocap="true"><geom type="sphere" size="0.1"/></body>
    <body mocap="true"><geom type="sphere" size="0.1"/></body>
  </worldbody>
</mujoco>
"""
CAP1, CAP2, SPH1, SPH2 = 0, 1, 2, 3
DISTMAX = 100.0


def _capsule_frames(a, b):
    """MuJoCo capsule placement for segments a-b: centre, row-major xmat (z = axis), half-length."""
    centre = 0.5 * (a + b)
    axis = b - a
    length = np.linalg.norm(axis, axis=1)
    z = np.where(length[:, None] > 0, axis / np.where(length > 0, length, 1.0)[:, None], [0, 0, 1.0])
    ref = np.where(np.abs(z[:, :1]) < 0.9, [1.0, 0, 0], [0, 1.0, 0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    xmat = np.stack([x, y, z], axis=2).reshape(-1, 9)  # columns = geom axes in world
    return centre, xmat, 0.5 * length


def mj_distance(kind, a1, b1, r1, a2, b2, r2):
    """Signed distance and fromto segment from mujoco.mj_geomDistance, pair by pair.

    kind: "cc" (capsule geom, capsule geom), "cs" (capsule geom, sphere geom at a2),
    "ss" (two sphere geoms at a1, a2).
    """
    m = mujoco.MjModel.from_xml_string(_MJCF)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    n = len(r1)
    g1 = SPH1 if kind == "ss" else CAP1
    g2 = CAP2 if kind == "cc" else SPH2
    c1, x1, h1 = _capsule_frames(a1, b1)
    c2, x2, h2 = _capsule_frames(a2, b2)
    if kind == "ss":
        c1, h1 = a1, np.zeros(n)
    if kind != "cc":
        c2, h2 = a2, np.zeros(n)
    eye = np.eye(3).ravel()
    dist = np.empty(n)
    fromto = np.empty((n, 6))
    ft = np.zeros(6)
    for i in range(n):
        m.geom_size[g1, :2] = r1[i], h1[i]
        m.geom_size[g2, :2] = r2[i], h2[i]
        m.geom_rbound[g1] = r1[i] + h1[i]
        m.geom_rbound[g2] = r2[i] + h2[i]
        d.geom_xpos[g1] = c1[i]
        d.geom_xpos[g2] = c2[i]
        d.geom_xmat[g1] = eye if kind == "ss" else x1[i]
        d.geom_xmat[g2] = x2[i] if kind == "cc" else eye
        dist[i] = mujoco.mj_geomDistance(m, d, g1, g2, DISTMAX, ft)
        fromto[i] = ft
    return dist, fromto


def _ours(kind, a1, b1, r1, a2, b2, r2):
    if kind == "cc":
        return np.asarray(cc_batch(a1, b1, r1, a2, b2, r2))
    if kind == "cs":
        return np.asarray(cs_batch(a1, b1, r1, a2, r2))
    return np.asarray(ss_batch(a1, r1, a2, r2))


def _reference_sets():
    rng = np.random.default_rng(20240502)
    touch, touch_d = pairs_touching(rng, 1000, 1.0)
    over, over_d = pairs_touching(rng, 500, 1.5)
    return {
        "generic": ("cc", pairs_generic(rng, 3000)),
        "parallel": ("cc", pairs_parallel(rng, 1500)),
        "near_parallel": ("cc", pairs_near_parallel(rng, 500)),
        "crossing": ("cc", pairs_crossing(rng, 1000)),
        "touching": ("cc", touch),
        "overlapping": ("cc", over),
        "deep": ("cc", pairs_deep(rng, 1000)),
        "zero_length": ("cc", pairs_zero_length(rng, 1000)),
        "capsule_sphere": ("cs", pairs_generic(rng, 1000)),
        "capsule_sphere_deep": ("cs", pairs_deep(rng, 500)),
        "sphere_sphere": ("ss", pairs_deep(rng, 500)),
    }, {"touching": (touch, touch_d), "overlapping": (over, over_d)}


@pytest.fixture(scope="module")
def reference():
    sets, exact = _reference_sets()
    out = {}
    for name, (kind, pair) in sets.items():
        dist, fromto = mj_distance(kind, *pair)
        out[name] = (kind, pair, dist, fromto)
    return out, exact


def test_matches_mujoco_geom_distance(reference):
    out, _ = reference
    total = 0
    for name, (kind, pair, ref, _) in out.items():
        ours = _ours(kind, *pair)
        err = np.abs(ours - ref)
        assert err.max() < TOL, (name, err.max(), int(np.argmax(err)))
        total += len(ref)
    assert total >= 10_000
    # The sets really contain the cases they are named after.
    _, cross, cross_ref, _ = out["crossing"]
    np.testing.assert_allclose(cross_ref, -(cross[2] + cross[5]), atol=1e-12)  # segments meet
    assert np.sum(out["deep"][2] < 0) > 500
    assert np.abs(out["touching"][2]).max() < 1e-12


def test_zero_length_capsule_is_mujoco_sphere(reference):
    """A zero-length capsule against a capsule equals MuJoCo's sphere-capsule distance."""
    out, _ = reference
    _, (a1, b1, r1, a2, _, r2), ref, _ = out["capsule_sphere"]
    ours = np.asarray(cc_batch(a1, b1, r1, a2, a2, r2))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)
    _, (a1, _, r1, a2, _, r2), ref, _ = out["sphere_sphere"]
    ours = np.asarray(cc_batch(a1, a1, r1, a2, a2, r2))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)


def test_exact_constructions(reference):
    """Touching / overlapping capsules built along a common perpendicular (known distance)."""
    _, exact = reference
    for pair, want in exact.values():
        np.testing.assert_allclose(_ours("cc", *pair), want, rtol=0, atol=1e-12)


def test_witness_points_match_mujoco_fromto(reference):
    """Closest points (on the surfaces) agree with MuJoCo's fromto where the minimiser is unique."""
    out, _ = reference
    checked = 0
    for name in ("generic", "zero_length", "touching", "overlapping", "capsule_sphere"):
        kind, (a1, b1, r1, a2, b2, r2), _, fromto = out[name]
        if kind == "cs":
            b2 = a2
        _, _, c1, c2 = (np.asarray(x) for x in seg_batch(a1, b1, a2, b2))
        gap = np.linalg.norm(c2 - c1, axis=1)
        d1, d2 = b1 - a1, b2 - a2
        sin = np.linalg.norm(np.cross(d1, d2), axis=1) / np.maximum(
            np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1), 1e-300
        )
        point = (np.linalg.norm(d1, axis=1) == 0) | (np.linalg.norm(d2, axis=1) == 0)
        use = (gap > 1e-3) & ((sin > 1e-3) | point)
        u = (c2 - c1)[use] / gap[use, None]
        p1 = c1[use] + r1[use, None] * u
        p2 = c2[use] - r2[use, None] * u
        np.testing.assert_allclose(p1, fromto[use, :3], rtol=0, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(p2, fromto[use, 3:], rtol=0, atol=1e-6, err_msg=name)
        checked += int(use.sum())
    assert checked > 3000


# --------------------------------------------------------------------------------------------
# Brute force
# --------------------------------------------------------------------------------------------


def _brute_segment_segment(a1, b1, a2, b2, n=201):
    """Dense grid over (s, t), then a second dense grid around the best cell."""
    lo_s, hi_s, lo_t, hi_t = 0.0, 1.0, 0.0, 1.0
    for _ in range(3):
        s = np.linspace(lo_s, hi_s, n)
        t = np.linspace(lo_t, hi_t, n)
        p = a1 + s[:, None] * (b1 - a1)
        q = a2 + t[:, None] * (b2 - a2)
        dist = np.linalg.norm(p[:, None, :] - q[None, :, :], axis=2)
        i, j = np.unravel_index(np.argmin(dist), dist.shape)
        hs, ht = 2 * (hi_s - lo_s) / (n - 1), 2 * (hi_t - lo_t) / (n - 1)
        lo_s, hi_s = max(0.0, s[i] - hs), min(1.0, s[i] + hs)
        lo_t, hi_t = max(0.0, t[j] - ht), min(1.0, t[j] + ht)
    return dist[i, j], p[i], q[j]


def test_segment_segment_vs_brute_force():
    rng = np.random.default_rng(7)
    sets = [pairs_generic(rng, 30), pairs_parallel(rng, 9), pairs_zero_length(rng, 6),
            pairs_crossing(rng, 5)]
    for k, (a1, b1, _, a2, b2, _) in enumerate(sets):
        s, t, c1, c2 = (np.asarray(x) for x in seg_batch(a1, b1, a2, b2))
        assert np.all((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1))
        np.testing.assert_allclose(c1, a1 + s[:, None] * (b1 - a1), atol=1e-15)
        np.testing.assert_allclose(c2, a2 + t[:, None] * (b2 - a2), atol=1e-15)
        ours = np.linalg.norm(c1 - c2, axis=1)
        for i in range(len(s)):
            dist, p, q = _brute_segment_segment(a1[i], b1[i], a2[i], b2[i])
            assert ours[i] <= dist + 1e-12  # never worse than any sample
            # Smooth minimum (distance > 0): grid error is second order; at 0 (crossing) first.
            assert dist - ours[i] < (1e-9 if ours[i] > 1e-3 else 1e-5)
            if k == 0:  # generic: unique minimiser, points agree too
                np.testing.assert_allclose(c1[i], p, atol=1e-5)
                np.testing.assert_allclose(c2[i], q, atol=1e-5)


def test_closest_point_segment_vs_brute_force():
    rng = np.random.default_rng(8)
    p = rng.normal(size=(40, 3))
    a = rng.normal(size=(40, 3))
    b = a + rng.normal(size=(40, 3))
    b[:5] = a[:5]  # zero-length
    t, q = (np.asarray(x) for x in pt_batch(p, a, b))
    ts = np.linspace(0.0, 1.0, 200_001)
    for i in range(40):
        cand = a[i] + ts[:, None] * (b[i] - a[i])
        dist = np.linalg.norm(cand - p[i], axis=1)
        j = np.argmin(dist)
        assert np.linalg.norm(q[i] - p[i]) <= dist[j] + 1e-15
        np.testing.assert_allclose(q[i], cand[j], atol=1e-5)
        np.testing.assert_allclose(q[i], a[i] + t[i] * (b[i] - a[i]), atol=1e-15)
    assert np.all(t[:5] == 0)


# --------------------------------------------------------------------------------------------
# Properties (hypothesis)
# --------------------------------------------------------------------------------------------

coord = st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False)
vec = st.tuples(coord, coord, coord).map(np.array)
radius = st.floats(0.0, 0.5, allow_nan=False, allow_subnormal=False)


@st.composite
def capsule_pairs(draw):
    """Two segments, often degenerate: zero-length, parallel, collinear, crossing, shared ends."""
    a1, b1, a2, b2 = draw(vec), draw(vec), draw(vec), draw(vec)
    kind = draw(st.sampled_from(["generic", "zero1", "zero2", "zero12", "parallel", "collinear",
                                 "crossing", "shared_end"]))
    if kind in ("zero1", "zero12"):
        b1 = a1.copy()
    if kind in ("zero2", "zero12"):
        b2 = a2.copy()
    if kind == "parallel":
        b2 = a2 + draw(st.sampled_from([-2.0, -1.0, 0.5, 1.0])) * (b1 - a1)
    if kind == "collinear":
        a2 = a1 + draw(st.sampled_from([-1.0, -0.5, 0.25, 0.5, 1.5])) * (b1 - a1)
        b2 = a2 + draw(st.sampled_from([-1.0, 0.5, 1.0])) * (b1 - a1)
    if kind == "crossing":
        mid = 0.5 * (a1 + b1)
        a2, b2 = mid + (mid - b2), b2
    if kind == "shared_end":
        a2 = b1.copy()
    return a1, b1, draw(radius), a2, b2, draw(radius)


def _rotation(q):
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


quaternion = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)
PROPS = settings(max_examples=150, deadline=None)


@PROPS
@given(capsule_pairs())
def test_symmetry(pair):
    a1, b1, r1, a2, b2, r2 = pair
    d = float(cc_one(a1, b1, r1, a2, b2, r2))
    assert abs(float(cc_one(a2, b2, r2, a1, b1, r1)) - d) < 1e-12  # swap capsules
    assert abs(float(cc_one(b1, a1, r1, b2, a2, r2)) - d) < 1e-12  # reverse both segments
    assert abs(float(cc_one(b1, a1, r1, a2, b2, r2)) - d) < 1e-12  # reverse one
    assert d >= -r1 - r2 - 1e-15
    assert abs(float(cs_one(a1, b1, r1, a2, r2)) - float(cs_one(b1, a1, r1, a2, r2))) < 1e-12


@PROPS
@given(capsule_pairs(), quaternion, vec)
def test_rigid_motion_invariance(pair, q, shift):
    a1, b1, r1, a2, b2, r2 = pair
    rot = _rotation(q)
    moved = [rot @ x + 3.0 * shift for x in (a1, b1, a2, b2)]
    d = float(cc_one(a1, b1, r1, a2, b2, r2))
    dm = float(cc_one(moved[0], moved[1], r1, moved[2], moved[3], r2))
    assert abs(d - dm) < 1e-9
    ds = float(cs_one(a1, b1, r1, a2, r2))
    dsm = float(cs_one(moved[0], moved[1], r1, moved[2], r2))
    assert abs(ds - dsm) < 1e-9


@PROPS
@given(capsule_pairs(), st.floats(0.0, 0.5, allow_nan=False))
def test_monotone_in_radius(pair, delta):
    a1, b1, r1, a2, b2, r2 = pair
    d = float(cc_one(a1, b1, r1, a2, b2, r2))
    d1 = float(cc_one(a1, b1, r1 + delta, a2, b2, r2))
    d2 = float(cc_one(a1, b1, r1, a2, b2, r2 + delta))
    assert d1 <= d and d2 <= d
    assert abs(d - delta - d1) < 1e-12 and abs(d - delta - d2) < 1e-12


@PROPS
@given(vec, vec, radius, vec, radius)
def test_reductions_agree(a, b, r, c, rs):
    """capsule_sphere == capsule_capsule with a zero-length second capsule; sphere_sphere ==
    both zero-length == capsule_sphere with a zero-length capsule; and the closed forms."""
    d_cs = float(cs_one(a, b, r, c, rs))
    assert abs(float(cc_one(a, b, r, c, c, rs)) - d_cs) < 1e-12
    assert abs(float(cc_one(c, c, rs, a, b, r)) - d_cs) < 1e-12
    d_ss = float(ss_one(a, r, c, rs))
    assert abs(d_ss - (np.linalg.norm(a - c) - r - rs)) < 1e-12
    assert abs(float(cc_one(a, a, r, c, c, rs)) - d_ss) < 1e-12
    assert abs(float(cs_one(a, a, r, c, rs)) - d_ss) < 1e-12


# --------------------------------------------------------------------------------------------
# Gradients
# --------------------------------------------------------------------------------------------

_e = np.eye(3)
_z = np.zeros(3)
DEGENERATE = {
    "both_points_coincident": (_z, _z, 0.1, _z, _z, 0.1),
    "both_points": (_z, _z, 0.1, _e[0], _e[0], 0.1),
    "first_point_on_second": (0.5 * _e[0], 0.5 * _e[0], 0.1, _z, _e[0], 0.1),
    "second_point": (_z, _e[0], 0.1, _e[1], _e[1], 0.1),
    "second_point_at_end": (_z, _e[0], 0.1, _e[0], _e[0], 0.1),
    "parallel": (_z, _e[0], 0.1, _e[1], _e[1] + _e[0], 0.1),
    "antiparallel": (_z, _e[0], 0.1, _e[1] + _e[0], _e[1], 0.1),
    "collinear_overlap": (_z, _e[0], 0.1, 0.5 * _e[0], 1.5 * _e[0], 0.1),
    "collinear_disjoint": (_z, _e[0], 0.1, 2 * _e[0], 3 * _e[0], 0.1),
    "identical": (_z, _e[0], 0.1, _z, _e[0], 0.1),
    "crossing": (-_e[0], _e[0], 0.1, -_e[1], _e[1], 0.1),
    "shared_end": (_z, _e[0], 0.1, _e[0], _e[0] + _e[1], 0.1),
    "t_junction": (-_e[0], _e[0], 0.1, _z, _e[1], 0.1),
    "zero_radii_touching": (-_e[0], _e[0], 0.0, -_e[1], _e[1], 0.0),
    # Below the thresholds: a 1e-17 rad angle, a 1e-15 m segment (overflow traps in float32).
    "parallel_to_rounding": (_z, _e[0], 0.1, [0.5, 1.0, 0.0], [1.5, 1.0, 1e-17], 0.1),
    "tiny_segment": (_z, 1e-15 * _e[0], 0.1, [0.5, 1.0, 0.0], [1.5, 1.0, 0.3], 0.1),
    "tiny_segment_on_other": (_z, 1e-15 * _e[1], 0.1, -_e[0], _e[0], 0.1),
}


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_gradients_finite_at_degenerate_cases(dtype):
    grad_cc = jax.jit(jax.grad(g.capsule_capsule, argnums=(0, 1, 2, 3, 4, 5)))
    grad_cs = jax.jit(jax.grad(g.capsule_sphere, argnums=(0, 1, 2, 3, 4)))
    grad_ss = jax.jit(jax.grad(g.sphere_sphere, argnums=(0, 1, 2, 3)))

    def seg_total(a1, b1, a2, b2):
        s, t, c1, c2 = g.segment_segment(a1, b1, a2, b2)
        return s + t + jnp.sum(c1) + jnp.sum(c2)

    grad_seg = jax.jit(jax.grad(seg_total, argnums=(0, 1, 2, 3)))
    grad_pt = jax.jit(jax.grad(lambda p, a, b: jnp.sum(g.closest_point_segment(p, a, b)[1]) +
                               g.closest_point_segment(p, a, b)[0], argnums=(0, 1, 2)))
    grad_norm = jax.jit(jax.grad(g.safe_norm))
    for name, pair in DEGENERATE.items():
        a1, b1, r1, a2, b2, r2 = (jnp.asarray(x, dtype) for x in pair)
        grads = [grad_cc(a1, b1, r1, a2, b2, r2), grad_cs(a1, b1, r1, a2, r2),
                 grad_cs(a2, b2, r2, a1, r1), grad_ss(a1, r1, a2, r2),
                 grad_seg(a1, b1, a2, b2), grad_pt(a2, a1, b1), grad_norm(a1 - a2)]
        for leaf in jax.tree_util.tree_leaves(grads):
            assert leaf.dtype == dtype, name
            assert np.all(np.isfinite(np.asarray(leaf))), name
        # The radius enters with slope -1 wherever it is.
        assert float(grads[0][2]) == -1.0 and float(grads[0][5]) == -1.0


def test_gradients_match_finite_differences():
    rng = np.random.default_rng(11)
    a1, b1, r1, a2, b2, r2 = pairs_generic(rng, 12)
    a1_, b1_, _, a2_, _, _ = pairs_zero_length(rng, 6)  # sphere vs capsule, generic positions
    grad_cc = jax.jit(jax.grad(g.capsule_capsule, argnums=(0, 1, 3, 4)))
    grad_cs = jax.jit(jax.grad(g.capsule_sphere, argnums=(0, 1, 3)))
    h = 1e-6

    def fd(f, args, argnums):
        out = []
        for k in argnums:
            col = np.zeros(3)
            for j in range(3):
                plus = list(args)
                minus = list(args)
                plus[k] = args[k] + h * _e[j]
                minus[k] = args[k] - h * _e[j]
                col[j] = (float(f(*plus)) - float(f(*minus))) / (2 * h)
            out.append(col)
        return out

    for i in range(12):
        args = (a1[i], b1[i], r1[i], a2[i], b2[i], r2[i])
        got = grad_cc(*args)
        want = fd(cc_one, args, (0, 1, 3, 4))
        for x, y in zip(got, want):
            np.testing.assert_allclose(np.asarray(x), y, atol=1e-6)
        assert any(np.abs(np.asarray(x)).max() > 1e-3 for x in got)
        args = (a2[i], b2[i], r2[i], a1[i], r1[i])
        got = grad_cs(*args)
        want = fd(cs_one, args, (0, 1, 3))
        for x, y in zip(got, want):
            np.testing.assert_allclose(np.asarray(x), y, atol=1e-6)


# --------------------------------------------------------------------------------------------
# JAX transformations, dtypes, shapes
# --------------------------------------------------------------------------------------------


def _mixed_pairs(n=24):
    rng = np.random.default_rng(3)
    parts = [pairs_generic(rng, n // 4), pairs_parallel(rng, n // 4),
             pairs_zero_length(rng, n // 4), pairs_crossing(rng, n // 4)]
    return tuple(np.concatenate(x) for x in zip(*parts))


def test_eager_equals_jit_and_vmap_equals_loop():
    a1, b1, r1, a2, b2, r2 = _mixed_pairs()
    batched = np.asarray(cc_batch(a1, b1, r1, a2, b2, r2))
    seg = [np.asarray(x) for x in seg_batch(a1, b1, a2, b2)]
    for i in range(len(r1)):
        args = (a1[i], b1[i], r1[i], a2[i], b2[i], r2[i])
        eager = float(g.capsule_capsule(*args))
        assert abs(float(cc_one(*args)) - eager) < 1e-14
        assert abs(batched[i] - eager) < 1e-14
        s, t, c1, c2 = g.segment_segment(a1[i], b1[i], a2[i], b2[i])
        np.testing.assert_allclose([float(s), float(t)], [seg[0][i], seg[1][i]], atol=1e-12)
        np.testing.assert_allclose(np.asarray(c1), seg[2][i], atol=1e-14)
        np.testing.assert_allclose(np.asarray(c2), seg[3][i], atol=1e-14)
    cs = np.asarray(cs_batch(a1, b1, r1, a2, r2))
    ss = np.asarray(ss_batch(a1, r1, a2, r2))
    for i in range(len(r1)):
        assert abs(cs[i] - float(g.capsule_sphere(a1[i], b1[i], r1[i], a2[i], r2[i]))) < 1e-14
        assert abs(ss[i] - float(g.sphere_sphere(a1[i], r1[i], a2[i], r2[i]))) < 1e-14


def test_nested_vmap_capsules_times_obstacles():
    """The envelope's pattern: C capsules x O obstacles by two vmaps."""
    a1, b1, r1, a2, b2, r2 = _mixed_pairs(8)
    f = jax.jit(jax.vmap(jax.vmap(g.capsule_capsule, in_axes=(None, None, None, 0, 0, 0)),
                         in_axes=(0, 0, 0, None, None, None)))
    got = np.asarray(f(a1, b1, r1, a2, b2, r2))
    assert got.shape == (8, 8)
    for i in range(8):
        for j in range(8):
            assert abs(got[i, j] - float(cc_one(a1[i], b1[i], r1[i], a2[j], b2[j], r2[j]))) < 1e-14


def test_float32_keeps_dtype():
    rng = np.random.default_rng(5)
    sets = [pairs_generic(rng, 200), pairs_parallel(rng, 200), pairs_near_parallel(rng, 200),
            pairs_crossing(rng, 200), pairs_zero_length(rng, 200)]
    for pair in sets:
        a1, b1, r1, a2, b2, r2 = pair
        want = np.asarray(cc_batch(*pair))
        got = cc_batch(*(x.astype(np.float32) for x in pair))
        assert got.dtype == jnp.float32
        np.testing.assert_allclose(np.asarray(got), want, rtol=0, atol=2e-6)
        f32 = [x.astype(np.float32) for x in pair]
        got = cs_batch(f32[0], f32[1], f32[2], f32[3], f32[5])
        assert got.dtype == jnp.float32
        np.testing.assert_allclose(np.asarray(got), cs_batch(a1, b1, r1, a2, r2), atol=2e-6)
        got = ss_batch(f32[0], f32[2], f32[3], f32[5])
        assert got.dtype == jnp.float32
        s, t, c1, c2 = seg_batch(*(f32[k] for k in (0, 1, 3, 4)))
        assert {x.dtype for x in (s, t, c1, c2)} == {jnp.dtype(jnp.float32)}
        assert g.safe_norm(f32[0][0]).dtype == jnp.float32
    # Python-float radii stay weak: float32 points give float32 distances.
    z = jnp.zeros(3, jnp.float32)
    assert g.capsule_capsule(z, z, 0.1, z, z, 0.2).dtype == jnp.float32


def test_no_recompile_on_second_call():
    traces = []

    def counted(*args):
        traces.append(1)
        return g.capsule_capsule(*args)

    f = jax.jit(jax.vmap(counted))
    a1, b1, r1, a2, b2, r2 = _mixed_pairs()
    f(a1, b1, r1, a2, b2, r2).block_until_ready()
    f(a2, b2, r2, a1, b1, r1).block_until_ready()
    assert len(traces) == 1 and f._cache_size() == 1


def test_bad_shapes_raise_value_error():
    z = jnp.zeros(3)
    with pytest.raises(ValueError, match=r"a1 must have shape \(3,\)"):
        g.capsule_capsule(jnp.zeros((5, 3)), z, 0.1, z, z, 0.1)
    with pytest.raises(ValueError, match=r"r2 must have shape \(\)"):
        g.capsule_capsule(z, z, 0.1, z, z, jnp.zeros(2))
    with pytest.raises(ValueError, match=r"c must have shape \(3,\)"):
        g.capsule_sphere(z, z, 0.1, jnp.zeros(2), 0.1)
    with pytest.raises(ValueError, match=r"c1 must have shape \(3,\)"):
        g.sphere_sphere(jnp.zeros(4), 0.1, z, 0.1)


def test_nan_in_gives_nan_out():
    z = jnp.zeros(3)
    nan = jnp.full(3, jnp.nan)
    assert np.isnan(float(cc_one(nan, z, 0.1, z, jnp.ones(3), 0.1)))
    assert np.isnan(float(cs_one(z, jnp.ones(3), 0.1, nan, 0.1)))
    assert np.isnan(float(ss_one(z, jnp.nan, z, 0.1)))
