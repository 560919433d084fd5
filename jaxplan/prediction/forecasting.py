"""The constant-acceleration model over any lead time: transition, process noise and forecasts.

State order (9,): position p (3), velocity v (3), acceleration a (3), SI units (m, m/s, m/s^2),
as in :mod:`jaxplan.prediction.kalman`, which filters with the same matrices.

* :func:`transition` is ``F(t)`` of eq. (3) of the paper, read as the 9x9 constant-acceleration
  matrix ``[[I, t I, t^2/2 I], [0, I, t I], [0, 0, I]]`` (the paper prints a 2x3 block matrix).
* :func:`process_noise` is ``Q(t)`` of continuous white-noise jerk with power spectral density
  ``jerk_std^2`` per axis (units of ``jerk_std``: m s^-2.5), integrated exactly over ``t``::

      Q(t) = jerk_std^2 * [[t^5/20, t^4/8, t^3/6],
                           [t^4/8,  t^3/3, t^2/2],
                           [t^3/6,  t^2/2, t    ]]  (x) I_3

  This is filterpy's ``Q_continuous_white_noise(3, dt, jerk_std**2, block_size=3,
  order_by_dim=False)``. We chose the continuous model (not the piecewise-constant discrete one)
  because it composes: ``F(t2) Q(t1) F(t2)^T + Q(t2) = Q(t1 + t2)``, so a forecast on an
  arbitrary, non-uniform time grid (:func:`forecast`) equals repeated predictions with any step.
* :func:`forecast` / :func:`forecast_state`: the closed-form forecast on any time grid.
* :func:`damped_transition` / :func:`damped_forecast`: a Singer-type damped extrapolation of
  the same filtered state (both decay rates 0 give the paper's constant acceleration).
* :func:`position_sigma`: the worst-direction position std of a forecast covariance (the
  k-sigma radius inflation of the chance-constrained clearance).

Everything is pure and jittable; numbers (times, noise, decay rates) are traced.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxplan._precision import mm

__all__ = [
    "transition",
    "process_noise",
    "forecast",
    "forecast_state",
    "damped_transition",
    "damped_forecast",
    "position_sigma",
]

_DIM = 3


def _sym(P: jax.Array) -> jax.Array:
    return 0.5 * (P + P.T)


def transition(t: jax.Array) -> jax.Array:
    """Constant-acceleration transition ``F(t)`` (9, 9) over a time step ``t`` (s), eq. (3).

    Defined for any real ``t`` (negative ``t`` extrapolates backwards).
    """
    t = jnp.asarray(t)
    one, zero = jnp.ones_like(t), jnp.zeros_like(t)
    a = jnp.stack([
        jnp.stack([one, t, 0.5 * t * t]),
        jnp.stack([zero, one, t]),
        jnp.stack([zero, zero, one]),
    ])
    return jnp.kron(a, jnp.eye(_DIM, dtype=a.dtype))


def process_noise(t: jax.Array, jerk_std: jax.Array) -> jax.Array:
    """Process noise ``Q(t)`` (9, 9) of continuous white-noise jerk (PSD ``jerk_std^2``).

    Args:
        t: time step (s), >= 0. Negative ``t`` gives NaN (no backwards noise).
        jerk_std: square root of the jerk PSD per axis (m s^-2.5), > 0 (NaN otherwise).
    """
    t = jnp.asarray(t)
    q = jnp.asarray(jerk_std) ** 2
    t2, t3 = t * t, t * t * t
    qa = jnp.stack([
        jnp.stack([t3 * t2 / 20.0, t2 * t2 / 8.0, t3 / 6.0]),
        jnp.stack([t2 * t2 / 8.0, t3 / 3.0, t2 / 2.0]),
        jnp.stack([t3 / 6.0, t2 / 2.0, t]),
    ])
    out = q * jnp.kron(qa, jnp.eye(_DIM, dtype=qa.dtype))
    ok = (t >= 0) & (jnp.asarray(jerk_std) > 0)
    return jnp.where(ok, out, jnp.nan)


def _jerk_std(model_or_params) -> jax.Array:
    if hasattr(model_or_params, "jerk_std"):
        return jnp.asarray(model_or_params.jerk_std)
    return jnp.asarray(model_or_params)


def forecast_state(model_or_params, x: jax.Array, P: jax.Array,
                   times: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Full-state forecast: ``F(t) x`` and ``F(t) P F(t)^T + Q(t)`` for each ``t`` in ``times``.

    Args:
        model_or_params: a :class:`~jaxplan.prediction.kalman.CAModel` (only its ``jerk_std``
            is used; the step ``dt`` is irrelevant) or the ``jerk_std`` itself.
        x: state (9,) at time 0. P: its covariance (9, 9).
        times: (n,) lead times (s) >= 0, any spacing (e.g. the plan's sample times minus now).
            Negative times give NaN.

    Returns:
        ``means`` (n, 9) and ``covs`` (n, 9, 9).
    """
    jerk_std = _jerk_std(model_or_params)

    def one(t):
        Ft = transition(t).astype(x.dtype)
        return mm(Ft, x), _sym(mm(mm(Ft, P), Ft.T) + process_noise(t, jerk_std).astype(P.dtype))

    means, covs = jax.vmap(one)(jnp.asarray(times, dtype=x.dtype))
    bad = (jnp.asarray(times) < 0)
    return (jnp.where(bad[:, None], jnp.nan, means), jnp.where(bad[:, None, None], jnp.nan, covs))


