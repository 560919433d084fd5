"""Rigid-body dynamics of the robot: its MJCF, MJX inverse dynamics, mechanical power.

Layer 3 (docs/design.md, "Layers"): imports ``robot``.

:func:`mjcf` writes a MuJoCo model of the robot from the same :class:`~jaxplan.robot.Robot`
data that kinematics and the envelope use: the URDF kinematic tree (joint origins and axes), the
URDF inertials, and capsule geoms equal to the envelope. The dynamics model has contacts
disabled (the planner has its own collision model; docs/design.md, "Performance notes": MJX
inverse dynamics would otherwise run collision first).

:func:`inverse_dynamics` runs the smooth-dynamics kernels of ``mujoco.mjx.inverse``
(kinematics, com_pos, com_vel, rne with the acceleration term: tau = M(q) qdd + c(q, qd) + g(q)
in one Newton-Euler pass, no mass matrix) and skips the
collision, constraint, sensor and passive-force stages, which this model does not have (faster
to compile; tested equal to the C ``mj_inverse``). The MJX
model's *structure* (tree, joint types) comes from a MuJoCo model compiled once per robot
structure; its *numbers* -- joint origins, masses, centres of mass, inertias (diagonalised here by
``eigh``, as MuJoCo's compiler does for ``fullinertia``), gravity -- are taken from the Robot's
traced arrays at call time. So a Robot passed as a jit argument, or vmapped over payloads, works.
Never call it un-jitted in a loop (eager MJX takes seconds per call): jit at the boundary.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import _env
from jaxplan._checks import as_float, check_last
from jaxplan._precision import highest
from jaxplan.robot import NUM_JOINTS, Robot, dh_frames_numpy

Array = jax.Array

_AXES = ("1 0 0", "0 1 0", "0 0 1")
# tool0 = flange rotated +90 deg about y (URDF); MuJoCo quaternions are (w, x, y, z).
_TOOL0_QUAT = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)


def _host_values(robot: Robot) -> dict[str, np.ndarray]:
    """The robot's numbers as float64 numpy arrays (ValueError under a trace)."""
    names = ("dh_d", "dh_a", "dh_alpha", "theta_offset", "q_min", "q_max", "capsule_a",
             "capsule_b", "capsule_radius", "joint_pos", "link_mass", "link_com",
             "link_inertia", "gravity")
    out = {}
    for n in names:
        v = getattr(robot, n)
        if isinstance(v, jax.core.Tracer):
            raise ValueError(
                "mjcf(robot) needs concrete robot values (it writes numbers into XML); call it "
                "outside jit/vmap"
            )
        out[n] = np.asarray(v, dtype=np.float64)
    return out


def _fmt(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.ravel(v))


def _body_origins_home(joint_pos: np.ndarray) -> np.ndarray:
    """World positions of base_link, link_1..link_6 origins at q = 0 (URDF rpy are all 0)."""
    return np.concatenate([np.zeros((1, 3)), np.cumsum(joint_pos, axis=0)], axis=0)


def _capsule_geoms(robot: Robot, v: dict[str, np.ndarray], geom_flags: str) -> dict[int, list[str]]:
    """The envelope's capsules as MJCF geoms, grouped by the body (DH frame) that carries them.

    Body-frame coordinates are the envelope's home-pose coordinates minus the body origin.
    """
    origins = _body_origins_home(v["joint_pos"])
    home = dh_frames_numpy(v["dh_d"], v["dh_a"], v["dh_alpha"], v["theta_offset"], np.zeros(NUM_JOINTS))
    geoms: dict[int, list[str]] = {i: [] for i in range(NUM_JOINTS + 1)}
    for c, frame in enumerate(robot.capsule_frame):
        T = home[frame]
        pa = T[:3, :3] @ v["capsule_a"][c] + T[:3, 3] - origins[frame]
        pb = T[:3, :3] @ v["capsule_b"][c] + T[:3, 3] - origins[frame]
        r = v["capsule_radius"][c]
        name = robot.capsule_names[c]
        if np.linalg.norm(pb - pa) < 1e-12:
            geoms[frame].append(
                f'<geom name="{name}" type="sphere" pos="{_fmt(pa)}" size="{r:.17g}" {geom_flags}/>'
            )
        else:
            geoms[frame].append(
                f'<geom name="{name}" type="capsule" fromto="{_fmt(pa)} {_fmt(pb)}" size="{r:.17g}" {geom_flags}/>'
            )
    return geoms


