"""``jaxplan uf-comparison`` stores every run's final archive (npz beside its chunk): the HV in
the report can be recomputed from it with moocore, by anyone."""

import json

import numpy as np

from experiments import uf_study
from jaxplan import cli

TINY = ["--seeds", "2", "--evaluations", "60", "--num-particles", "6", "--archive-size", "6"]


def test_the_stored_archives_give_the_reported_hypervolumes(tmp_path):
    argv = ["uf-comparison", *TINY, "--algorithms", "mopso", "pymoo_nsga2_numpy", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    folder = tmp_path / "uf_comparison"
    tag = "e60_p6_a6_s2"
    ours = np.load(folder / f"mopso_{tag}_archives.npz")
    runs = json.loads((folder / f"mopso_{tag}.json").read_text())["runs"]
    for k in range(1, 11):
        F = ours[f"uf{k}"]
        assert F.shape == (2, 6, 3 if k >= 8 else 2)
        again = [uf_study.platemo_hv(f[np.all(np.isfinite(f), axis=1)], k) for f in F]
        np.testing.assert_allclose(again, runs[str(k)]["hv"], rtol=0, atol=1e-12)
        pymoo = np.load(folder / f"pymoo_nsga2_numpy_{tag}" / f"uf{k}_archives.npz")["F"]
        chunk = json.loads((folder / f"pymoo_nsga2_numpy_{tag}" / f"uf{k}.json").read_text())
        again = [uf_study.platemo_hv(f[np.all(np.isfinite(f), axis=1)], k) for f in pymoo]
        np.testing.assert_allclose(again, chunk["hv"], rtol=0, atol=1e-12)


def test_the_abc_study_stores_its_archives_too(tmp_path):
    argv = ["abc-study", "--seeds", "2", "--evaluations", "52", "--num-particles", "4", "--archive-size", "4",
            "--functions", "2", "4", "--no-grid", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    chunks = sorted((tmp_path / "abc_study").glob("chunk_*[0-9].json"))
    assert chunks
    for path in chunks:
        runs = json.loads(path.read_text())["runs"]
        arch = np.load(path.with_name(path.stem + "_archives.npz"))
        for k in (2, 4):
            F = arch[f"uf{k}"]  # (configs, seeds, archive, m)
            assert F.shape[1:] == (2, 4, 2)
            again = [[uf_study.platemo_hv(f[np.all(np.isfinite(f), axis=1)], k) for f in c] for c in F]
            np.testing.assert_allclose(again, runs[str(k)]["hv"], rtol=0, atol=1e-12)
