"""Scenarios for the real-time loop: a robot task, obstacles on their true paths, a camera.

Layer 8 (``docs/design.md``, "Layers"; with ``realtime``).

A :class:`Scenario` holds the start and goal configurations, each obstacle's *true* motion
(positions and velocities on a fine time grid, interpolated by cubic Hermite splines in
:func:`obstacle_state`), radii with a padding mask (1-3 obstacles in padded arrays), and the
camera (:class:`jaxplan.prediction.camera.Camera`). Scenarios are pytrees; a batch is a Scenario
whose leaves have a leading axis (:func:`sample`), which ``jax.vmap`` maps over.

The paper's task (section 5): the end effector goes from (24, 112, 14) mm to (-32, 553, -31) mm.
In the robot's base frame the first point lies 0.11 m from the base axis, 14 mm above the floor,
inside the base itself, so the points must be in a work-object frame that the paper does not
give. :data:`PAPER_WOBJ` is ours: a translation (0.30, -0.28, 0.25) m from the base frame, no
rotation, which puts both points 0.33-0.36 m in front of the robot at 0.22-0.26 m height; the
tool points straight down (flange z = -z of the base; flange x = -x of the base), the TCP is the
flange (the paper gives no tool). The IK branch is the one nearest to an elbow-up, wrist-down
reference pose.

:func:`example_problem` is the same task as one re-planning problem
(:class:`jaxplan.planner.ReplanProblem`) with a static obstacle on the straight joint-space path.
"""

from __future__ import annotations

import dataclasses
import inspect

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan._checks import bad_value
from jaxplan._pytree import static_field
from jaxplan import kinematics, planner, trajectory
from jaxplan import _random_scenarios
from jaxplan._random_scenarios import MOTION_NAMES, START_TRIES, START_WINDOW, sample_batch  # noqa: F401  (re-exported)
from jaxplan.envelope import Obstacles
from jaxplan.prediction import camera as camera_mod
from jaxplan.prediction import motion
from jaxplan.robot import Robot, irb120

Array = jax.Array

# The paper's task points (mm) and our work-object frame (m) for them.
PAPER_START_MM = (24.0, 112.0, 14.0)
PAPER_GOAL_MM = (-32.0, 553.0, -31.0)
PAPER_WOBJ = (0.30, -0.28, 0.25)
TOOL_DOWN = ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0))  # R_base_flange
_Q_REF = (0.0, 0.3, 0.3, 0.0, 1.0, 0.0)  # elbow up, wrist pointing down


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Scenario:
    """One re-planning scenario (batch it by giving every leaf a leading axis).

    Attributes:
        q_start: ``(6,)`` start configuration (rad); the robot starts at rest.
        q_goal: ``(6,)`` goal configuration (rad).
        obstacle_p: ``(N, O, 3)`` true obstacle positions at ``t_i = i * truth_dt`` (m).
        obstacle_v: ``(N, O, 3)`` true velocities (m/s).
        obstacle_radius: ``(O,)`` m.
        obstacle_mask: ``(O,)`` bool, False for padding.
        camera: the sensor (rate, noise, dropouts, latency).
        truth_dt: static, spacing of the truth grid (s).
        name: static label.
    """

    q_start: Array
    q_goal: Array
    obstacle_p: Array
    obstacle_v: Array
    obstacle_radius: Array
    obstacle_mask: Array
    camera: camera_mod.Camera
    truth_dt: float = static_field(0.01)
    name: str = static_field("scenario")

    @property
    def duration(self) -> float:
        """Length of the truth grid (s): the longest a run of this scenario can last."""
        return (self.obstacle_p.shape[-3] - 1) * self.truth_dt

    @property
    def num_obstacles(self) -> int:
        return self.obstacle_radius.shape[-1]


def obstacle_state(scenario: Scenario, t) -> tuple[Array, Array]:
    """True obstacle positions and velocities at times ``t`` (cubic Hermite interpolation).

    Args:
        scenario: one scenario (unbatched).
        t: times (s), any shape; clamped to the truth grid.

    Returns:
        ``p, v``: ``t.shape + (O, 3)``.
    """
    P, V = scenario.obstacle_p, scenario.obstacle_v
    h = scenario.truth_dt
    t = jnp.clip(jnp.asarray(t, P.dtype), 0.0, scenario.duration)
    i = jnp.clip(jnp.floor(t / h).astype(jnp.int32), 0, P.shape[0] - 2)
    u = ((t - i * h) / h)[..., None, None]
    p0, p1, v0, v1 = P[i], P[i + 1], V[i] * h, V[i + 1] * h
    u2, u3 = u * u, u * u * u
    p = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * v0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * v1
    v = ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * v0 + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * v1) / h
    return p, v