def forecast(model_or_params, x: jax.Array, P: jax.Array,
             times: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Position forecast (mean and covariance) on an arbitrary time grid.

    Closed form of the constant-acceleration model: ``mean(t) = p + v t + a t^2 / 2`` and
    ``cov(t)`` = the position block of ``F(t) P F(t)^T + Q(t)``; because the white-jerk ``Q``
    composes (module docstring) this equals repeated
    :func:`jaxplan.prediction.kalman.kf_predict` on any sub-grid.

    Args:
        model_or_params: a :class:`~jaxplan.prediction.kalman.CAModel` or its ``jerk_std``.
        x: state (9,) now. P: covariance (9, 9).
        times: (n,) lead times (s) >= 0 from now (NaN for negative ones).

    Returns:
        ``means`` (n, 3) (m) and ``covs`` (n, 3, 3) (m^2).
    """
    means, covs = forecast_state(model_or_params, x, P, times)
    return means[:, :_DIM], covs[:, :_DIM, :_DIM]


def damped_transition(t: jax.Array, velocity_decay=0.0, accel_decay=0.0) -> jax.Array:
    """Transition ``Phi(t)`` (9, 9) of the damped kinematic model (Singer-type, per axis)::

        dp/dt = v,   dv/dt = a - velocity_decay * v,   da/dt = -accel_decay * a

    i.e. ``expm(A t)`` with ``A = [[0, 1, 0], [0, -lv, 1], [0, 0, -la]]``. With both decay
    rates 0 it is the constant-acceleration :func:`transition` (eq. 3). A positive
    ``accel_decay`` (1/s) makes an estimated acceleration fade (Singer 1970: manoeuvres end), a
    positive ``velocity_decay`` makes the obstacle come to rest (a reaching hand stops): the
    forecast of a noisy, slow or stopping obstacle then stays bounded over a long horizon instead
    of growing like ``a t^2 / 2``. Rates are traced (sweepable); ``t >= 0`` (s).
    """
    t = jnp.asarray(t)
    lv = jnp.asarray(velocity_decay, t.dtype)
    la = jnp.asarray(accel_decay, t.dtype)
    zero, one = jnp.zeros((), t.dtype), jnp.ones((), t.dtype)
    A = jnp.stack([jnp.stack([zero, one, zero]), jnp.stack([zero, -lv, one]), jnp.stack([zero, zero, -la])])
    phi = jax.scipy.linalg.expm(A * t)
    return jnp.kron(phi, jnp.eye(_DIM, dtype=phi.dtype))


def damped_forecast(jerk_std, x: jax.Array, P: jax.Array, times: jax.Array, *,
                    velocity_decay=0.0, accel_decay=0.0, hold_braking=False) -> tuple[jax.Array, jax.Array]:
    """Position forecast of the filtered CA state under :func:`damped_transition`.

    The filter itself stays the paper's constant-acceleration KF (eqs. 3-8); only the
    extrapolation damps. Mean ``Phi(t) x``; covariance ``Phi(t) P Phi(t)^T + Q(t)`` with the
    undamped white-jerk ``Q`` (conservative: damping only shrinks the noise a forecast gathers).
    With both rates 0 and ``hold_braking`` off this equals :func:`forecast`.

    ``hold_braking`` (traced bool): a braking obstacle comes to rest. From the first lead time
    (of ``times``, taken in order) at which the forecast velocity points against the current one
    (``v(t) . v(0) < 0``), the mean is held where it is at that time. Without it, the acceleration
    the filter estimates while an obstacle brakes (a hand stopping at the end of a reach, ~2 m/s^2)
    extrapolates into a motion back the way it came: a withdrawn hand is forecast to come back in
    by ``a / (velocity_decay * accel_decay)``, tens of centimetres. The covariance is unchanged.

    Args:
        jerk_std: the process noise (m s^-2.5). x: (9,) state. P: (9, 9).
        times: (n,) lead times (s) >= 0 (NaN for negative ones), increasing.
        velocity_decay, accel_decay: rates (1/s), >= 0, traced.
        hold_braking: bool (traced).

    Returns:
        ``means`` (n, 3) (m) and ``covs`` (n, 3, 3) (m^2).
    """
    jerk_std = _jerk_std(jerk_std)

    def one(t):
        Ft = damped_transition(t, velocity_decay, accel_decay).astype(x.dtype)
        return mm(Ft, x), _sym(mm(mm(Ft, P), Ft.T) + process_noise(t, jerk_std).astype(P.dtype))

    times = jnp.asarray(times, dtype=x.dtype)
    means, covs = jax.vmap(one)(jnp.maximum(times, 0.0))
    reversed_ = mm(means[:, _DIM:2 * _DIM], x[_DIM:2 * _DIM]) < 0  # (n,)
    first = jnp.argmax(reversed_)
    held = jnp.where((jnp.arange(times.shape[0]) >= first)[:, None] & jnp.any(reversed_),
                     means[first, :_DIM], means[:, :_DIM])
    means = means.at[:, :_DIM].set(jnp.where(jnp.asarray(hold_braking), held, means[:, :_DIM]))
    bad = times < 0
    means = jnp.where(bad[:, None], jnp.nan, means)[:, :_DIM]
    covs = jnp.where(bad[:, None, None], jnp.nan, covs)[:, :_DIM, :_DIM]
    return means, covs


def position_sigma(covs: jax.Array) -> jax.Array:
    """Worst-direction position standard deviation of covariances ``(..., 3, 3)`` (m^2) -> ``(...)`` m.

    ``sqrt`` of the largest eigenvalue of the symmetrised covariance (0 where it is not positive):
    the radius inflation of the chance-constrained clearance is ``k_sigma`` times this.
    """
    sym = 0.5 * (covs + jnp.swapaxes(covs, -1, -2))
    return jnp.sqrt(jnp.maximum(jnp.linalg.eigvalsh(sym)[..., -1], 0.0))
