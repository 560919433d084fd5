"""Ground-truth obstacle motion models for simulations, and a path-crossing scenario sampler.

Each model is ``f(key, ts, params) -> Motion(p, v, a)``: positions (T, 3) (m), velocities (T, 3)
(m/s) and accelerations (T, 3) (m/s^2) on an arbitrary time grid ``ts`` (T,) (s), all analytic
(no numerical integration), for one obstacle; batch with ``jax.vmap`` over keys (and params).
Shape-defining counts (segments, modes, reaches) are static keyword arguments. Params are
dataclass pytrees whose numbers are traced leaves, so a study can vmap over them.

Models and their smoothness (what the tests check):

* :func:`piecewise_ca`: piecewise constant acceleration (the paper's KF model, eq. 3, taken
  literally as ground truth); segment durations random; each segment's acceleration is random
  plus a spring-damper pull towards the workspace centre (so the obstacle stays near the robot).
  Position and velocity are continuous (C1); acceleration jumps at switch times, so jerk is
  impulsive there and zero elsewhere.
* :func:`min_jerk_reach`: a human hand entering the workspace and withdrawing: alternating
  minimum-jerk moves (Flash & Hogan 1985, ``s = 10 u^3 - 15 u^4 + 6 u^5``) between a rest point
  outside and random targets inside, with dwell and rest pauses. C2; jerk finite (it jumps by
  at most ``60 |dp| / D^3`` at the start/end of a move).
* :func:`sinusoidal`: independent sinusoid per axis (a Lissajous curve). C-infinity.
* :func:`circular`: uniform circular motion in a random plane. C-infinity.
* :func:`random_smooth`: random smooth motion, a sample of a Gaussian process with a squared-
  exponential kernel of time scale ``length_s``, drawn with random Fourier features. C-infinity.

:func:`crossing` makes an obstacle pass through a given point (e.g. a point on the robot's
planned path) at a given time, which is what the real-time scenarios need.

Workspace numbers (defaults): centre (0.4, 0, 0.4) m in the robot base frame, i.e. in front of
the IRB 120 within its 0.58 m reach; motions stay within roughly +-0.5 m of it (99 % of samples;
piecewise CA occasionally up to 0.8 m).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp

from jaxplan._precision import mm
from jaxplan.prediction._motion_core import (
    CENTRE,
    Motion,
    PiecewiseCAParams,
    WhiteJerkParams,
    as_vec3,
    cast_params,
    default_field,
    piecewise_ca,
    uniform,
    white_jerk,
)

__all__ = [
    "Motion",
    "PiecewiseCAParams",
    "MinJerkReachParams",
    "SinusoidalParams",
    "CircularParams",
    "RandomSmoothParams",
    "CrossingParams",
    "piecewise_ca",
    "min_jerk_reach",
    "sinusoidal",
    "circular",
    "random_smooth",
    "crossing",
    "WhiteJerkParams",
    "white_jerk",
    "MODELS",
    "sample",
]


# ------------------------------------------------------------------ minimum-jerk reaches
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MinJerkReachParams:
    """A hand reaching into the workspace and withdrawing (all traced leaves).

    Attributes:
        centre: (3,) workspace centre (m). target_spread: std of reach targets about it (m).
        rest_dist: (lo, hi) distance of the rest point outside, from the centre (m).
        onset: (lo, hi) time of the first move (s). move: (lo, hi) duration of a move (s).
        dwell: (lo, hi) pause at a target (s). rest: (lo, hi) pause at the rest point (s).
    """

    centre: jax.Array | tuple = default_field(CENTRE)
    target_spread: jax.Array | float = 0.1
    rest_dist: jax.Array | tuple = (0.5, 0.7)
    onset: jax.Array | tuple = (0.2, 1.5)
    move: jax.Array | tuple = (0.8, 1.4)
    dwell: jax.Array | tuple = (0.3, 1.0)
    rest: jax.Array | tuple = (0.3, 1.2)


def _min_jerk_profile(u):
    """s, s', s'' of the minimum-jerk blend on u in [0, 1] (derivatives w.r.t. u)."""
    u = jnp.clip(u, 0.0, 1.0)
    inside = (u > 0) & (u < 1)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    return s, jnp.where(inside, ds, 0.0), jnp.where(inside, dds, 0.0)


