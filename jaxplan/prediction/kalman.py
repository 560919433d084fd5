"""Constant-acceleration Kalman filter for obstacle positions (the paper's section 3.1, eqs. 2-8).

State order (9,): position p (3), velocity v (3), acceleration a (3), in the robot base frame,
SI units (m, m/s, m/s^2). The camera measures position only, ``H = [I 0 0]`` (eq. 4).

Reading of the paper (docs/design.md, "Reading the paper"):

* eq. (3) prints a 2x3 block matrix; the intended transition is the 9x9 constant-acceleration
  matrix ``F(dt) = [[I, dt I, dt^2/2 I], [0, I, dt I], [0, 0, I]]``.
* eq. (7) adds the process noise ``w`` to the *estimate*; the intended filter adds it only
  through ``Q`` in the covariance prediction, which is what :func:`kf_predict` does.
* eq. (8) writes the covariance update as ``(I - K H) P``; we use the Joseph form
  ``(I - K H) P (I - K H)^T + K R K^T`` (same value in exact arithmetic, stays symmetric positive
  definite in float32). filterpy's ``KalmanFilter.update`` uses the same form.

Process noise: continuous white-noise jerk with power spectral density ``jerk_std^2`` per axis,
integrated exactly over ``dt`` (:func:`process_noise`; ``F(t)``, ``Q(t)`` and the forecasts live in
:mod:`jaxplan.prediction.forecasting`, re-exported here: ``kalman.forecast`` etc. keep working).

Everything here is pure and jittable; the model is a pytree whose numbers (dt, noise stds) are
traced leaves, so it vmaps over obstacles, scenarios and noise settings. Invalid model numbers
inside traced code (dt <= 0, non-positive jerk noise) give NaN matrices instead of raising; the
host constructor :func:`ca_model` raises ``ValueError``.

Bad measurements never reach the state (traced rules, :func:`measurement_ok`):

* a measurement ``z`` with any non-finite component, or a covariance ``R`` that is not finite,
  symmetric (to rounding) and positive definite, is a *missed frame*: predict only;
* the innovation gate: a measurement whose normalised innovation squared ``y^T S^-1 y``
  (:func:`innovation_nis`; chi-square, 3 dof) exceeds :data:`GATE_CHI2` = 100 (10 sigma) is
  rejected (predict only; docs/design.md, "The real-time loop", says how often ordinary frames
  reach it). :func:`track_step` counts rejections (``TrackState.gated``) and restarts the track
  at the measurement after
  :data:`RESTART_AFTER` in a row (a real jump). :func:`kf_update` / :func:`kf_filter` gate
  too, without restart; ``gate=jnp.inf`` switches the gate off.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxplan import _checks
from jaxplan._precision import mm
from jaxplan._pytree import concrete_or_none
from jaxplan.prediction import forecasting
from jaxplan.prediction.forecasting import (  # re-exported: kalman.forecast etc. keep working
    _DIM,
    _sym,
    damped_forecast,
    damped_transition,
    forecast,
    forecast_state,
    position_sigma,
    process_noise,
    transition,
)

__all__ = [
    "CAModel", "ca_model", "kf_predict", "kf_update", "kf_filter", "kf_init", "kf_track",
    "TrackState", "track_init", "track_step", "measurement_ok", "innovation_nis",
    "GATE_CHI2", "RESTART_AFTER",
    *forecasting.__all__,
]

#: the innovation gate: a measurement whose normalised innovation squared (3 dof) is above this
#: is rejected: a 10-sigma innovation, the chi-square(3) quantile 1 - 1.6e-21. Not the 1 - 1e-6
#: quantile (30.66): the loop's model (jerk_std 2) under-covers sampled manoeuvres, whose
#: ordinary frames reached 82.8 (docs/design.md, "The real-time loop")
GATE_CHI2 = 100.0

#: gated measurements in a row after which :func:`track_step` restarts at the measurement (1/6 s)
RESTART_AFTER = 5


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CAModel:
    """Constant-acceleration model of one obstacle (all fields are traced leaves).

    Attributes:
        dt: filter step (s), > 0 (the camera period, 1/30 s by default in experiments).
        jerk_std: sqrt of the white-noise jerk PSD per axis (m s^-2.5), > 0.
        meas_std: camera position noise std (m), scalar or (3,) per axis, > 0.

    Properties ``F`` (9, 9), ``Q`` (9, 9), ``H`` (3, 9), ``R`` (3, 3) are computed from the leaves,
    so one source of truth exists and a vmapped model gives batched matrices. Build it with
    :func:`ca_model` (which checks the numbers on the host).
    """

    dt: jax.Array
    jerk_std: jax.Array
    meas_std: jax.Array

    @property
    def F(self) -> jax.Array:  # noqa: N802 (the paper's name)
        """State transition (9, 9) over ``dt``; NaN if ``dt <= 0``."""
        return jnp.where(self.dt > 0, transition(self.dt), jnp.nan)

    @property
    def Q(self) -> jax.Array:  # noqa: N802
        """Process noise (9, 9) over ``dt``; NaN if ``dt <= 0`` or ``jerk_std <= 0``."""
        return jnp.where(self.dt > 0, process_noise(self.dt, self.jerk_std), jnp.nan)

    @property
    def H(self) -> jax.Array:  # noqa: N802
        """Measurement matrix (3, 9): the camera sees position only (eq. 4)."""
        dtype = jnp.result_type(self.dt, self.meas_std)
        return jnp.eye(_DIM, 3 * _DIM, dtype=dtype)

    @property
    def R(self) -> jax.Array:  # noqa: N802
        """Measurement noise (3, 3) = diag(meas_std^2); NaN if any std <= 0."""
        s = jnp.broadcast_to(jnp.asarray(self.meas_std), (_DIM,))
        return jnp.where(jnp.all(s > 0), jnp.diag(s * s), jnp.nan)


def ca_model(dt, *, jerk_std, meas_std) -> CAModel:
    """Build a :class:`CAModel`, checking concrete numbers on the host.

    Args:
        dt: filter step (s), > 0.
        jerk_std: sqrt of the white-noise jerk PSD (m s^-2.5), > 0.
        meas_std: camera noise std (m), scalar or (3,), > 0.

    Raises:
        ValueError: if ``dt``, ``jerk_std`` or ``meas_std`` does not hold real numbers (bool,
            complex, string dtypes), ``meas_std`` is not a scalar or (3,) (the others not
            scalars), or a concrete (non-traced) one is not finite and > 0 (NaN, inf, 0 and
            negative values are rejected). Traced values are not checked; invalid ones give NaN
            matrices (see :class:`CAModel`).
    """
    for name, val, shapes, unit in (("dt", dt, ((),), "s"), ("jerk_std", jerk_std, ((),), "m s^-2.5"),
                                    ("meas_std", meas_std, ((), (3,)), "m")):
        shape = jnp.shape(val)
        if shape not in shapes:
            raise ValueError(f"ca_model: {name} must have shape {' or '.join(map(str, shapes))}, "
                             f"got {shape}")
        _checks.floating_or_int(f"ca_model: {name}", val)
        if concrete_or_none(val) is not None:
            _checks.in_range(f"ca_model: {name}", val, lo=0, lo_open=True, unit=unit)
    return CAModel(dt=jnp.asarray(dt), jerk_std=jnp.asarray(jerk_std),
                   meas_std=jnp.asarray(meas_std))


def kf_predict(model: CAModel, x: jax.Array, P: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Time update, eq. (7) as intended: ``x = F x``, ``P = F P F^T + Q``.

    Args:
        model: the constant-acceleration model (its ``dt`` is the step).
        x: state (9,). P: covariance (9, 9).

    Returns:
        ``(x, P)`` predicted one step ``dt`` ahead.
    """
    F = model.F
    return mm(F, x), _sym(mm(mm(F, P), F.T) + model.Q)


