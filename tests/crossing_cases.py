"""A resting robot and one obstacle on a straight line through its tool (tests of evasion).

``crossing()`` takes a random scenario's start configuration and replaces its obstacles by one
sphere moving at ``speed`` along +y through the flange position of the resting robot, passing
it at ``t_hit``; the other obstacle slots are masked. A plain stop (staying) is hit; moving the
arm a few cm sideways in time keeps clear.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan import kinematics, scenarios

T_HIT = 1.2  # s: when the obstacle's centre passes the resting tool


def crossing(speed=0.25, radius=0.05, t_hit=T_HIT, dtype=jnp.float64):
    """``(robot, scenario)`` (see the module)."""
    robot = jaxplan.irb120()  # drawn in float64 (a float32 draw may keep another start), then cast
    sc = scenarios.index(scenarios.sample(jax.random.PRNGKey(3), 1, robot=robot), 0)
    tool = np.asarray(kinematics.fk_positions(robot, sc.q_start), float)[-1]
    t = np.arange(sc.obstacle_p.shape[0]) * sc.truth_dt
    u = np.array([0.0, 1.0, 0.0]) * speed
    p = np.full(sc.obstacle_p.shape, 10.0)  # the other slots far away, masked
    p[:, 0] = tool + (t - t_hit)[:, None] * u
    v = np.zeros_like(p)
    v[:, 0] = u
    mask = np.zeros(sc.obstacle_mask.shape, bool)
    mask[0] = True
    radius = np.full(sc.obstacle_radius.shape, radius)
    sc = dataclasses.replace(sc, obstacle_p=jnp.asarray(p), obstacle_v=jnp.asarray(v),
                             obstacle_radius=jnp.asarray(radius), obstacle_mask=jnp.asarray(mask))
    cast = jax.tree_util.tree_map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, sc)
    return jaxplan.irb120(dtype), cast


def true_forecast(scenario, t0, times, dtype=jnp.float64):
    """A :class:`jaxplan.planner.Forecast` that is the truth: the obstacles' true centres at
    ``t0 + times`` (no uncertainty)."""
    p, _ = scenarios.obstacle_state(scenario, t0 + np.asarray(times))  # (G, O, 3)
    return jaxplan.planner.make_forecast(times, np.swapaxes(np.asarray(p), 0, 1), np.asarray(scenario.obstacle_radius),
                                         mask=np.asarray(scenario.obstacle_mask), dtype=dtype)
