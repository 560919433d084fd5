"""Scoring one decision vector: objectives (eqs. 11-13) and constraint violations.

:func:`evaluate` -> ``(F = (S1, S2, S3), violation)`` is the function every optimiser particle
calls; it is pure, jittable and vmappable over particles (``x``) and over problems (see
:func:`jaxplan.planner.problem_axes`, :func:`evaluate_problems`). Evaluation of one x
(``docs/design.md``, "The re-planning problem"):

  1. clip x into the box, build the plan from (q0, qd0, qdd0) through the K-1 vias to qg at rest
     (:func:`jaxplan.planner.decode`);
  2. S1 = total time (eq. 11), S3 = exact RMS jerk (eq. 13), S2 = energy (eq. 12) from MJX
     torques at ``num_nodes`` Gauss-Legendre nodes per segment
     (:func:`jaxplan.objectives.energy`);
  3. joint limits (position, velocity, acceleration, jerk; rates scaled by ``limit_scale``) on
     ``num_fine`` uniform samples per segment (cheap: polynomial evaluations only);
  4. clearance of the envelope to every obstacle at ``num_samples`` samples per segment, each
     obstacle taken at its forecast position at the same absolute time, its radius inflated by
     ``k_sigma * sigma(t)`` (:class:`jaxplan.planner.Forecast`); static obstacles;
     self-collision clearance; with ``ssm_time`` > 0, each pair's clearance less ``ssm_time``
     times the robot's closing speed on it (:func:`ssm_clearance`);
  5. the start (:func:`escape_shortfall`): over the first :data:`ESCAPE_FRACTIONS` of the first
     segment no capsule-obstacle pair closes in below ``min(margin, its clearance at s = 0)``.

Constraint violation, per kind, normalised to be comparable (:class:`Violations`); the total is
their sum; 0 means feasible. NaN anywhere in F or the violation becomes +inf.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import envelope, geometry, objectives
from jaxplan import trajectory as tr
from jaxplan.planner.problem import ReplanProblem, _check_x, decode
from jaxplan.robot import NUM_JOINTS

Array = jax.Array

#: fractions of the first segment where the plan's start is checked (:func:`escape_shortfall`):
#: s = 0 and three early samples before the first clearance sample (s = 1 / num_samples). A
#: re-planning loop executes only the first frames of each plan; these are what it executes.
ESCAPE_FRACTIONS = (0.0, 1.0 / 64.0, 1.0 / 32.0, 1.0 / 16.0)

__all__ = ["Violations", "Evaluation", "ESCAPE_FRACTIONS", "clearance_at", "obstacle_clearances", "ssm_clearance",
           "escape_shortfall", "evaluate_plan", "evaluate_full", "evaluate", "fitness",
           "evaluate_batch", "evaluate_problems"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Violations:
    """Constraint violations per kind, each ``()`` and >= 0 (0 = satisfied).

    position, velocity, acceleration, jerk: as :class:`jaxplan.trajectory.LimitViolations`
    (excess over the range / relative excess over the scaled limit). clearance:
    ``max(0, margin - min clearance) / length_scale`` (with ``ssm_time`` > 0 the minimum is of
    :func:`ssm_clearance`: each pair's clearance less its speed allowance); self_collision: the same with
    ``self_margin``; bounds: the largest excess of x beyond the box, over the box's width
    (x is clipped into the box before decoding, and flagged here); jerk_jump: the largest
    ``max(0, |qddd(0) - qddd0| / qddd_max - jerk_jump)`` over the joints (the jump at the splice
    in units of Table 2's jerk, beyond what ``ReplanParams.jerk_jump`` allows); escape: how far
    a capsule-obstacle pair comes in at the plan's start below ``min(margin, its clearance at
    s = 0) - escape_tol``, over ``length_scale`` (:func:`escape_shortfall`).
    """

    position: Array
    velocity: Array
    acceleration: Array
    jerk: Array
    clearance: Array
    self_collision: Array
    bounds: Array
    jerk_jump: Array
    escape: Array

    def total(self) -> Array:
        return sum(jax.tree_util.tree_leaves(self))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Everything :func:`evaluate_full` finds about one decision vector.

    Attributes:
        F: ``(3,)`` objectives (S1 s, S2 J, S3 rad/s^3); NaN -> +inf.
        violation: ``()`` total normalised violation (sum of ``kinds``); NaN -> +inf.
        kinds: :class:`Violations`.
        min_clearance: ``()`` smallest obstacle clearance over the samples (m; radii inflated).
        min_self_clearance: ``()`` smallest self-collision clearance (m).
    """

    F: Array
    violation: Array
    kinds: Violations
    min_clearance: Array
    min_self_clearance: Array


def _nan_to_inf(x: Array) -> Array:
    return jnp.where(jnp.isnan(x), jnp.inf, x)


def obstacle_clearances(problem: ReplanProblem, q, t, per_capsule: bool = False) -> Array:
    """Clearance of configurations ``q (N, 6)`` at absolute times ``t (N,)`` to each obstacle (m).

    The envelope capsules against every forecast sphere at time t (``geometry.capsule_sphere``,
    radii inflated by ``k_sigma * sigma(t)``), then against every static obstacle
    (``geometry.capsule_capsule``), each the minimum over the capsules (``per_capsule``, static:
    every capsule apart).

    Returns:
        ``(N, O + S)`` (``per_capsule``: ``(N, C, O + S)``, C the envelope's capsules): the
        ``O`` moving obstacles (forecast order), then the ``S`` static ones; +inf where an
        obstacle is masked out.
    """
    a, b, r = envelope.capsules_world(problem.robot, q)  # (N, C, 3), (C,)
    if per_capsule:
        return _pair_clearances(problem, a, b, r.astype(a.dtype), t)
    return _obstacle_clearances(problem, a, b, r.astype(a.dtype), t)


def _pair_clearances(problem: ReplanProblem, a, b, r, t) -> Array:
    """``(N, C, O + S)``: every capsule against every obstacle (moving at time t, then static)."""
    moving = problem.forecast.at(t, problem.params.k_sigma)  # fields (N, O, ...)
    # (N, C, O): every capsule against every forecast sphere at the sample's time
    cap_sph = jax.vmap(geometry.capsule_sphere, in_axes=(None, None, None, 0, 0))
    per_cap = jax.vmap(cap_sph, in_axes=(0, 0, 0, None, None))
    d_mov = jax.vmap(per_cap, in_axes=(0, 0, None, 0, 0))(a, b, r, moving.a.astype(a.dtype), moving.radius.astype(a.dtype))
    d_mov = jnp.where(moving.mask[:, None, :], d_mov, jnp.inf)
    st = problem.static
    cap_cap = jax.vmap(geometry.capsule_capsule, in_axes=(None, None, None, 0, 0, 0))
    per_cap_st = jax.vmap(cap_cap, in_axes=(0, 0, 0, None, None, None))
    d_st = jax.vmap(per_cap_st, in_axes=(0, 0, None, None, None, None))(
        a, b, r, st.a.astype(a.dtype), st.b.astype(a.dtype), st.radius.astype(a.dtype))
    d_st = jnp.where(st.mask[None, None, :], d_st, jnp.inf)
    return jnp.concatenate([d_mov, d_st], axis=-1)


def _obstacle_clearances(problem: ReplanProblem, a, b, r, t) -> Array:
    return jnp.min(_pair_clearances(problem, a, b, r, t), axis=-2, initial=jnp.inf)


def ssm_clearance(problem: ReplanProblem, q, qd, t) -> Array:
    """The clearance less the speed and separation allowance (m), ``(N,)``: for configurations
    ``q (N, 6)`` moving with ``qd (N, 6)`` at absolute times ``t (N,)``, the minimum over
    capsule-obstacle pairs of ``d - ssm_time * max(closing, 0)``, ``closing = -dd/dt`` the
    robot's own closing speed on that obstacle (m/s; a forward-mode derivative of the pair's
    distance along ``qd``, the obstacle held where the forecast puts it at t). With
    ``ssm_time = 0`` the obstacle clearance of :func:`clearance_at`.
    """
    robot = problem.robot

    def pairs(qq):
        a, b, r = envelope.capsules_world(robot, qq)
        return _pair_clearances(problem, a, b, r.astype(a.dtype), t)

    d, dd = jax.jvp(pairs, (q,), (qd.astype(q.dtype),))
    closing = jnp.where(jnp.isfinite(d), jnp.maximum(-dd, 0.0), 0.0)
    eff = d - problem.params.ssm_time * closing
    return jnp.min(eff, axis=(-2, -1), initial=jnp.inf)


def escape_shortfall(problem: ReplanProblem, plan: tr.Plan) -> Array:
    """How far the plan's start closes in on an obstacle it may not close on (m, ``()``, >= 0).

    At the fractions ``s_k`` of :data:`ESCAPE_FRACTIONS` of the first segment (absolute times
    ``s_k T_1``), with ``d_p(s)`` the clearance of capsule-obstacle pair ``p``
    (:func:`obstacle_clearances` per capsule: forecast spheres inflated by ``k_sigma`` sigma, and
    the static obstacles):

    ``max_{k >= 1, p} max(0, min(margin, d_p(0)) - escape_tol - d_p(s_k))``

    A pair outside the margin must stay outside (the clearance constraint at more samples); one
    inside it (the plan starts there: an obstacle came to the robot) may not come closer: the
    plan leaves without moving toward the obstacle on the way. A robot that is closing on an
    obstacle inside the margin has no such plan (the fallback stop brakes it). ``escape_tol =
    inf`` turns the check off (0).
    """
    s = jnp.asarray(ESCAPE_FRACTIONS, plan.coeffs.dtype)
    tau = plan.durations[0] * s
    q = tr.quintic_eval(plan.coeffs[0][None], tau[:, None])[0]  # (E, 6): the first segment starts at 0
    d = obstacle_clearances(problem, q, tau, per_capsule=True)  # (E, C, O + S)
    p = problem.params
    floor = jnp.minimum(p.margin, d[0]) - p.escape_tol
    short = jnp.where(jnp.isfinite(d[1:]) & jnp.isfinite(floor), floor - d[1:], 0.0)
    return jnp.max(jnp.maximum(short, 0.0), initial=0.0)


def clearance_at(problem: ReplanProblem, q, t) -> tuple[Array, Array]:
    """Clearance of configurations ``q (N, 6)`` at absolute times ``t (N,)`` (m).

    One FK per configuration serves all three checks: envelope capsules against the forecast
    spheres at time t and the static obstacles (the minimum of :func:`obstacle_clearances`),
    and the self-collision pairs.
    Equal to :func:`jaxplan.clearance` / :func:`jaxplan.envelope.self_clearance` (tested).

    Returns:
        ``(obstacle clearance (N,), self clearance (N,))``; +inf where there is no obstacle
        (no self pair).
    """
    robot = problem.robot
    a, b, r = envelope.capsules_world(robot, q)  # (N, C, 3), (C,)
    r = r.astype(a.dtype)
    d_obs = jnp.min(_obstacle_clearances(problem, a, b, r, t), axis=-1, initial=jnp.inf)
    if robot.self_pairs:
        i = np.asarray([pr[0] for pr in robot.self_pairs])
        j = np.asarray([pr[1] for pr in robot.self_pairs])
        pair = jax.vmap(geometry.capsule_capsule, in_axes=(0, 0, 0, 0, 0, 0))
        d_self = jax.vmap(pair, in_axes=(0, 0, None, 0, 0, None))(
            a[:, i], b[:, i], r[i], a[:, j], b[:, j], r[j])
        d_self = jnp.min(d_self, axis=-1)
    else:
        d_self = jnp.full(t.shape, jnp.inf, a.dtype)
    return d_obs, d_self


def evaluate_plan(problem: ReplanProblem, plan: tr.Plan) -> Evaluation:
    """Objectives and constraints of a plan (for :func:`evaluate_full`, or to check any plan).

    The ``bounds`` violation is 0 here (a plan has no decision vector).
    """
    p = problem.params
    robot = problem.robot
    s1 = objectives.total_time(plan)
    s2 = objectives.energy(robot, plan, problem.num_nodes, per_joint=problem.per_joint,
                           num_fine=problem.num_fine)
    s3 = objectives.jerk_rms(plan)

    # s = 0 included: the jerk of a quintic peaks at its ends and jumps at every via.
    fine = jnp.linspace(0.0, 1.0, problem.num_fine + 1)
    _, states = tr.sample_normalised(plan, fine)
    lim = tr.limit_violations(robot, *states, scale=p.limit_scale)

    s = jnp.arange(1, problem.num_samples + 1) / problem.num_samples
    t, (q, qd, _, _) = tr.sample_normalised(plan, s)
    q, qd, t = q.reshape(-1, NUM_JOINTS), qd.reshape(-1, NUM_JOINTS), t.reshape(-1)
    d_obs, d_self = clearance_at(problem, q, t)
    min_obs = jnp.min(d_obs)
    min_self = jnp.min(d_self, initial=jnp.inf)
    # speed and separation monitoring: only where it is on (the branch costs a forward-mode pass)
    min_ssm = jax.lax.cond(p.ssm_time > 0, lambda: jnp.min(ssm_clearance(problem, q, qd, t)), lambda: min_obs)
    kinds = Violations(
        position=lim.position,
        velocity=lim.velocity,
        acceleration=lim.acceleration,
        jerk=lim.jerk,
        clearance=jnp.maximum(p.margin - jnp.minimum(min_obs, min_ssm), 0.0) / p.length_scale,
        self_collision=jnp.maximum(p.self_margin - min_self, 0.0) / p.length_scale,
        bounds=jnp.zeros_like(s1),
        jerk_jump=jnp.max(jnp.maximum(
            jnp.abs(states[3][0, 0] - problem.qddd0) / robot.qddd_max - p.jerk_jump, 0.0)),
        escape=escape_shortfall(problem, plan) / p.length_scale,
    )
    F = _nan_to_inf(jnp.stack([s1, s2, s3]))
    return Evaluation(F=F, violation=_nan_to_inf(kinds.total()), kinds=kinds,
                      min_clearance=min_obs, min_self_clearance=min_self)


def evaluate_full(problem: ReplanProblem, x) -> Evaluation:
    """:func:`evaluate` with everything a caller needs to inspect the plan (:class:`Evaluation`).

    Raises:
        ValueError: if ``x`` is not of shape ``(problem.num_vars,)`` (static, also under jit).
    """
    _check_x(problem, x)
    x = jnp.asarray(x)
    width = jnp.maximum(problem.upper - problem.lower, jnp.finfo(x.dtype).tiny)
    outside = jnp.maximum(jnp.maximum(x - problem.upper, problem.lower - x), 0.0) / width
    ev = evaluate_plan(problem, decode(problem, x))
    kinds = dataclasses.replace(ev.kinds, bounds=_nan_to_inf(jnp.max(outside)))
    return dataclasses.replace(ev, kinds=kinds, violation=_nan_to_inf(kinds.total()))


def evaluate(problem: ReplanProblem, x) -> tuple[Array, Array]:
    """Objectives and total constraint violation of decision vector ``x``.

    Pure and jittable; vmap over particles with ``jax.vmap(evaluate, in_axes=(None, 0))`` and
    over problems with ``in_axes=(problem_axes(problem), 0)``.

    Args:
        problem: the :class:`ReplanProblem`.
        x: ``(D,)`` decision vector, ``D = problem.num_vars`` (another length raises
            ValueError); values outside the box are clipped and flagged in the ``bounds``
            violation kind (so an outside x is never feasible).

    Returns:
        ``F (3,)`` = (S1 s, S2 J, S3 rad/s^3) and ``violation ()`` (0 = feasible).
    """
    ev = evaluate_full(problem, x)
    return ev.F, ev.violation


@jax.jit
def fitness(x, problem: ReplanProblem) -> tuple[Array, Array]:
    """:func:`evaluate` with the optimisers' argument order (``jaxplan.moo.Problem(fn=fitness,
    data=problem)``), jitted on its own: JAX traces it once per problem structure and reuses
    that trace at every call site (the swarm's first evaluation and every step's, each
    vmapped), as it does for the MJX stages -- a re-plan used to trace the objective twice.
    """
    return evaluate(problem, x)


evaluate_batch = jax.jit(jax.vmap(evaluate, in_axes=(None, 0)))
evaluate_batch.__doc__ = """``jit(vmap(evaluate))`` over particles: ``(problem, X (N, D)) -> (F (N, 3), V (N,))``."""


def evaluate_problems(problems: ReplanProblem, X, chunk: int = 1) -> tuple[Array, Array]:
    """:func:`evaluate` for a stack of problems, each with its own particles, in chunks.

    Same result as ``vmap(vmap(evaluate))`` with :func:`problem_axes`, but the problems axis
    runs as a ``lax.map`` over chunks of ``chunk`` problems (static), so the working set of one
    step (``chunk x N`` evaluations) stays in cache; on the CPU this was about twice as fast as a
    full vmap at 64 x 256 (``experiments/bench_evaluate.py`` measures both). Jittable.

    Args:
        problems: stacked problems (:func:`stack_problems`), leading axis P; one shared robot.
        X: ``(P, N, D)`` decision vectors.
        chunk: problems per step (static).

    Returns:
        ``F (P, N, 3)``, ``violation (P, N)``.
    """
    robot = problems.robot
    per_problem = jax.vmap(evaluate, in_axes=(None, 0))

    def one(args):
        p, x = args
        return per_problem(dataclasses.replace(p, robot=robot), x)

    return jax.lax.map(one, (dataclasses.replace(problems, robot=None), X), batch_size=chunk)
