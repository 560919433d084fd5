"""Forward and closed-form inverse kinematics of a 6R arm with a spherical wrist (the paper's section 2.1).

Layer 2 (docs/design.md, "Layers"): imports only ``jaxplan.robot``.

The paper's eq. (1) prints the modified (proximal) DH matrix with a typo (alpha in the
translation column); the robot is described by the *standard* DH of Table 1, which is what is
implemented: A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i + theta_offset_i.

Forward kinematics writes the rotation and translation entries as separate arrays instead of
chaining batched 4x4 products (about 7x faster on CPU; docs/design.md, "Performance notes");
everything broadcasts over leading batch axes, so ``q (..., 6)`` may have any batch shape.

Inverse kinematics uses the spherical wrist (a4 = a5 = d5 = 0) and a1 = d2 = d3 = 0, as on the
IRB 120: the wrist centre gives q1 (shoulder front/back), the planar two-link problem with the
forearm offset sqrt(a3^2 + d4^2) gives q2, q3 (elbow up/down), and R_3_6 = Rz(theta4) Ry(-theta5)
Rz(theta6) gives q4, q5, q6 (wrist flip). Branch b = 4 * shoulder + 2 * elbow + wrist, each bit
0 for the first solution.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxplan._checks import as_float, check_last
from jaxplan._precision import einsum
from jaxplan.robot import NUM_FRAMES, NUM_JOINTS, Robot

Array = jax.Array

NUM_IK_BRANCHES = 8


def _frames_entries(robot: Robot, q: Array, num: int):
    """Rotation entries R[r][c] and position p[r] of frames 0..num, each an array ``q.shape[:-1]``."""
    one = jnp.ones(q.shape[:-1], q.dtype)
    zero = jnp.zeros(q.shape[:-1], q.dtype)
    R = [[one, zero, zero], [zero, one, zero], [zero, zero, one]]
    p = [zero, zero, zero]
    out = [(R, p)]
    for i in range(num):
        th = q[..., i] + robot.theta_offset[i]
        ct, st = jnp.cos(th), jnp.sin(th)
        ca, sa = jnp.cos(robot.dh_alpha[i]), jnp.sin(robot.dh_alpha[i])
        a, d = robot.dh_a[i], robot.dh_d[i]
        # Standard DH: A = [[ct, -st ca, st sa, a ct], [st, ct ca, -ct sa, a st], [0, sa, ca, d]].
        A = [[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [zero, sa + zero, ca + zero]]
        t = [a * ct, a * st, d + zero]
        R_new = [[R[r][0] * A[0][c] + R[r][1] * A[1][c] + R[r][2] * A[2][c] for c in range(3)]
                 for r in range(3)]
        p_new = [R[r][0] * t[0] + R[r][1] * t[1] + R[r][2] * t[2] + p[r] for r in range(3)]
        R, p = R_new, p_new
        out.append((R, p))
    return out


def _stack_frame(R, p) -> Array:
    zero = jnp.zeros_like(p[0])
    rows = [jnp.stack([R[r][0], R[r][1], R[r][2], p[r]], axis=-1) for r in range(3)]
    rows.append(jnp.stack([zero, zero, zero, zero + 1], axis=-1))
    return jnp.stack(rows, axis=-2)


def fk(robot: Robot, q) -> Array:
    """Forward kinematics to every frame.

    Args:
        robot: the robot model.
        q: joint angles ``(..., 6)`` in rad.

    Returns:
        ``(..., 7, 4, 4)`` homogeneous transforms base->frame: index 0 is the base frame, index
        i the DH frame after joint i, index 6 the flange (= URDF ``tool0``); translations in m.
        NaN in q gives NaN in the frames that depend on it.
    """
    q = as_float(q, robot)
    check_last(q, (NUM_JOINTS,), "q")
    q = q.astype(jnp.result_type(q.dtype, robot.dtype))
    frames = _frames_entries(robot, q, NUM_JOINTS)
    return jnp.stack([_stack_frame(R, p) for R, p in frames], axis=-3)


def fk_positions(robot: Robot, q) -> Array:
    """Origins of every frame, ``(..., 7, 3)`` m (cheaper than :func:`fk` when only points matter)."""
    q = as_float(q, robot)
    check_last(q, (NUM_JOINTS,), "q")
    frames = _frames_entries(robot, q, NUM_JOINTS)
    return jnp.stack([jnp.stack(p, axis=-1) for _, p in frames], axis=-2)


def _frames_scan(robot: Robot, q: Array, num: int) -> Array:
    """Frames 0..num as ``(num + 1, ..., 12)``: each frame's rotation (row-major), then its
    position. A scan over the joints, so every frame is computed once and stored: written as one
    expression, XLA's CPU fusion computes the chain again for every entry that uses it."""
    batch = q.shape[:-1]
    E0 = jnp.broadcast_to(jnp.asarray([1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0], q.dtype), batch + (12,))

    # the joints' sines and cosines first (the loop body is then products and sums only, which
    # XLA fuses into one loop per joint)
    th = jnp.moveaxis(q + robot.theta_offset, -1, 0)  # (6, ...)
    cos_q, sin_q = jnp.cos(th), jnp.sin(th)

    def joint(E, x):
        ct, st, ca, sa, a, d = x
        zero = jnp.zeros_like(ct)
        A = [[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [zero, sa + zero, ca + zero]]
        t = [a * ct, a * st, d + zero]
        e = jnp.unstack(E, axis=-1)  # one op to trace, not twelve indexings
        R = [[e[3 * r + c] for c in range(3)] for r in range(3)]
        out = [R[r][0] * A[0][c] + R[r][1] * A[1][c] + R[r][2] * A[2][c] for r in range(3) for c in range(3)]
        out += [R[r][0] * t[0] + R[r][1] * t[1] + R[r][2] * t[2] + e[9 + r] for r in range(3)]
        E = jnp.stack(out, axis=-1)
        return E, E

    alpha = robot.dh_alpha[:num]
    _, Es = jax.lax.scan(joint, E0, (cos_q[:num], sin_q[:num], jnp.cos(alpha), jnp.sin(alpha),
                                     robot.dh_a[:num], robot.dh_d[:num]))
    return jnp.concatenate([E0[None], Es])


def frame_points(robot: Robot, q, frames: tuple[int, ...], points) -> Array:
    """Points rigid on FK frames, in the base frame: ``(..., P, 3)`` m.

    Point ``k`` is ``points[k]`` (``(P, 3)``, m, possibly traced) in frame ``frames[k]`` (a
    static tuple of frame indices 0..6 as in :func:`fk`). The same numbers as transforming by
    :func:`fk`'s matrices, in fewer and cheaper ops: the frames come from a scan over the joints
    (:func:`_frames_scan`), each point entry-wise from its frame, with no 4x4 matrices, no
    gather and no small matrix products (the envelope's capsules are computed this way at every
    clearance sample).

    Raises:
        ValueError: ``frames`` empty or not ints in 0..6, ``points`` not of shape
            ``(len(frames), 3)``, or ``q`` without a last axis of 6.
    """
    frames = tuple(frames)
    if not frames or any(isinstance(f, bool) or not isinstance(f, int) or not 0 <= f < NUM_FRAMES for f in frames):
        raise ValueError(f"frame_points: frames must be a non-empty tuple of ints in 0..{NUM_FRAMES - 1}, got {frames}")
    if jnp.shape(points) != (len(frames), 3):
        raise ValueError(f"frame_points: points must have shape ({len(frames)}, 3) (one per frame), "
                         f"got {jnp.shape(points)}")
    q = as_float(q, robot)
    check_last(q, (NUM_JOINTS,), "q")
    q = q.astype(jnp.result_type(q.dtype, robot.dtype))
    num = max(frames, default=0) + 1
    E = _frames_scan(robot, q, num - 1)  # (F, ..., 12)
    pts = [jnp.unstack(p) for p in jnp.unstack(jnp.asarray(points).astype(q.dtype))]
    e = [jnp.unstack(Ef, axis=-1) for Ef in jnp.unstack(E)]  # (F, 12) arrays of the batch shape
    out = []
    for k, f in enumerate(frames):
        x, y, z = pts[k]
        out.append(jnp.stack([e[f][3 * r] * x + e[f][3 * r + 1] * y + e[f][3 * r + 2] * z + e[f][9 + r]
                              for r in range(3)], axis=-1))
    return jnp.stack(out, axis=-2)


def flange(robot: Robot, q) -> Array:
    """Flange pose ``(..., 4, 4)`` (frame 6 of :func:`fk`)."""
    return fk(robot, q)[..., NUM_FRAMES - 1, :, :]


def _wrap(angle: Array) -> Array:
    """Wrap to (-pi, pi]."""
    return jnp.pi - jnp.mod(jnp.pi - angle, 2 * jnp.pi)


def _tolerance(dtype) -> Array:
    """Rounding tolerance of the IK tests: 1e-9 in float64, 1e-5 in float32."""
    return jnp.asarray(1e-9 if dtype == jnp.float64 else 1e-5, dtype)


def _ik_arm(robot: Robot, pw: Array, dtype) -> tuple[Array, Array, Array, Array]:
    """Shoulder and elbow for a wrist centre ``pw (3,)`` (tolerances of ``dtype``).

    Returns:
        ``q1 (2,)`` (front, back), ``q2, q3 (2, 2)`` (shoulder, elbow up/down) and
        ``reachable (2,)`` per shoulder branch.
    """
    d1, a2, a3, d4 = robot.dh_d[0], robot.dh_a[1], robot.dh_a[2], robot.dh_d[3]
    # Shoulder: q1 front and back (over the top).
    q1_front = jnp.arctan2(pw[1], pw[0]) - robot.theta_offset[0]
    q1 = jnp.stack([_wrap(q1_front), _wrap(q1_front + jnp.pi)])  # (2,)

    # Arm plane: r along the arm's forward direction, h above the shoulder.
    r = jnp.cos(q1 + robot.theta_offset[0]) * pw[0] + jnp.sin(q1 + robot.theta_offset[0]) * pw[1]
    h = pw[2] - d1
    L = jnp.sqrt(a3 * a3 + d4 * d4)  # shoulder-free forearm length, elbow to wrist centre
    beta = jnp.arctan2(a3, d4)
    s = (r * r + h * h - a2 * a2 - L * L) / (2 * a2 * L)  # sin(q2 - psi), (2,)
    reachable = jnp.abs(s) <= 1 + _tolerance(dtype)
    s_c = jnp.clip(s, -1, 1)
    delta0 = jnp.arcsin(s_c)
    delta = jnp.stack([delta0, jnp.pi - delta0], axis=-1)  # (2 shoulder, 2 elbow)
    q3 = _wrap(beta - delta) - robot.theta_offset[2]
    k1 = a2 + L * jnp.sin(delta)
    k2 = L * jnp.cos(delta)
    q2 = _wrap(jnp.arctan2(r[:, None], h) - jnp.arctan2(k2, k1))  # theta2 = q2 - pi/2 is in offset
    return q1, q2, q3, reachable


def _ik_wrist(robot: Robot, R03: Array, R: Array) -> tuple[Array, Array, Array]:
    """Wrist angles ``q4, q5, q6 (2, 2, 2)`` (last axis: wrist flip) from the arm's ``R03``
    ``(2, 2, 3, 3)`` and the flange rotation ``R (3, 3)``."""
    dtype = R.dtype
    zeros = jnp.zeros((2, 2), dtype)
    R36 = einsum("...ji,jk->...ik", R03, R)
    # R36 = Rz(t4) Ry(-t5) Rz(t6) for the IRB 120's alphas (90, -90, 0).
    c5 = jnp.clip(R36[..., 2, 2], -1, 1)
    s5_abs = jnp.sqrt(jnp.maximum(R36[..., 0, 2] ** 2 + R36[..., 1, 2] ** 2, 0))
    sign = jnp.asarray([1.0, -1.0], dtype)  # wrist: theta5 > 0, theta5 < 0
    s5 = s5_abs[..., None] * sign
    t5 = jnp.arctan2(s5, c5[..., None])
    singular = s5_abs[..., None] < _tolerance(dtype)
    t4_reg = jnp.arctan2(-sign * R36[..., 1, 2, None], -sign * R36[..., 0, 2, None])
    t6_reg = jnp.arctan2(-sign * R36[..., 2, 1, None], sign * R36[..., 2, 0, None])
    # Wrist singularity (t5 = 0 or pi): only t4 +- t6 is defined; keep t4 = 0.
    t46 = jnp.arctan2(R36[..., 1, 0], R36[..., 0, 0])[..., None] + zeros[..., None] * sign
    t4 = jnp.where(singular, 0.0, t4_reg)
    t6 = jnp.where(singular, jnp.where(c5[..., None] > 0, t46, -t46), t6_reg)
    q4 = _wrap(t4 - robot.theta_offset[3])
    q5 = _wrap(t5 - robot.theta_offset[4])
    q6 = _wrap(t6 - robot.theta_offset[5])
    return q4, q5, q6


def _ik_one(robot: Robot, T: Array) -> tuple[Array, Array]:
    """IK for one pose ``T (4, 4)`` -> ``(q (8, 6), valid (8,))``."""
    dtype = T.dtype
    R, p = T[:3, :3], T[:3, 3]
    pw = p - robot.dh_d[5] * R[:, 2]  # wrist centre: back from the flange along its z axis
    q1, q2, q3, reachable = _ik_arm(robot, pw, dtype)

    q1_b = jnp.broadcast_to(q1[:, None], (2, 2))
    zeros = jnp.zeros((2, 2), dtype)
    q_arm = jnp.stack([q1_b, q2, q3, zeros, zeros, zeros], axis=-1)  # (2, 2, 6)
    frames = _frames_entries(robot, q_arm, 3)
    R03 = jnp.stack([jnp.stack(row, axis=-1) for row in frames[3][0]], axis=-2)  # (2, 2, 3, 3)
    q4, q5, q6 = _ik_wrist(robot, R03, R)

    qs = jnp.stack(
        [jnp.broadcast_to(q_arm[..., None, j], (2, 2, 2)) for j in range(3)] + [q4, q5, q6],
        axis=-1,
    ).reshape(NUM_IK_BRANCHES, NUM_JOINTS)
    lim_tol = _tolerance(dtype)
    in_limits = jnp.all((qs >= robot.q_min - lim_tol) & (qs <= robot.q_max + lim_tol), axis=-1)
    reach = jnp.broadcast_to(reachable[:, None, None], (2, 2, 2)).reshape(NUM_IK_BRANCHES)
    valid = reach & in_limits & jnp.all(jnp.isfinite(qs), axis=-1)
    return qs, valid


def ik(robot: Robot, T) -> tuple[Array, Array]:
    """Closed-form inverse kinematics: all 8 branches of a flange pose.

    Args:
        robot: the robot model (standard DH, spherical wrist, a1 = d2 = d3 = 0).
        T: flange pose(s) ``(..., 4, 4)`` in the base frame (m).

    Returns:
        q: ``(..., 8, 6)`` rad, branch b = 4 * shoulder + 2 * elbow + wrist. Joint 6 is returned
           in (-pi, pi]; q6 +- 2 pi is the same pose and also within the IRB 120's +-400 deg
           range (:func:`ik_nearest` picks the representative closest to a reference).
        valid: ``(..., 8)`` bool: reachable, within joint limits and finite. Invalid branches
           still hold finite numbers (the nearest reachable solution) unless T has NaN.
    """
    T = as_float(T, robot)
    check_last(T, (4, 4), "T")
    T = T.astype(jnp.result_type(T.dtype, robot.dtype))
    batch = T.shape[:-2]
    flat = T.reshape((-1, 4, 4))
    q, valid = jax.vmap(_ik_one, in_axes=(None, 0))(robot, flat)
    return q.reshape(batch + (NUM_IK_BRANCHES, NUM_JOINTS)), valid.reshape(batch + (NUM_IK_BRANCHES,))


def ik_nearest(robot: Robot, T, q_ref, weights=None) -> tuple[Array, Array]:
    """The valid IK branch nearest to a reference configuration.

    Joint 6 is shifted by multiples of 2 pi to the representative closest to ``q_ref`` that is
    inside its limits. Distance: weighted squared joint distance (weights default 1).

    Args:
        robot: the robot model.
        T: flange pose ``(..., 4, 4)``.
        q_ref: reference configuration ``(..., 6)`` rad (e.g. the current one).
        weights: optional ``(6,)`` joint weights.

    Returns:
        q: ``(..., 6)`` rad, the nearest valid solution (the nearest branch, flagged, if none is valid).
        ok: ``(...,)`` bool, whether a valid branch exists.
    """
    q_all, valid = ik(robot, T)
    q_ref = as_float(q_ref, robot)
    check_last(q_ref, (NUM_JOINTS,), "q_ref")
    w = jnp.ones(NUM_JOINTS, q_all.dtype) if weights is None else jnp.asarray(weights, q_all.dtype)
    q_ref = q_ref[..., None, :]
    two_pi = 2 * math.pi
    # Joint 6 representatives within limits nearest to the reference.
    k = jnp.round((q_ref[..., 5] - q_all[..., 5]) / two_pi)
    q6 = q_all[..., 5] + k * two_pi
    q6 = jnp.where(q6 > robot.q_max[5], q6 - two_pi, q6)
    q6 = jnp.where(q6 < robot.q_min[5], q6 + two_pi, q6)
    q_all = q_all.at[..., 5].set(q6)
    dist = jnp.sum(w * (q_all - q_ref) ** 2, axis=-1)
    dist = jnp.where(valid, dist, jnp.inf)
    dist_any = jnp.where(jnp.isfinite(dist), dist, jnp.sum(w * (q_all - q_ref) ** 2, axis=-1) + 1e30)
    best = jnp.argmin(jnp.where(jnp.any(valid, axis=-1, keepdims=True), dist, dist_any), axis=-1)
    q = jnp.take_along_axis(q_all, best[..., None, None], axis=-2)[..., 0, :]
    return q, jnp.any(valid, axis=-1)


def within_limits(robot: Robot, q) -> Array:
    """Whether ``q (..., 6)`` is inside the joint ranges -> ``(...,)`` bool."""
    q = as_float(q, robot)
    check_last(q, (NUM_JOINTS,), "q")
    return jnp.all((q >= robot.q_min) & (q <= robot.q_max), axis=-1)