def _inertial(v: dict[str, np.ndarray], i: int) -> str:
    """The ``<inertial>`` element of body ``i`` (0 = base_link) from the URDF inertials."""
    I = v["link_inertia"][i]
    full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
    return (f'<inertial pos="{_fmt(v["link_com"][i])}" mass="{v["link_mass"][i]:.17g}" '
            f'fullinertia="{_fmt(full)}"/>')


def _robot_bodies(robot: Robot, v: dict[str, np.ndarray], geoms: dict[int, list[str]],
                  tool0_site: bool) -> list[str]:
    """The nested bodies base_link, link_1..link_6 (joints, inertials, geoms, flange sites)."""
    lines = [f'<body name="{robot.link_names[0]}" pos="0 0 0">', _inertial(v, 0), *geoms[0]]
    for j in range(NUM_JOINTS):
        i = j + 1
        lines += [
            f'<body name="{robot.link_names[i]}" pos="{_fmt(v["joint_pos"][j])}">',
            f'<joint name="joint_{i}" type="hinge" axis="{_AXES[robot.joint_axis[j]]}" '
            f'range="{v["q_min"][j]:.17g} {v["q_max"][j]:.17g}"/>',
            _inertial(v, i),
            *geoms[i],
        ]
    if tool0_site:
        lines += ['<site name="flange" pos="0 0 0" size="0.005"/>',
                  f'<site name="tool0" pos="0 0 0" quat="{_fmt(_TOOL0_QUAT)}" size="0.005"/>']
    return lines + ["</body>"] * (NUM_JOINTS + 1)


def _obstacle_bodies(obstacles: int) -> list[str]:
    """Mocap bodies ``obstacle_k`` with a unit sphere geom each, parked below the floor."""
    return [
        f'<body name="obstacle_{k}" mocap="true" pos="0 0 -10">'
        f'<geom name="obstacle_{k}" type="sphere" size="0.05" contype="2" conaffinity="1" '
        f'rgba="0.9 0.2 0.2 0.5"/></body>'
        for k in range(obstacles)
    ]


def mjcf(robot: Robot, *, contacts: bool = False, obstacles: int = 0, timestep: float = 0.001,
         tool0_site: bool = True) -> str:
    """The robot as a MuJoCo MJCF string.

    Bodies ``base_link`` (welded to the world) and ``link_1``..``link_6`` follow the URDF tree
    with the Robot's ``joint_pos``, ``joint_axis``, inertials and joint ranges; every envelope
    capsule becomes a capsule geom (a sphere geom when its length is zero) on the body whose DH
    frame carries it. Its body-frame coordinates are the envelope's home-pose coordinates minus
    the body origin, which is valid because every URDF link frame is axis-aligned with the base
    at q = 0 (all rpy are 0 for the IRB 120).

    Args:
        robot: the robot model (concrete values: call outside jit).
        contacts: False for the dynamics model (contact flag disabled, geoms collide with
            nothing); True for validation, where robot geoms collide with obstacle geoms only.
        obstacles: number of mocap obstacle bodies ``obstacle_0..`` with a unit sphere geom each
            (set their size and mocap position per frame; used by ``jaxplan.sim``).
        timestep: simulation timestep (s).
        tool0_site: add sites ``flange`` (DH frame 6 origin) and ``tool0`` (its URDF frame).

    Returns:
        The XML text.
    """
    v = _host_values(robot)
    # contype/conaffinity: robot geoms are type 1 and collide only with obstacles (type 2).
    robot_geom = 'contype="1" conaffinity="2"' if contacts else 'contype="0" conaffinity="0"'
    lines = _robot_bodies(robot, v, _capsule_geoms(robot, v, robot_geom), tool0_site)
    flag = "" if contacts else '<flag contact="disable"/>'
    return "\n".join([
        f'<mujoco model="{robot.name}">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{timestep:.17g}" gravity="{_fmt(v["gravity"])}">{flag}</option>',
        "  <worldbody>",
        *("    " + line for line in lines),
        *("    " + line for line in _obstacle_bodies(obstacles)),
        "  </worldbody>",
        "</mujoco>",
        "",
    ])


