"""What the loop decides with: the initial plan, the safe fallback, the swarm's seeds.

All functions are pure and traced (they run inside the loop's frame step). The choice rule is the
planner's (:func:`jaxplan.planner.choose`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxplan import planner
from jaxplan import trajectory as tr
from jaxplan.brake import brake_plan
from jaxplan.robot import NUM_JOINTS, Robot

Array = jax.Array

_NEAR = 0.02  # m: length scale of the fallback's closeness penalty
_SOON = 0.5  # s: the fallback's weight on a lead time t is exp(-t / _SOON)
_GUARD = 0.10  # m: under this obstacle clearance the robot's own closing speed is penalised
_CLOSING = 1e-4  # m/s: a closing speed that weighs as much as touching at one lead time (SSM first)
_RATE_DT = 1.0 / 60.0  # s: step of the robot-only closing speed
_DEEP = -0.1  # m: clearances are clipped here in the fallback's score

#: detour directions of :func:`seed_candidates` (normalised there)
SEED_DIRECTIONS = (
    tuple(planner.LIFT_DIRECTION),  # shoulder back, elbow up: over an obstacle in front
    (0.0, 0.5, 1.0, 0.0, 0.0, 0.0),  # forward and down
    (1.0, 0.0, 0.0, 0.0, 0.0, 0.0),  # around the base, one way
    (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0),  # and the other
)


def initial_plan(robot: Robot, scenario, config) -> tr.Plan:
    """The plan before any obstacle is seen: a rest-to-rest move q_start -> q_goal.

    K segments with vias on the straight joint-space line, durations from the limits
    (:func:`jaxplan.trajectory.rest_to_rest_time` over the whole move at ``limit_scale / 2``,
    split evenly, then the whole plan slowed down where its dense samples exceed
    ``limit_scale`` times Table 2's rates, and until its jerk at t = 0 is within
    ``replan.jerk_jump`` times Table 2's, the jump from rest) -- the nominal path the obstacle may
    cross.

    Args:
        robot: the robot. scenario: a :class:`jaxplan.scenarios.Scenario` (its start and goal).
        config: a :class:`jaxplan.realtime.Config` (``num_segments``, ``t_min``, ``replan``).
    """
    K = config.num_segments
    qs, qg = scenario.q_start.astype(robot.dtype), scenario.q_goal.astype(robot.dtype)
    T = jnp.maximum(tr.rest_to_rest_time(robot, qg - qs, 0.5 * config.replan.limit_scale), 3 * config.t_min)
    frac = (jnp.arange(1, K) / K).astype(robot.dtype)[:, None]
    vias = qs + frac * (qg - qs)
    z = jnp.zeros_like(qs)
    durations = jnp.full((K,), T / K, robot.dtype)
    # split through vias, the move peaks higher than one quintic (its jerk at t = 0 above all):
    # time-scale it until dense samples are within limit_scale of Table 2 (at rest at both ends,
    # a uniform scale lambda divides velocity, acceleration and jerk by lambda, lambda^2, lambda^3)
    _, states = tr.sample_normalised(tr.through_vias(qs, z, z, vias, qg, durations, rule=config.via_rule), jnp.linspace(0.0, 1.0, 65))
    lim = tr.limit_violations(robot, *states, scale=config.replan.limit_scale)
    lam = jnp.maximum(jnp.maximum(1.0, 1.0 + lim.velocity),
                      jnp.maximum(jnp.sqrt(1.0 + lim.acceleration), jnp.cbrt(1.0 + lim.jerk)))
    # the jump from rest (jerk 0) to the plan's first jerk within ReplanParams.jerk_jump of
    # Table 2's (a positive bound; the default inf is none, and >= 1 the limit check above holds)
    jj = config.replan.jerk_jump
    start_jump = jnp.max(jnp.abs(states[3][0, 0]) / robot.qddd_max)
    lam = jnp.maximum(lam, jnp.cbrt(jnp.where(jj > 0, start_jump / jnp.where(jj > 0, jj, 1.0), 0.0)))
    return tr.through_vias(qs, z, z, vias, qg, durations * lam, rule=config.via_rule)


def stop_plan(robot: Robot, q, qd, qdd, num_segments: int, limit_scale=1.0, offset=None,
              carry=1.0, qddd=None, jerk_jump=float("inf")) -> tr.Plan:
    """The safe fallback: decelerate from (q, qd, qdd) to rest, within the limits where possible.

    One quintic to rest at ``q + carry (qd T / 2 + qdd T^2 / 12) + offset`` (``carry`` = 1: the
    stop point of a smooth deceleration; 0: brake and come back to ``q``; moved by ``offset``
    rad, default 0; clipped into the joint ranges) with the shortest T among 0.1 .. 3 s whose
    samples respect the rate limits and whose jerk at the start is within ``jerk_jump`` times
    Table 2's of the executing jerk ``qddd`` (default 0; ``jerk_jump`` default inf: no bound;
    :class:`jaxplan.planner.ReplanParams`), followed by ``num_segments - 1`` hold segments (to keep
    the plan's static shape).

    A rest point clipped to a joint's range makes that joint's quintic overshoot the range when
    T is longer than its own stop needs. With three or more segments, those joints stop sooner
    where they can: the first segment ends at the shortest T' < T at which each of them stops
    inside its range within the rate limits, they hold there, and the other joints keep their
    T-quintic, split at T' (so their motion is unchanged); then ``num_segments - 2`` holds.
    """
    Ts = jnp.linspace(0.1, 3.0, 30).astype(q.dtype)
    offset = jnp.zeros_like(q) if offset is None else jnp.asarray(offset, q.dtype)
    qddd = jnp.zeros_like(q) if qddd is None else qddd
    qfs, coeffs, bad, rate_j, range_j = jax.vmap(
        lambda T: _stop_candidate(robot, q, qd, qdd, T, limit_scale, offset, carry, qddd, jerk_jump))(Ts)
    i = jnp.argmax(bad <= 0)  # first feasible (0 if none: the shortest)
    i = jnp.where(jnp.any(bad <= 0), i, jnp.argmin(bad))
    T, qf = Ts[i], qfs[i]
    zeros = jnp.zeros((num_segments, NUM_JOINTS), q.dtype)
    knots_q = jnp.concatenate([q[None], jnp.broadcast_to(qf, (num_segments, NUM_JOINTS))])
    knots_qd = jnp.concatenate([qd[None], zeros])
    knots_qdd = jnp.concatenate([qdd[None], zeros])
    durations = jnp.concatenate([T[None], jnp.full((num_segments - 1,), 0.05, q.dtype)])
    if num_segments >= 3:
        need = range_j[i] > 0  # (6,) these joints leave their range on the T-quintic
        ok = jnp.all(~need | ((rate_j <= 0) & (range_j <= 0)), axis=-1) & (jnp.arange(Ts.shape[0]) < i)
        split = jnp.any(need) & jnp.any(ok)
        k = jnp.argmax(ok)
        mid = tr.quintic_eval(coeffs[i][None], (Ts[k] * jnp.ones((1, NUM_JOINTS), q.dtype)))
        zero = jnp.zeros_like(q)
        mid_q, mid_qd, mid_qdd = (jnp.where(need, rest, m[0]) for rest, m in zip((qfs[k], zero, zero), mid[:3]))
        end_q = jnp.where(need, qfs[k], qf)
        split_q = jnp.concatenate([q[None], mid_q[None], jnp.broadcast_to(end_q, (num_segments - 1, NUM_JOINTS))])
        split_qd = jnp.concatenate([qd[None], mid_qd[None], zeros[1:]])
        split_qdd = jnp.concatenate([qdd[None], mid_qdd[None], zeros[1:]])
        split_T = jnp.concatenate([Ts[k][None], (T - Ts[k])[None], jnp.full((num_segments - 2,), 0.05, q.dtype)])
        knots_q, knots_qd, knots_qdd, durations = (jnp.where(split, a, b) for a, b in zip(
            (split_q, split_qd, split_qdd, split_T), (knots_q, knots_qd, knots_qdd, durations)))
    return tr.from_knots(knots_q, knots_qd, knots_qdd, durations)


def _stop_candidate(robot: Robot, q, qd, qdd, T, limit_scale, offset, carry, qddd, jerk_jump):
    """One stop of duration ``T`` (:func:`stop_plan`): ``(rest point (6,), coefficients (6, 6),
    bad, per-joint rate excess (6,), per-joint range excess (6,))``. ``bad`` is the sum of the worst
    velocity, acceleration, jerk and jerk-jump excesses (0 = within all); a joint's rate excess
    is its worst of the four (<= 0 within), its range excess the largest excursion beyond its
    range over 33 samples divided by the range's span (0 inside)."""
    qf = q + carry * (qd * T / 2 + qdd * T * T / 12) + offset
    qf = jnp.clip(qf, robot.q_min, robot.q_max)
    c = tr.quintic_coeffs(T, q, qd, qdd, qf, jnp.zeros_like(q), jnp.zeros_like(q))
    s = jnp.linspace(0.0, 1.0, 17).astype(q.dtype) * T
    _, v, a, j = tr.quintic_eval(c[None], s[:, None])  # (17, 6)
    lim = tr.limit_violations(robot, jnp.broadcast_to(qf, v.shape), v, a, j, scale=limit_scale)
    jump_j = jnp.abs(j[0] - qddd) / robot.qddd_max - jerk_jump
    bad = lim.velocity + lim.acceleration + lim.jerk + jnp.max(jnp.maximum(jump_j, 0.0))
    rate_j = jnp.max(jnp.stack([jnp.max(jnp.abs(x), axis=0) / (limit_scale * m) - 1.0 for x, m in
                                ((v, robot.qd_max), (a, robot.qdd_max), (j, robot.qddd_max))] + [jump_j]), axis=0)
    p = tr.quintic_eval(c[None], (jnp.linspace(0.0, 1.0, 33).astype(q.dtype) * T)[:, None])[0]
    range_j = jnp.max(jnp.maximum(jnp.maximum(p - robot.q_max, robot.q_min - p), 0.0), axis=0) / (robot.q_max - robot.q_min)
    return qf, c, bad, rate_j, range_j


def forecast_clearance(problem: planner.ReplanProblem, q, t) -> Array:
    """Clearance of configurations ``q (N, 6)`` at lead times ``t (N,)`` to the forecast (radii
    inflated by ``k_sigma`` sigma) and, less ``self_margin``, to the robot itself: ``(N,)`` m."""
    obs, self_c = planner.clearance_at(problem, q, t)
    return jnp.minimum(obs, self_c - problem.params.self_margin)


def _unit(g: Array) -> Array:
    g = jnp.where(jnp.all(jnp.isfinite(g)), g, 0.0)
    return g / jnp.maximum(jnp.linalg.norm(g), 1e-9)


def fallback_score(problem: planner.ReplanProblem, plan: tr.Plan, offset=0.0,
                   closing_speed=_CLOSING) -> tuple[Array, Array]:
    """How bad a fallback plan is against the forecast: ``(score, smallest clearance (m))``.

    At the forecast's lead times ``t`` (the plan sampled at ``offset + t`` s from its start:
    ``offset`` > 0 scores what is left of a plan that started earlier), with ``c(t)`` the clearance
    (:func:`forecast_clearance`) and ``w(t) = exp(-max(t, 0) / 0.5 s)`` (what comes soon counts
    most: the forecast is least sure of what comes late):

    ``score = sum_t w(t) [exp(-c(t) / 2 cm) + closing(t) / closing_speed]``
    (``closing_speed`` default 0.1 mm/s, :attr:`jaxplan.realtime.Config.fallback_closing_speed`)

    where ``closing(t)`` is the robot's *own* closing speed on the obstacles (m/s, the plan moved
    on by 1/60 s, the obstacle held still), on the obstacle where the forecast puts it at ``t``
    and on the obstacle where it is at lead time 0, the largest of: each obstacle's separation
    (its clearance to the nearest capsule) shrinking where that separation is under 10 cm
    (backing away from one obstacle can close on another), and each capsule in contact with an
    obstacle going deeper (as the sweep classifies a contact: the tool backing out of an
    obstacle must not push the wrist into it). A capsule a few cm from an obstacle that another
    capsule is nearer to may close on it (an arm with a hand between its links must be able to
    back out). The
    first term is a smooth leximin of the clearance; the second is what ISO/TS 15066 speed and separation monitoring forbids -- the robot moving
    *toward* a person close to it -- weighted so that it comes first (1 mm/s of closing weighs
    as much as a forecast 5 cm deep in contact): a robot that must stop near an obstacle
    prefers to stop or back off rather than brake into it, even where that leaves the forecast
    closer.
    """
    lead = problem.forecast.times
    q_now = tr.sample(plan, offset + lead)[0]
    q_next = tr.sample(plan, offset + lead + _RATE_DT)[0]
    c = forecast_clearance(problem, q_now, lead)
    # clipped at -10 cm (deep contact): exp(5) keeps the later lead times' differences visible in
    # float32 beside a first lead time in contact, which every candidate shares
    c = jnp.where(jnp.isnan(c), _DEEP, jnp.clip(c, _DEEP, 1.0))

    def closing(now, nxt, near):  # closing speeds (m/s, >= 0) where `near`, else 0
        rate = jnp.where(jnp.isfinite(now) & jnp.isfinite(nxt), (nxt - now) / _RATE_DT, 0.0)
        return jnp.where(near, jnp.maximum(-rate, 0.0), 0.0)

    def closing_on(when):  # the robot's own closing speed on the obstacles where they are at `when`
        # per capsule and obstacle (N, C, O + S)
        pair_now = planner.obstacle_clearances(problem, q_now, when, per_capsule=True)
        pair_next = planner.obstacle_clearances(problem, q_next, when, per_capsule=True)
        # each obstacle's separation (its nearest capsule, SSM's separation distance) under 10 cm;
        # moving away from one obstacle must not close on another
        sep_now, sep_next = jnp.min(pair_now, axis=-2), jnp.min(pair_next, axis=-2)
        sep = jnp.max(closing(sep_now, sep_next, sep_now < _GUARD), axis=-1, initial=0.0)
        # and every capsule in contact (the tool backing out must not push the wrist deeper in)
        touching = jnp.max(closing(pair_now, pair_next, pair_now < 0.0), axis=(-2, -1), initial=0.0)
        return jnp.maximum(sep, touching)

    # on the forecast obstacle, and on the obstacle held where it is at the plan's start (the
    # forecast may be wrong about where it goes; moving toward where it is is what SSM forbids)
    closing = jnp.maximum(closing_on(lead), closing_on(jnp.zeros_like(lead)))
    w = jnp.exp(-jnp.maximum(lead, 0.0) / _SOON)
    return jnp.sum(w * (jnp.exp(-c / _NEAR) + closing / closing_speed)), jnp.min(c)


def fallback_plan(problem: planner.ReplanProblem, num_segments: int, limit_scale=1.0,
                  steps=(0.0, 0.1, 0.2, 0.35), closing_speed=_CLOSING, brake=False) -> tuple[tr.Plan, Array]:
    """The safe fallback when the optimiser found nothing feasible (see :func:`fallback_choice`).

    Returns:
        ``(plan, smallest predicted clearance of the chosen candidate (m))``.
    """
    plan, clear, _ = fallback_choice(problem, num_segments, limit_scale, steps, closing_speed, brake)
    return plan, clear


def plain_stop(robot: Robot, q, qd, qdd, num_segments: int, limit_scale=1.0, brake=False, **jerk) -> tr.Plan:
    """A stop to rest with no backing away: :func:`stop_plan`, or with ``brake`` (a traced bool;
    used only where ``num_segments >= 3``) the jerk-limited brake (:func:`jaxplan.brake.brake_plan`)
    where it is within the limits and stops sooner. ``jerk``: ``qddd`` and ``jerk_jump`` of both."""
    stop = stop_plan(robot, q, qd, qdd, num_segments, limit_scale, **jerk)
    if num_segments < 3 or brake is False:
        return stop
    fast, T, ok = brake_plan(robot, q, qd, qdd, num_segments, limit_scale, **jerk)
    use = brake & ok & (T < stop.durations[0])
    return jax.tree_util.tree_map(lambda a, b: jnp.where(use, a, b), fast, stop)


def fallback_choice(problem: planner.ReplanProblem, num_segments: int, limit_scale=1.0,
                    steps=(0.0, 0.1, 0.2, 0.35), closing_speed=_CLOSING,
                    brake=False) -> tuple[tr.Plan, Array, Array]:
    """The safe fallback when the optimiser found nothing feasible: stop, backing away if that helps.

    Candidates are :func:`stop_plan` (decelerate to rest within the limits) with the rest point
    moved by ``step`` rad (each of ``steps``) along one of two directions: the gradient of the
    stopped configuration's worst forecast clearance (away from where the obstacle is predicted
    to be) and the gradient of the current configuration's clearance at the plan's start (away
    from where it is now). Each is scored by :func:`fallback_score` (closeness to the forecast,
    soon weighing most, and the robot's own closing speed near an obstacle); the least scored
    wins (a plain stop on ties). A plain stop is what the paper's strategy implies; an obstacle
    that comes *to* a stopped robot (a reaching hand) needs the robot to make room. With
    ``brake`` (a traced bool, used where ``num_segments >= 3``;
    :attr:`jaxplan.realtime.Config.fallback_brake`) the
    jerk-limited brake (:func:`jaxplan.brake.brake_plan`, the shortest stop, up to 1.9 times
    shorter than the quintic) is one more candidate where it is within the limits.

    Returns:
        ``(plan, smallest predicted clearance of the chosen candidate (m), its score)``.
    """
    robot = problem.robot
    q, qd, qdd = problem.q0, problem.qd0, problem.qdd0
    lead = problem.forecast.times
    jj = dict(qddd=problem.qddd0, jerk_jump=problem.params.jerk_jump)
    base = stop_plan(robot, q, qd, qdd, num_segments, limit_scale, **jj)
    q_rest = base.coeffs[-1, :, 0]  # the hold segments start (and stay) at the rest point

    def worst(qq):
        return jnp.min(forecast_clearance(problem, jnp.broadcast_to(qq, (lead.shape[0], NUM_JOINTS)), lead))

    def now(qq):
        return forecast_clearance(problem, qq[None], jnp.zeros((1,), q.dtype))[0]

    dirs = jnp.stack([_unit(jax.grad(worst)(q_rest)), _unit(jax.grad(now)(q))])
    moves = jnp.asarray([s for s in steps if s > 0], q.dtype)
    offsets = jnp.concatenate([jnp.zeros((1, NUM_JOINTS), q.dtype),
                               (moves[None, :, None] * dirs[:, None, :]).reshape(-1, NUM_JOINTS)])

    # each rest point as a stop (carried on along the motion) and as a turn back (near q)
    carry = jnp.repeat(jnp.asarray([1.0, 0.0], q.dtype), offsets.shape[0])
    offsets = jnp.concatenate([offsets, offsets])

    def cand(offset, c):
        plan = stop_plan(robot, q, qd, qdd, num_segments, limit_scale, offset=offset, carry=c, **jj)
        score, clear = fallback_score(problem, plan, closing_speed=closing_speed)
        return plan, clear, score

    plans, clear, score = jax.vmap(cand)(offsets, carry)
    if num_segments >= 3 and brake is not False:
        fast, _, ok = brake_plan(robot, q, qd, qdd, num_segments, limit_scale, **jj)
        ok = ok & brake
        fast_score, fast_clear = fallback_score(problem, fast, closing_speed=closing_speed)
        # appended last: a plain stop still wins ties
        plans = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b[None]]), plans, fast)
        clear = jnp.concatenate([clear, fast_clear[None]])
        score = jnp.concatenate([score, jnp.where(ok, fast_score, jnp.inf)[None]])
    score = jnp.where(jnp.isnan(score), jnp.inf, score)
    i = jnp.argmin(score)
    return jax.tree_util.tree_map(lambda x: x[i], plans), clear[i], score[i]


