"""``jaxplan bench-uf``: one compiled call per function (default) or per objective count, the
same archives either way."""

import json

from experiments import bench_uf
from jaxplan import cli


def test_batches_name_the_compiled_calls():
    assert bench_uf.batches([3, 1, 9], "function") == {"uf1": (1,), "uf3": (3,), "uf9": (9,)}
    assert bench_uf.batches([3, 1, 9, 8], "objective-count") == {"m2": (1, 3), "m3": (8, 9)}


def test_both_dispatches_give_the_same_hypervolumes(tmp_path):
    tiny = ["--seeds", "1", "--evaluations", "40", "--num-particles", "4", "--archive-size", "4",
            "--functions", "2", "3", "--pymoo-runs", "0"]
    out = {}
    for dispatch in bench_uf.DISPATCH:
        path = tmp_path / f"{dispatch}.json"
        assert cli.main(["bench-uf", *tiny, "--dispatch", dispatch, "--out", str(path)]) == 0
        out[dispatch] = json.loads(path.read_text())
    per_function, family = out["function"]["ours"], out["objective-count"]["ours"]
    assert sorted(per_function["per_call"]) == ["uf2", "uf3"]
    assert sorted(family["per_call"]) == ["m2"]
    assert per_function["evaluations"] == family["evaluations"] > 0
    assert per_function["hv_mean"] == family["hv_mean"]
    assert out["function"]["config"]["dispatch"] == "function"
