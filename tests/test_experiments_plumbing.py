"""The studies' plumbing: the one resume rule (experiments._chunks) and the progress bar."""

from __future__ import annotations

import json

import pytest

from bad_inputs_common import float32_jax
from experiments import _chunks
from experiments._log import Progress
from jaxplan import provenance


def test_a_chunk_is_reused_only_when_config_seed_and_sources_match(tmp_path, monkeypatch, capsys):
    path = tmp_path / "c" / "seed_001.json"
    calls = []

    def compute(value=1.5):
        calls.append(value)
        return {"x": value}

    first = _chunks.load_or_compute(path, {"a": 1}, 1, compute)
    assert first["x"] == 1.5 and first["provenance"]["config"] == {"a": 1} and len(calls) == 1
    assert first["provenance"]["jaxplan_source_sha256_16"] == provenance.source_digest()
    assert _chunks.load_or_compute(path, {"a": 1}, 1, compute)["x"] == 1.5 and len(calls) == 1  # reused
    _chunks.load_or_compute(path, {"a": 2}, 1, compute)  # another config
    _chunks.load_or_compute(path, {"a": 2}, 7, compute)  # another seed
    assert len(calls) == 3
    assert _chunks.load(path, {"a": 2}, 7) is not None
    monkeypatch.setattr(provenance, "source_digest", lambda: "0123456789abcdef")
    assert _chunks.load(path, {"a": 2}, 7) is None  # other sources
    _chunks.load_or_compute(path, {"a": 2}, 7, compute)
    assert json.loads(path.read_text())["provenance"]["jaxplan_source_sha256_16"] == "0123456789abcdef"
    path.write_text('{"x": 1')  # a truncated file does not parse: recomputed, and said so
    assert _chunks.load_or_compute(path, {"a": 2}, 7, lambda: compute(2.5))["x"] == 2.5
    assert _chunks.load_or_compute(path, {"a": 2}, 7, compute, force=True)["x"] == 1.5
    err = capsys.readouterr().err
    assert "another config" in err and "another seed" in err and "other jaxplan sources" in err
    assert "does not parse" in err and "reused" in err
    assert _chunks.check({"x": 1}, {}, None) == "no provenance block"


def test_stored_reports_a_chunk_of_other_sources_but_not_a_damaged_one(tmp_path, monkeypatch):
    import pytest  # noqa: PLC0415

    path = tmp_path / "chunk.json"
    _chunks.load_or_compute(path, {"a": 1}, 1, lambda: {"x": 1.5})
    monkeypatch.setattr(provenance, "source_digest", lambda: "0123456789abcdef")
    assert _chunks.load(path, {"a": 1}, 1) is None  # not reusable for computing ...
    assert _chunks.stored(path)["x"] == 1.5  # ... but reportable as it is
    with pytest.raises(ValueError, match="is not a number"):
        _chunks.stored(path, lambda d: None if isinstance(d["x"], str) else "x is not a number")
    chunk = json.loads(path.read_text())
    chunk["x"] = 2.5
    path.write_text(json.dumps(chunk))
    with pytest.raises(ValueError, match="wrong checksum"):
        _chunks.stored(path)
    with pytest.raises(ValueError, match="missing"):
        _chunks.stored(tmp_path / "none.json")


def test_git_commit_can_be_named_by_the_environment(monkeypatch):
    monkeypatch.setenv("JAXPLAN_GIT_COMMIT", "abc123")
    assert provenance.git_commit() == "abc123"


def test_progress_line():
    p = Progress("t", 10, unit="seeds")
    p.skip(2)
    line = p.line(3)
    assert "3/10 seeds" in line and "ETA" in line
    p(10)  # the last tenth: a log line, no error