def _detour_rows(problem: planner.ReplanProblem, line, dirs, limit_scale, lifts, safety) -> list[Array]:
    """Vias on the straight ``line`` ``(K-1, 6)``, unmoved or lifted along each of ``dirs``;
    each segment ``safety`` times its rest-to-rest time."""
    K = problem.num_segments
    dtype = problem.q0.dtype
    q0, qg = problem.q0, problem.qg
    offsets = jnp.concatenate([jnp.zeros((1, NUM_JOINTS), dtype),
                               (jnp.asarray(lifts, dtype)[:, None, None] * dirs[None]).reshape(-1, NUM_JOINTS)])
    vias = line[None] + offsets[:, None, :]  # (V, K-1, 6)
    knots = jnp.concatenate([jnp.broadcast_to(q0, (vias.shape[0], 1, NUM_JOINTS)), vias,
                             jnp.broadcast_to(qg, (vias.shape[0], 1, NUM_JOINTS))], axis=1)
    t_rr = tr.rest_to_rest_time(problem.robot, jnp.diff(knots, axis=1), limit_scale)  # (V, K)
    rows = []
    for f in safety:
        T = jnp.maximum(f * t_rr, problem.lower[-K:] * 1.5)
        rows.append(jnp.concatenate([vias.reshape(vias.shape[0], -1), T], axis=-1))
    return rows


