"""True float32 matrix products in jaxplan's traced code.

On NVIDIA GPUs since Ampere, JAX's default precision for a float32 matrix product is TF32 (a
10-bit mantissa: about 1e-3 relative error per product). jaxplan's products are tiny (3 x 3
rotations, the Kalman filter's 9 x 9 covariances, a few weights), so TF32 buys no speed, and it
breaks the loop: the camera's measurement covariance comes out asymmetric beyond the Kalman
filter's check, so every camera frame is a missed frame and the robot does not see its obstacles
move; a float32 sweep on an H200 touched obstacles in 805 of 1,024 runs (docs/design.md,
"Precision on a GPU"). Every matrix product of jaxplan's own traced code goes
through :func:`mm` or :func:`einsum` (``Precision.HIGHEST``: true float32 on a GPU, the same
numbers as before on a CPU), and MJX's products run under :func:`highest`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: the precision of every matrix product in jaxplan's traced code
HIGHEST = jax.lax.Precision.HIGHEST


def mm(a, b):
    """``a @ b`` at :data:`HIGHEST` precision (``jnp.matmul``'s broadcasting rules)."""
    return jnp.matmul(a, b, precision=HIGHEST)


def einsum(subscripts: str, *operands):
    """``jnp.einsum`` at :data:`HIGHEST` precision."""
    return jnp.einsum(subscripts, *operands, precision=HIGHEST)


def highest():
    """Context manager: products traced inside it (MJX's) use :data:`HIGHEST` precision."""
    return jax.default_matmul_precision("highest")
