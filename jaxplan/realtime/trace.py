"""What the loop records: one :class:`Frame` per camera frame, a :class:`Trace` per run."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import trajectory as tr
from jaxplan._pytree import static_field

Array = jax.Array


class Frame(NamedTuple):
    """What one frame records (a :class:`Trace` stacks these over frames).

    ``O`` obstacles, ``G`` forecast lead times (``Config.horizon_points``), ``D`` decision
    variables, ``K`` plan segments. ``true_clearance`` follows :func:`jaxplan.clearance`: -inf
    with an unmasked NaN obstacle (position or radius), never NaN for a finite ``q``.
    """

    t: Array  # () s, the frame's time k / frame_rate
    q: Array  # (6,) rad, state on the active plan at t (before the decision)
    qd: Array
    qdd: Array
    z: Array  # (O, 3) measurement (NaN = missed)
    estimate: Array  # (O, 3) position estimate used for the forecast (0 before the first sighting)
    forecast_means: Array  # (O, G, 3) at lead times linspace(0, horizon, G)
    forecast_sigma: Array  # (O, G) m, capped at sigma_cap
    forecast_mask: Array  # (O,) obstacles in the forecast (seen, not padding)
    predicted_clearance: Array  # of the remaining plan before the decision
    true_clearance: Array  # robot vs the true obstacles at t
    triggered: Array
    # a new optimised plan (replanned) or the fallback stop (fallback) was decided at this frame;
    # it becomes active ``Config.replan_latency_frames`` frames later (``adopted`` marks that frame)
    replanned: Array
    fallback: Array
    feasible_found: Array
    chosen_x: Array  # (D,)
    chosen_F: Array  # (3,)
    evaluations: Array
    plan_coeffs: Array  # (K, 6, 6) active plan after the decision
    plan_durations: Array  # (K,)
    plan_t0: Array
    at_goal: Array
    # () bool: an unmasked obstacle is unknown (non-finite radius, track state, covariance or
    # forecast; in simulation a non-finite true position): the frame counts as in contact and
    # the robot stops (the fallback stop; docs/design.md, "The real-time loop")
    unsafe: Array
    gated: Array  # (O,) bool: this frame's measurement was rejected by the KF's innovation gate
    # () bool: a new plan became active at this frame (the decision of ``replan_latency_frames``
    # frames before; with latency 0 the frame's own re-plan or fallback)
    adopted: Array
    # () bool: the frame triggered a re-plan that waited for a slot in the batch's re-plan bucket
    # (re-plan compaction, ``realtime.batch_fn("compact")``; always False elsewhere)
    deferred: Array = None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trace:
    """A run: :class:`Frame` fields stacked over frames (leading axis F), plus the frame rate.

    ``latency_s`` holds per-frame wall times when measured (:func:`jaxplan.realtime.run_timed`),
    else NaN.
    """

    frames: Frame
    latency_s: Array
    frame_rate: float = static_field(30.0)

    def executed(self, rate_hz: float = 1000.0):
        """The executed motion resampled from the recorded active plans.

        Returns:
            ``(t (n,), q, qd, qdd, qddd (n, 6))`` numpy arrays from 0 to the last frame.
        """
        f = self.frames
        num = int(np.shape(f.t)[0])
        t_end = (num - 1) / self.frame_rate
        t = np.arange(0.0, t_end + 0.5 / rate_hz, 1.0 / rate_hz)
        states = resample(f.plan_coeffs, f.plan_durations, f.plan_t0, jnp.asarray(t), self.frame_rate)
        return (t, *(np.asarray(s, float) for s in states))

    def arrival_time(self) -> float:
        """Time the robot reaches the goal at rest (s): end of the final plan; NaN if never."""
        f = self.frames
        at_goal = np.asarray(f.at_goal)
        if not at_goal.any():
            return float("nan")
        last = -1
        return float(np.asarray(f.plan_t0)[last] + np.asarray(f.plan_durations)[last].sum())


@jax.jit
def resample(coeffs, durations, t0, t, frame_rate):
    """The recorded active plans sampled at times ``t (n,)`` s: each time uses the plan that was
    active after the decision of its frame ``floor(t * frame_rate)``.

    Args:
        coeffs: ``(F, K, 6, 6)``; durations: ``(F, K)``; t0: ``(F,)`` (a trace's plan fields).
        t: ``(n,)`` s. frame_rate: Hz.

    Returns:
        ``(q, qd, qdd, qddd)``, each ``(n, 6)``.
    """
    k = jnp.clip(jnp.floor(t * frame_rate + 1e-9).astype(jnp.int32), 0, coeffs.shape[0] - 1)

    def one(ki, ti):
        plan = tr.Plan(coeffs=coeffs[ki], durations=durations[ki])
        # a frame's plan starts at or before its frame time: a rounding-level negative offset
        # is its start, not "before the plan" (a real one, a bug, stays visible)
        d = ti - t0[ki]
        d = jnp.where(d > -1e-9, jnp.maximum(d, 0.0), d)
        q, qd, qdd, qddd = tr.sample(plan, d[None])
        return q[0], qd[0], qdd[0], qddd[0]

    return jax.vmap(one)(k, t)
