"""Test setup: float64 and the MJX CPU flag before JAX starts.

Reference comparisons run in float64 (``jax_enable_x64``); float32 tests pass float32 inputs
explicitly and check the dtype is kept. Importing ``jaxplan`` first adds the XLA CPU flag where the
installed jaxlib knows it (before jax starts). The persistent compilation cache is off.
"""

import os

# No persistent compilation cache in tests (every jaxplan command uses one): a test run compiles
# what it needs, as on a clean CI machine, and a cache cannot hide a re-compile.
os.environ["JAXPLAN_COMPILE_CACHE"] = "off"

import jaxplan  # noqa: F401, E402  (sets XLA_FLAGS before jax is imported)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
