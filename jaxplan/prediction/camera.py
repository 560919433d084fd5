"""Kinect-like depth camera: obstacle position measurements with depth-dependent noise.

Noise model (Kinect v1, structured light), per measurement, in the camera frame (x, y lateral,
z = optical axis = depth), independent Gaussian components:

* axial std ``sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2`` m and lateral std
  ``sigma_L(z) = 0.8 px * z / 585 px`` m: Nguyen, Izadi & Lovell, "Modeling Kinect sensor noise
  for improved 3D reconstruction and tracking", 3DIMPVT 2012 (fits for surfaces within 60 deg of
  fronto-parallel; 585 px = the Kinect v1 depth focal length). Khoshelham & Oude Elberink,
  Sensors 12:1437 (2012), report the same quadratic growth (about 4 cm at 5 m).
* plus ``centroid_std`` (default 5 mm) in quadrature on every axis: **our assumption**, not from
  those papers, for the jitter of segmenting the obstacle and taking its centroid (the papers
  model single pixels; the paper we reproduce says Kinect positions are "not accurate enough").
* valid range 0.5 m to 4.5 m depth (Kinect v1 specification); outside it, or behind the
  camera, the frame is NaN.
* dropouts: each frame is lost (NaN) with probability ``dropout_prob`` (default 0.05,
  our assumption for occlusion and segmentation failures), independently.
* latency: the frame at time t shows the obstacle at ``t - latency_s``, rounded to whole frames
  (default 0); the first frames, before anything was seen, are NaN.
* rate: 30 Hz (Kinect v1 depth stream).

Default pose: at (1.6, 0, 0.9) m in the robot base frame, looking at (0.4, 0, 0.35) m (the
paper does not give the pose; this puts the workspace at 1.1-1.5 m depth).

All functions are pure and jittable; :class:`Camera` is a pytree of traced leaves; build it with
:func:`kinect`, which checks the numbers on the host.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan._checks import bad_value, finite, floating_or_int, in_range, shape_is
from jaxplan._precision import mm

__all__ = ["Camera", "kinect", "frame_times", "noise_std", "measurement_cov",
           "measurement_covs", "measure"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Camera:
    """A depth camera (all fields traced leaves; see the module docstring for the numbers).

    Attributes:
        position: (3,) camera centre in the robot base frame (m).
        R_world_cam: (3, 3) rotation; columns = camera x, y, z (optical axis) in the world.
        rate_hz: frame rate (Hz). latency_s: delay of each frame (s), >= 0.
        dropout_prob: probability a frame is lost, in [0, 1).
        axial_c0, axial_c1, axial_z0: ``sigma_z = c0 + c1 (z - z0)^2`` (m, 1/m, m).
        lateral_px, focal_px: ``sigma_L = lateral_px * z / focal_px`` (px, px).
        centroid_std: extra isotropic std (m). min_depth, max_depth: valid depth range (m).
    """

    position: jax.Array
    R_world_cam: jax.Array
    rate_hz: jax.Array
    latency_s: jax.Array
    dropout_prob: jax.Array
    axial_c0: jax.Array
    axial_c1: jax.Array
    axial_z0: jax.Array
    lateral_px: jax.Array
    focal_px: jax.Array
    centroid_std: jax.Array
    min_depth: jax.Array
    max_depth: jax.Array


def _look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    z = target - position
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], 1)


def kinect(position=(1.6, 0.0, 0.9), target=(0.4, 0.0, 0.35), *, rate_hz=30.0, latency_s=0.0,
           dropout_prob=0.05, centroid_std=0.005, axial_c0=0.0012, axial_c1=0.0019,
           axial_z0=0.4, lateral_px=0.8, focal_px=585.0, min_depth=0.5, max_depth=4.5,
           dtype=None) -> Camera:
    """A Kinect-v1-like camera at ``position`` looking at ``target`` (host constructor).

    Raises:
        ValueError: naming the argument (``kinect: <name> must be ...``): ``position`` or
            ``target`` not a finite 3-vector (m) or ``position == target``; a number that is not
            a finite real scalar; ``rate_hz <= 0``, ``latency_s < 0``, ``dropout_prob`` not in
            [0, 1), a negative noise coefficient, ``focal_px <= 0`` or not
            ``0 <= min_depth < max_depth``.
    """
    for name, v in (("position", position), ("target", target)):
        floating_or_int(f"kinect: {name}", v)
        shape_is(f"kinect: {name}", v, (3,))
        finite(f"kinect: {name}", v, allowed="finite (m)")
    position, target = np.asarray(position, float), np.asarray(target, float)
    if not np.linalg.norm(target - position) > 0:
        raise bad_value("kinect: target", target, "a point other than position")
    rules = {  # name: (value, lower bound, lower bound open, upper bound (open), unit)
        "rate_hz": (rate_hz, 0.0, True, None, "Hz"), "latency_s": (latency_s, 0.0, False, None, "s"),
        "dropout_prob": (dropout_prob, 0.0, False, 1.0, "a probability"),
        "centroid_std": (centroid_std, 0.0, False, None, "m"), "axial_c0": (axial_c0, 0.0, False, None, "m"),
        "axial_c1": (axial_c1, 0.0, False, None, "1/m"), "axial_z0": (axial_z0, None, False, None, "m"),
        "lateral_px": (lateral_px, 0.0, False, None, "px"), "focal_px": (focal_px, 0.0, True, None, "px"),
        "min_depth": (min_depth, 0.0, False, None, "m"), "max_depth": (max_depth, min_depth, True, None, "m"),
    }
    for name, (val, lo, lo_open, hi, unit) in rules.items():
        _number(f"kinect: {name}", val, lo, lo_open, hi, unit + (", > min_depth" if name == "max_depth" else ""))
    dt = dtype or jnp.result_type(float)
    f = lambda v: jnp.asarray(v, dt)  # noqa: E731
    return Camera(f(position), f(_look_at(position, target)), f(rate_hz), f(latency_s),
                  f(dropout_prob), f(axial_c0), f(axial_c1), f(axial_z0), f(lateral_px),
                  f(focal_px), f(centroid_std), f(min_depth), f(max_depth))


def _number(name: str, v, lo, lo_open: bool, hi=None, unit: str = "") -> None:
    """A finite real scalar within ``lo`` (open as flagged) and ``hi`` (open)."""
    if isinstance(v, (bool, np.bool_)) or np.ndim(v) != 0:
        raise bad_value(name, v, "a real scalar")
    floating_or_int(name, v)
    in_range(name, v, lo, hi, lo_open=lo_open, hi_open=True, unit=unit)


def _check_pair(name: str, pair, lo, lo_open: bool, hi, unit: str) -> None:
    """A ``(lo, hi)`` range of two finite reals, ``lo <= hi``, within the bounds given (hi open)."""
    if isinstance(pair, (str, bytes)) or np.shape(pair) != (2,):
        raise bad_value(name, pair, f"a (lo, hi) pair ({unit})")
    floating_or_int(name, pair)
    in_range(name, pair, lo, hi, lo_open=lo_open, hi_open=True, unit=unit)
    if not pair[0] <= pair[1]:
        raise bad_value(name, tuple(pair), f"a (lo, hi) pair with lo <= hi ({unit})")


def frame_times(duration: float, rate_hz: float = 30.0) -> np.ndarray:
    """Frame times ``k / rate_hz`` for ``k = 0 .. round(duration * rate_hz) - 1`` (host, numpy).

    Raises:
        ValueError: if ``duration`` (s) or ``rate_hz`` (Hz) is not finite and > 0.
    """
    in_range("frame_times: duration", duration, 0.0, lo_open=True, unit="s")
    in_range("frame_times: rate_hz", rate_hz, 0.0, lo_open=True, unit="Hz")
    return np.arange(int(round(duration * rate_hz))) / rate_hz


def _check_key(what: str, key) -> None:
    """ValueError unless ``key`` is one PRNG key: a typed key of shape () or a raw ``(2,)`` uint32
    key (``jax.random.PRNGKey``). Shapes and dtypes are static, so tracers are checked too.
    (Here, the lowest layer whose host entry points take keys: scenarios and realtime use it.)"""
    dtype = getattr(key, "dtype", None)
    if dtype is not None and jnp.issubdtype(dtype, jax.dtypes.prng_key):
        if jnp.shape(key) != ():
            raise ValueError(f"{what} must be one PRNG key (shape ()), got a key array of shape {jnp.shape(key)}")
        return
    if dtype is None or np.dtype(dtype) != np.uint32 or jnp.shape(key) != (2,):
        shown = f"shape {jnp.shape(key)} {dtype}" if dtype is not None else type(key).__name__
        raise ValueError(f"{what} must be a PRNG key (jax.random.key(seed), or jax.random.PRNGKey(seed): "
                         f"shape (2,) uint32), got {shown}")


def noise_std(camera: Camera, p: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Noise stds in the camera frame at world position ``p`` (3,).

    Returns:
        ``stds`` (3,) = (lateral, lateral, axial) in m, and the ``depth`` (m) of ``p``.
    """
    depth = mm(p - camera.position, camera.R_world_cam[:, 2])
    axial = camera.axial_c0 + camera.axial_c1 * (depth - camera.axial_z0) ** 2
    lateral = camera.lateral_px * jnp.abs(depth) / camera.focal_px
    stds = jnp.stack([lateral, lateral, axial])
    return jnp.sqrt(stds * stds + camera.centroid_std**2), depth