def min_jerk_reach(key: jax.Array, ts: jax.Array,
                   params: MinJerkReachParams = MinJerkReachParams(), *,
                   num_reaches: int = 3) -> Motion:
    """Alternating minimum-jerk reach-in / withdraw moves (C2, finite jerk).

    The hand rests at a point ``rest_dist`` from the centre (random horizontal direction,
    slightly above), moves to a random target near the centre, dwells, withdraws to the rest
    point, rests, and repeats ``num_reaches`` times (static); then stays at rest.

    Args:
        key: PRNG key. ts: (T,) times (s). params: :class:`MinJerkReachParams`.
        num_reaches: static number of reach-withdraw cycles.

    Returns:
        :class:`Motion` on ``ts``.
    """
    ts = jnp.asarray(ts)
    dt = ts.dtype
    params = cast_params(params, ts)
    n_moves = 2 * num_reaches
    k_dir, k_dist, k_tgt, k_on, k_mv, k_dw, k_rs = jax.random.split(key, 7)
    c = as_vec3(params.centre, ts)
    ang = uniform(k_dir, (), -jnp.pi, jnp.pi, dt)
    direction = jnp.stack([jnp.cos(ang), jnp.sin(ang), jnp.asarray(0.3, dt)])
    direction = direction / jnp.linalg.norm(direction)
    rest_pt = c + uniform(k_dist, (), *params.rest_dist, dt) * direction
    targets = c + params.target_spread * jax.random.normal(k_tgt, (num_reaches, 3), dt)
    # waypoints: rest, t1, rest, t2, rest, ...  -> displacement of each move
    ends = jnp.stack([targets, jnp.broadcast_to(rest_pt, targets.shape)], 1).reshape(n_moves, 3)
    begins = jnp.concatenate([rest_pt[None], ends[:-1]], 0)
    deltas = ends - begins
    durs = uniform(k_mv, (n_moves,), *params.move, dt)
    pauses = jnp.stack([uniform(k_dw, (num_reaches,), *params.dwell, dt),
                        uniform(k_rs, (num_reaches,), *params.rest, dt)], 1).reshape(n_moves)
    onset = uniform(k_on, (), *params.onset, dt)
    starts = onset + jnp.concatenate([jnp.zeros((1,), dt), jnp.cumsum(durs + pauses)[:-1]])
    u = (ts[:, None] - starts[None, :]) / durs[None, :]  # (T, n_moves)
    s, ds, dds = _min_jerk_profile(u)
    p = rest_pt + mm(s, deltas)
    v = mm(ds / durs, deltas)
    a = mm(dds / durs**2, deltas)
    return Motion(p, v, a)


# ------------------------------------------------------------------ periodic motions
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SinusoidalParams:
    """Independent sinusoid per axis (all traced leaves).

    Attributes:
        centre: (3,) mean position (m). amp: (lo, hi) amplitude per axis (m).
        freq: (lo, hi) frequency per axis (Hz).
    """

    centre: jax.Array | tuple = default_field(CENTRE)
    amp: jax.Array | tuple = (0.05, 0.25)
    freq: jax.Array | tuple = (0.1, 0.6)