def obstacles_at(scenario: Scenario, t) -> Obstacles:
    """The scenario's obstacles at one time ``t`` (scalar) as spheres."""
    p, _ = obstacle_state(scenario, t)
    return Obstacles(a=p, b=p, radius=scenario.obstacle_radius, mask=scenario.obstacle_mask)


def tool_down_pose(p) -> np.ndarray:
    """Flange pose ``(4, 4)`` at base-frame point ``p`` (m) with the tool pointing down."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(TOOL_DOWN)
    T[:3, 3] = np.asarray(p, float)
    return T


def paper_task_configurations(robot: Robot | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal configurations of the paper's task in :data:`PAPER_WOBJ` (rad)."""
    robot = irb120(jnp.float64 if jax.config.read("jax_enable_x64") else None) if robot is None else robot
    wobj = np.asarray(PAPER_WOBJ)
    qs, ok_s = kinematics.ik_nearest(robot, tool_down_pose(wobj + np.asarray(PAPER_START_MM) / 1000), jnp.asarray(_Q_REF))
    qg, ok_g = kinematics.ik_nearest(robot, tool_down_pose(wobj + np.asarray(PAPER_GOAL_MM) / 1000), qs)
    if not (bool(ok_s) and bool(ok_g)):
        raise ValueError("the paper's task points are not reachable in PAPER_WOBJ")
    return np.asarray(qs, float), np.asarray(qg, float)


def example_problem(robot: Robot | None = None, *, obstacle_radius: float = 0.05,
                    **kwargs) -> planner.ReplanProblem:
    """The paper's task as one re-planning problem, with one static obstacle on the straight path.

    Start and goal from :func:`paper_task_configurations` (the robot at rest at the start). The
    obstacle, a sphere, sits where the tool is half way along the straight joint-space path, so
    the plan with vias on that line collides and a plan must go around it. It is given as a
    constant :class:`jaxplan.planner.Forecast` (so it goes through the moving-obstacle path of
    the evaluation).

    Args:
        robot: default :func:`jaxplan.irb120`.
        obstacle_radius: m.
        **kwargs: passed on to :func:`jaxplan.planner.make_problem`.
    """
    robot = irb120() if robot is None else robot
    q_start, q_goal = paper_task_configurations(robot)
    T_mid = np.asarray(kinematics.fk(robot, jnp.asarray(0.5 * (q_start + q_goal), robot.dtype)))
    tool = robot.capsule_names.index("tool")
    frame = robot.capsule_frame[tool]
    centre = T_mid[frame, :3, :3] @ np.asarray(robot.capsule_a[tool]) + T_mid[frame, :3, 3]
    fc = planner.make_forecast([0.0], centre[None, None, :], [obstacle_radius], dtype=robot.dtype)
    return planner.make_problem(robot, q_start, q_goal, forecast=fc, **kwargs)


def nominal_duration(robot: Robot, q_start, q_goal, scale=0.5) -> float:
    """Duration (s) of the rest-to-rest quintic between two configurations at ``scale`` x limits."""
    return float(trajectory.rest_to_rest_time(robot, jnp.asarray(q_goal) - jnp.asarray(q_start), scale))


def _truth_grid(duration: float, truth_dt: float) -> jnp.ndarray:
    n = int(round(duration / truth_dt)) + 1
    return jnp.arange(n) * truth_dt


def reach(point, t_cross, ts, *, start, move_s=0.8, dwell_s=0.5) -> motion.Motion:
    """A hand reaching into the workspace: rest at ``start``, a minimum-jerk move that arrives at
    ``point`` at ``t_cross``, a dwell of ``dwell_s`` there, and a minimum-jerk withdrawal to
    ``start`` (Flash & Hogan profile ``s(u) = 10u^3 - 15u^4 + 6u^5``; C2, finite jerk).

    Args:
        point, start: ``(3,)`` m. t_cross: arrival time (s). ts: ``(T,)`` s.
        move_s: duration of each move (s). dwell_s: time spent at ``point`` (s).
    """
    ts = jnp.asarray(ts)
    point = jnp.asarray(point, ts.dtype)
    start = jnp.asarray(start, ts.dtype)

    def profile(u):
        u = jnp.clip(u, 0.0, 1.0)
        s = u ** 3 * (10 - 15 * u + 6 * u * u)
        ds = 30 * u * u * (1 - u) ** 2
        dds = 60 * u * (1 - u) * (1 - 2 * u)
        return s, ds, dds

    s_in, ds_in, dds_in = profile((ts - (t_cross - move_s)) / move_s)
    s_out, ds_out, dds_out = profile((ts - (t_cross + dwell_s)) / move_s)
    s = s_in - s_out
    ds = (ds_in - ds_out) / move_s
    dds = (dds_in - dds_out) / move_s ** 2
    d = point - start
    return motion.Motion(start + s[:, None] * d, ds[:, None] * d, dds[:, None] * d)