def mj_model(robot: Robot, **kwargs):
    """A compiled ``mujoco.MjModel`` of :func:`mjcf` (C MuJoCo; host side)."""
    import mujoco  # noqa: PLC0415

    return mujoco.MjModel.from_xml_string(mjcf(robot, **kwargs))


@functools.lru_cache(maxsize=16)
def _template(structure: tuple, dtype_name: str):
    """The MJX model of a robot structure, numbers to be overwritten (cached per structure)."""
    joint_axis, = structure
    mjx = _env.import_mjx()
    import mujoco  # noqa: PLC0415

    # Structure only: unit placeholders for numbers that dynamics_model() overwrites.
    body = []
    for j in range(NUM_JOINTS):
        body.append(
            f'<body name="l{j + 1}"><joint type="hinge" axis="{_AXES[joint_axis[j]]}"/>'
            '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
        )
    xml = (
        '<mujoco><compiler angle="radian" inertiafromgeom="false"/>'
        '<option><flag contact="disable"/></option><worldbody>'
        '<body name="l0"><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
        + "".join(body) + "</body>" * (NUM_JOINTS + 1) + "</worldbody></mujoco>"
    )
    # Concrete arrays even when first called under a jit trace (nothing traced may be cached).
    with jax.ensure_compile_time_eval():
        # on this process's device: MJX's default, jax.devices()[0], is another process's device in
        # a multi-process run (jax.distributed), and its arrays could not be closed over here
        m = mjx.put_model(mujoco.MjModel.from_xml_string(xml), device=jax.local_devices()[0])
        return _cast_floats(m, jnp.dtype(dtype_name))


def _cast_floats(tree, dtype):
    def cast(x):
        if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jnp.floating):
            return x.astype(dtype)
        return x

    return jax.tree_util.tree_map(cast, tree)


