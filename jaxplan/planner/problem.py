"""The re-planning problem: :class:`ReplanProblem`, its parameters, its box and its decoding.

Layer 7 (``docs/design.md``, "Layers"). One :class:`ReplanProblem` is the robot's state now, the
goal configuration, a forecast of the obstacles over the horizon (:class:`Forecast`), static
obstacles, limits and margins (:class:`ReplanParams`). A decision vector
``x = (vias (K-1) x 6 row-major, durations K)`` (:func:`bounds`) is decoded into a
piecewise-quintic plan (:func:`decode`) from ``(q0, qd0, qdd0)`` through the K-1 vias to ``qg``
at rest (:func:`jaxplan.trajectory.through_vias`).

Problems are pytrees (arrays traced, counts static). A stack of problems of equal shapes
(:func:`stack_problems`) is vmapped with :func:`problem_axes` (one shared robot); changing a
parameter through :func:`replace_params` keeps its dtype, so nothing compiles again.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan._checks import bad_value, floating_or_int, in_range, is_concrete, positive_int
from jaxplan._pytree import static_field
from jaxplan import objectives
from jaxplan import trajectory as tr
from jaxplan.envelope import Obstacles
from jaxplan.planner.forecast import Forecast, make_forecast
from jaxplan.robot import NUM_JOINTS, Robot, validate

Array = jax.Array

__all__ = ["ReplanParams", "ReplanProblem", "bounds", "MIN_DURATION", "decode", "make_problem",
           "replace_params", "problem_axes", "stack_problems"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ReplanParams:
    """Numbers a user may sweep (traced leaves, each a scalar).

    Attributes:
        margin: required clearance to obstacles (m).
        k_sigma: chance-constraint inflation of obstacle radii, in forecast sigmas.
        self_margin: required self-collision clearance (m).
        limit_scale: factor on Table 2's velocity, acceleration and jerk limits.
        length_scale: length (m) that normalises clearance violations (a violation of 1 = one
            length_scale too close).
        jerk_jump: the largest jerk jump at the plan's start, per joint, in units of that
            joint's Table 2 jerk limit (default ``inf``: off; a quintic spline is C2 at a
            splice, its jerk jumps, and this bounds the jump): a plan is feasible only where
            ``|qddd(0) - qddd0| <= jerk_jump * qddd_max``. Any value >= 2 only adds to the
            violation of plans already beyond the jerk limit (the executing plan and the new one
            each keep their jerk within ``limit_scale`` <= 1 of it); 0 asks for a splice
            continuous in jerk too.
        ssm_time: speed and separation monitoring (s, default 0 = off): at every clearance
            sample, each envelope capsule's clearance to each obstacle must exceed ``margin``
            plus ``ssm_time`` times the robot's own closing speed on that obstacle (m/s; the
            obstacle held where the forecast puts it, > 0 only toward it), so a plan that moves
            toward an obstacle slows down near it, and a stop from it has room (ISO/TS 15066's
            protective separation distance, with the obstacle's own motion left to the
            forecast). Moving away costs nothing.
        escape_tol: the plan's start (m, default 0.1 mm; ``inf``: off): at the first
            :data:`jaxplan.planner.ESCAPE_FRACTIONS` of the first segment no capsule-obstacle
            pair may come closer than ``min(margin, its clearance at the start) - escape_tol``
            (the ``escape`` violation kind). A plan that starts inside the margin (an obstacle
            came to the robot, or the forecast moved) must leave it without closing on any
            obstacle on the way -- no motion toward a person within the protective distance,
            as ISO/TS 15066 speed and separation monitoring asks -- rather than close now and
            promise to leave later (the clearance samples start at s = 1/n); the tolerance
            keeps a plan from rest from failing on rounding.

    Raises:
        ValueError: (for concrete values; traced ones pass) a value that is not a finite real
            number (``jerk_jump`` and ``escape_tol`` may be ``inf``), a negative ``margin``, ``k_sigma``, ``self_margin``,
            ``ssm_time``, ``jerk_jump`` or ``escape_tol``, or a ``limit_scale``
            or ``length_scale`` that is not > 0 (a limit scale <= 0 would pass every plan).
    """

    margin: Array | float = 0.02
    k_sigma: Array | float = 0.0
    self_margin: Array | float = 0.0
    limit_scale: Array | float = 1.0
    length_scale: Array | float = 0.05
    ssm_time: Array | float = 0.0
    jerk_jump: Array | float = float("inf")
    escape_tol: Array | float = 1e-4

    def __post_init__(self):
        for name, lo_open, unit in _PARAM_RULES:
            v = getattr(self, name)
            if _host_value(v):
                floating_or_int(f"ReplanParams.{name}", v)
                in_range(f"ReplanParams.{name}", v, 0.0, lo_open=lo_open, unit=unit)
        for name, what in (("jerk_jump", ">= 0 (factor on Table 2's jerk limits; inf = no bound)"),
                           ("escape_tol", ">= 0 (m; inf = no check at the plan's start)")):
            v = getattr(self, name)
            if _host_value(v):
                floating_or_int(f"ReplanParams.{name}", v)
                if not np.all(np.asarray(v, float) >= 0):  # NaN fails too; inf = off
                    raise bad_value(f"ReplanParams.{name}", v, what)


#: (field, lower bound 0 open, unit) of :class:`ReplanParams`
_PARAM_RULES = (("margin", False, "m"), ("k_sigma", False, "forecast sigmas"),
                ("self_margin", False, "m"), ("limit_scale", True, "factor on Table 2's limits"),
                ("length_scale", True, "m"), ("ssm_time", False, "s"))


def _host_value(v) -> bool:
    """True for a concrete number or array (a pytree field to check on the host); False for a
    tracer and for the placeholders JAX puts into a pytree's leaves while mapping over it."""
    if isinstance(v, jax.core.Tracer):
        return False
    return isinstance(v, (bool, int, float, complex, str, np.generic, np.ndarray, jax.Array))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ReplanProblem:
    """One re-planning problem (a pytree: arrays traced, counts static).

    Attributes:
        robot: the robot model (limits, envelope, dynamics).
        q0, qd0, qdd0: ``(6,)`` current state (rad, rad/s, rad/s^2): the plan starts here.
        qddd0: ``(6,)`` the executing plan's jerk there (rad/s^3; 0 at rest): the new plan's
            jerk at its start may differ from it by ``params.jerk_jump`` times Table 2's.
        qg: ``(6,)`` goal configuration (rad): the plan ends here at rest.
        forecast: moving spherical obstacles (:class:`Forecast`).
        static: fixed obstacles (:class:`~jaxplan.envelope.Obstacles`, may be empty).
        params: :class:`ReplanParams`.
        lower, upper: ``(D,)`` box of the decision vector (see :func:`bounds`).
        num_segments: K (static); D = 6 (K - 1) + K.
        num_samples: clearance samples per segment (static), at s = 1/n, 2/n, ..., 1.
        num_nodes: Gauss-Legendre inverse-dynamics nodes per segment for S2 (static).
        num_fine: uniform sub-intervals per segment for |power| and the joint limits (static).
        per_joint: S2 as sum_j |tau_j qd_j| instead of |tau . qd| (static).
        via_rule: how :func:`decode` sets the via velocities and accelerations (static;
            :data:`jaxplan.trajectory.VIA_RULES`): ``"parabola"`` (default) or ``"min_jerk"``
            (least integrated squared jerk, :mod:`jaxplan.min_jerk`).
    """

    robot: Robot
    q0: Array
    qd0: Array
    qdd0: Array
    qddd0: Array
    qg: Array
    forecast: Forecast
    static: Obstacles
    params: ReplanParams
    lower: Array
    upper: Array
    num_segments: int = static_field(3)
    num_samples: int = static_field(8)
    num_nodes: int = static_field(objectives.DEFAULT_ENERGY_NODES)
    num_fine: int = static_field(32)
    per_joint: bool = static_field(False)
    via_rule: str = static_field("parabola")

    @property
    def num_vars(self) -> int:
        return NUM_JOINTS * (self.num_segments - 1) + self.num_segments


