"""The bad-input catalogue: every case of ``tests/bad_inputs_*.py`` with its exact outcome.

Areas: ``library`` (constructors and host entry points), ``traced`` (non-finite data inside the
loop, the KF's innovation gate, ``clearance``), ``resume`` (chunks, checksums, umask, --chunk),
``cli`` (every subcommand's arguments and output paths, checked before any work).
"""

from __future__ import annotations

import importlib

import pytest

_AREAS = ("library", "traced", "resume", "cli")


def _cases():
    out = []
    for area in _AREAS:
        try:
            module = importlib.import_module(f"bad_inputs_{area}")
        except ModuleNotFoundError as err:
            if err.name != f"bad_inputs_{area}":
                raise
            continue
        out += module.CASES
    return out


CASES = _cases()


def test_catalogue_is_large_and_names_are_unique():
    names = [c.name for c in CASES]
    assert len(names) == len(set(names)), "duplicate case names"
    assert len(names) >= 60, f"only {len(names)} cases"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input(case):
    case.check()
