"""Write tests/data/uf_pygmo.npz: pygmo.cec2009 (unconstrained UF1-UF10) at fixed points, for
ports tested where pygmo is not installed (the torch port on the GPU machine,
tests/test_torch_uf.py). Run from the repository root: python tests/data/make_uf_pygmo.py.
tests/test_torch_uf.py checks the stored values against pygmo wherever pygmo is installed (CI)."""

from pathlib import Path

import numpy as np
import pygmo

from experiments import _numpy_uf as nuf

POINTS = 64


def points(k: int, n: int) -> np.ndarray:
    """POINTS uniform points in UFk's box (n variables), then the corners of x1 (and x2)."""
    lo, hi = nuf.bounds(k, n)
    X = np.random.default_rng(500 + 10 * k + n).uniform(lo, hi, size=(POINTS, n))
    lead = 2 if k >= 8 else 1
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * lead)).reshape(lead, -1).T
    C = np.tile(X[:1], (len(corners), 1))
    C[:, :lead] = corners
    return np.vstack([X, C])


def pygmo_values(k: int, X: np.ndarray) -> np.ndarray:
    prob = pygmo.problem(pygmo.cec2009(prob_id=k, is_constrained=False, dim=X.shape[1]))
    return np.array([prob.fitness(x) for x in X])


def main() -> None:
    out = {}
    for k in nuf.UFS:
        for n in (30, 5 if k >= 8 else 10):
            X = points(k, n)
            out[f"X{k}_{n}"], out[f"F{k}_{n}"] = X, pygmo_values(k, X)
    np.savez_compressed(Path(__file__).with_name("uf_pygmo.npz"), **out)


if __name__ == "__main__":
    main()