def bounds(problem: ReplanProblem) -> tuple[Array, Array]:
    """The box of the decision vector ``x = (vias (K-1)*6 row-major, durations K)``.

    make_problem sets the vias' box to the joint ranges (Table 1, shrunk by ``via_pad`` rad) and
    every duration's box to ``[t_min, t_max]`` (see :func:`make_problem` for the defaults).

    Returns:
        ``(lower (D,), upper (D,))``.
    """
    return problem.lower, problem.upper


MIN_DURATION = 1e-3  # s: floor on decoded durations (quintic coefficients divide by T^5)


def _check_x(problem: ReplanProblem, x) -> None:
    """ValueError unless ``x`` has shape ``(num_vars,)`` (a static check: valid under tracing)."""
    n, K = problem.num_vars, problem.num_segments
    if tuple(jnp.shape(x)) != (n,):
        raise ValueError(f"x must have shape (num_vars,) = ({n},) (6 (K-1) + K for K = {K} segments), "
                         f"got shape {tuple(jnp.shape(x))}")


def decode(problem: ReplanProblem, x) -> tr.Plan:
    """The plan of decision vector ``x (D,)`` (clipped into the box first, durations >= 1 ms).

    Returns:
        A :class:`jaxplan.trajectory.Plan` from the problem's current state through the K-1
        vias to the goal at rest.

    Raises:
        ValueError: if ``x`` is not of shape ``(problem.num_vars,)``.
    """
    _check_x(problem, x)
    x = jnp.clip(jnp.asarray(x), problem.lower, problem.upper)
    K = problem.num_segments
    vias = x[: NUM_JOINTS * (K - 1)].reshape(K - 1, NUM_JOINTS)
    durations = jnp.maximum(x[NUM_JOINTS * (K - 1):], MIN_DURATION)  # only if lower < t_min
    return tr.through_vias(problem.q0, problem.qd0, problem.qdd0, vias, problem.qg, durations,
                           rule=problem.via_rule)