def _wait_rows(problem: planner.ReplanProblem, limit_scale) -> list[Array]:
    """Wait, then go: the first via at the current configuration, its segment as long as the box
    allows (the obstacle may pass), then the straight path."""
    K = problem.num_segments
    dtype = problem.q0.dtype
    q0, qg, hi = problem.q0, problem.qg, problem.upper
    wait_vias = jnp.concatenate([q0[None], q0 + (jnp.arange(1, K - 1) / (K - 1)).astype(dtype)[:, None] * (qg - q0)])
    t_go = tr.rest_to_rest_time(problem.robot, qg - q0, limit_scale)
    rows = []
    for wait in (0.5, 1.0):
        T = jnp.concatenate([wait * hi[-K:-K + 1], jnp.full((K - 1,), 1.3 * t_go / (K - 1), dtype)])
        rows.append(jnp.concatenate([wait_vias.reshape(-1), T])[None])
    return rows


def _retreat_rows(problem: planner.ReplanProblem, dirs, limit_scale, retreats) -> list[Array]:
    """Back off, wait, then go: move to a retreat point (back along the path, or along the first
    of ``dirs``, the lift direction), hold there (an obstacle that comes *to* the robot needs room, not a stop), then
    the straight path to the goal."""
    K = problem.num_segments
    dtype = problem.q0.dtype
    q0, qg, lo, hi = problem.q0, problem.qg, problem.lower, problem.upper
    robot = problem.robot
    path = (qg - q0) / jnp.maximum(jnp.linalg.norm(qg - q0), 1e-6)
    backs = jnp.stack([-path, dirs[0]])
    t_go = tr.rest_to_rest_time(robot, qg - q0, limit_scale)
    rows = []
    for beta in retreats:
        for d in backs:
            q_r = jnp.clip(q0 + beta * d, robot.q_min, robot.q_max)
            t_back = tr.rest_to_rest_time(robot, q_r - q0, limit_scale)
            vias_r = jnp.concatenate([q_r[None], jnp.broadcast_to(q_r, (K - 2, NUM_JOINTS))])
            for wait, f_back in ((0.5, 1.2), (1.0, 1.2), (0.5, 2.0), (1.0, 2.0)):
                T = jnp.concatenate([jnp.maximum(f_back * t_back, 1.5 * lo[-K:-K + 1]),
                                     jnp.full((K - 2,), wait / (K - 2), dtype) * hi[-K + 1:-K + 2],
                                     (1.5 * t_go)[None]])
                rows.append(jnp.concatenate([vias_r.reshape(-1), T])[None])
    return rows


