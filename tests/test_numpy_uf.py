"""The numpy port of UF1-UF10 (experiments/_numpy_uf.py) against pygmo.cec2009 and jaxplan.moo.uf.

1000 uniform points per function inside the box plus its 2 x 2 (x 2) corners of the leading
variables, to 1e-10 (relative and absolute); bounds exactly. The last tests check that these
comparisons fail on a port with a sign error, two variables swapped, the objectives swapped or a
wrong bound.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pygmo
import pytest

from experiments import _numpy_uf as nuf
from jaxplan import moo

N_VAR, N_POINTS, TOL = 30, 1000, 1e-10


def _pygmo(k):
    return pygmo.problem(pygmo.cec2009(prob_id=k, is_constrained=False, dim=N_VAR))


def _points(k):
    """N_POINTS uniform points in UFk's box, then the corners of x1 (and x2 for UF8-UF10)."""
    lo, hi = nuf.bounds(k, N_VAR)
    X = np.random.default_rng(100 + k).uniform(lo, hi, size=(N_POINTS, N_VAR))
    lead = 2 if k >= 8 else 1
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * lead)).reshape(lead, -1).T
    C = np.tile(X[:1], (len(corners), 1))
    C[:, :lead] = corners
    return np.vstack([X, C])


def _pygmo_values(k, X):
    prob = _pygmo(k)
    return np.array([prob.fitness(x) for x in X])


def _close(got, ref):
    np.testing.assert_allclose(got, ref, rtol=TOL, atol=TOL)


@pytest.mark.parametrize("k", nuf.UFS)
def test_bounds_match_pygmo_and_jaxplan(k):
    lo, hi = nuf.bounds(k, N_VAR)
    plo, phi = _pygmo(k).get_bounds()
    jlo, jhi = moo.uf_bounds(k, N_VAR)
    for a, b in ((lo, plo), (hi, phi), (lo, jlo), (hi, jhi)):
        np.testing.assert_array_equal(a, b)
    assert lo.dtype == hi.dtype == np.float64


@pytest.mark.parametrize("k", nuf.UFS)
def test_values_match_pygmo_and_jaxplan_float64(k):
    X = _points(k)
    got = nuf.evaluate(k, X)
    assert got.shape == (len(X), nuf.num_objectives(k)) and got.dtype == np.float64
    assert np.all(np.isfinite(got))
    _close(got, _pygmo_values(k, X))
    p = moo.uf(k, N_VAR, dtype=jnp.float64)
    _close(got, np.asarray(jax.vmap(p.fn)(jnp.asarray(X, jnp.float64))))
    assert p.num_objectives == nuf.num_objectives(k)


def test_other_sizes_match_pygmo():
    """n = 10 (UF1-UF7) and n = 5 (UF8-UF10): the index sets and j / n depend on n."""
    for k in nuf.UFS:
        n = 5 if k >= 8 else 10
        prob = pygmo.problem(pygmo.cec2009(prob_id=k, is_constrained=False, dim=n))
        lo, hi = nuf.bounds(k, n)
        X = np.random.default_rng(k).uniform(lo, hi, size=(50, n))
        _close(nuf.evaluate(k, X), np.array([prob.fitness(x) for x in X]))


def _mutants(port):
    """Wrong ports: sign of x4 flipped, x4 and x5 swapped (J1 / J2 mixed up), objectives swapped."""
    def flip(k, X):
        X = np.array(X)
        X[:, 3] *= -1
        return port(k, X)

    def swap_vars(k, X):
        return port(k, np.array(X)[:, [0, 1, 2, 4, 3, *range(5, X.shape[1])]])

    def swap_objs(k, X):
        return port(k, X)[:, ::-1]

    return {"sign": flip, "variables": swap_vars, "objectives": swap_objs}


@pytest.mark.parametrize("k", nuf.UFS)
def test_the_value_check_can_fail(k):
    X = _points(k)[:200]
    ref = _pygmo_values(k, X)
    for name, wrong in _mutants(nuf.evaluate).items():
        with pytest.raises(AssertionError):
            _close(wrong(k, X), ref)


@pytest.mark.parametrize("k", nuf.UFS)
def test_the_bounds_check_can_fail(k):
    plo, phi = _pygmo(k).get_bounds()
    for i in (0, 1, N_VAR - 1):
        lo, hi = nuf.bounds(k, N_VAR)
        lo[i] -= 1.0
        hi[i] += 0.5
        for a, b in ((lo, plo), (hi, phi)):
            with pytest.raises(AssertionError):
                np.testing.assert_array_equal(a, b)


def test_bad_inputs():
    with pytest.raises(ValueError, match="1..10"):
        nuf.bounds(11)
    with pytest.raises(ValueError, match="n >= 5"):
        nuf.evaluate(8, np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"\(N, n\)"):
        nuf.evaluate(1, np.zeros(30))