# --- host side: building problems ---------------------------------------------------------------

def _vec(name, v, dtype, robot: Robot | None = None) -> Array:
    """``v`` (default zeros) as a ``(6,)`` array of ``dtype``: real, finite and, with ``robot``,
    inside the joint ranges (ValueError naming ``name`` and the joint otherwise)."""
    if v is None:
        return jnp.zeros((NUM_JOINTS,), dtype)
    floating_or_int(name, v)
    if tuple(np.shape(v)) != (NUM_JOINTS,):
        raise ValueError(f"{name} must have shape ({NUM_JOINTS},) (one value per joint), got shape "
                         f"{tuple(np.shape(v))}")
    if is_concrete(v):
        a = np.asarray(v, float)
        if not np.all(np.isfinite(a)):
            raise bad_value(name, v, "finite")
        if robot is not None:
            lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
            out = np.flatnonzero((a < lo - _RANGE_TOL) | (a > hi + _RANGE_TOL))
            if out.size:
                j = int(out[0])
                raise ValueError(f"{name}[{j}] (joint {j + 1}) must be within the joint range "
                                 f"[{lo[j]:.6g}, {hi[j]:.6g}] rad, got {a[j]:.6g}")
    return jnp.asarray(v, dtype)


_RANGE_TOL = 1e-6  # rad: slack on the joint ranges (limits stored in float32 round by ~1e-7)


def make_problem(robot: Robot, q0, qg, *, qd0=None, qdd0=None, qddd0=None, forecast: Forecast | None = None,
                 static: Obstacles | None = None, params: ReplanParams | None = None,
                 num_segments: int = 3, t_min: float = 0.1, t_max: float | None = None,
                 via_pad: float = 0.0, num_samples: int = 8,
                 num_nodes: int = objectives.DEFAULT_ENERGY_NODES, num_fine: int = 32,
                 per_joint: bool = False, via_rule: str = "parabola") -> ReplanProblem:
    """A :class:`ReplanProblem` from host-side values.

    Bounds of the decision vector: each via in ``[q_min + via_pad, q_max - via_pad]`` (Table 1),
    each duration in ``[t_min, t_max]``. Default ``t_max = max(2 T_ref, 1 s)`` with ``T_ref`` the
    shortest rest-to-rest quintic from q0 to qg within the limits
    (:func:`jaxplan.trajectory.rest_to_rest_time`): one segment alone may then take the whole
    move at half speed. ``t_min`` must be > 0 (quintic coefficients divide by T^5).

    Args:
        robot: the robot.
        q0, qg: ``(6,)`` current and goal configurations (rad), inside the joint ranges.
        qd0, qdd0, qddd0: ``(6,)`` current velocity, acceleration and jerk (default 0).
        forecast: moving obstacles (default: none).
        static: fixed obstacles (default: none).
        params: :class:`ReplanParams` (default values there).
        num_segments: K >= 1.
        t_min, t_max: duration bounds (s), ``0 < t_min < t_max``, finite.
        via_pad: margin inside the joint ranges for the vias (rad), finite, >= 0.
        num_samples, num_nodes, num_fine, per_joint, via_rule: see :class:`ReplanProblem`
            (ints >= 1, a bool, one of :data:`jaxplan.trajectory.VIA_RULES`).

    Raises:
        ValueError: naming the argument that is malformed: a state that is not a finite real
            ``(6,)`` vector, a configuration outside the joint ranges (naming the joint), a count
            that is not an int >= 1, a duration bound that is not finite or out of order, or a
            ``forecast``, ``static``, ``params`` or ``robot`` of the wrong type.
    """
    if not isinstance(robot, Robot):
        raise bad_value("robot", type(robot), "a jaxplan Robot (e.g. jaxplan.irb120())")
    validate(robot)
    dtype = robot.dtype
    q0, qg = _vec("q0", q0, dtype, robot), _vec("qg", qg, dtype, robot)
    qd0, qdd0, qddd0 = _vec("qd0", qd0, dtype), _vec("qdd0", qdd0, dtype), _vec("qddd0", qddd0, dtype)
    counts = {k: positive_int(k, v) for k, v in (("num_segments", num_segments), ("num_samples", num_samples),
                                                  ("num_nodes", num_nodes), ("num_fine", num_fine))}
    if not isinstance(per_joint, (bool, np.bool_)):
        raise bad_value("per_joint", per_joint, "a bool")
    if via_rule not in tr.VIA_RULES:
        raise bad_value("via_rule", via_rule, "one of " + ", ".join(map(repr, tr.VIA_RULES)))
    K = counts["num_segments"]
    lower, upper = _box(robot, q0, qg, K, t_min, t_max, via_pad)
    forecast, static = _obstacles(forecast, static, dtype)
    params = ReplanParams() if params is None else params
    if not isinstance(params, ReplanParams):
        raise bad_value("params", type(params), "a jaxplan.planner.ReplanParams")
    params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), params)
    return ReplanProblem(
        robot=robot, q0=q0, qd0=qd0, qdd0=qdd0, qddd0=qddd0, qg=qg, forecast=forecast, static=static,
        params=params, lower=jnp.asarray(lower, dtype), upper=jnp.asarray(upper, dtype),
        num_segments=K, num_samples=counts["num_samples"], num_nodes=counts["num_nodes"],
        num_fine=counts["num_fine"], per_joint=bool(per_joint), via_rule=via_rule,
    )