def paper_task(*, seed: int = 0, obstacle_radius: float = 0.06, kind: str = "reach",
               reach_from: float = 0.6, reach_s: float = 1.2, dwell_s: float = 0.5,
               speed=(0.25, 0.25), cross_fraction: float = 0.5,
               duration: float = 12.0, truth_dt: float = 0.01,
               camera: camera_mod.Camera | None = None, robot: Robot | None = None) -> Scenario:
    """The paper's grasping task with one obstacle that crosses the nominal path mid-motion.

    The nominal path is the rest-to-rest quintic between the task's start and goal at half the
    Table 2 limits (:func:`nominal_duration`). The obstacle (a sphere, hand-sized by default)
    is at the flange's nominal position at ``cross_fraction`` of the nominal duration, at that
    same time:

    * ``kind="reach"`` (default): a human hand (:func:`reach`) resting ``reach_from`` m out from
      the robot (radially, at the crossing height, turned by a random angle of up to 30 deg
      from ``seed``) reaches into the path in ``reach_s`` s (minimum jerk, peak speed
      ``1.875 reach_from / reach_s``: 0.94 m/s by default), dwells ``dwell_s`` s on the path, and
      withdraws -- it enters from outside the robot's envelope and leaves again. The defaults
      make the reach visible for ``reach_s`` = 1.2 s before the crossing, about half the
      nominal move; a faster, shorter reach (e.g. ``reach_from=0.45, reach_s=0.8``) starts
      when the tool is already within 0.15 m of the point and leaves the robot no time to stop
      and back off (docs/design.md, "The real-time loop");
    * ``kind="line"``: a straight, nearly horizontal pass at ``speed`` (m/s, a (lo, hi) range)
      in a random direction from ``seed``;
    * ``kind="drop"``: an object lowered vertically at the mean of ``speed`` through the path
      point, coming to rest on the floor.

    Raises:
        ValueError: naming the argument: a radius, duration, truth_dt, reach_from or reach_s
            that is not finite and > 0, ``truth_dt > duration``, a dwell_s that is not finite
            and >= 0, cross_fraction outside (0, 1), a speed that is not a (lo, hi) pair with
            0 < lo <= hi, a seed that is not an int, an unknown kind, or a camera / robot of
            the wrong type.
    """
    _check_paper_task(seed, kind, camera, robot, speed, duration, truth_dt, obstacle_radius=obstacle_radius,
                      cross_fraction=cross_fraction, reach_from=reach_from, reach_s=reach_s, dwell_s=dwell_s)
    robot = irb120() if robot is None else robot
    qs, qg = paper_task_configurations(robot)
    t_cross, point = _crossing(robot, qs, qg, cross_fraction)
    ts = _truth_grid(duration, truth_dt)
    key = jax.random.PRNGKey(seed)
    if kind == "reach":
        m = _reach_in(key, point, t_cross, ts, reach_from, reach_s, dwell_s)
    elif kind == "drop":
        m = _drop(point, t_cross, ts, float(np.mean(speed)), obstacle_radius)
    else:
        params = motion.CrossingParams(speed=speed, vertical=0.1, acc_std=0.0)
        m = motion.crossing(key, point, t_cross, ts, params)
    cam = camera_mod.kinect() if camera is None else camera
    dtype = robot.dtype
    return Scenario(
        q_start=jnp.asarray(qs, dtype), q_goal=jnp.asarray(qg, dtype),
        obstacle_p=m.p[:, None, :].astype(dtype), obstacle_v=m.v[:, None, :].astype(dtype),
        obstacle_radius=jnp.asarray([obstacle_radius], dtype), obstacle_mask=jnp.ones((1,), bool),
        camera=cam, truth_dt=truth_dt, name="paper_task",
    )