def measurement_ok(z: jax.Array, R: jax.Array) -> jax.Array:
    """Whether a measurement may update a filter: ``z`` (3,) finite and ``R`` (3, 3) finite,
    symmetric (to ``100 eps`` of its largest entry) and positive definite (a Cholesky factor
    exists with a positive diagonal). False = a missed frame. Traced: a () bool."""
    finite = jnp.all(jnp.isfinite(z)) & jnp.all(jnp.isfinite(R))
    eye = jnp.eye(_DIM, dtype=R.dtype)
    R0 = jnp.where(finite, R, eye)
    scale = jnp.max(jnp.abs(R0))
    sym = jnp.max(jnp.abs(R0 - R0.T)) <= 100 * jnp.finfo(R0.dtype).eps * scale
    L = jnp.linalg.cholesky(jnp.where(sym, _sym(R0), eye))
    pd = jnp.all(jnp.isfinite(L)) & jnp.all(jnp.diagonal(L) > 0)
    return finite & sym & pd


def _update(model: CAModel, x, P, z, R, gate):
    """The gated Joseph update: ``(x, P, ok, accepted, nis)``; the prior where not accepted."""
    H = model.H
    ok = measurement_ok(z, R)
    R = jnp.where(ok, R, jnp.eye(_DIM, dtype=R.dtype))  # double-where: nothing bad enters
    z_safe = jnp.where(ok, z, mm(H, x))
    S = mm(mm(H, P), H.T) + R
    K = jnp.linalg.solve(S, mm(H, P)).T  # P H^T S^-1, S and P symmetric
    y = z_safe - mm(H, x)
    nis = mm(y, jnp.linalg.solve(S, y))
    accepted = ok & ~(nis > gate)  # NaN nis = a NaN prior: passed on (loud), never hidden
    x_post = x + mm(K, y)
    ikh = jnp.eye(P.shape[0], dtype=P.dtype) - mm(K, H)
    P_post = _sym(mm(mm(ikh, P), ikh.T) + mm(mm(K, R), K.T))
    return jnp.where(accepted, x_post, x), jnp.where(accepted, P_post, P), ok, accepted, nis