def sinusoidal(key: jax.Array, ts: jax.Array, params: SinusoidalParams = SinusoidalParams()
               ) -> Motion:
    """``p_i(t) = c_i + A_i sin(2 pi f_i t + phi_i)`` per axis, random A, f, phi (C-infinity)."""
    ts = jnp.asarray(ts)
    dt = ts.dtype
    params = cast_params(params, ts)
    ka, kf, kp = jax.random.split(key, 3)
    amp = uniform(ka, (3,), *params.amp, dt)
    w = 2 * jnp.pi * uniform(kf, (3,), *params.freq, dt)
    phi = uniform(kp, (3,), 0.0, 2 * jnp.pi, dt)
    arg = w * ts[:, None] + phi
    c = as_vec3(params.centre, ts)
    return Motion(c + amp * jnp.sin(arg), amp * w * jnp.cos(arg), -amp * w * w * jnp.sin(arg))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CircularParams:
    """Uniform circular motion in a random plane (all traced leaves).

    Attributes:
        centre: (3,) mean circle centre (m). spread: std of the circle centre about it (m).
        radius: (lo, hi) radius (m). omega: (lo, hi) angular speed (rad/s), random sign.
    """

    centre: jax.Array | tuple = default_field(CENTRE)
    spread: jax.Array | float = 0.05
    radius: jax.Array | tuple = (0.1, 0.3)
    omega: jax.Array | tuple = (0.5, 2.5)


def circular(key: jax.Array, ts: jax.Array, params: CircularParams = CircularParams()) -> Motion:
    """Circle ``c + r (cos(w t + phi) e1 + sin(w t + phi) e2)`` in a random plane (C-infinity)."""
    ts = jnp.asarray(ts)
    dt = ts.dtype
    params = cast_params(params, ts)
    kc, kn, kr, kw, ks, kp = jax.random.split(key, 6)
    c = as_vec3(params.centre, ts) + params.spread * jax.random.normal(kc, (3,), dt)
    basis, _ = jnp.linalg.qr(jax.random.normal(kn, (3, 3), dt))
    e1, e2 = basis[:, 0], basis[:, 1]
    r = uniform(kr, (), *params.radius, dt)
    w = uniform(kw, (), *params.omega, dt) * jnp.where(jax.random.bernoulli(ks), 1.0, -1.0)
    arg = (w * ts + uniform(kp, (), 0.0, 2 * jnp.pi, dt))[:, None]
    cs, sn = jnp.cos(arg), jnp.sin(arg)
    p = c + r * (cs * e1 + sn * e2)
    v = r * w * (-sn * e1 + cs * e2)
    return Motion(p, v, -(w * w) * (p - c))


# ------------------------------------------------------------------ random smooth
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RandomSmoothParams:
    """Gaussian-process-like smooth motion (all traced leaves).

    Attributes:
        centre: (3,) mean position (m). std: marginal position std per axis (m).
        length_s: time scale of the squared-exponential kernel (s).
    """

    centre: jax.Array | tuple = default_field(CENTRE)
    std: jax.Array | float = 0.15
    length_s: jax.Array | float = 1.0


def random_smooth(key: jax.Array, ts: jax.Array,
                  params: RandomSmoothParams = RandomSmoothParams(), *,
                  num_modes: int = 32) -> Motion:
    """Random Fourier features of a squared-exponential GP, per axis (C-infinity).

    ``p(t) = c + std sqrt(2/M) sum_m w_m cos(omega_m t + b_m)`` with ``omega ~ N(0, 1/length^2)``,
    ``b ~ U(0, 2 pi)``, ``w ~ N(0, 1)``, ``M = num_modes`` (static), independently per axis; as
    M grows this tends to a GP with kernel ``std^2 exp(-dt^2 / (2 length^2))`` (Rahimi & Recht).
    """
    ts = jnp.asarray(ts)
    dt = ts.dtype
    params = cast_params(params, ts)
    kw, kb, ka = jax.random.split(key, 3)
    omega = jax.random.normal(kw, (num_modes, 3), dt) / params.length_s
    phase = uniform(kb, (num_modes, 3), 0.0, 2 * jnp.pi, dt)
    amp = params.std * jnp.sqrt(2.0 / num_modes) * jax.random.normal(ka, (num_modes, 3), dt)
    arg = omega[None] * ts[:, None, None] + phase[None]  # (T, M, 3)
    c = as_vec3(params.centre, ts)
    p = c + jnp.sum(amp * jnp.cos(arg), 1)
    v = -jnp.sum(amp * omega * jnp.sin(arg), 1)
    a = -jnp.sum(amp * omega**2 * jnp.cos(arg), 1)
    return Motion(p, v, a)


