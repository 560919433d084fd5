"""The torch port of UF1-UF10 (experiments/_torch_uf.py), EvoX's objective, against pygmo.cec2009.

The reference values are pygmo's at fixed points (``tests/data/uf_pygmo.npz``, written by
``tests/data/make_uf_pygmo.py``), so the port is checked on machines without pygmo (the GPU
machine: ``experiments/gpu/run.sh evox`` runs this file there). Where pygmo is installed the stored
values are checked against it first; where torch is not, the port's tests are skipped. The last
test checks that the comparison fails on a port with a sign error.
"""

from pathlib import Path

import numpy as np
import pytest

DATA = np.load(Path(__file__).parent / "data" / "uf_pygmo.npz")
CASES = sorted(name[1:] for name in DATA.files if name.startswith("X"))  # "k_n"


def _case(case):
    k, n = (int(v) for v in case.split("_"))
    return k, n, DATA[f"X{case}"], DATA[f"F{case}"]


@pytest.mark.parametrize("case", CASES)
def test_stored_values_are_pygmos(case):
    pygmo = pytest.importorskip("pygmo")
    k, n, X, F = _case(case)
    prob = pygmo.problem(pygmo.cec2009(prob_id=k, is_constrained=False, dim=n))
    np.testing.assert_allclose(np.array([prob.fitness(x) for x in X]), F, rtol=1e-12, atol=1e-12)
    lo, hi = prob.get_bounds()
    assert np.all(X >= lo) and np.all(X <= hi)


def test_every_function_and_size_is_stored():
    assert sorted(CASES) == sorted(f"{k}_{n}" for k in range(1, 11) for n in (30, 5 if k >= 8 else 10))


@pytest.mark.parametrize("case", CASES)
def test_torch_port_matches_pygmo(case):
    torch = pytest.importorskip("torch")
    from experiments import _torch_uf as tuf

    k, n, X, F = _case(case)
    got = tuf.evaluate(k, torch.as_tensor(X, dtype=torch.float64))
    assert got.dtype == torch.float64 and tuple(got.shape) == F.shape == (len(X), tuf.num_objectives(k))
    np.testing.assert_allclose(got.numpy(), F, rtol=1e-10, atol=1e-10)
    got32 = tuf.evaluate(k, torch.as_tensor(X, dtype=torch.float32))
    assert got32.dtype == torch.float32
    np.testing.assert_allclose(got32.numpy(), F, rtol=1e-4, atol=1e-4)
    lo, hi = tuf.bounds(k, n, dtype=torch.float64)
    assert np.all(X >= lo.numpy()) and np.all(X <= hi.numpy())


def test_torch_bounds_match_numpy_port():
    torch = pytest.importorskip("torch")
    from experiments import _numpy_uf as nuf
    from experiments import _torch_uf as tuf

    for k in range(1, 11):
        for a, b in zip(tuf.bounds(k, 30, dtype=torch.float64), nuf.bounds(k, 30)):
            np.testing.assert_array_equal(a.numpy(), b)


def test_comparison_fails_on_a_wrong_port():
    torch = pytest.importorskip("torch")
    from experiments import _torch_uf as tuf

    k, _, X, F = _case("1_30")
    Xw = torch.as_tensor(X, dtype=torch.float64).clone()
    Xw[:, 3] = -Xw[:, 3]  # x4 with the wrong sign
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(tuf.evaluate(k, Xw).numpy(), F, rtol=1e-10, atol=1e-10)


def test_bad_input():
    torch = pytest.importorskip("torch")
    from experiments import _torch_uf as tuf

    with pytest.raises(ValueError, match="UF number"):
        tuf.evaluate(11, torch.zeros((2, 30)))
    with pytest.raises(ValueError, match="n >= 5"):
        tuf.evaluate(8, torch.zeros((2, 4)))
    with pytest.raises(ValueError, match="X must be"):
        tuf.evaluate(1, torch.zeros(30))


def test_evox_runner_rejects_bad_input():
    pytest.importorskip("torch")
    pytest.importorskip("evox")
    from experiments import _evox_uf

    with pytest.raises(ValueError, match="mode must be one of"):
        _evox_uf.evox_nsga2_runs(1, [0], 400, 20, mode="parallel")
    with pytest.raises(ValueError, match="evaluations must be >= 40"):
        _evox_uf.evox_nsga2_runs(1, [0], 39, 20)
