"""MJX inverse dynamics against the C library (mj_inverse) and the reference inertial table."""

import re
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import jaxplan
from jaxplan import dynamics

REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference" / "irb120.md"


@pytest.fixture(scope="module")
def robot():
    return jaxplan.irb120()


@pytest.fixture(scope="module")
def inv():
    return jax.jit(dynamics.inverse_dynamics)


def _states(robot, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 6))
    qd = rng.uniform(-1, 1, (n, 6)) * np.asarray(robot.qd_max)
    qdd = rng.uniform(-1, 1, (n, 6)) * np.asarray(robot.qdd_max)
    return q, qd, qdd


def _mj_inverse(model, q, qd, qdd):
    d = mujoco.MjData(model)
    out = np.empty_like(q)
    for i in range(len(q)):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[i], qd[i], qdd[i]
        mujoco.mj_inverse(model, d)
        out[i] = d.qfrc_inverse
    return out


def _reference_inertials():
    """Parse the inertial table of shared/reference/irb120.md (link_6's row per its note)."""
    if not REFERENCE.exists():
        pytest.skip(f"{REFERENCE} not found")
    rows = {}
    for line in REFERENCE.read_text().splitlines():
        m = re.match(r"\|\s*(base_link|link_\d)\s*\|\s*([\d.e-]+)\s*\|\s*\(([^)]*)\)\s*\|(.*)\|", line)
        if m:
            name, mass, com, rest = m.groups()
            vals = [float(x) for x in rest.split("|")]
            rows[name] = (float(mass), [float(x) for x in com.split(",")], vals)
    assert len(rows) == 7
    # The note below the table: link_6's tensor is diag(0.001) with zero off-diagonals.
    rows["link_6"] = (rows["link_6"][0], rows["link_6"][1], [0.001, 0, 0, 0.001, 0, 0.001])
    return rows


def test_model_inertials_equal_the_reference_table(robot):
    model = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot))
    for name, (mass, com, (ixx, ixy, ixz, iyy, iyz, izz)) in _reference_inertials().items():
        b = model.body(name)
        assert b.mass[0] == pytest.approx(mass, rel=1e-12)
        np.testing.assert_allclose(b.ipos, com, atol=1e-12)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, b.iquat)
        R = R.reshape(3, 3)
        full = R @ np.diag(b.inertia) @ R.T
        ref = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        np.testing.assert_allclose(full, ref, atol=1e-10)
    assert sum(model.body(f"link_{i}").mass[0] for i in range(1, 7)) == pytest.approx(11.931)


def test_mjx_inverse_dynamics_matches_mj_inverse(robot, inv):
    q, qd, qdd = _states(robot, 300, seed=0)
    ref = _mj_inverse(mujoco.MjModel.from_xml_string(dynamics.mjcf(robot)), q, qd, qdd)
    tau = np.asarray(inv(robot, q, qd, qdd))
    assert tau.shape == (300, 6)
    np.testing.assert_allclose(tau, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())


def test_traced_robot_numbers_are_used(robot, inv):
    """A payload on link_6 and a different gravity, passed as traced values, match MuJoCo C."""
    heavy = robot.replace(link_mass=robot.link_mass.at[6].set(3.0),
                          link_com=robot.link_com.at[6].set(jnp.array([0.05, 0.0, 0.01])),
                          gravity=jnp.array([0.0, 0.5, -9.7]))
    q, qd, qdd = _states(robot, 50, seed=1)
    ref = _mj_inverse(mujoco.MjModel.from_xml_string(dynamics.mjcf(heavy)), q, qd, qdd)
    np.testing.assert_allclose(np.asarray(inv(heavy, q, qd, qdd)), ref, rtol=1e-8,
                               atol=1e-8 * np.abs(ref).max())
    # vmapped over two robots = each one alone
    both = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), robot, heavy)
    out = jax.jit(jax.vmap(dynamics.inverse_dynamics, in_axes=(0, None, None, None)))(both, q, qd, qdd)
    np.testing.assert_allclose(np.asarray(out[1]), ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())


def test_power_is_tau_dot_qd(robot):
    q, qd, qdd = _states(robot, 20, seed=2)
    ref_tau = _mj_inverse(mujoco.MjModel.from_xml_string(dynamics.mjcf(robot)), q, qd, qdd)
    p_total = np.asarray(jax.jit(dynamics.power)(robot, q, qd, qdd))
    p_joint = np.asarray(jax.jit(lambda *a: dynamics.power(*a, per_joint=True))(robot, q, qd, qdd))
    np.testing.assert_allclose(p_total, np.abs((ref_tau * qd).sum(-1)), rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(p_joint, np.abs(ref_tau * qd).sum(-1), rtol=1e-8, atol=1e-9)
    assert (p_joint >= p_total - 1e-12).all()


def test_batch_shapes_vmap_and_no_recompile(robot):
    traces = []

    def f(robot, q, qd, qdd):
        traces.append(1)
        return dynamics.inverse_dynamics(robot, q, qd, qdd)

    jf = jax.jit(f)
    q, qd, qdd = _states(robot, 6, seed=3)
    q, qd, qdd = (x.reshape(3, 2, 6) for x in (q, qd, qdd))
    tau = jf(robot, q, qd, qdd)
    assert tau.shape == (3, 2, 6)
    jf(robot, q + 0.1, qd, qdd)
    assert len(traces) == 1
    single = jax.jit(dynamics.inverse_dynamics)(robot, q[1, 0], qd[1, 0], qdd[1, 0])
    assert single.shape == (6,)
    np.testing.assert_allclose(np.asarray(single), np.asarray(tau[1, 0]), rtol=1e-10, atol=1e-10)
    # broadcasting qdd = 0 (gravity + Coriolis only)
    assert jax.jit(dynamics.inverse_dynamics)(robot, q, qd, jnp.zeros(6)).shape == (3, 2, 6)


def test_float32(robot):
    r32 = jaxplan.irb120(jnp.float32)
    q, qd, qdd = _states(robot, 10, seed=4)
    tau32 = jax.jit(dynamics.inverse_dynamics)(r32, *(jnp.asarray(x, jnp.float32) for x in (q, qd, qdd)))
    assert tau32.dtype == jnp.float32
    ref = _mj_inverse(mujoco.MjModel.from_xml_string(dynamics.mjcf(robot)), q, qd, qdd)
    np.testing.assert_allclose(np.asarray(tau32), ref, atol=1e-3 * np.abs(ref).max())


def test_nan_state_gives_nan_torque(robot):
    q, qd, qdd = _states(robot, 2, seed=5)
    q[0, 2] = np.nan
    tau = np.asarray(jax.jit(dynamics.inverse_dynamics)(robot, q, qd, qdd))
    assert np.isnan(tau[0]).any() and np.isfinite(tau[1]).all()


def test_bad_shapes_and_traced_mjcf_raise_value_error(robot):
    with pytest.raises(ValueError, match="qd must have shape"):
        dynamics.inverse_dynamics(robot, jnp.zeros(6), jnp.zeros(5), jnp.zeros(6))
    with pytest.raises(ValueError, match="concrete"):
        jax.jit(lambda r: len(dynamics.mjcf(r)))(robot)


def test_import_and_first_call_print_nothing_to_stdout():
    code = ("import jaxplan, jax; r = jaxplan.irb120(); "
            "jax.jit(jaxplan.dynamics.inverse_dynamics)(r, jax.numpy.zeros(6), jax.numpy.zeros(6), jax.numpy.zeros(6))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""