MODELS: dict[str, tuple[Callable, type]] = {
    "piecewise_ca": (piecewise_ca, PiecewiseCAParams),
    "min_jerk_reach": (min_jerk_reach, MinJerkReachParams),
    "sinusoidal": (sinusoidal, SinusoidalParams),
    "circular": (circular, CircularParams),
    "random_smooth": (random_smooth, RandomSmoothParams),
}


def sample(name: str, key: jax.Array, ts: jax.Array, params=None) -> Motion:
    """Sample the motion model called ``name`` (a key of :data:`MODELS`) with default params.

    Raises:
        ValueError: on the host, if ``name`` is not a known model.
    """
    if name not in MODELS:
        raise ValueError(f"unknown motion model {name!r}; known: {sorted(MODELS)}")
    fn, cls = MODELS[name]
    return fn(key, ts, cls() if params is None else params)


# ------------------------------------------------------------------ crossing sampler
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CrossingParams:
    """Straight constant-acceleration crossing (all traced leaves).

    Attributes:
        speed: (lo, hi) speed at the crossing time (m/s).
        vertical: scale of the vertical component of the random direction (0 = horizontal).
        acc_std: std of each acceleration component (m/s^2).
    """

    speed: jax.Array | tuple = (0.2, 0.8)
    vertical: jax.Array | float = 0.3
    acc_std: jax.Array | float = 0.2


def crossing(key: jax.Array, point: jax.Array, t_cross: jax.Array, ts: jax.Array,
             params=None, *, model: str = "line") -> Motion:
    """An obstacle that is at ``point`` at time ``t_cross`` (e.g. on the robot's planned path).

    ``model="line"`` (default): a straight constant-acceleration pass through ``point`` with a
    random direction (mostly horizontal) and speed (:class:`CrossingParams`):
    ``p(t) = point + v (t - t_cross) + a (t - t_cross)^2 / 2``.
    Any other name of :data:`MODELS`: that model sampled with ``key`` and translated so that its
    position at ``t_cross`` is ``point`` (translation keeps its velocities and accelerations;
    for ``min_jerk_reach``, choose ``t_cross`` during a dwell to make it a reach *to* the point).

    Args:
        key: PRNG key. point: (3,) crossing point (m). t_cross: crossing time (s), traced.
        ts: (T,) times (s). params: the model's params (default: its defaults).
        model: static name, ``"line"`` or a key of :data:`MODELS`.

    Returns:
        :class:`Motion` on ``ts`` with ``p(t_cross) == point``.

    Raises:
        ValueError: on the host, for an unknown ``model``.
    """
    ts = jnp.asarray(ts)
    point = jnp.asarray(point, ts.dtype)
    t_cross = jnp.asarray(t_cross, ts.dtype)
    if model == "line":
        params = cast_params(CrossingParams() if params is None else params, ts)
        kd, ks, ka = jax.random.split(key, 3)
        d = jax.random.normal(kd, (3,), ts.dtype) * jnp.array([1.0, 1.0, 0.0], ts.dtype)
        d = d + jnp.array([0.0, 0.0, 1.0], ts.dtype) * params.vertical * jax.random.normal(
            jax.random.fold_in(kd, 1), (), ts.dtype)
        d = d / jnp.linalg.norm(d)
        vel = uniform(ks, (), *params.speed, ts.dtype) * d
        acc = params.acc_std * jax.random.normal(ka, (3,), ts.dtype)
        tau = (ts - t_cross)[:, None]
        return Motion(point + vel * tau + 0.5 * acc * tau * tau, vel + acc * tau,
                      jnp.broadcast_to(acc, (ts.shape[0], 3)))
    if model not in MODELS:
        raise ValueError(f"unknown crossing model {model!r}; known: 'line', {sorted(MODELS)}")
    m = sample(model, key, jnp.concatenate([ts, t_cross[None]]), params)
    shift = point - m.p[-1]
    return Motion(m.p[:-1] + shift, m.v[:-1], m.a[:-1])
