"""Re-plan compaction: a batch of scenarios in lock-step where only the triggered ones pay for
the optimiser.

Under ``jax.vmap`` the re-plan's ``lax.cond`` becomes a select, so every frame of every scenario
runs the optimiser (``batch_fn("vmap")``). Here each frame is split (:meth:`Loop.prepare`,
decide, :meth:`Loop.finish`): the cheap parts are vmapped over all ``B`` scenarios, and the
scenarios whose frame decides with the optimiser (triggered, not at the goal, no re-plan
pending, the frame not unsafe) are gathered into a bucket of a static ``M`` slots, the optimiser
runs once, vmapped over the bucket, and the decisions are scattered back. More than ``M``
triggered scenarios: the rest wait a frame (``Frame.deferred``), those that waited longest first
(then by index); a re-plan only to arrive sooner (``Config.improve_ratio``) takes a slot only
after every other and without one is dropped, not deferred (the check comes again
``improve_period`` frames later); an unsafe frame's plain stop needs no optimiser and never waits. Without a
deferral or a dropped re-plan every scenario's frames are those of ``batch_fn("vmap")`` (the
same step, the same keys). The optimiser's cost per frame is ``M`` re-plans instead of ``B``.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

from jaxplan.realtime.frame_step import _keep, _replan, _unsafe_stop
from jaxplan.realtime.loop import Loop, LoopState
from jaxplan.realtime.trace import Trace
from jaxplan.scenarios import Scenario

Array = jax.Array

#: the bucket's default size, a fraction of the batch (rounded up)
BUCKET_FRACTION = 0.5


def bucket_size(batch: int, bucket: int | None) -> int:
    """The bucket's slots for a batch of ``batch`` scenarios: ``bucket`` clipped to
    ``[1, batch]``, or ``ceil(BUCKET_FRACTION * batch)`` for None."""
    if bucket is None:
        return max(1, math.ceil(BUCKET_FRACTION * batch))
    return max(1, min(int(bucket), batch))


def _where_b(c, new, old):
    """``new[b]`` where ``c[b]`` else ``old[b]``, for pytrees with a leading batch axis."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(c.reshape(c.shape + (1,) * (a.ndim - 1)), a, b),
                                  new, old)


def compact_step(loop: Loop, states: LoopState, inputs, waited: Array, bucket: int):
    """One frame of ``B`` scenarios (leaves with a leading axis) with a re-plan bucket of
    ``bucket`` slots.

    Args:
        states, inputs: batched :class:`LoopState` and :class:`FrameInputs`.
        waited: ``(B,)`` int32, frames each scenario's re-plan has waited so far.
        bucket: static number of slots.

    Returns:
        ``(states, frames, waited)``.
    """
    p = jax.vmap(loop.prepare)(states, inputs)
    need = p.do & ~p.unsafe
    B = need.shape[0]
    # longest wait first; a re-plan only to arrive sooner (p.improve) after every other
    urgency = jnp.where(p.improve, waited, waited + loop.config.num_frames + 1)
    order = jnp.argsort(-jnp.where(need, urgency, -1), stable=True)[:bucket]
    filled = need[order]
    slot = jnp.full((B,), bucket, jnp.int32).at[order].set(
        jnp.where(filled, jnp.arange(bucket, dtype=jnp.int32), bucket))
    chosen = slot < bucket

    def gather(tree):
        return jax.tree_util.tree_map(lambda x: x[order], tree)

    num_vars = loop.template.num_vars
    planned = jax.vmap(lambda s, k, ta, pr, fb, im: _replan(loop, s, k, ta, pr, fb, None, improve=im))(
        gather(p.state), gather(inputs.key), p.t_adopt[order], gather(p.problem), gather(p.fb_problem),
        p.improve[order])
    kept = jax.vmap(lambda s: _keep(loop, s, num_vars, None))(p.state)
    stopped = jax.vmap(lambda s, now: _unsafe_stop(loop, s, num_vars, now, None))(p.state, (p.t, p.q, p.qd, p.qdd))
    stop_now = p.do & p.unsafe
    d = _where_b(stop_now, stopped, kept)
    d = _where_b(chosen, jax.tree_util.tree_map(lambda x: x[jnp.minimum(slot, bucket - 1)], planned), d)
    deferred = need & ~chosen & ~p.improve  # an improving re-plan without a slot is dropped (tried again later)
    states, frames = jax.vmap(loop.finish)(p, d, stop_now | chosen, inputs, deferred)
    return states, frames, jnp.where(deferred, waited + 1, 0)


def _compact_runs(loop: Loop, keys, scenarios: Scenario, bucket: int | None) -> Trace:
    B = scenarios.q_start.shape[0]
    M = bucket_size(B, bucket)
    inputs = jax.vmap(loop.inputs)(keys, scenarios)  # leaves (B, F, ...)
    inputs = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), inputs)
    states = jax.vmap(loop.init)(keys, scenarios)

    def body(carry, frame_inputs):  # the scenarios stay out of the carry (they do not change)
        states, waited = carry
        states, frames, waited = compact_step(loop, states._replace(scenario=scenarios), frame_inputs, waited, M)
        return (states._replace(scenario=None), waited), frames

    carry = (states._replace(scenario=None), jnp.zeros((B,), jnp.int32))
    _, frames = jax.lax.scan(body, carry, inputs)
    frames = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), frames)
    F = loop.config.num_frames
    return Trace(frames=frames, latency_s=jnp.full((B, F), jnp.nan, loop.robot.dtype),
                 frame_rate=loop.config.frame_rate)


@functools.lru_cache(maxsize=None)
def compact_fn(bucket: int | None):
    """The jitted compact runner for one bucket size (made once per size)."""
    return jax.jit(functools.partial(_compact_runs, bucket=bucket))
