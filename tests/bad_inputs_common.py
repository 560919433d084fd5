"""The shape of one case of the bad-input catalogue (``tests/test_bad_inputs.py``).

Each ``tests/bad_inputs_*.py`` module holds ``CASES``: a list of :class:`Case`. A case is a name
and a callable that runs the bad input and asserts its *exact* outcome: :func:`rejects` for a
``ValueError`` that names the argument (and, with ``match``, what is allowed), :func:`flags` for
traced code that must return a flag (the callable asserts it itself).
"""

from __future__ import annotations

import contextlib
import re
from typing import Callable, NamedTuple

import pytest


class Case(NamedTuple):
    name: str  # unique, "<area>/<what>"
    check: Callable[[], None]


def rejects(name: str, fn: Callable[[], object], argument: str, match: str | None = None,
            error: type[Exception] = ValueError) -> Case:
    """``fn()`` raises ``error`` whose message names ``argument`` (and matches regex ``match``)."""

    def check():
        with pytest.raises(error) as info:
            fn()
        msg = str(info.value)
        assert argument in msg, f"message does not name {argument!r}: {msg}"
        if match is not None:
            assert re.search(match, msg), f"message does not match {match!r}: {msg}"

    return Case(name, check)


def flags(name: str, check: Callable[[], None]) -> Case:
    """A case whose callable asserts the flag (or handled outcome) itself."""
    return Case(name, check)


def cli(argv: list[str], capsys=None) -> tuple[int, str]:
    """Run ``jaxplan argv`` in this process: ``(exit code, stderr)``."""
    import contextlib
    import io

    from jaxplan import cli as cli_mod

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = cli_mod.main(list(argv))
        except SystemExit as exc:  # argparse's own errors
            code = int(exc.code or 0)
    return code, err.getvalue()


def cli_rejects(name: str, argv: list[str], argument: str, match: str | None = None) -> Case:
    """``jaxplan argv`` exits with 2 and an error naming ``argument`` (no traceback)."""

    def check():
        code, err = cli(argv)
        assert code == 2, f"exit {code}, stderr: {err}"
        assert "Traceback" not in err, err
        assert argument in err, f"stderr does not name {argument!r}: {err}"
        if match is not None:
            assert re.search(match, err), f"stderr does not match {match!r}: {err}"

    return Case(name, check)


@contextlib.contextmanager
def float32_jax():
    """JAX's default float32 inside (the tests switch float64 on), restored after."""
    import jax

    old = bool(jax.config.jax_enable_x64)
    jax.config.update("jax_enable_x64", False)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", old)