def _check_paper_task(seed, kind, camera, robot, speed, duration, truth_dt, **numbers) -> None:  # its ValueErrors
    if kind not in ("reach", "line", "drop"):
        raise bad_value("kind", kind, "'reach', 'line' or 'drop'")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise bad_value("seed", seed, "an integer (the PRNG seed)")
    r = "; reach_from (m) and reach_s (s) > 0, dwell_s (s) >= 0"  # one rule for the three
    for name, lo_open, hi, unit in (("obstacle_radius", True, None, "m"), ("cross_fraction", True, 1.0, ""),
                                    ("reach_from", True, None, "m" + r), ("reach_s", True, None, "s" + r),
                                    ("dwell_s", False, None, "s" + r)):
        camera_mod._number(name, numbers[name], 0.0, lo_open, hi, unit)
    camera_mod._check_pair("speed", speed, 0.0, True, None, "m/s")
    _check_common(duration, truth_dt, camera, robot)


def _check_common(duration, truth_dt, camera, robot) -> None:
    """The checks paper_task and sample share: ``duration`` and ``truth_dt`` (s) finite, > 0, two
    truth samples at least; ``camera`` and ``robot`` None or of their types."""
    camera_mod._number("duration", duration, 0.0, True, unit="s")
    camera_mod._number("truth_dt", truth_dt, 0.0, True, unit="s")
    if not truth_dt <= duration:
        raise bad_value("truth_dt", truth_dt, f"<= duration = {duration} (s; two truth samples at least)")
    if camera is not None and not isinstance(camera, camera_mod.Camera):
        raise bad_value("camera", type(camera), "None or a jaxplan.prediction.camera.Camera")
    if robot is not None and not isinstance(robot, Robot):
        raise bad_value("robot", type(robot), "None or a jaxplan Robot")


def _crossing(robot: Robot, qs, qg, cross_fraction: float):
    """Time (s) and flange position (m) at ``cross_fraction`` of the nominal rest-to-rest move."""
    T_nom = nominal_duration(robot, qs, qg)
    plan = trajectory.through_vias(qs, np.zeros(6), np.zeros(6), np.zeros((0, 6)), qg, np.array([T_nom]))
    t_cross = cross_fraction * T_nom
    q_cross = trajectory.sample(plan, jnp.asarray([t_cross]))[0][0]
    return t_cross, kinematics.flange(robot, q_cross)[:3, 3]


def _reach_in(key, point, t_cross, ts, reach_from, reach_s, dwell_s) -> motion.Motion:
    """The hand of ``kind="reach"``: from ``reach_from`` m out (radially, turned by up to 30 deg)."""
    radial = np.array([float(point[0]), float(point[1]), 0.0])
    radial /= np.linalg.norm(radial)
    angle = float(jax.random.uniform(key, (), minval=-np.pi / 6, maxval=np.pi / 6))
    c, s_ = np.cos(angle), np.sin(angle)
    out = np.array([c * radial[0] - s_ * radial[1], s_ * radial[0] + c * radial[1], 0.0])
    return reach(point, t_cross, ts, start=np.asarray(point) + reach_from * out, move_s=reach_s,
                 dwell_s=dwell_s)


def _drop(point, t_cross, ts, v, obstacle_radius) -> motion.Motion:
    """The object of ``kind="drop"``: lowered at ``v`` m/s through ``point``, resting on the floor."""
    tau = ts - t_cross
    z_floor = obstacle_radius
    zp = jnp.maximum(point[2] - v * tau, z_floor)
    pos = jnp.stack([jnp.full_like(ts, point[0]), jnp.full_like(ts, point[1]), zp], axis=-1)
    vel = jnp.stack([jnp.zeros_like(ts), jnp.zeros_like(ts), jnp.where(zp > z_floor, -v, 0.0)], axis=-1)
    return motion.Motion(pos, vel, jnp.zeros_like(vel))


