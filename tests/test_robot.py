"""The robot model: the paper's tables, SI units, and clear errors for malformed robots."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from jaxplan import robot as robot_mod


def test_tables_in_si_units():
    r = jaxplan.irb120()
    np.testing.assert_allclose(np.asarray(r.dh_d), [0.29, 0, 0, 0.302, 0, 0.072])
    np.testing.assert_allclose(np.asarray(r.dh_a), [0, 0.27, 0.07, 0, 0, 0])
    np.testing.assert_allclose(np.rad2deg(np.asarray(r.q_min)), [-165, -110, -110, -160, -120, -400])
    np.testing.assert_allclose(np.rad2deg(np.asarray(r.q_max)), [165, 110, 70, 160, 120, 400])
    np.testing.assert_allclose(np.asarray(r.qd_max), [1.92, 1.48, 1.57, 2.442, 2.09, 2.26])
    np.testing.assert_allclose(np.asarray(r.qdd_max), [5.57, 6.39, 5.39, 5.04, 6.39, 6.57])
    np.testing.assert_allclose(np.asarray(r.qddd_max), [20, 25, 20, 25, 20, 20])
    assert r.num_capsules == len(r.capsule_names) == np.asarray(r.capsule_radius).shape[0]


def test_robot_is_a_pytree_with_static_structure():
    r = jaxplan.irb120()
    leaves, treedef = jax.tree_util.tree_flatten(r)
    assert all(isinstance(x, jax.Array) for x in leaves)
    r2 = jax.tree_util.tree_unflatten(treedef, leaves)
    assert r2.capsule_frame == r.capsule_frame
    # vmapping over a leaf (e.g. a sweep of radii) works
    radii = jnp.stack([r.capsule_radius, r.capsule_radius * 1.1])
    out = jax.vmap(lambda rad: r.replace(capsule_radius=rad).capsule_radius.sum())(radii)
    assert out.shape == (2,)


def test_malformed_robot_raises_value_error_naming_the_shape():
    r = jaxplan.irb120()
    with pytest.raises(ValueError, match=r"dh_d must have shape \(6,\)"):
        robot_mod.validate(dataclasses.replace(r, dh_d=jnp.zeros(5)))
    with pytest.raises(ValueError, match=r"capsule_radius must have shape"):
        robot_mod.validate(dataclasses.replace(r, capsule_radius=jnp.zeros(3)))
    with pytest.raises(ValueError, match="self_pairs"):
        robot_mod.validate(dataclasses.replace(r, self_pairs=((0, 99),)))
    with pytest.raises(ValueError, match="float dtype"):
        jaxplan.irb120(jnp.int32)
    with pytest.raises(ValueError, match="Robot"):
        robot_mod.validate("not a robot")


def test_public_functions_reject_a_malformed_robot():
    bad = dataclasses.replace(jaxplan.irb120(), dh_a=jnp.zeros(4))
    with pytest.raises(ValueError, match=r"dh_a must have shape \(6,\)"):
        jaxplan.fk(bad, jnp.zeros(6))
    with pytest.raises(ValueError, match=r"dh_a must have shape \(6,\)"):
        jaxplan.ik(bad, jnp.eye(4))
