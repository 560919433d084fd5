"""Argument checks shared by the robot layers (private: kinematics, envelope and dynamics use them).

They run while tracing (shapes are static), so they cost nothing at run time.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan.robot import Robot, validate


def as_float(x, robot: Robot) -> jax.Array:
    """``x`` as an array, integer input cast to the robot's dtype; checks ``robot`` first."""
    validate(robot)
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(robot.dtype)
    return x


def check_last(x: jax.Array, shape: tuple[int, ...], what: str) -> None:
    """ValueError unless the trailing axes of ``x`` are ``shape`` (named ``what`` in the message)."""
    if x.ndim < len(shape) or tuple(x.shape[x.ndim - len(shape):]) != shape:
        expected = "(..., " + ", ".join(map(str, shape)) + ")"
        raise ValueError(f"{what} must have shape {expected}, got {tuple(x.shape)}")


# --- host-boundary checks (constructors, entry points): ValueError naming argument, value, rule ---

def bad_value(what: str, value, allowed: str) -> ValueError:
    """The one message shape of a rejected input: ``"<what> must be <allowed>, got <value>"``."""
    return ValueError(f"{what} must be {allowed}, got {_show(value)}")


def _show(value) -> str:
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 (an object numpy cannot hold: show its repr)
        return repr(value)
    if arr.ndim == 0 or arr.size <= 8:
        return repr(value) if not isinstance(value, (np.ndarray, jax.Array)) else np.array2string(arr)
    return f"an array of shape {arr.shape} ({arr.dtype})"


def is_concrete(x) -> bool:
    """True unless ``x`` (or a leaf of it) is a JAX tracer (checks run only on concrete values)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def finite(what: str, x, *, allowed: str = "finite") -> None:
    """ValueError unless every element of concrete ``x`` is finite (tracers pass)."""
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x, dtype=float))):
        raise bad_value(what, x, allowed)


def in_range(what: str, x, lo=None, hi=None, *, lo_open: bool = False, hi_open: bool = False,
             unit: str = "") -> None:
    """ValueError unless concrete ``x`` is finite and within ``[lo, hi]`` (open ends as flagged)."""
    if not is_concrete(x):
        return
    a = np.asarray(x, dtype=float)
    ok = np.all(np.isfinite(a))
    if lo is not None:
        ok = ok and bool(np.all(a > lo) if lo_open else np.all(a >= lo))
    if hi is not None:
        ok = ok and bool(np.all(a < hi) if hi_open else np.all(a <= hi))
    if not ok:
        left = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
        right = "" if hi is None else (f"< {hi}" if hi_open else f"<= {hi}")
        rule = " and ".join(s for s in (left, right) if s) or "finite"
        raise bad_value(what, x, f"finite and {rule}" + (f" ({unit})" if unit else ""))


def positive_int(what: str, x) -> int:
    """``x`` as an int, ValueError unless it is an integer >= 1 (bools rejected)."""
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1:
        raise bad_value(what, x, "an integer >= 1")
    return int(x)


def shape_is(what: str, x, shape: tuple[int, ...]) -> None:
    """ValueError unless ``np.shape(x) == shape``."""
    if tuple(np.shape(x)) != tuple(shape):
        raise ValueError(f"{what} must have shape {tuple(shape)}, got shape {tuple(np.shape(x))}")


def floating_or_int(what: str, x) -> None:
    """ValueError unless ``x`` holds real numbers (no bool, complex, string or object dtype)."""
    dt = np.asarray(x).dtype if not hasattr(x, "dtype") else np.dtype(x.dtype)
    if dt == bool or not (np.issubdtype(dt, np.floating) or np.issubdtype(dt, np.integer)):
        raise ValueError(f"{what} must hold real numbers (a float or int dtype), got dtype {dt}")