def _rotation_to_quat(R: Array) -> Array:
    """Rotation matrix ``(3, 3)`` -> unit quaternion (w, x, y, z), branch-free (Shepperd)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    cands = jnp.stack([
        jnp.stack([1 + tr, R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]),
        jnp.stack([R[2, 1] - R[1, 2], 1 + R[0, 0] - R[1, 1] - R[2, 2], R[0, 1] + R[1, 0], R[0, 2] + R[2, 0]]),
        jnp.stack([R[0, 2] - R[2, 0], R[0, 1] + R[1, 0], 1 - R[0, 0] + R[1, 1] - R[2, 2], R[1, 2] + R[2, 1]]),
        jnp.stack([R[1, 0] - R[0, 1], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1], 1 - R[0, 0] - R[1, 1] + R[2, 2]]),
    ])
    k = jnp.argmax(jnp.stack([tr, R[0, 0], R[1, 1], R[2, 2]]))
    q = cands[k]
    return q / jnp.linalg.norm(q)


def _principal(I: Array) -> tuple[Array, Array]:
    """Inertia tensor ``(3, 3)`` -> principal moments ``(3,)`` and frame quaternion ``(4,)``."""
    w, V = jnp.linalg.eigh(I)
    V = V.at[:, 2].multiply(jnp.sign(jnp.linalg.det(V)))  # right-handed
    return w, _rotation_to_quat(V)


def dynamics_model(robot: Robot):
    """The MJX model of ``robot`` with its (possibly traced) numbers filled in.

    Body order in the MJX model: world, base_link, link_1..link_6.
    """
    m = _template((tuple(robot.joint_axis),), jnp.dtype(robot.dtype).name)
    dtype = robot.dtype
    inertia, iquat = jax.vmap(_principal)(robot.link_inertia.astype(dtype))
    zero3 = jnp.zeros((1, 3), dtype)
    body_pos = jnp.concatenate([zero3, zero3, robot.joint_pos.astype(dtype)])
    body_ipos = jnp.concatenate([zero3, robot.link_com.astype(dtype)])
    body_mass = jnp.concatenate([jnp.zeros((1,), dtype), robot.link_mass.astype(dtype)])
    body_inertia = jnp.concatenate([zero3, inertia])
    body_iquat = jnp.concatenate([jnp.asarray([[1, 0, 0, 0]], dtype), iquat])
    opt = m.opt.replace(gravity=robot.gravity.astype(dtype))
    return m.replace(body_pos=body_pos, body_ipos=body_ipos, body_mass=body_mass,
                     body_inertia=body_inertia, body_iquat=body_iquat, opt=opt)


@jax.jit
def _smooth_inverse(m, d0, qi, qdi, qddi):
    """tau of one state ``(6,)``: the smooth-dynamics part of ``mjx.inverse`` (no collision,
    constraints, sensors, passive forces: the model has none), as C MuJoCo's ``mj_inverse`` does
    it: recursive Newton-Euler with the acceleration term (``rne`` flg_acc), tau = M(q) qdd +
    bias(q, qd) in one pass -- no composite-rigid-body mass matrix (``crb``), no ``mul_m``.

    Jitted on its own and written for one state: JAX traces MJX's Python once per model
    structure and dtype and reuses that trace at every call site (the optimiser's swarm and
    archive evaluations, every compile in the process); ``vmap`` then batches the traced
    program, which is much cheaper than tracing MJX under ``vmap`` again.
    """
    mjx = _env.import_mjx()
    with highest():  # MJX's rotations at true float32 on a GPU (jaxplan/_precision.py)
        d = d0.replace(qpos=qi, qvel=qdi, qacc=qddi)
        d = mjx.kinematics(m, d)
        d = mjx.com_pos(m, d)
        d = mjx.com_vel(m, d)
        return mjx.rne(m, d, flg_acc=True).qfrc_bias


def inverse_dynamics(robot: Robot, q, qd, qdd) -> Array:
    """Joint torques that produce ``qdd`` at state ``(q, qd)``: tau = M(q) qdd + C(q, qd) qd + g(q).

    Args:
        robot: the robot model (traced values allowed).
        q, qd, qdd: ``(..., 6)`` rad, rad/s, rad/s^2 (broadcast to a common batch shape).

    Returns:
        ``(..., 6)`` joint torques, N m (MJX ``qfrc_inverse``; no friction, no armature).
    """
    mjx = _env.import_mjx()
    q, qd, qdd = (as_float(x, robot) for x in (q, qd, qdd))
    for x, n in ((q, "q"), (qd, "qd"), (qdd, "qdd")):
        check_last(x, (NUM_JOINTS,), n)
    dtype = jnp.result_type(q.dtype, qd.dtype, qdd.dtype, robot.dtype)
    robot_d = robot if robot.dtype == dtype else _cast_floats(robot, dtype)
    batch = jnp.broadcast_shapes(q.shape[:-1], qd.shape[:-1], qdd.shape[:-1])
    flat = [jnp.broadcast_to(x.astype(dtype), batch + (NUM_JOINTS,)).reshape((-1, NUM_JOINTS))
            for x in (q, qd, qdd)]
    m = dynamics_model(robot_d)
    d0 = _cast_floats(mjx.make_data(m, device=jax.local_devices()[0]), dtype)

    tau = jax.vmap(_smooth_inverse, in_axes=(None, None, 0, 0, 0))(m, d0, *flat)
    # With x64 enabled, MJX's numpy constants promote float32 work to float64: return the dtype
    # that was asked for.
    tau = tau.astype(dtype)
    return tau.reshape(batch + (NUM_JOINTS,))


def power(robot: Robot, q, qd, qdd, *, per_joint: bool = False) -> Array:
    """Mechanical power drawn by the joints (integrand of the paper's eq. (12)).

    Args:
        robot: the robot model.
        q, qd, qdd: ``(..., 6)`` state and acceleration.
        per_joint: False -> |tau . qd| (total mechanical power, the paper's eq. (12) as
            docs/design.md, "Reading the paper", reads it: braking joints offset driving ones);
            True -> sum_j |tau_j qd_j| (each joint's power counted as a cost, as cuRobo reports
            energy).

    Returns:
        ``(...,)`` W.
    """
    tau = inverse_dynamics(robot, q, qd, qdd)
    qd = jnp.broadcast_to(as_float(qd, robot), tau.shape).astype(tau.dtype)
    if per_joint:
        return jnp.sum(jnp.abs(tau * qd), axis=-1)
    return jnp.abs(jnp.sum(tau * qd, axis=-1))
