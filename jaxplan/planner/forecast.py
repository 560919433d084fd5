"""Predicted obstacles over the re-planning horizon: :class:`Forecast` and :func:`make_forecast`.

A forecast is a set of spheres whose centres and position uncertainty are given on a time grid
(absolute times from the plan's start). The evaluation takes every obstacle at its forecast
position at the same absolute time as the robot's sample (linear interpolation, held beyond the
grid's ends) and inflates its radius by ``k_sigma * sigma(t)`` (the chance constraint, see
``docs/design.md``, "The re-planning problem").

``sigma(t)`` is the square root of the *largest eigenvalue* of the forecast position covariance
(:func:`jaxplan.prediction.kalman.position_sigma`, computed once here), so the inflated sphere of
radius ``r + k sigma`` contains the k-sigma ellipsoid around every point of the obstacle --
conservative, unlike ``sqrt(trace / 3)``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan._checks import bad_value, finite, floating_or_int, in_range, is_concrete
from jaxplan.envelope import Obstacles
from jaxplan.prediction import kalman

Array = jax.Array

__all__ = ["Forecast", "make_forecast"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Forecast:
    """Predicted spherical obstacles on a time grid (absolute times from the plan's start).

    Attributes:
        times: ``(G,)`` s, increasing (G >= 1).
        means: ``(O, G, 3)`` predicted centre (m, base frame).
        sigma: ``(O, G)`` m, sqrt of the largest eigenvalue of the position covariance (0 for a
            certain position).
        radius: ``(O,)`` m.
        mask: ``(O,)`` bool, False for padding.
    """

    times: Array
    means: Array
    sigma: Array
    radius: Array
    mask: Array

    @property
    def num(self) -> int:
        return self.radius.shape[-1]

    def at(self, t, k_sigma=0.0) -> Obstacles:
        """The obstacles at absolute times ``t (N,)``: an :class:`Obstacles` with ``(N, O, ...)`` fields.

        Positions and sigma are interpolated linearly in time and held beyond the grid.
        """
        interp = jax.vmap(lambda f: jnp.interp(t, self.times, f), in_axes=-1, out_axes=-1)
        centres = jax.vmap(interp)(self.means)  # (O, N, 3)
        sigma = jax.vmap(lambda s: jnp.interp(t, self.times, s))(self.sigma)  # (O, N)
        centres = jnp.swapaxes(centres, 0, 1)
        radius = (self.radius[:, None] + k_sigma * sigma).T
        mask = jnp.broadcast_to(self.mask, radius.shape)
        return Obstacles(a=centres, b=centres, radius=radius, mask=mask)


def make_forecast(times, means, radius, covs=None, mask=None, dtype=None) -> Forecast:
    """A :class:`Forecast` from host values (e.g. ``jaxplan.prediction.forecast`` per obstacle).

    Args:
        times: ``(G,)`` absolute times from the plan's start (s), finite, strictly increasing.
        means: ``(O, G, 3)`` (or ``(G, 3)`` for one obstacle) predicted centres (m), finite
            (padding too: a masked row is still computed with).
        radius: ``(O,)`` or scalar, m, finite and >= 0.
        covs: optional ``(O, G, 3, 3)`` (or ``(G, 3, 3)``) position covariances (m^2), finite,
            symmetric positive semi-definite; reduced to ``sigma = sqrt(largest eigenvalue)``.
        mask: optional ``(O,)`` bool.
        dtype: float dtype; default that of ``means``.

    Raises:
        ValueError: naming the argument: shapes that do not fit, a non-real dtype, non-finite
            values (where concrete), times not strictly increasing, negative radii, covariances
            that are not positive semi-definite.
    """
    for name, v in (("times", times), ("means", means), ("radius", radius), ("covs", covs)):
        if v is not None:
            floating_or_int(f"forecast {name}", v)
    means = jnp.asarray(means, dtype)
    if means.ndim == 2:
        means = means[None]
        covs = None if covs is None else jnp.asarray(covs)[None]
    dtype = means.dtype
    times = jnp.asarray(times, dtype)
    if means.ndim != 3 or means.shape[-1] != 3 or times.ndim != 1 or means.shape[1] != times.shape[0]:
        raise ValueError(f"forecast means must have shape (O, G, 3) with G = len(times) and times of "
                         f"shape (G,); got means of shape {means.shape}, times of shape {times.shape}")
    num_o, num_g = means.shape[:2]
    if num_g < 1 or (is_concrete(times) and np.any(np.diff(np.asarray(times)) <= 0)):
        raise bad_value("forecast times", times, "a non-empty, strictly increasing (G,) array (s)")
    finite("forecast times", times)
    finite("forecast means", means, allowed="finite (m; padding too)")
    if np.ndim(radius) not in (0, 1) or np.size(radius) not in (1, num_o):
        raise ValueError(f"forecast radius must be a scalar or of shape ({num_o},), got shape "
                         f"{np.shape(radius)}")
    radius = jnp.broadcast_to(jnp.asarray(radius, dtype), (num_o,))
    in_range("forecast radius", radius, 0.0, unit="m")
    sigma = jnp.zeros((num_o, num_g), dtype) if covs is None else _sigma(covs, num_o, num_g, dtype)
    mask = jnp.ones((num_o,), bool) if mask is None else jnp.asarray(mask, bool)
    if mask.shape != (num_o,):
        raise ValueError(f"forecast mask must have shape ({num_o},), got {mask.shape}")
    return Forecast(times=times, means=means, sigma=sigma, radius=radius, mask=mask)


def _sigma(covs, num_o: int, num_g: int, dtype) -> Array:
    """``sqrt`` of the largest eigenvalue of each checked covariance ``(O, G, 3, 3)`` -> ``(O, G)``."""
    covs = jnp.asarray(covs, dtype)
    if covs.shape != (num_o, num_g, 3, 3):
        raise ValueError(f"forecast covs must have shape {(num_o, num_g, 3, 3)}, got {covs.shape}")
    finite("forecast covs", covs, allowed="finite (m^2)")
    if is_concrete(covs) and covs.size:
        c = np.asarray(covs, float)
        scale = max(float(np.max(np.abs(c))), 1e-300)
        asym = float(np.max(np.abs(c - np.swapaxes(c, -1, -2))))
        low = float(np.min(np.linalg.eigvalsh(0.5 * (c + np.swapaxes(c, -1, -2)))))
        if asym > 1e-6 * scale or low < -1e-6 * scale:
            raise ValueError(f"forecast covs must be symmetric positive semi-definite (m^2), got "
                             f"asymmetry {asym:.3g} and smallest eigenvalue {low:.3g}")
    return kalman.position_sigma(covs)
