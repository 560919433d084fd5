"""A second ``jaxplan demo`` loads its traced frame step from the cache and runs the same motion.

Two processes with one compilation cache folder (the test run's own, a temp folder): the first
traces, exports and compiles the step (``jaxplan/_exported.py``), the second loads the traced
program (and the compiled one from the XLA cache); both write the same executed motion. Timing
is not asserted here (``experiments/bench_*`` and the demo's own output report it).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["demo", "--frames", "3", "--particles", "2", "--iterations", "1", "--no-figures", "--no-animation",
        "--quiet"]


def _demo(out: Path, cache: Path) -> dict:
    env = {**os.environ, "JAXPLAN_COMPILE_CACHE": str(cache)}
    r = subprocess.run([sys.executable, "-m", "jaxplan.cli", *ARGS, "--out", str(out)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads((out / "summary.json").read_text())


def test_second_demo_loads_the_traced_step_and_runs_the_same_motion(tmp_path):
    cache = tmp_path / "xla"
    first = _demo(tmp_path / "a", cache)
    traced = list(Path(str(cache) + "-traced").glob("loop_step-*.pkl"))
    assert len(traced) == 1 and not first["step_traced_from_disk"]
    second = _demo(tmp_path / "b", cache)
    assert second["step_traced_from_disk"]
    a, b = (np.load(tmp_path / d / "trajectory.npz") for d in ("a", "b"))
    assert sorted(a.files) == sorted(b.files)
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
