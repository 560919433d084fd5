"""Test setup: float64 and the MJX CPU flag before JAX starts.

Reference comparisons run in float64 (``jax_enable_x64``); float32 tests pass float32 inputs
explicitly and check the dtype is kept.
"""

import os

os.environ.setdefault("XLA_FLAGS", "")
if "--xla_cpu_use_fusion_emitters" not in os.environ["XLA_FLAGS"]:
    os.environ["XLA_FLAGS"] += " --xla_cpu_use_fusion_emitters=false"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
