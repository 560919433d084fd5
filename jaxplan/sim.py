"""MuJoCo (C, CPU) validation of an executed trajectory: contacts, distances, limits, torques.

Layer 9 (docs/design.md, "Layers"). Independent of the planner's own checks: the executed motion is
played densely (default 1 kHz) in the IRB 120's MJCF (:func:`jaxplan.dynamics.mjcf` with
contacts on), the obstacles are mocap bodies moved along their *true* paths, and MuJoCo itself
finds robot-obstacle contacts (``mj_fwdPosition``'s collision detection) and minimum distances
(``mj_geomDistance``). Joint limits are checked on the dense samples; ``mj_inverse`` gives the
torques, integrated (trapezoid) into the energy for a cross-check of the planner's S2.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np

from jaxplan import dynamics, trajectory
from jaxplan.robot import Robot, irb120
from jaxplan.scenarios import Scenario, obstacle_state


#: m/s: a robot closing faster than this on the obstacle it touches caused the contact
APPROACH_TOL = 0.005


class Trajectory(NamedTuple):
    """An executed motion sampled on a time grid: ``t (n,)`` s; ``q, qd, qdd, qddd (n, 6)``."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray


@dataclasses.dataclass(frozen=True)
class Report:
    """What MuJoCo saw.

    Attributes:
        contacts: number of samples with at least one robot-obstacle contact.
        contact_pairs: total robot-obstacle contacts summed over samples.
        min_distance: smallest robot-obstacle signed distance (m) by ``mj_geomDistance``.
        max_abs_q, max_abs_qd, max_abs_qdd, max_abs_qddd: ``(6,)`` per-joint maxima.
        q_in_range: every sample inside the joint ranges (Table 1).
        q_excess: ``(6,)`` rad, per joint the largest excursion beyond its range (0 inside).
        q_out_t: time of the first sample outside a joint range (s; NaN if none).
        within_limits: every sample within Table 2's rate limits (and ranges), with ``tol``.
        energy_J: integral of |tau . qd| dt with tau from ``mj_inverse``.
        energy_per_joint_J: integral of sum_j |tau_j qd_j| dt.
        rate_hz: sampling rate of the check. num_samples.
        robot_caused_contacts: contact samples where the robot's own motion was closing the
            distance to the obstacle it touches faster than ``approach_tol`` (m/s) -- the
            robot moving toward the person, in the sense of ISO/TS 15066 speed and separation
            monitoring (:func:`classify_contact`).
        obstacle_caused_contacts: the other contact samples (robot at rest or moving away:
            the obstacle came to the robot).
        max_approach_speed: the largest such robot closing speed over contact samples (m/s;
            0 without contacts).
        first_contact_t: time of the first contact sample (s; NaN without contacts).
        contact_onsets: contact episodes, per obstacle (a run of consecutive samples in
            contact with that obstacle).
        robot_caused_onsets: the episodes whose first sample is robot-caused (the robot's
            closing speed on that obstacle's pairs above ``approach_tol``): the robot ran into
            it. The rest began with the robot at rest or moving away; their robot-caused
            samples, if any, come later (the arm moving inside an obstacle that came to it).
    """

    contacts: int
    contact_pairs: int
    min_distance: float
    max_abs_q: np.ndarray
    max_abs_qd: np.ndarray
    max_abs_qdd: np.ndarray
    max_abs_qddd: np.ndarray
    q_in_range: bool
    within_limits: bool
    energy_J: float
    energy_per_joint_J: float
    rate_hz: float
    num_samples: int
    robot_caused_contacts: int = 0
    obstacle_caused_contacts: int = 0
    max_approach_speed: float = 0.0
    first_contact_t: float = float("nan")
    contact_onsets: int = 0
    robot_caused_onsets: int = 0
    q_excess: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))
    q_out_t: float = float("nan")

    @property
    def cause(self) -> str:
        """``"none"``, ``"robot"`` (any robot-caused contact sample) or ``"obstacle"``."""
        if self.contacts == 0:
            return "none"
        return "robot" if self.robot_caused_contacts > 0 else "obstacle"

    def to_dict(self) -> dict[str, Any]:
        d = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(self).items()}
        return d | {"cause": self.cause}