def sample(key, n: int, *, max_obstacles: int = 3, duration: float = 12.0, truth_dt: float = 0.01,
           radius=(0.04, 0.10), noise_scale=(0.5, 2.0), dropout=(0.0, 0.15),
           start_clearance: float = 0.10, robot: Robot | None = None) -> Scenario:
    """A batch of ``n`` random scenarios from one key (leaves get a leading axis ``n``).

    Each scenario: random start and goal configurations (reachable, tool above 0.12 m, no
    self-collision), 1 to ``max_obstacles`` spherical obstacles (the rest masked), each crossing
    the nominal start-goal path at a random point and time with a random motion model among
    ``line``, ``min_jerk_reach``, ``sinusoidal``, ``random_smooth`` (translated so it passes the
    point at that time), radii in ``radius`` (m), camera noise scaled by a factor in
    ``noise_scale`` and dropout probability in ``dropout``.

    No obstacle starts in or at the robot: each is drawn up to :data:`START_TRIES` times (crossing
    point, time, model, radius) and the first draw that keeps at least ``start_clearance`` (m)
    from the robot's envelope on the nominal motion during its first :data:`START_WINDOW` s is
    kept (if none does, the draw that comes least close). A scenario whose obstacle is inside the
    arm when first seen, or reaches it before the camera has seen it for a few frames, tests
    nothing a planner can do.

    Raises:
        ValueError: naming the argument: ``key`` not a PRNG key; ``n``, ``max_obstacles`` not ints
            >= 1; ``duration``, ``truth_dt`` not finite and > 0 (or ``truth_dt > duration``);
            ``radius``, ``noise_scale`` not finite (lo, hi) pairs with 0 < lo <= hi; ``dropout``
            not one with 0 <= lo <= hi < 1; ``start_clearance`` not finite and >= 0; a robot of
            the wrong type.
    """
    return _sampled(key, n, max_obstacles, duration, truth_dt, radius, noise_scale, dropout, start_clearance,
                    robot)[0]


def sample_with_models(key, n: int, **kwargs) -> tuple[Scenario, np.ndarray]:
    """:func:`sample` (same arguments and checks) and the motion model of each obstacle, which the
    scenarios do not record: ``(n, max_obstacles)`` int indices into :data:`MOTION_NAMES`, -1: none."""
    try:
        bound = inspect.signature(sample).bind(key, n, **kwargs)
    except TypeError as err:
        raise ValueError(f"sample_with_models takes sample's arguments: {err}") from None
    bound.apply_defaults()
    sc, models = _sampled(*bound.arguments.values())
    return sc, np.asarray(models)


def _sampled(key, n, max_obstacles, duration, truth_dt, radius, noise_scale, dropout, start_clearance,
             robot) -> tuple[Scenario, jax.Array]:
    """:func:`sample`'s checks and draw -> ``(scenarios, motion model indices (n, max_obstacles))``."""
    _check_sample(key, n, max_obstacles, duration, truth_dt, radius, noise_scale, dropout, robot)
    if (isinstance(start_clearance, (bool, np.bool_))
            or not isinstance(start_clearance, (int, float, np.integer, np.floating))
            or not np.isfinite(start_clearance) or start_clearance < 0):
        raise bad_value("start_clearance", start_clearance, "a finite number >= 0 (m)")
    robot = irb120() if robot is None else robot
    ts = _truth_grid(duration, truth_dt).astype(robot.dtype)
    ranges = jnp.asarray([radius, noise_scale, dropout], robot.dtype)
    qs, qg, p, v, r, mask, cam, models = sample_batch(
        jax.random.split(key, n), robot, ts, camera_mod.kinect(dtype=robot.dtype), ranges,
        jnp.asarray(start_clearance, robot.dtype), max_obstacles)
    return Scenario(q_start=qs, q_goal=qg, obstacle_p=p, obstacle_v=v, obstacle_radius=r,
                    obstacle_mask=mask, camera=cam, truth_dt=truth_dt, name="random"), models


def _check_sample(key, n, max_obstacles, duration, truth_dt, radius, noise_scale, dropout, robot) -> None:
    camera_mod._check_key("key", key)
    for name, v in (("n", n), ("max_obstacles", max_obstacles)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 1:
            raise bad_value(name, v, "an integer >= 1 (n and max_obstacles count scenarios and obstacles)")
    camera_mod._check_pair("radius", radius, 0.0, True, None, "m")
    camera_mod._check_pair("noise_scale", noise_scale, 0.0, True, None, "factor on the camera noise")
    camera_mod._check_pair("dropout", dropout, 0.0, False, 1.0, "a probability")
    _check_common(duration, truth_dt, None, robot)


def random_configurations(key, n: int, *, robot: Robot | None = None) -> Array:
    """``n`` random configurations ``(n, 6)`` (rad) drawn as :func:`sample` draws its starts and
    goals: reachable, no self-collision, the tool above 0.12 m and 0.25 m from the base axis.

    Raises:
        ValueError: ``key`` not a PRNG key, ``n`` not an int >= 1, a robot of the wrong type.
    """
    _check_sample(key, n, 1, 1.0, 0.01, (0.05, 0.05), (1.0, 1.0), (0.0, 0.0), robot)
    robot = irb120() if robot is None else robot
    return _random_scenarios.random_configurations(jax.random.split(key, n), robot)


def index(batch: Scenario, i: int) -> Scenario:
    """Scenario ``i`` of a batch."""
    return jax.tree_util.tree_map(lambda x: x[i], batch)