def innovation_nis(model: CAModel, x: jax.Array, P: jax.Array, z: jax.Array,
                   R: jax.Array | None = None) -> jax.Array:
    """Normalised innovation squared ``y^T S^-1 y`` of ``z`` against the prior ``(x, P)``.

    Chi-square with 3 dof for a consistent filter; what the gate (:data:`GATE_CHI2`) compares.
    NaN-free: a missed frame (:func:`measurement_ok` False) gives 0.
    """
    R = model.R if R is None else R
    return _update(model, x, P, z, R, jnp.inf)[4]


def kf_update(model: CAModel, x: jax.Array, P: jax.Array, z: jax.Array,
              R: jax.Array | None = None, *, gate=GATE_CHI2) -> tuple[jax.Array, jax.Array]:
    """Measurement update, eq. (8), Joseph form, with the innovation gate.

    Args:
        model: the model (gives ``H`` and, unless ``R`` is passed, ``R``).
        x: prior state (9,). P: prior covariance (9, 9).
        z: measured position (3,) (m); any non-finite component = missed frame (the prior).
        R: optional measurement covariance (3, 3) for this frame (e.g. the camera's
            depth-dependent one, :func:`jaxplan.prediction.camera.measurement_cov`); one that is
            not finite, symmetric and positive definite makes the frame a missed one.
        gate: reject (return the prior) where the normalised innovation squared exceeds this
            (default :data:`GATE_CHI2`; ``jnp.inf`` = no gate). Traced.

    Returns:
        ``(x, P)`` posterior (the prior for a missed or gated frame).
    """
    R = model.R if R is None else R
    x, P, _, _, _ = _update(model, x, P, z, R, gate)
    return x, P


def _check_sequence(zs, name: str) -> None:
    if jnp.ndim(zs) != 2 or jnp.shape(zs)[-1] != _DIM:
        raise ValueError(f"{name}: measurements must have shape (T, 3), got {jnp.shape(zs)}")
    if jnp.shape(zs)[0] == 0:
        raise ValueError(f"{name}: measurement sequence is empty")
    arr = concrete_or_none(zs)
    if arr is not None and not np.any(np.all(np.isfinite(arr), axis=-1)):
        raise ValueError(f"{name}: every measurement is NaN (no frame to filter on); "
                         "at least one finite (3,) row is needed")


