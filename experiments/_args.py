"""Checks of command-line arguments, run before any work (compile, computation) starts.

Every subcommand's ``run(args)`` calls these first; each raises a ``ValueError`` naming the
option, the value and what is allowed (``jaxplan.cli`` prints it as ``jaxplan CMD: error: ...``
and exits with 2).
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path


def _bad(option: str, value, allowed: str) -> ValueError:
    return ValueError(f"{option} must be {allowed}, got {value!r}")


def positive_int(option: str, value) -> int:
    """``value`` is an integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise _bad(option, value, "an integer >= 1")
    return value


def nonneg_int(option: str, value) -> int:
    """``value`` is an integer >= 0."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _bad(option, value, "an integer >= 0")
    return value


def at_least(option: str, value, lo: int) -> int:
    """``value`` is an integer >= ``lo``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise _bad(option, value, f"an integer >= {lo}")
    return value


def int_list(option: str, text: str, lo: int = 1) -> list[int]:
    """The integers of a comma-separated option (``"1,1000,100000"``), each >= ``lo``."""
    parts = [v.strip() for v in str(text).split(",") if v.strip()]
    try:
        values = [int(v) for v in parts]
    except ValueError:
        values = []
    if not values or min(values) < lo:
        raise _bad(option, text, f"comma-separated integers >= {lo}")
    return values


def nonneg_float(option: str, value, unit: str = "") -> float:
    """``value`` is a finite number >= 0."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise _bad(option, value, "a finite number >= 0" + (f" ({unit})" if unit else ""))
    return float(value)


def positive_float(option: str, value, unit: str = "") -> float:
    """``value`` is a finite number > 0."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise _bad(option, value, "a finite number > 0" + (f" ({unit})" if unit else ""))
    return float(value)


def float_in(option: str, value, lo: float, hi: float, unit: str = "") -> float:
    """``value`` is a finite number in ``[lo, hi]``."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
        raise _bad(option, value, f"a finite number in [{lo}, {hi}]" + (f" ({unit})" if unit else ""))
    return float(value)


def out_dir(option: str, path) -> Path:
    """``path`` can be a results folder: an existing writable folder, or creatable (not a file)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise _bad(option, str(path), "a folder (it is an existing file)")
    probe = p
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise _bad(option, str(path), f"a folder path ({probe} is a file)")
    if not _writable(probe):
        raise _bad(option, str(path), f"a writable folder ({probe} is not writable)")
    return p


def _writable(folder: Path) -> bool:
    """A file can be created in ``folder`` (tried, then removed: access() is wrong for root, /proc)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def out_file(option: str, path) -> Path:
    """``path`` can be written as a file: not a folder, its folder writable or creatable."""
    p = Path(path)
    if p.is_dir():
        raise _bad(option, str(path), "a file path (it is an existing folder)")
    folder = p.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise _bad(option, str(path), f"a file path in a folder ({folder} is a file)")
    if not _writable(folder):
        raise _bad(option, str(path), f"a file in a writable folder ({folder} is not writable)")
    if p.exists() and not os.access(p, os.W_OK):
        raise _bad(option, str(path), "a writable file")
    return p


def report_path(out, stem: str, full: bool):
    """The Markdown report of a UF study: ``out/<stem>.md``, or ``out/<stem>_full.md`` for a
    ``--full`` (CEC 2009 budget) run, so that the two budgets' reports sit side by side."""
    return Path(out) / f"{stem}{'_full' if full else ''}.md"