def from_plan(plan: trajectory.Plan, rate_hz: float = 1000.0, t0: float = 0.0) -> Trajectory:
    """Sample a :class:`jaxplan.trajectory.Plan` densely (its own polynomials, exact derivatives)."""
    t = np.arange(0.0, float(plan.duration) + 0.5 / rate_hz, 1.0 / rate_hz)
    q, qd, qdd, qddd = (np.asarray(x, float) for x in trajectory.sample(plan, jnp.asarray(t)))
    return Trajectory(t + t0, q, qd, qdd, qddd)


def from_samples(t, q, qd=None, qdd=None, qddd=None) -> Trajectory:
    """A trajectory from samples; missing derivatives by finite differences (np.gradient)."""
    t = np.asarray(t, float)
    q = np.asarray(q, float)
    if t.ndim != 1 or q.shape != (t.shape[0], 6):
        raise ValueError(f"expected t (n,) and q (n, 6), got {t.shape} and {q.shape}")
    qd = np.gradient(q, t, axis=0) if qd is None else np.asarray(qd, float)
    qdd = np.gradient(qd, t, axis=0) if qdd is None else np.asarray(qdd, float)
    qddd = np.gradient(qdd, t, axis=0) if qddd is None else np.asarray(qddd, float)
    return Trajectory(t, q, qd, qdd, qddd)


def _as_trajectory(obj, rate_hz: float) -> Trajectory:
    if isinstance(obj, Trajectory):
        return obj
    if isinstance(obj, trajectory.Plan):
        return from_plan(obj, rate_hz)
    if hasattr(obj, "executed"):  # a realtime Trace
        return Trajectory(*obj.executed(rate_hz))
    if isinstance(obj, dict) or hasattr(obj, "files"):  # dict or np.load(...) of trajectory.npz
        keys = ("qd", "qdd", "qddd")
        return from_samples(obj["t"], obj["q"], *(obj[k] if k in obj else None for k in keys))
    raise ValueError(
        "validate() takes a sim.Trajectory, a trajectory.Plan, a realtime Trace or a dict/npz with "
        f"'t' and 'q'; got {type(obj).__name__}")


class _Scene(NamedTuple):
    """The MuJoCo models of one check: contacts on (with obstacles) and the dynamics model."""

    model: Any
    data: Any
    model_dyn: Any
    data_dyn: Any
    robot_geoms: list[int]
    obs_geoms: list[int]


def _scene(robot: Robot, scenario: Scenario) -> _Scene:
    """Compile both models; size the obstacle spheres to the scenario's radii."""
    num_obs = scenario.num_obstacles
    model = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot, contacts=True, obstacles=num_obs))
    model_dyn = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot))
    robot_geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in robot.capsule_names]
    obs_geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{k}") for k in range(num_obs)]
    radii = np.asarray(scenario.obstacle_radius, float)
    for k, g in enumerate(obs_geoms):  # the broad phase reads rbound/aabb: keep them in step
        model.geom_size[g, 0] = radii[k]
        model.geom_rbound[g] = radii[k]
        model.geom_aabb[g] = (0.0, 0.0, 0.0, radii[k], radii[k], radii[k])
    return _Scene(model, mujoco.MjData(model), model_dyn, mujoco.MjData(model_dyn), robot_geoms,
                  obs_geoms)