def test_a_bad_chunk_is_named_moved_aside_and_recomputed(tmp_path, capsys):
    path = tmp_path / "chunk.json"

    def validate(d):
        return None if isinstance(d.get("x"), float) else "x is not a number"

    _chunks.load_or_compute(path, {"a": 1}, 1, lambda: {"x": 1.5}, validate=validate)
    chunk = json.loads(path.read_text())
    assert chunk["provenance"]["payload_sha256"] == provenance.checksum({"x": 1.5})
    chunk["x"] = 9.99  # tampered, checksum stale
    path.write_text(json.dumps(chunk))
    assert _chunks.load_or_compute(path, {"a": 1}, 1, lambda: {"x": 2.5}, validate=validate)["x"] == 2.5
    chunk = json.loads(path.read_text())
    chunk["x"] = "nine"  # the wrong structure, checksum made to match
    chunk["provenance"]["payload_sha256"] = provenance.checksum(_chunks.payload_of(chunk))
    path.write_text(json.dumps(chunk))
    assert _chunks.load(path, {"a": 1}, 1, validate=validate) is None and path.exists()  # load alone keeps it
    assert _chunks.load_or_compute(path, {"a": 1}, 1, lambda: {"x": 3.5}, validate=validate)["x"] == 3.5
    rejected = sorted(p.name for p in (tmp_path / "rejected").iterdir())
    assert rejected == ["chunk.1.json", "chunk.2.json"]
    assert json.loads((tmp_path / "rejected" / "chunk.1.json").read_text())["x"] == 9.99
    err = capsys.readouterr().err
    assert f"{path} is not reused: a wrong checksum" in err and "the wrong structure (x is not a number)" in err
    assert str(tmp_path / "rejected" / "chunk.2.json") in err


def test_result_files_honour_the_umask(tmp_path):
    import os
    import stat

    old = os.umask(0o027)
    try:
        p = provenance.write_json(tmp_path / "r.json", {"x": 1})
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o640
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".tmp")]




def _per_config_runs(folder):
    out = {}
    for f in sorted((folder / "abc_study").glob("chunk_*.json")):
        d = json.loads(f.read_text())
        for j, cfg in enumerate(d["configs"]):
            out[json.dumps(cfg)] = {k: {m: v[j] for m, v in r.items()} for k, r in d["runs"].items()}
    return out


def test_abc_study_results_do_not_depend_on_chunk(tmp_path):
    """Same (config, seed) numbers, byte for byte, with --chunk 1 and --chunk 3 (4 configs: 3 + 1)."""
    from jaxplan import cli

    tiny = ["--seeds", "2", "--evaluations", "52", "--num-particles", "4", "--archive-size", "4",
            "--functions", "2", "4", "--no-grid"]
    with float32_jax():  # as the CLI runs it (the test session runs float64)
        for c in (1, 3):
            assert cli.main(["abc-study", "--out", str(tmp_path / f"c{c}"), *tiny, "--chunk", str(c)]) == 0
    one, three = _per_config_runs(tmp_path / "c1"), _per_config_runs(tmp_path / "c3")
    assert len(one) == 4 and json.dumps(one, sort_keys=True) == json.dumps(three, sort_keys=True)
    assert any(h > 0 for r in one.values() for h in r["2"]["hv"])  # not trivially equal zeros
    md = [(tmp_path / f"c{c}" / "abc_study.md").read_text().split("## Time")[0].split("\n", 3) for c in (1, 3)]
    assert "--chunk 1 " in md[0][2] and "--chunk 3 " in md[1][2]  # the command names its chunking
    assert md[0][3] == md[1][3]  # the same tables and "functions won" line


def test_bench_compile_table_is_the_committed_json():
    """The README's level table is ``bench_compile.table`` of the committed JSON (one row a level)."""
    import json
    from pathlib import Path

    from experiments import bench_compile

    root = Path(__file__).resolve().parents[1]
    rows = json.loads((root / "results" / "bench" / "compile_levels.json").read_text())["levels"]
    text = bench_compile.table(rows)
    assert [r["level"] for r in rows] == [1, 2, 3] and len(text.splitlines()) == 5
    readme = (root / "README.md").read_text()
    for r in rows:
        d = r["demo"]
        assert f"{d['compile_s']:.1f} s | {d['replan_median_ms']:.0f} ms | {d['frame_p95_ms']:.0f} ms |" in readme
        assert f"| {r['level']} | {r['kernel']['compile_s']:.1f} |" in text


def test_stop_range_rejects_no_states():
    from experiments import stop_range

    with pytest.raises(ValueError, match="--states must be >= 1"):
        stop_range.main(["--states", "0"])
