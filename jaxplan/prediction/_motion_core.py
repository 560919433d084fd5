"""The :class:`Motion` type, helpers shared by the motion models, and the two
constant-acceleration ground truths (private: import them from :mod:`jaxplan.prediction.motion`).

* :func:`piecewise_ca`: the paper's KF model (eq. 3) taken literally as ground truth, with
  random segment durations and a pull towards the workspace centre.
* :func:`white_jerk`: constant acceleration driven by continuous white jerk, exactly the KF's
  model with its ``Q`` (the calibration case).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxplan._precision import mm
from jaxplan.prediction.forecasting import process_noise, transition

CENTRE = (0.4, 0.0, 0.4)  # default workspace centre (m), in front of the robot


def default_field(value):
    """A dataclass field whose default is ``value`` (a tuple default, shared, never mutated)."""
    return dataclasses.field(default_factory=lambda: value)


def as_vec3(x, like):
    """``x`` broadcast to ``(3,)`` in the dtype of ``like``."""
    return jnp.broadcast_to(jnp.asarray(x, dtype=like.dtype), (3,))


class Motion(NamedTuple):
    """Positions ``p``, velocities ``v``, accelerations ``a`` on a time grid, each (T, 3)."""

    p: jax.Array
    v: jax.Array
    a: jax.Array


def cast_params(params, ts):
    """Params as arrays of the time grid's dtype (so float32 grids stay float32)."""
    return jax.tree.map(lambda x: jnp.asarray(x, ts.dtype), params)


def uniform(key, shape, lo, hi, dtype):
    """``U(lo, hi)`` samples of ``shape`` (bounds may be traced)."""
    return jax.random.uniform(key, shape, dtype, 0.0, 1.0) * (hi - lo) + lo


# ------------------------------------------------------------------ piecewise constant acceleration
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PiecewiseCAParams:
    """Piecewise constant acceleration (all traced leaves).

    Attributes:
        centre: (3,) workspace centre (m). spread: std of the start position about it (m).
        speed_std: std of each initial velocity component (m/s).
        acc_std: std of each segment's random acceleration component (m/s^2).
        seg_min, seg_max: segment duration range (s).
        stiffness: pull towards the centre (1/s^2). damping: velocity damping (1/s), both
            applied to each segment's acceleration from the state at the segment start.
    """

    centre: jax.Array | tuple = default_field(CENTRE)
    spread: jax.Array | float = 0.15
    speed_std: jax.Array | float = 0.2
    acc_std: jax.Array | float = 0.3
    seg_min: jax.Array | float = 0.3
    seg_max: jax.Array | float = 1.0
    stiffness: jax.Array | float = 1.0
    damping: jax.Array | float = 1.5


def piecewise_ca(key: jax.Array, ts: jax.Array, params: PiecewiseCAParams = PiecewiseCAParams(),
                 *, num_segments: int = 32) -> Motion:
    """Piecewise constant acceleration from t = 0 (C1, see :mod:`jaxplan.prediction.motion`).

    Args:
        key: PRNG key. ts: (T,) times (s), >= 0. params: :class:`PiecewiseCAParams`.
        num_segments: static number of segments; the last one lasts forever (make
            ``num_segments * seg_min`` cover the time span you need).

    Returns:
        :class:`Motion` on ``ts``.
    """
    ts = jnp.asarray(ts)
    dt = ts.dtype
    params = cast_params(params, ts)
    k0, k1, k2, k3 = jax.random.split(key, 4)
    c = as_vec3(params.centre, ts)
    p0 = c + params.spread * jax.random.normal(k0, (3,), dt)
    v0 = params.speed_std * jax.random.normal(k1, (3,), dt)
    durs = uniform(k2, (num_segments,), params.seg_min, params.seg_max, dt)
    a_rand = params.acc_std * jax.random.normal(k3, (num_segments, 3), dt)
    starts = jnp.concatenate([jnp.zeros((1,), dt), jnp.cumsum(durs)[:-1]])

    def seg(state, inp):
        p, v = state
        d, ar = inp
        acc = ar - params.stiffness * (p - c) - params.damping * v
        return (p + v * d + 0.5 * acc * d * d, v + acc * d), (p, v, acc)

    _, (ps, vs, accs) = lax.scan(seg, (p0, v0), (durs, a_rand))
    k = jnp.clip(jnp.searchsorted(starts, ts, side="right") - 1, 0, num_segments - 1)
    tau = (ts - starts[k])[:, None]
    p = ps[k] + vs[k] * tau + 0.5 * accs[k] * tau * tau
    v = vs[k] + accs[k] * tau
    return Motion(p, v, accs[k])


# ------------------------------------------------------------------ the KF's own model
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class WhiteJerkParams:
    """The Kalman filter's own model as ground truth (all traced leaves).

    Attributes:
        centre: (3,) mean start position (m). spread: start position std (m).
        speed_std: start velocity std (m/s). acc_std: start acceleration std (m/s^2).
        jerk_std: sqrt of the white-jerk PSD (m s^-2.5), as in ``kalman.process_noise``.
    """

    centre: jax.Array | tuple = default_field(CENTRE)
    spread: jax.Array | float = 0.1
    speed_std: jax.Array | float = 0.2
    acc_std: jax.Array | float = 0.2
    jerk_std: jax.Array | float = 1.0


def white_jerk(key: jax.Array, ts: jax.Array, params: WhiteJerkParams = WhiteJerkParams()
               ) -> Motion:
    """Constant acceleration driven by continuous white jerk: exactly the KF's model (eq. 3, Q).

    Sampled exactly on any increasing grid ``ts`` (t[0] is the start): each interval adds
    ``N(0, Q(dt))`` to ``F(dt) x``. Not smooth (acceleration is a Brownian motion), so it is not in
    :data:`jaxplan.prediction.motion.MODELS`; it is the calibration case where the KF's intervals must hold.
    """
    ts = jnp.asarray(ts)
    dt = ts.dtype
    params = cast_params(params, ts)
    k0, k1, k2, kw = jax.random.split(key, 4)
    x0 = jnp.concatenate([as_vec3(params.centre, ts) + params.spread * jax.random.normal(k0, (3,), dt),
                          params.speed_std * jax.random.normal(k1, (3,), dt),
                          params.acc_std * jax.random.normal(k2, (3,), dt)])
    steps = jnp.diff(ts, prepend=ts[:1])
    noise = jax.random.normal(kw, (ts.shape[0], 9), dt)

    def step(x, inp):
        h, n = inp
        Q = process_noise(h, params.jerk_std)
        L = jnp.linalg.cholesky(Q + jnp.eye(9, dtype=dt) * (1e-30 + 1e-12 * jnp.trace(Q)))
        x = mm(transition(h), x) + jnp.where(h > 0, mm(L, n), 0.0)
        return x, x

    _, xs = lax.scan(step, x0, (steps, noise))
    return Motion(xs[:, :3], xs[:, 3:6], xs[:, 6:])