def _contact_pairs(scene: _Scene, mask: np.ndarray) -> list[tuple[int, int]]:
    """(robot geom, obstacle geom) of every robot-obstacle contact after ``mj_fwdPosition``."""
    robot_set = set(scene.robot_geoms)
    obs_set = set(g for k, g in enumerate(scene.obs_geoms) if mask[k])
    data = scene.data
    pairs = []
    for c in range(data.ncon):
        g1, g2 = data.contact[c].geom1, data.contact[c].geom2
        if g1 in robot_set and g2 in obs_set:
            pairs.append((g1, g2))
        elif g2 in robot_set and g1 in obs_set:
            pairs.append((g2, g1))
    return pairs


def _approach_speed(scene: _Scene, q, qd, pairs, h: float = 1e-4) -> float:
    """The robot's own closing speed (m/s, > 0 = toward) over the contact ``pairs`` at ``(q, qd)``:
    ``-(d(q + h qd) - d(q)) / h`` with the obstacles held where they are (``mj_geomDistance``)."""
    model, data = scene.model, scene.data
    d0 = [mujoco.mj_geomDistance(model, data, rg, og, 10.0, None) for rg, og in pairs]
    data.qpos[:] = q + h * qd
    mujoco.mj_kinematics(model, data)
    d1 = [mujoco.mj_geomDistance(model, data, rg, og, 10.0, None) for rg, og in pairs]
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    return max(-(b - a) / h for a, b in zip(d0, d1))


class _Play(NamedTuple):
    contacts: int
    pairs: int
    robot_caused: int
    max_approach: float
    first_contact_t: float
    min_distance: float
    power: np.ndarray
    power_joint: np.ndarray
    onsets: int
    robot_onsets: int


def _play(scene: _Scene, traj: Trajectory, p_obs: np.ndarray, mask: np.ndarray,
          approach_tol: float) -> _Play:
    """Every sample: obstacles to their true positions, contacts (classified by the robot's own
    closing speed, :func:`classify_contact`), distances, inverse dynamics."""
    model, data, model_dyn, data_dyn = scene.model, scene.data, scene.model_dyn, scene.data_dyn
    n = traj.t.shape[0]
    contacts = pairs = robot_caused = onsets = robot_onsets = 0
    max_approach, first_t, min_dist = 0.0, float("nan"), np.inf
    power, power_joint = np.empty(n), np.empty(n)
    touching = set()  # obstacle geoms in contact at the previous sample
    for i in range(n):
        data.qpos[:] = traj.q[i]
        for k in range(len(scene.obs_geoms)):
            data.mocap_pos[k] = p_obs[i, k] if mask[k] else (0.0, 0.0, -100.0)
        mujoco.mj_fwdPosition(model, data)
        hits = _contact_pairs(scene, mask)
        if hits:
            speed = _approach_speed(scene, traj.q[i], traj.qd[i], hits)
            contacts += 1
            robot_caused += speed > approach_tol
            max_approach = max(max_approach, speed)
            first_t = traj.t[i] if contacts == 1 else first_t
        now = {og for _, og in hits}
        for og in now - touching:  # an episode starts: who closed the gap?
            onsets += 1
            robot_onsets += _approach_speed(scene, traj.q[i], traj.qd[i],
                                            [h for h in hits if h[1] == og]) > approach_tol
        touching = now
        pairs += len(hits)
        for k, og in enumerate(scene.obs_geoms):
            if mask[k]:
                for rg in scene.robot_geoms:
                    min_dist = min(min_dist, mujoco.mj_geomDistance(model, data, rg, og, 10.0, None))
        data_dyn.qpos[:], data_dyn.qvel[:], data_dyn.qacc[:] = traj.q[i], traj.qd[i], traj.qdd[i]
        mujoco.mj_inverse(model_dyn, data_dyn)
        tau_qd = data_dyn.qfrc_inverse * traj.qd[i]
        power[i] = abs(tau_qd.sum())
        power_joint[i] = np.abs(tau_qd).sum()
    return _Play(contacts, pairs, robot_caused, max_approach, float(first_t), min_dist, power, power_joint,
                 onsets, robot_onsets)