def seed_candidates(problem: planner.ReplanProblem, limit_scale=1.0,
                    lifts=(0.3, 0.7), safety=(1.3, 2.0), retreats=(0.25, 0.5)) -> Array:
    """Structured starting points for the swarm (traced): detours around the straight path.

    Vias on the straight joint-space line from the current configuration to the goal, unmoved
    or displaced by ``lift`` rad along each of :data:`SEED_DIRECTIONS`; each segment's
    duration ``safety`` times its rest-to-rest time within the limits (at least the box's
    lower bound). ``(1 + 4 len(lifts)) len(safety)`` detour rows, two wait-then-go rows (the
    first via at the current configuration, held for half or all of the longest segment) and, for
    three or more segments, ``8 len(retreats)`` back-off-wait-go rows (move ``retreat`` rad back
    along the path or shoulder-back-elbow-up, fast or slow, hold there for half or all of the
    longest segment, then go), clipped into the box. Random particles alone rarely start feasible
    in a 15-dimensional box; these give the swarm feasible or nearly feasible plans to improve on
    (MMOPSO itself is unchanged).

    Returns:
        ``(S, D)`` decision vectors inside ``[problem.lower, problem.upper]``.
    """
    K = problem.num_segments
    dtype = problem.q0.dtype
    frac = (jnp.arange(1, K) / K).astype(dtype)[:, None]
    line = problem.q0 + frac * (problem.qg - problem.q0)  # (K-1, 6)
    dirs = jnp.asarray(SEED_DIRECTIONS, dtype)
    dirs = dirs / jnp.linalg.norm(dirs, axis=-1, keepdims=True)
    rows = _detour_rows(problem, line, dirs, limit_scale, lifts, safety)
    if K > 1:
        rows += _wait_rows(problem, limit_scale)
    if K > 2:
        rows += _retreat_rows(problem, dirs, limit_scale, retreats)
    return jnp.clip(jnp.concatenate(rows), problem.lower, problem.upper)