def _box(robot: Robot, q0, qg, K: int, t_min, t_max, via_pad) -> tuple[np.ndarray, np.ndarray]:
    """The decision vector's box (host numpy): vias in the padded joint ranges, durations in
    ``[t_min, t_max]`` (default ``t_max`` from the rest-to-rest time, see :func:`make_problem`)."""
    for name, v in (("t_min", t_min), ("t_max", t_max), ("via_pad", via_pad)):
        if v is not None:
            floating_or_int(name, v)
            if np.ndim(v) != 0:
                raise bad_value(name, v, "a scalar")
    in_range("t_min", t_min, 0.0, lo_open=True, unit="s")
    in_range("via_pad", via_pad, 0.0, unit="rad")
    if t_max is None:
        t_ref = float(tr.rest_to_rest_time(robot, np.asarray(qg) - np.asarray(q0)))
        t_max = max(2.0 * t_ref, 1.0)
    in_range("t_max", t_max, float(t_min), lo_open=True, unit="s, > t_min")
    q_lo = np.asarray(robot.q_min) + via_pad
    q_hi = np.asarray(robot.q_max) - via_pad
    if np.any(q_lo >= q_hi):
        raise bad_value("via_pad", via_pad, "small enough to leave room inside the joint ranges (rad)")
    lower = np.concatenate([np.tile(q_lo, K - 1), np.full(K, t_min)])
    upper = np.concatenate([np.tile(q_hi, K - 1), np.full(K, t_max)])
    return lower, upper


def _obstacles(forecast, static, dtype) -> tuple[Forecast, Obstacles]:
    """The moving and static obstacles, empty where not given (checked types)."""
    if forecast is None:
        forecast = make_forecast([0.0], np.zeros((0, 1, 3)), np.zeros((0,)), dtype=dtype)
    if not isinstance(forecast, Forecast):
        raise ValueError(f"forecast must be a jaxplan.planner.Forecast, got {type(forecast).__name__}")
    if static is None:
        static = Obstacles.none(dtype)
    if not isinstance(static, Obstacles):
        raise ValueError(f"static must be a jaxplan.envelope.Obstacles, got {type(static).__name__}")
    return forecast, static


def replace_params(problem: ReplanProblem, **changes) -> ReplanProblem:
    """A copy with some :class:`ReplanParams` changed, cast to the problem's dtype.

    Passing the new values through here keeps their dtype and weak-type flag equal to the old
    ones, so a jitted evaluation does not compile again (a bare Python float would).
    """
    dtype = problem.q0.dtype
    cast = {k: jnp.asarray(v, dtype) for k, v in changes.items()}
    return dataclasses.replace(problem, params=dataclasses.replace(problem.params, **cast))


def problem_axes(problem: ReplanProblem, axis: int = 0):
    """``in_axes`` for vmapping over a stack of problems that share one robot (robot unbatched)."""
    # the params node gets one axis for all its leaves (a prefix): mapping into it would build a
    # ReplanParams of axis numbers, which its own checks reject (limit_scale = 0)
    axes = jax.tree_util.tree_map(lambda _: axis, dataclasses.replace(problem, robot=None),
                                  is_leaf=lambda v: isinstance(v, ReplanParams))
    return dataclasses.replace(axes, robot=None)


def stack_problems(problems: list[ReplanProblem]) -> ReplanProblem:
    """Stack problems of equal shapes along a new leading axis (the robot of the first is kept).

    Vmap over the result with :func:`problem_axes`.
    """
    first = problems[0]
    rest = [dataclasses.replace(p, robot=None) for p in problems]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *rest)
    return dataclasses.replace(stacked, robot=first.robot)