def kf_filter(model: CAModel, x0: jax.Array, P0: jax.Array, zs: jax.Array,
              Rs: jax.Array | None = None, *, gate=GATE_CHI2) -> tuple[jax.Array, jax.Array]:
    """Filter a measurement sequence with ``lax.scan``: at each step predict, then update.

    Args:
        model: the model; one step = ``model.dt``.
        x0: state (9,) one step *before* the first measurement. P0: its covariance (9, 9).
        zs: measured positions (T, 3) (m); a non-finite row = missed frame (predict only).
        Rs: optional per-frame covariances (T, 3, 3) (default ``model.R``); a bad one
            (:func:`measurement_ok`) = missed frame.
        gate: of :func:`kf_update`; no restart here (a jump stays gated until the growing
            prediction takes it in): :func:`kf_track` restarts.

    Returns:
        ``xs`` (T, 9) and ``Ps`` (T, 9, 9): posteriors after each frame.

    Raises:
        ValueError: on the host, if ``zs`` is not (T, 3) with T >= 1, or if a concrete ``zs``
            has no finite row. Inside traced code an all-NaN sequence is not flagged here (the
            growing ``Ps`` show it); use :func:`kf_track` for a start flag.
    """
    _check_sequence(zs, "kf_filter")

    def step(carry, inp):
        x, P = carry
        z, R = inp
        x, P = kf_predict(model, x, P)
        x, P = kf_update(model, x, P, z, R, gate=gate)
        return (x, P), (x, P)

    if Rs is None:
        Rs = jnp.broadcast_to(model.R, (zs.shape[0], _DIM, _DIM))
    _, (xs, Ps) = lax.scan(step, (x0, P0), (zs, Rs))
    return xs, Ps


