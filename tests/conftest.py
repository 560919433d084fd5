"""Test setup: float64 and the MJX CPU flag before JAX starts.

Reference comparisons run in float64 (``jax_enable_x64``); float32 tests pass float32 inputs
explicitly and check the dtype is kept. Importing ``jaxplan`` first adds the XLA CPU flag where the
installed jaxlib knows it (before jax starts). The persistent compilation cache is per run.
"""

import os
import tempfile
import uuid

# One persistent compilation cache per test run, fresh each run (what a clean CI machine has):
# the xdist workers and the CLI subprocesses share what they compile alike; nothing survives
# into the next run. Re-compile checks count traces, which a cache does not change.
_RUN = os.environ.get("PYTEST_XDIST_TESTRUNUID") or os.environ.setdefault("JAXPLAN_TEST_RUN", uuid.uuid4().hex)
os.environ["JAXPLAN_COMPILE_CACHE"] = os.path.join(tempfile.gettempdir(), f"jaxplan-test-xla-{_RUN}")

import jaxplan  # noqa: E402  (sets XLA_FLAGS before jax is imported)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jaxplan.enable_compile_cache()
