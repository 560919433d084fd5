"""Process-level settings that must be in place before JAX starts its backend.

MJX inverse dynamics on the CPU is ~100x slower with XLA's CPU fusion emitters on
(docs/design.md, "Performance notes"), so jaxplan adds ``--xla_cpu_use_fusion_emitters=false``
to ``XLA_FLAGS`` unless the user already set that flag or opted out with
``JAXPLAN_KEEP_XLA_FLAGS=1``. jaxlib 0.11 no longer has the flag (and XLA aborts on unknown
flags), so it is only added for jaxlib < 0.11.

Import-time effect (intended, and the only one in jaxplan): ``import jaxplan`` calls
:func:`configure_xla_flags`. The flag only takes effect if it is set before JAX initialises its
CPU backend (at the first computation), so it has to happen at import: importing jaxplan before
any JAX computation runs is enough. This module itself does not import jax.

MJX prints "Failed to import warp" to stdout when it is imported without the optional warp
backend; :func:`import_mjx` swallows that so CLI output stays clean.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import os

_FLAG = "--xla_cpu_use_fusion_emitters"


def _jaxlib_knows_flag() -> bool:
    """The flag exists in jaxlib 0.7-0.10; XLA aborts on unknown flags, and 0.11 dropped it."""
    try:
        version = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        return False
    parts = []
    for piece in version.split(".")[:2]:
        digits = "".join(ch for ch in piece if ch.isdigit())
        parts.append(int(digits or 0))
    return tuple(parts) < (0, 11)


def configure_xla_flags() -> None:
    """Append the CPU fusion-emitter flag to ``XLA_FLAGS`` (idempotent; only where jaxlib has it)."""
    if os.environ.get("JAXPLAN_KEEP_XLA_FLAGS") == "1" or not _jaxlib_knows_flag():
        return
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG not in flags:
        os.environ["XLA_FLAGS"] = (flags + f" {_FLAG}=false").strip()


def import_mjx():
    """Import and return ``mujoco.mjx`` without its import-time prints."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        from mujoco import mjx  # noqa: PLC0415
    return mjx


def enable_compile_cache() -> None:
    """Persist XLA compilations across processes: every ``jaxplan`` command calls this, so a
    second run of the same command (or a resumed study) loads its executables instead of
    compiling them again.

    Folder: ``$JAXPLAN_COMPILE_CACHE`` or ``~/.cache/jaxplan/xla``; set it to ``off`` to disable.
    Only compilations that took at least a second are stored.
    """
    where = os.environ.get("JAXPLAN_COMPILE_CACHE", os.path.expanduser("~/.cache/jaxplan/xla"))
    if where == "off":
        return
    import jax  # noqa: PLC0415  (this module does not import jax at import time)

    jax.config.update("jax_compilation_cache_dir", where)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
