"""The segment-sphere collision envelope of the robot, and its clearance to obstacles (paper 2.2).

Layer 2 (docs/design.md, "Layers"; builds on ``kinematics`` and ``geometry``).

The paper envelopes links by cylinders and joints/tool/obstacles by spheres. A cylinder with
hemispherical caps around a segment is a *capsule* (segment + radius); a sphere is a zero-length
capsule. The robot's envelope is a list of capsules, each rigid on one FK frame
(``robot.capsule_frame``); obstacles are spheres or capsules in padded arrays with a mask, so the
number of obstacles can vary per scenario while shapes stay static. Distances are exact signed
distances (negative = penetration depth) from :mod:`jaxplan.geometry`.

Batching: :func:`clearance` and friends accept ``q (..., 6)`` and flatten/vmap over the leading
axes internally; the obstacles are one set (``O`` entries). For obstacles that move with time,
vmap over (q, obstacles) pairs: ``jax.vmap(clearance, in_axes=(None, 0, 0))``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import geometry
from jaxplan._checks import as_float, check_last
from jaxplan.kinematics import frame_points
from jaxplan.robot import NUM_JOINTS, Robot

Array = jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Obstacles:
    """A padded set of ``O`` obstacles: capsules from ``a`` to ``b`` with ``radius`` (spheres: a == b).

    Attributes:
        a: ``(O, 3)`` first end point (m, base frame).
        b: ``(O, 3)`` second end point (m).
        radius: ``(O,)`` m.
        mask: ``(O,)`` bool, False for padding entries (ignored by every distance).
    """

    a: Array
    b: Array
    radius: Array
    mask: Array

    @property
    def num(self) -> int:
        return self.radius.shape[-1]

    @staticmethod
    def capsules(a, b, radii, mask=None) -> "Obstacles":
        """Capsule obstacles from end points ``a, b (O, 3)`` and ``radii (O,)``."""
        a = jnp.asarray(a)
        b = jnp.asarray(b)
        if not jnp.issubdtype(a.dtype, jnp.floating):
            a = a.astype(jnp.result_type(float))
        b = b.astype(a.dtype)
        if a.ndim != 2 or a.shape[-1] != 3 or b.shape != a.shape:
            raise ValueError(
                f"obstacle end points must both have shape (O, 3), got {tuple(a.shape)} and {tuple(b.shape)}"
            )
        num = a.shape[0]
        radii = jnp.broadcast_to(jnp.asarray(radii, a.dtype), (num,)) if np.ndim(radii) == 0 else jnp.asarray(radii, a.dtype)
        if radii.shape != (num,):
            raise ValueError(f"obstacle radii must have shape ({num},), got {tuple(radii.shape)}")
        if not isinstance(radii, jax.core.Tracer) and bool(jnp.any(radii < 0)):
            raise ValueError("obstacle radii must be >= 0")
        if mask is None:
            mask = jnp.ones((num,), bool)
        mask = jnp.asarray(mask, bool)
        if mask.shape != (num,):
            raise ValueError(f"obstacle mask must have shape ({num},), got {tuple(mask.shape)}")
        return Obstacles(a=a, b=b, radius=radii, mask=mask)

    @staticmethod
    def spheres(centers, radii, mask=None) -> "Obstacles":
        """Spherical obstacles (zero-length capsules) at ``centers (O, 3)`` with ``radii (O,)``."""
        centers = jnp.asarray(centers)
        return Obstacles.capsules(centers, centers, radii, mask)

    @staticmethod
    def none(dtype=None) -> "Obstacles":
        """An empty set (O = 0): clearance is +inf."""
        dtype = jnp.result_type(float) if dtype is None else dtype
        z = jnp.zeros((0, 3), dtype)
        return Obstacles(a=z, b=z, radius=jnp.zeros((0,), dtype), mask=jnp.zeros((0,), bool))


def capsules_world(robot: Robot, q) -> tuple[Array, Array, Array]:
    """The robot's envelope in the base frame.

    Args:
        robot: the robot model.
        q: ``(..., 6)`` rad.

    Returns:
        a, b: ``(..., C, 3)`` capsule end points (m); radius: ``(C,)`` m.
    """
    frames = tuple(robot.capsule_frame)
    ends = frame_points(robot, q, frames + frames, jnp.concatenate([robot.capsule_a, robot.capsule_b]))
    a, b = ends[..., :len(frames), :], ends[..., len(frames):, :]
    return a, b, robot.capsule_radius


def _pairwise(a1, b1, r1, a2, b2, r2) -> Array:
    """Signed distances between capsule sets ``(C, 3)`` and ``(O, 3)`` -> ``(C, O)``."""
    inner = jax.vmap(geometry.capsule_capsule, in_axes=(None, None, None, 0, 0, 0))
    return jax.vmap(inner, in_axes=(0, 0, 0, None, None, None))(a1, b1, r1, a2, b2, r2)


def _flat(robot: Robot, q) -> tuple[Array, tuple[int, ...]]:
    q = as_float(q, robot)
    check_last(q, (NUM_JOINTS,), "q")
    q = q.astype(jnp.result_type(q.dtype, robot.dtype))
    return q.reshape((-1, NUM_JOINTS)), q.shape[:-1]


def obstacle_fill(obstacles: Obstacles) -> Array:
    """The distance every robot capsule gets to each obstacle whose numbers are not ordinary.

    The rules for non-finite obstacle data (traced: values are never rejected, they decide):

    * masked (padding): ``+inf``, whatever its numbers (NaN included) -- the only obstacles
      ignored;
    * unknown: an unmasked obstacle with a NaN in ``a``, ``b`` or ``radius``, or a non-finite
      radius, or a capsule with an infinite end point whose two ends differ (an unbounded
      capsule): ``-inf`` (unknown = in contact, unsafe);
    * infinitely far: an unmasked sphere (``a == b``) at an infinite position (no NaN) with a
      finite radius: ``+inf``, so the minimum is that of the other obstacles;
    * ordinary (finite ends and radius): NaN here, meaning "computed" (:func:`distances`).

    Args:
        obstacles: ``O`` obstacles (fields ``(O, 3)``, ``(O,)``).

    Returns:
        ``(O,)``: ``+inf``, ``-inf``, or NaN where the distance is computed.
    """
    a, b, r = obstacles.a, obstacles.b, obstacles.radius
    nan_any = jnp.any(jnp.isnan(a) | jnp.isnan(b), axis=-1) | jnp.isnan(r)
    inf_any = jnp.any(jnp.isinf(a) | jnp.isinf(b), axis=-1)
    sphere = jnp.all(a == b, axis=-1)
    unknown = nan_any | ~jnp.isfinite(r) | (inf_any & ~sphere)
    far = inf_any & ~unknown
    fill = jnp.where(unknown, -jnp.inf, jnp.where(far, jnp.inf, jnp.nan))
    return jnp.where(obstacles.mask, fill, jnp.inf).astype(jnp.result_type(r, float))


def distances(robot: Robot, q, obstacles: Obstacles) -> Array:
    """Signed distance of every robot capsule to every obstacle.

    Non-finite obstacle data follow :func:`obstacle_fill`: masked entries give +inf; an unmasked
    obstacle with a NaN (end point or radius) or a non-finite radius gives -inf (unknown = in
    contact); a sphere at an infinite position (no NaN, finite radius) gives +inf (infinitely
    far). The gradient with respect to ``q`` stays finite: such obstacles never enter the
    arithmetic (double ``where``).

    Args:
        robot: the robot model.
        q: ``(..., 6)`` rad.
        obstacles: ``O`` obstacles.

    Returns:
        ``(..., C, O)`` m, negative where a capsule penetrates an obstacle.
    """
    if not isinstance(obstacles, Obstacles):
        raise ValueError(f"obstacles must be a jaxplan.envelope.Obstacles, got {type(obstacles).__name__}")
    qf, batch = _flat(robot, q)
    dtype = qf.dtype
    oa, ob, orad = (x.astype(dtype) for x in (obstacles.a, obstacles.b, obstacles.radius))
    fill = obstacle_fill(Obstacles(a=oa, b=ob, radius=orad, mask=obstacles.mask))
    use = jnp.isnan(fill)  # the obstacles whose distance is computed
    # double where: the others are replaced by a harmless sphere, so no NaN/inf enters the
    # arithmetic (values or gradients)
    oa, ob = (jnp.where(use[:, None], x, 0.0) for x in (oa, ob))
    orad = jnp.where(use, orad, 0.0)

    def one(qi):
        a, b, r = capsules_world(robot, qi)
        d = _pairwise(a, b, r.astype(dtype), oa, ob, orad)
        return jnp.where(use[None, :], d, fill[None, :])

    out = jax.vmap(one)(qf)
    return out.reshape(batch + out.shape[1:])


def clearance(robot: Robot, q, obstacles: Obstacles) -> Array:
    """Smallest signed distance between the robot's envelope and the obstacles.

    Args:
        robot: the robot model.
        q: ``(..., 6)`` rad.
        obstacles: ``O`` obstacles; masked ones, and only they, are ignored.

    Returns:
        ``(...,)`` m; +inf when there is no (unmasked) obstacle; negative = penetration depth.
        Non-finite data (:func:`obstacle_fill`): an unmasked obstacle with any NaN, or a
        non-finite radius, makes it ``-inf`` (unknown = in contact: unsafe); a sphere at
        +-inf with a finite radius is infinitely far (+inf), so the minimum is that of the
        finite obstacles. Never NaN for a finite ``q``.
    """
    d = distances(robot, q, obstacles)
    return jnp.min(d, axis=(-2, -1), initial=jnp.inf)


def self_distances(robot: Robot, q) -> Array:
    """Signed distances of the robot's self-collision pairs ``robot.self_pairs`` -> ``(..., P)`` m."""
    qf, batch = _flat(robot, q)
    if not robot.self_pairs:
        return jnp.zeros(batch + (0,), qf.dtype)
    i = jnp.asarray([p[0] for p in robot.self_pairs])
    j = jnp.asarray([p[1] for p in robot.self_pairs])

    def one(qi):
        a, b, r = capsules_world(robot, qi)
        r = r.astype(a.dtype)
        return jax.vmap(geometry.capsule_capsule)(a[i], b[i], r[i], a[j], b[j], r[j])

    out = jax.vmap(one)(qf)
    return out.reshape(batch + out.shape[1:])


def self_clearance(robot: Robot, q) -> Array:
    """Smallest signed distance between non-adjacent envelope capsules -> ``(...,)`` m."""
    return jnp.min(self_distances(robot, q), axis=-1, initial=jnp.inf)
