"""The random draws behind :func:`jaxplan.scenarios.sample` (layer 8, with ``scenarios``).

Start and goal configurations, obstacles crossing the nominal path (each drawn until it keeps
clear of the start of the motion) and camera noise, as one jitted function per shape; the host
checks and the :class:`jaxplan.scenarios.Scenario` it fills live in ``scenarios``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from jaxplan import kinematics, trajectory
from jaxplan.envelope import Obstacles, clearance, self_clearance
from jaxplan.prediction import motion
from jaxplan.robot import Robot

Array = jax.Array

#: the motion models of :func:`jaxplan.scenarios.sample`, in the order its draw indexes them
MOTION_NAMES = ("line", "min_jerk_reach", "sinusoidal", "random_smooth")


def _random_configuration(key, robot: Robot, n_candidates: int = 16) -> Array:
    """A random reachable configuration clear of self-collision with the tool above the floor."""
    lo = jnp.asarray([-2.0, -0.6, -1.2, -1.5, -1.6, -2.0], robot.dtype)
    hi = jnp.asarray([2.0, 1.2, 0.9, 1.5, 1.6, 2.0], robot.dtype)
    cand = jax.random.uniform(key, (n_candidates, 6), robot.dtype, lo, hi)
    self_ok = self_clearance(robot, cand) > 0.01
    z = kinematics.fk_positions(robot, cand)[:, 6, 2]
    reach = jnp.linalg.norm(kinematics.fk_positions(robot, cand)[:, 6, :2], axis=-1)
    ok = self_ok & (z > 0.12) & (reach > 0.25)
    return cand[jnp.argmax(ok)]


@jax.jit
def random_configurations(keys, robot: Robot) -> Array:
    """:func:`_random_configuration` for each of ``keys (n, 2)``: ``(n, 6)`` rad (one compile per
    robot dtype and ``n``)."""
    return jax.vmap(lambda k: _random_configuration(k, robot))(keys)


#: draws per obstacle in :func:`sample` to find one that starts clear of the robot
START_TRIES = 16
#: s: the first part of the nominal motion that :func:`sample`'s obstacles keep clear of
START_WINDOW = 0.5


@functools.partial(jax.jit, static_argnames=("max_obstacles",))
def sample_batch(keys, robot: Robot, ts, base_cam, ranges, start_clearance, max_obstacles: int):
    """:func:`sample`'s work, one compile per robot dtype, grid length and ``max_obstacles``
    (``ranges`` rows: radius, noise scale, dropout; traced)."""
    (r_lo, r_hi), (n_lo, n_hi), (d_lo, d_hi) = ranges

    def one(key):
        ks, kg, kn, kobs, kcam = jax.random.split(key, 5)
        qs = _random_configuration(ks, robot)
        qg = _random_configuration(kg, robot)
        T_nom = trajectory.rest_to_rest_time(robot, qg - qs, 0.5)
        plan = trajectory.through_vias(qs, jnp.zeros(6), jnp.zeros(6), jnp.zeros((0, 6)), qg, T_nom[None])
        num = jax.random.randint(kn, (), 1, max_obstacles + 1)

        def obstacle(k):
            kf, km, kp, kr = jax.random.split(k, 4)
            frac = jax.random.uniform(kf, (), robot.dtype, 0.2, 0.8)
            t_cross = frac * T_nom
            q_cross = trajectory.sample(plan, t_cross[None])[0][0]
            point = kinematics.fk_positions(robot, q_cross)[jax.random.randint(kp, (), 4, 7)]
            motions = [motion.crossing(km, point, t_cross, ts, model=name) for name in MOTION_NAMES]
            which = jax.random.randint(jax.random.fold_in(km, 7), (), 0, len(MOTION_NAMES))
            p = jnp.stack([m.p for m in motions])[which]
            v = jnp.stack([m.v for m in motions])[which]
            r = jax.random.uniform(kr, (), robot.dtype, r_lo, r_hi)
            return p, v, r, which

        t_w = jnp.linspace(0.0, START_WINDOW, 11).astype(robot.dtype)
        q_w = trajectory.sample(plan, t_w)[0]  # (11, 6) the nominal motion's first START_WINDOW s

        def start_gap(p, r):
            """Smallest clearance (m) of one draw to the nominal motion over the window."""
            p_w = jax.vmap(lambda c: jnp.interp(t_w, ts, c), in_axes=1, out_axes=1)(p)  # (11, 3)
            o = Obstacles(a=p_w[:, None], b=p_w[:, None], radius=jnp.broadcast_to(r, (11, 1)),
                          mask=jnp.ones((11, 1), bool))
            return jnp.min(jax.vmap(lambda q, oi: clearance(robot, q, oi))(q_w, o))

        def away(k):  # the first of START_TRIES draws that starts clear of the robot
            p, v, r, which = jax.vmap(obstacle)(jax.random.split(k, START_TRIES))
            c = jax.vmap(start_gap)(p, r)
            ok = c >= start_clearance
            i = jnp.where(jnp.any(ok), jnp.argmax(ok), jnp.argmax(c))
            return p[i], v[i], r[i], which[i]

        p, v, r, which = jax.vmap(away)(jax.random.split(kobs, max_obstacles))
        mask = jnp.arange(max_obstacles) < num
        kc1, kc2 = jax.random.split(kcam)
        scale = jax.random.uniform(kc1, (), robot.dtype, n_lo, n_hi)
        cam = dataclasses.replace(
            base_cam,
            axial_c0=base_cam.axial_c0 * scale, axial_c1=base_cam.axial_c1 * scale,
            lateral_px=base_cam.lateral_px * scale, centroid_std=base_cam.centroid_std * scale,
            dropout_prob=jax.random.uniform(kc2, (), robot.dtype, d_lo, d_hi))
        models = jnp.where(mask, which, -1).astype(jnp.int32)  # index into MOTION_NAMES, -1: no obstacle
        return qs, qg, jnp.swapaxes(p, 0, 1), jnp.swapaxes(v, 0, 1), r, mask, cam, models

    return jax.vmap(one)(keys)