def classify_contact(approach_speed: float, approach_tol: float = APPROACH_TOL) -> str:
    """``"robot"`` if the robot's own closing speed at a contact exceeds ``approach_tol`` (m/s),
    else ``"obstacle"``.

    The closing speed is the rate at which the robot's motion alone shrinks the distance to the
    obstacle it touches (obstacles held still): ISO/TS 15066's speed and separation monitoring
    counts the robot's speed toward the person; a robot at rest (speed 0) or moving away (< 0)
    did not cause the contact -- the obstacle came to it.
    """
    return "robot" if approach_speed > approach_tol else "obstacle"


def validate(trace_or_trajectory, scenario: Scenario, *, robot: Robot | None = None,
             rate_hz: float = 1000.0, tol: float = 1e-6, approach_tol: float = APPROACH_TOL) -> Report:
    """Play an executed motion in MuJoCo with the obstacles on their true paths.

    Args:
        trace_or_trajectory: a :class:`Trajectory`, a :class:`jaxplan.trajectory.Plan` (starting
            at t = 0), a :class:`jaxplan.realtime.Trace`, or a dict/npz with ``t`` and ``q``.
        scenario: the (unbatched) scenario whose true obstacle paths are used.
        robot: the robot (default IRB 120).
        rate_hz: sampling rate for Plans and Traces (default 1 kHz).
        tol: relative tolerance on the rate limits (numerical noise).
        approach_tol: robot closing speed (m/s) above which a contact counts as robot-caused
            (:func:`classify_contact`).

    Returns:
        A :class:`Report`.
    """
    robot = irb120() if robot is None else robot
    traj = _as_trajectory(trace_or_trajectory, rate_hz)
    mask = np.asarray(scenario.obstacle_mask)
    p_obs = np.asarray(obstacle_state(scenario, jnp.asarray(traj.t))[0], float)  # (n, O, 3)
    played = _play(_scene(robot, scenario), traj, p_obs, mask, approach_tol)
    contacts, pairs, min_dist, power, power_joint = (played.contacts, played.pairs, played.min_distance,
                                                     played.power, played.power_joint)

    n = traj.t.shape[0]
    lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
    max_abs = [np.abs(x).max(axis=0) for x in (traj.q, traj.qd, traj.qdd, traj.qddd)]
    beyond = np.maximum(np.maximum(traj.q - hi, lo - traj.q), 0.0)  # (n, 6) rad outside the range
    out = np.flatnonzero((beyond > tol).any(axis=1)) if n else np.zeros(0, int)
    q_in_range = out.size == 0
    rates_ok = all((m <= np.asarray(lim, float) * (1 + tol)).all() for m, lim in
                   zip(max_abs[1:], (robot.qd_max, robot.qdd_max, robot.qddd_max)))
    return Report(
        contacts=int(contacts), contact_pairs=int(pairs), min_distance=float(min_dist),
        max_abs_q=max_abs[0], max_abs_qd=max_abs[1], max_abs_qdd=max_abs[2], max_abs_qddd=max_abs[3],
        q_in_range=q_in_range, within_limits=bool(q_in_range and rates_ok),
        energy_J=float(np.trapezoid(power, traj.t)) if n > 1 else 0.0,
        energy_per_joint_J=float(np.trapezoid(power_joint, traj.t)) if n > 1 else 0.0,
        rate_hz=float(rate_hz), num_samples=int(n),
        robot_caused_contacts=int(played.robot_caused),
        obstacle_caused_contacts=int(played.contacts - played.robot_caused),
        max_approach_speed=float(played.max_approach), first_contact_t=played.first_contact_t,
        contact_onsets=int(played.onsets), robot_caused_onsets=int(played.robot_onsets),
        q_excess=beyond.max(axis=0) if n else np.zeros(lo.shape), q_out_t=float(traj.t[out[0]]) if out.size else float("nan"),
    )