def measurement_cov(camera: Camera, p: jax.Array) -> jax.Array:
    """World-frame measurement covariance (3, 3) (m^2) at position ``p`` (3,)."""
    stds, _ = noise_std(camera, p)
    Rc = camera.R_world_cam
    return mm(Rc * stds**2, Rc.T)


def measurement_covs(camera: Camera, zs: jax.Array, fallback_depth=1.3) -> jax.Array:
    """Per-frame covariances (T, 3, 3) evaluated at the measured positions ``zs`` (T, 3).

    This is what a filter can use (it does not know the truth). NaN frames get the covariance at
    ``fallback_depth`` on the optical axis so no NaN enters the filter's arithmetic.
    """
    valid = jnp.all(jnp.isfinite(zs), -1, keepdims=True)
    nominal = camera.position + fallback_depth * camera.R_world_cam[:, 2]
    return jax.vmap(lambda z: measurement_cov(camera, z))(jnp.where(valid, zs, nominal))


def measure(key: jax.Array, camera: Camera, p_true: jax.Array) -> jax.Array:
    """Camera frames of an obstacle whose true positions at the frame times are ``p_true``.

    Args:
        key: PRNG key. camera: :class:`Camera`.
        p_true: (T, 3) true positions (m) at the camera's frame times ``k / rate_hz``.

    Returns:
        ``zs`` (T, 3) (m): noisy positions; NaN rows for dropouts, out-of-range depth and the
        first ``round(latency_s * rate_hz)`` frames.
    """
    n = p_true.shape[0]
    k_noise, k_drop = jax.random.split(key)
    lag = jnp.round(camera.latency_s * camera.rate_hz).astype(jnp.int32)
    src = jnp.arange(n) - lag
    seen = p_true[jnp.clip(src, 0, n - 1)]
    stds, depth = jax.vmap(lambda p: noise_std(camera, p))(seen)
    noise_cam = stds * jax.random.normal(k_noise, (n, 3), p_true.dtype)
    zs = seen + mm(noise_cam, camera.R_world_cam.T)
    keep = ((src >= 0) & (depth >= camera.min_depth) & (depth <= camera.max_depth)
            & ~jax.random.bernoulli(k_drop, camera.dropout_prob, (n,)))
    return jnp.where(keep[:, None], zs, jnp.nan)