def kf_init(model: CAModel, z: jax.Array, *, vel_std=1.0, acc_std=5.0,
            R: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """Initial state from a single position measurement.

    ``x = [z, 0, 0]``, ``P = blockdiag(R, vel_std^2 I, acc_std^2 I)``: the position is the
    measurement with the camera's covariance, velocity and acceleration are unknown with the given
    prior stds (defaults: 1 m/s and 5 m/s^2, generous for a hand or a carried object). We chose a
    one-frame start (rather than differencing the first 2-3 frames) because differencing noisy
    frames 33 ms apart gives velocity errors of ~sqrt(2) * std / dt, worse than the prior, and the
    filter's covariance stays honest about what it does not know.

    Args:
        model: the model (gives ``R`` if not passed). z: first measurement (3,) (m).
        vel_std: prior velocity std (m/s). acc_std: prior acceleration std (m/s^2).
        R: optional covariance (3, 3) of ``z``.

    Returns:
        ``(x0, P0)`` at the time of ``z``.
    """
    R = model.R if R is None else R
    dtype = jnp.result_type(z, R)
    x0 = jnp.concatenate([z, jnp.zeros(2 * _DIM, dtype)]).astype(dtype)
    P0 = jnp.zeros((3 * _DIM, 3 * _DIM), dtype)
    P0 = P0.at[:_DIM, :_DIM].set(R)
    P0 = P0.at[_DIM:2 * _DIM, _DIM:2 * _DIM].set(jnp.eye(_DIM, dtype=dtype) * vel_std**2)
    P0 = P0.at[2 * _DIM:, 2 * _DIM:].set(jnp.eye(_DIM, dtype=dtype) * acc_std**2)
    return x0, P0


class TrackState(NamedTuple):
    """Per-obstacle tracker state.

    Attributes:
        x: (9,) state; P: (9, 9) covariance (both NaN before the start).
        started: () bool, a valid measurement has started the track.
        gated: () int32, measurements rejected by the innovation gate so far.
        streak: () int32, consecutive gated measurements (0 after an accepted one or a
            restart; a missed frame leaves it unchanged).
    """

    x: jax.Array
    P: jax.Array
    started: jax.Array
    gated: jax.Array = 0
    streak: jax.Array = 0


def track_init(dtype=None) -> TrackState:
    """A tracker that has seen nothing yet (NaN state, ``started`` False, no gated frames)."""
    dtype = dtype or jnp.result_type(float)
    zero = jnp.zeros((), jnp.int32)
    return TrackState(jnp.full((3 * _DIM,), jnp.nan, dtype),
                      jnp.full((3 * _DIM, 3 * _DIM), jnp.nan, dtype), jnp.asarray(False), zero, zero)


def track_step(model: CAModel, state: TrackState, z: jax.Array, R: jax.Array | None = None, *,
               vel_std=1.0, acc_std=5.0, gate=GATE_CHI2,
               restart_after: int = RESTART_AFTER) -> TrackState:
    """One camera frame of :func:`kf_track` (for a real-time loop's ``lax.scan``).

    A measurement is *valid* when :func:`measurement_ok` (finite ``z``; finite, symmetric,
    positive definite ``R``). Not started and ``z`` valid: start with :func:`kf_init`. Started:
    predict, then update; an invalid ``z`` = predict only; a valid one outside the innovation
    gate (normalised innovation squared > ``gate``) = predict only, counted in ``gated`` and
    ``streak``; the ``restart_after``-th consecutive gated one restarts the track at the
    measurement with :func:`kf_init` (the obstacle really jumped). Not started and ``z``
    invalid: stay unstarted (NaN state).

    Args:
        model: the model. state: :class:`TrackState` after the previous frame.
        z: this frame's measurement (3,) (m), NaN if missed. R: optional covariance (3, 3).
        vel_std, acc_std: prior stds of :func:`kf_init`.
        gate: the gate threshold (default :data:`GATE_CHI2`; traced; ``jnp.inf``: no gate).
        restart_after: consecutive gated frames before a restart (static; default
            :data:`RESTART_AFTER`).
    """
    R = model.R if R is None else R
    x, P, started, gated, streak = state
    valid = measurement_ok(z, R)
    R_safe = jnp.where(valid, R, jnp.eye(_DIM, dtype=R.dtype))
    x_new, P_new = kf_init(model, jnp.where(valid, z, 0.0), vel_std=vel_std, acc_std=acc_std,
                           R=R_safe)
    x_run, P_run = kf_predict(model, jnp.where(started, x, 0.0), jnp.where(started, P, 0.0))
    x_run, P_run, _, accepted, _ = _update(model, x_run, P_run, z, R, gate)
    rejected = started & valid & ~accepted
    streak = jnp.where(rejected, streak + 1, jnp.where(started & accepted, 0, streak))
    restart = rejected & (streak >= restart_after)
    start_now = valid & (~started | restart)
    nan = jnp.nan
    x = jnp.where(start_now, x_new, jnp.where(started, x_run, nan))
    P = jnp.where(start_now, P_new, jnp.where(started, P_run, nan))
    return TrackState(x.astype(state.x.dtype), P.astype(state.P.dtype), started | valid,
                      (gated + rejected).astype(jnp.int32),
                      jnp.where(restart, 0, streak).astype(jnp.int32))


def kf_track(model: CAModel, zs: jax.Array, Rs: jax.Array | None = None, *, vel_std=1.0,
             acc_std=5.0, gate=GATE_CHI2) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Track an obstacle from its measurements alone: start at the first valid frame, then filter.

    Frames before the first valid measurement have no estimate (NaN); the first valid one
    starts the filter with :func:`kf_init`; after that each frame is predict + update (invalid
    = predict only, outside the gate = predict only, :data:`RESTART_AFTER` gated in a row =
    restart). A ``lax.scan`` of :func:`track_step`.

    Args:
        model: the model. zs: measurements (T, 3) (m), non-finite rows = missed frames.
        Rs: optional per-frame covariances (T, 3, 3).
        vel_std, acc_std: prior stds of :func:`kf_init`. gate: of :func:`track_step`.

    Returns:
        ``xs`` (T, 9), ``Ps`` (T, 9, 9) (NaN before the start) and ``started`` (T,) bool: whether
        the filter has started at each frame. An all-NaN sequence gives all-NaN output and
        ``started`` all False (and raises ``ValueError`` when ``zs`` is concrete).
    """
    _check_sequence(zs, "kf_track")
    if Rs is None:
        Rs = jnp.broadcast_to(model.R, (zs.shape[0], _DIM, _DIM))

    def step(state, inp):
        state = track_step(model, state, *inp, vel_std=vel_std, acc_std=acc_std, gate=gate)
        return state, state

    _, out = lax.scan(step, track_init(jnp.result_type(zs, Rs)), (zs, Rs))
    return out.x, out.P, out.started
