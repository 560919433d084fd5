"""Process-level settings that must be in place before JAX starts its backend.

MJX inverse dynamics on the CPU is ~100x slower with XLA's CPU fusion emitters on (DESIGN.md
section 6), so jaxplan adds ``--xla_cpu_use_fusion_emitters=false`` to ``XLA_FLAGS`` unless the
user already set that flag or opted out with ``JAXPLAN_KEEP_XLA_FLAGS=1``. The flag only takes
effect if it is set before JAX initialises its CPU backend; importing jaxplan before any JAX
computation runs is enough.

MJX prints "Failed to import warp" to stdout when it is imported without the optional warp
backend; :func:`import_mjx` swallows that so CLI output stays clean.
"""

from __future__ import annotations

import contextlib
import io
import os

_FLAG = "--xla_cpu_use_fusion_emitters"


def configure_xla_flags() -> None:
    """Append the CPU fusion-emitter flag to ``XLA_FLAGS`` (idempotent)."""
    if os.environ.get("JAXPLAN_KEEP_XLA_FLAGS") == "1":
        return
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG not in flags:
        os.environ["XLA_FLAGS"] = (flags + f" {_FLAG}=false").strip()


def import_mjx():
    """Import and return ``mujoco.mjx`` without its import-time prints."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        from mujoco import mjx  # noqa: PLC0415
    return mjx
