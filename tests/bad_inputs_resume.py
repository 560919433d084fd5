"""Catalogue cases, area ``resume``: chunks on disk that must not be trusted, result files' mode, and
the options of the UF studies (abc-study, uf-comparison, bench-moo, bench-uf), rejected before any work.

A chunk that does not parse, has the wrong structure, a stale checksum, or another config, seed or
source digest is named in the log, moved into ``rejected/`` beside it and recomputed
(``experiments._chunks.load_or_compute``); result files get mode ``0o666 & ~umask``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import stat
import tempfile
import time
from pathlib import Path

from bad_inputs_common import cli, cli_rejects, flags, float32_jax, rejects

from experiments import _chunks
from jaxplan import provenance

CONFIG, SEED = {"a": 1, "b": [0.25, 0.65]}, 3


def _validate(d: dict) -> str | None:
    return None if isinstance(d.get("hv"), list) and len(d["hv"]) == 2 else "hv is not 2 numbers"


def _resume(damage, why: str, *, config=CONFIG, seed=SEED, sources=()):
    """A case: a good chunk is written, ``damage(path)`` spoils it, and the next ``load_or_compute``
    must name the file and ``why`` in the log, move it into rejected/ intact, and recompute."""

    def check():
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "study" / "chunk_00.json"
            calls = []

            def compute():
                calls.append(1)
                return {"hv": [0.5, 0.25]}

            _chunks.load_or_compute(path, CONFIG, SEED, compute, validate=_validate, sources=sources)
            damage(path)
            spoilt = path.read_bytes()
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                got = _chunks.load_or_compute(path, config, seed, compute, validate=_validate, sources=sources)
            log = err.getvalue()
            moved = Path(tmp) / "study" / "rejected" / "chunk_00.1.json"
            assert len(calls) == 2, "not recomputed"
            assert got["hv"] == [0.5, 0.25] and got["provenance"]["config"] == provenance.to_jsonable(config)
            assert str(path) in log and why in log and str(moved) in log, log
            assert moved.read_bytes() == spoilt, "the rejected chunk was not kept as it was"
            assert json.loads(path.read_text())["provenance"]["seed"] == seed

    return check


def _edit(fn):
    """``damage``: parse the chunk, ``fn(chunk)``, write it back (checksum left as it was)."""

    def damage(path: Path):
        chunk = json.loads(path.read_text())
        fn(chunk)
        path.write_text(json.dumps(chunk))

    return damage


def _resign(fn):
    """``damage``: like :func:`_edit`, then the checksum recomputed (only ``validate`` can tell)."""

    def damage(path: Path):
        chunk = json.loads(path.read_text())
        fn(chunk)
        chunk["provenance"]["payload_sha256"] = provenance.checksum(_chunks.payload_of(chunk))
        path.write_text(json.dumps(chunk))

    return damage


def _other_sources():
    """A chunk made with one study source file, asked for with another (other contents)."""

    def check():
        with tempfile.TemporaryDirectory() as tmp:
            a, b = Path(tmp) / "a" / "study.py", Path(tmp) / "b" / "study.py"
            for f, text in ((a, "x = 1\n"), (b, "x = 2\n")):
                f.parent.mkdir()
                f.write_text(text)
            path = Path(tmp) / "chunk.json"
            _chunks.load_or_compute(path, CONFIG, SEED, lambda: {"hv": [1.0, 2.0]}, sources=(str(a),))
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                got = _chunks.load_or_compute(path, CONFIG, SEED, lambda: {"hv": [3.0, 4.0]}, sources=(str(b),))
            assert got["hv"] == [3.0, 4.0] and "other study sources" in err.getvalue()
            assert (Path(tmp) / "rejected" / "chunk.1.json").exists()

    return check


def _reused_when_intact():
    def check():
        with tempfile.TemporaryDirectory() as tmp:
            path, calls = Path(tmp) / "chunk.json", []
            for _ in range(2):
                got = _chunks.load_or_compute(path, CONFIG, SEED, lambda: calls.append(1) or {"hv": [1.0, 2.0]},
                                              validate=_validate)
            assert len(calls) == 1 and got["hv"] == [1.0, 2.0] and not (Path(tmp) / "rejected").exists()

    return check


def _numbered_not_overwritten():
    def check():
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "chunk.json"
            for text in ('{"hv": [1', '[1, 2]'):
                path.write_text(text)
                with contextlib.redirect_stderr(io.StringIO()):
                    _chunks.load_or_compute(path, CONFIG, SEED, lambda: {"hv": [1.0, 2.0]})
            rej = Path(tmp) / "rejected"
            assert (rej / "chunk.1.json").read_text() == '{"hv": [1' and (rej / "chunk.2.json").read_text() == "[1, 2]"

    return check


def _malformed_compute():
    def fn():
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "chunk.json"
            try:
                _chunks.load_or_compute(path, CONFIG, SEED, lambda: {"hv": "oops"}, validate=_validate)
            finally:
                assert not path.exists(), "a malformed result was written"

    return fn


def _umask(mask: int, mode: int):
    def check():
        old = os.umask(mask)
        try:
            with tempfile.TemporaryDirectory() as tmp:
                for write in (lambda p: provenance.write_json(p, {"x": 1}), lambda p: provenance.write_text(p, "x"),
                              lambda p: provenance.write_npz(p, x=[1.0])):
                    p = write(Path(tmp) / "f.out")
                    assert stat.S_IMODE(p.stat().st_mode) == mode, oct(p.stat().st_mode)
        finally:
            os.umask(old)

    return check




def _e2e_abc_study():
    """A tiny abc-study; one chunk tampered (HV 9.99, checksum stale), another truncated: the rerun
    names both, moves them aside, recomputes them, and 9.99 reaches no report."""

    def check():
        with tempfile.TemporaryDirectory() as tmp, float32_jax():
            argv = ["abc-study", "--out", tmp, *_TINY_ABC, "--chunk", "2"]
            code, _ = cli(argv)
            assert code == 0
            files = sorted((Path(tmp) / "abc_study").glob("chunk_*.json"))
            before = [json.loads(f.read_text())["runs"] for f in files]
            assert len(files) == 2
            _edit(lambda c: c["runs"]["2"]["hv"][0].__setitem__(0, 9.99))(files[0])
            files[1].write_text(files[1].read_text()[:100])
            code, err = cli(argv)
            assert code == 0, err
            assert all(f"{f} is not reused" in err for f in files), err
            assert "wrong checksum" in err and "does not parse" in err
            assert [json.loads(f.read_text())["runs"] for f in files] == before  # recomputed, the same bits
            assert len(list((Path(tmp) / "abc_study" / "rejected").glob("*.json"))) == 2
            assert "9.99" not in (Path(tmp) / "abc_study.md").read_text()

    return check


# tiny abc-study / uf-comparison / bench-moo settings: a rejection must come before any compile
_TINY_ABC = ["--seeds", "2", "--evaluations", "52", "--num-particles", "4", "--archive-size", "4",
             "--functions", "2", "4", "--no-grid"]
_TINY = ["--seeds", "2", "--evaluations", "52", "--num-particles", "4", "--archive-size", "4"]


def _before_work(name: str, argv: list[str], argument: str, match: str | None = None, out: str = "out"):
    """:func:`cli_rejects` with ``--out <tmp>/<out>`` added, quickly (no compile: < 20 s) and
    nothing written there."""
    inner = cli_rejects

    def check():
        with tempfile.TemporaryDirectory() as tmp:
            target = Path(tmp) / out
            t0 = time.perf_counter()
            inner(name, [*argv, "--out", str(target)], argument, match).check()
            assert time.perf_counter() - t0 < 20, "rejected only after some work"
            assert not target.exists(), "something was written before the rejection"

    return flags(name, check)


def _out_is_file(command: str, extra: list[str]):
    def check():
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "a_file"
            f.write_text("keep me")
            cli_rejects("", [command, *extra, "--out", str(f)], "--out", "folder|file").check()
            assert f.read_text() == "keep me"

    return check


CASES = [
    flags("resume/truncated-chunk", _resume(lambda p: p.write_text(p.read_text()[:40]), "does not parse")),
    flags("resume/not-json-text", _resume(lambda p: p.write_bytes(b"\xff\xfe garbage"), "does not parse")),
    flags("resume/json-not-an-object", _resume(lambda p: p.write_text("[1, 2, 3]"), "the wrong structure")),
    flags("resume/no-provenance-block", _resume(lambda p: p.write_text('{"hv": [0.5, 0.25]}'), "no provenance block")),
    flags("resume/no-checksum", _resume(_edit(lambda c: c["provenance"].pop("payload_sha256")), "no checksum")),
    flags("resume/tampered-value-stale-checksum",
          _resume(_edit(lambda c: c["hv"].__setitem__(0, 9.99)), "wrong checksum")),
    flags("resume/wrong-structure-checksum-matches",
          _resume(_resign(lambda c: c.__setitem__("hv", [9.99])), "the wrong structure (hv is not 2 numbers)")),
    flags("resume/wrong-structure-missing-key",
          _resume(_resign(lambda c: c.pop("hv")), "the wrong structure")),
    flags("resume/another-config", _resume(lambda p: None, "another config", config={"a": 2, "b": [0.25, 0.65]})),
    flags("resume/another-seed", _resume(lambda p: None, "another seed (3)", seed=4)),
    flags("resume/other-jaxplan-sources",
          _resume(_edit(lambda c: c["provenance"].__setitem__("jaxplan_source_sha256_16", "0" * 16)),
                  "other jaxplan sources")),
    flags("resume/other-study-sources", _other_sources()),
    flags("resume/intact-chunk-reused", _reused_when_intact()),
    flags("resume/rejected-files-numbered-never-overwritten", _numbered_not_overwritten()),
    rejects("resume/compute-returns-malformed", _malformed_compute(), "compute()", "wrong structure",
            error=RuntimeError),
    flags("resume/umask-022-gives-0644", _umask(0o022, 0o644)),
    flags("resume/umask-077-gives-0600", _umask(0o077, 0o600)),
    flags("resume/umask-002-gives-0664", _umask(0o002, 0o664)),
    flags("resume/abc-study-tampered-and-truncated-chunks-end-to-end", _e2e_abc_study()),
    _before_work("resume/abc-study-zero-particles-and-archive",
                 ["abc-study", *_TINY_ABC, "--num-particles", "0", "--archive-size", "0"], "--num-particles", ">= 1"),
    _before_work("resume/abc-study-zero-archive", ["abc-study", *_TINY_ABC, "--archive-size", "0"], "--archive-size"),
    _before_work("resume/abc-study-zero-seeds", ["abc-study", *_TINY_ABC, "--seeds", "0"], "--seeds", ">= 1"),
    _before_work("resume/abc-study-zero-chunk", ["abc-study", *_TINY_ABC, "--chunk", "0"], "--chunk", ">= 1"),
    _before_work("resume/abc-study-budget-below-one-iteration", ["abc-study", *_TINY_ABC, "--evaluations", "11"],
                 "--evaluations", ">= 12"),
    _before_work("resume/abc-study-unknown-function", ["abc-study", *_TINY_ABC, "--functions", "11"], "--functions"),
    _before_work("resume/abc-study-repeated-function", ["abc-study", *_TINY_ABC, "--functions", "2", "2"],
                 "--functions", "distinct"),
    _before_work("resume/abc-study-nan-grid", ["abc-study", *_TINY_ABC[:-1], "--grid-a", "nan"], "--grid-a", "finite"),
    flags("resume/abc-study-out-is-a-file", _out_is_file("abc-study", _TINY_ABC)),
    cli_rejects("resume/abc-study-out-in-proc", ["abc-study", *_TINY_ABC, "--out", "/proc/jaxplan_abc"], "--out",
                "writable"),
    _before_work("resume/uf-comparison-zero-seeds", ["uf-comparison", *_TINY, "--seeds", "0"], "--seeds"),
    _before_work("resume/uf-comparison-zero-particles", ["uf-comparison", *_TINY, "--num-particles", "0"],
                 "--num-particles"),
    _before_work("resume/uf-comparison-budget-too-small",
                 ["uf-comparison", *_TINY, "--evaluations", "10", "--algorithms", "mopso", "r2smmopso"],
                 "--evaluations", "r2smmopso"),
    flags("resume/uf-comparison-out-is-a-file", _out_is_file("uf-comparison", _TINY)),
    _before_work("resume/bench-moo-zero-repeats", ["bench-moo", *_TINY, "--repeats", "0"], "--repeats",
                 out="moo.json"),
    _before_work("resume/bench-moo-zero-rounds", ["bench-moo", *_TINY, "--rounds", "0"], "--rounds",
                 out="moo.json"),
    _before_work("resume/bench-moo-negative-archive", ["bench-moo", *_TINY, "--archive-size", "-1"], "--archive-size",
                 out="moo.json"),
    _before_work("resume/bench-moo-budget-too-small", ["bench-moo", *_TINY, "--evaluations", "7"], "--evaluations",
                 out="moo.json"),
    cli_rejects("resume/bench-moo-out-is-a-folder", ["bench-moo", *_TINY, "--out", "/tmp"], "--out", "folder"),
    _before_work("resume/bench-uf-negative-pymoo-runs", ["bench-uf", *_TINY, "--pymoo-runs", "-1"], "--pymoo-runs",
                 out="uf.json"),
    _before_work("resume/bench-uf-function-11", ["bench-uf", *_TINY, "--functions", "1", "11"], "--functions",
                 out="uf.json"),
    _before_work("resume/bench-uf-budget-too-small", ["bench-uf", *_TINY, "--evaluations", "7"], "--evaluations",
                 out="uf.json"),
    cli_rejects("resume/bench-uf-out-is-a-folder", ["bench-uf", *_TINY, "--out", "/tmp"], "--out", "folder"),
    _before_work("resume/bench-uf-dispatch-unknown", ["bench-uf", *_TINY, "--dispatch", "family"], "--dispatch",
                 "invalid choice", out="uf.json"),
]
