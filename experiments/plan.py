"""Plan one motion: start, goal and obstacles from a JSON file -> the chosen plan as JSON.

A one-off plan (no camera, no loop): the problem file gives the robot's start (joint angles, or a
point the tool reaches pointing down) and goal, the obstacles and a few margins; the planner
(jaxplan.planner.solve: an optimiser of jaxplan.moo over planner.evaluate, the straight
joint-space plan as one starting particle) returns the plan it chooses. docs/plan.md describes
both files in full; docs/plan_example.json is an example.

Problem file (JSON object; every length in m, angle in rad, time in s; unknown keys are errors):
  q_start          6 joint angles inside the joint ranges, or
  start_point      [x, y, z] of the flange in the base frame (IK: tool pointing down, elbow up)
  q_goal           6 joint angles inside the joint ranges, or
  goal_point       [x, y, z] (IK: tool pointing down, the branch nearest the start)
  qd0, qdd0        optional 6 velocities (rad/s) and accelerations (rad/s^2) at the start,
                   within the velocity / acceleration limits (default 0: at rest)
  obstacles        optional list of moving spheres {"center": [x, y, z], "radius": r >= 0,
                   "velocity": [vx, vy, vz] m/s (default 0), "sigma": position std >= 0 (m,
                   default 0)}: constant-velocity forecast over the whole horizon
  static_obstacles optional list of {"center": [x, y, z], "radius": r} spheres or
                   {"a": [x, y, z], "b": [x, y, z], "radius": r} capsules
  params           optional {"margin": clearance required (m, >= 0, default 0.02),
                   "k_sigma": radius inflation in sigmas (>= 0, default 0),
                   "limit_scale": factor on the velocity/acceleration/jerk limits (> 0, default 1)}
  num_segments     optional number of quintic segments K >= 1 (default 3)
  description      optional free text

Plan file: "plan" (segments: start time, duration, per joint the quintic's 6 coefficients
a0..a5 of q(tau) = sum a_k tau^k, tau in s from the segment's start), "x" (the decision
vector), "objectives" (S1 total time s, S2 energy J, S3 RMS jerk rad/s^3), "feasible",
"violation" (total and per kind, normalised), "min_clearance_m", "min_self_clearance_m",
"optimizer", "problem" (the input) and "provenance". A malformed problem file exits with code 2
and a one-line message naming the field.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

_TOP = ("q_start", "start_point", "q_goal", "goal_point", "qd0", "qdd0", "obstacles",
        "static_obstacles", "params", "num_segments", "description")
_MOVING = ("center", "radius", "velocity", "sigma")
_PARAMS = {"margin": (0.0, False), "k_sigma": (0.0, False), "limit_scale": (0.0, True)}
Q_REFERENCE = (0.0, 0.3, 0.3, 0.0, 1.0, 0.0)  # rad: elbow up, wrist down (IK of start_point)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from jaxplan import moo  # noqa: PLC0415 - the registry names the optimisers

    p.add_argument("--problem", required=True, metavar="FILE.json", help="the problem file (see above)")
    p.add_argument("--out", required=True, metavar="PLAN.json", help="where to write the plan")
    p.add_argument("--particles", type=int, default=64, help="swarm size (default 64)")
    p.add_argument("--archive", type=int, default=64, help="archive size (default 64)")
    p.add_argument("--iterations", type=int, default=50, help="optimiser iterations (default 50)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--optimizer", default="r2smmopso", choices=sorted(moo.OPTIMIZERS),
                   help="optimiser (default r2smmopso)")
    p.add_argument("--float32", action="store_true", help="run in float32 (default float64)")


# --- reading and checking the problem file (host only: nothing is compiled before it passes) ----

def _keys(where: str, obj, allowed, required=()) -> dict:
    if not isinstance(obj, dict):
        raise ValueError(f"{where} must be a JSON object, got {type(obj).__name__}")
    unknown = sorted(set(obj) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")
    for k in required:
        if k not in obj:
            raise ValueError(f"{where}.{k} is missing (required)")
    return obj


def _vector(where: str, value, n: int, unit: str) -> np.ndarray:
    ok = isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                         for v in value)
    if not ok or len(value) != n:
        raise ValueError(f"{where} must be a list of {n} numbers ({unit}), got {value!r}")
    a = np.asarray(value, np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where} = {value!r}: every entry must be finite ({unit})")
    return a


def _number(where: str, value, unit: str, lo: float = 0.0, strict: bool = False) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number ({unit}), got {value!r}")
    if value < lo or (strict and value == lo):
        raise ValueError(f"{where} = {value!r} {unit}: must be {'>' if strict else '>='} {lo}")
    return float(value)


def _within(where: str, q: np.ndarray, lo, hi, unit: str) -> np.ndarray:
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    bad = np.flatnonzero((q < lo) | (q > hi))
    if bad.size:
        j = int(bad[0])
        raise ValueError(f"{where}[{j}] = {q[j]:.6g} {unit} is outside the allowed range "
                         f"[{lo[j]:.6g}, {hi[j]:.6g}] of joint {j + 1}")
    return q


def _configuration(data: dict, name: str, robot, q_ref) -> np.ndarray:
    """``q_<name>`` (rad, in range) or the IK of ``<name>_point`` (tool down, nearest q_ref)."""
    from jaxplan import kinematics, scenarios  # noqa: PLC0415

    qk, pk = f"q_{name}", f"{name}_point"
    if (qk in data) == (pk in data):
        raise ValueError(f"problem: give exactly one of {qk!r} (6 rad) and {pk!r} ([x, y, z] m)")
    if qk in data:
        return _within(f"problem.{qk}", _vector(f"problem.{qk}", data[qk], 6, "rad"),
                       robot.q_min, robot.q_max, "rad")
    p = _vector(f"problem.{pk}", data[pk], 3, "m")
    q, ok = kinematics.ik_nearest(robot, np.asarray(scenarios.tool_down_pose(p), robot.dtype),
                                  np.asarray(q_ref, robot.dtype))
    if not bool(ok):
        raise ValueError(f"problem.{pk} = {p.tolist()} m is not reachable with the tool pointing down")
    return np.asarray(q, np.float64)


def _moving(data: dict) -> dict:
    obs = data.get("obstacles", [])
    if not isinstance(obs, list):
        raise ValueError(f"problem.obstacles must be a list, got {type(obs).__name__}")
    out = {"center": np.zeros((len(obs), 3)), "velocity": np.zeros((len(obs), 3)),
           "radius": np.zeros(len(obs)), "sigma": np.zeros(len(obs))}
    for i, o in enumerate(obs):
        w = f"problem.obstacles[{i}]"
        _keys(w, o, _MOVING, required=("center", "radius"))
        out["center"][i] = _vector(f"{w}.center", o["center"], 3, "m")
        out["radius"][i] = _number(f"{w}.radius", o["radius"], "m")
        out["velocity"][i] = _vector(f"{w}.velocity", o.get("velocity", [0.0] * 3), 3, "m/s")
        out["sigma"][i] = _number(f"{w}.sigma", o.get("sigma", 0.0), "m")
    return out


def _static(data: dict) -> dict:
    obs = data.get("static_obstacles", [])
    if not isinstance(obs, list):
        raise ValueError(f"problem.static_obstacles must be a list, got {type(obs).__name__}")
    a, b, r = np.zeros((len(obs), 3)), np.zeros((len(obs), 3)), np.zeros(len(obs))
    for i, o in enumerate(obs):
        w = f"problem.static_obstacles[{i}]"
        if isinstance(o, dict) and "center" in o:
            _keys(w, o, ("center", "radius"), required=("radius",))
            a[i] = b[i] = _vector(f"{w}.center", o["center"], 3, "m")
        else:
            _keys(w, o, ("a", "b", "radius"), required=("a", "b", "radius"))
            a[i], b[i] = _vector(f"{w}.a", o["a"], 3, "m"), _vector(f"{w}.b", o["b"], 3, "m")
        r[i] = _number(f"{w}.radius", o["radius"], "m")
    return {"a": a, "b": b, "radius": r}


def parse_problem(data, robot) -> dict:
    """The checked host values of a problem file's JSON object (ValueError naming the field).

    Returns:
        A dict with ``q_start, q_goal, qd0, qdd0`` (``(6,)`` float64), ``moving`` and ``static``
        (arrays per field), ``params`` (dict) and ``num_segments`` (int).
    """
    data = _keys("problem", data, _TOP)
    spec = {"q_start": _configuration(data, "start", robot, Q_REFERENCE)}
    spec["q_goal"] = _configuration(data, "goal", robot, spec["q_start"])
    for name, limit, unit in (("qd0", robot.qd_max, "rad/s"), ("qdd0", robot.qdd_max, "rad/s^2")):
        v = _vector(f"problem.{name}", data.get(name, [0.0] * 6), 6, unit)
        spec[name] = _within(f"problem.{name}", v, -np.asarray(limit), limit, unit)
    spec["moving"], spec["static"] = _moving(data), _static(data)
    params = _keys("problem.params", data.get("params", {}), tuple(_PARAMS))
    spec["params"] = {k: _number(f"problem.params.{k}", v, "", lo=_PARAMS[k][0], strict=_PARAMS[k][1])
                      for k, v in params.items()}
    k = data.get("num_segments", 3)
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise ValueError(f"problem.num_segments must be an integer >= 1, got {k!r}")
    spec["num_segments"] = k
    return spec


def build_problem(spec: dict, robot):
    """The :class:`jaxplan.planner.ReplanProblem` of a parsed problem file.

    The moving obstacles are forecast at constant velocity on the grid ``[0, H]`` with ``H`` the
    longest plan the box allows (``K t_max``), covariance ``sigma^2 I``.
    """
    from jaxplan import planner  # noqa: PLC0415
    from jaxplan.envelope import Obstacles  # noqa: PLC0415

    dtype, K = robot.dtype, spec["num_segments"]
    base = planner.make_problem(robot, spec["q_start"], spec["q_goal"], num_segments=K)
    t_max = float(base.upper[-1])
    times = np.array([0.0, K * t_max])
    mv = spec["moving"]
    means = mv["center"][:, None, :] + times[None, :, None] * mv["velocity"][:, None, :]
    covs = (mv["sigma"] ** 2)[:, None, None, None] * np.broadcast_to(np.eye(3), (len(times), 3, 3))
    fc = planner.make_forecast(times, means.reshape(-1, 2, 3), mv["radius"], covs=covs.reshape(-1, 2, 3, 3),
                               dtype=dtype)
    st = spec["static"]
    static = Obstacles.capsules(np.asarray(st["a"], dtype), np.asarray(st["b"], dtype),
                                np.asarray(st["radius"], dtype))
    return planner.make_problem(robot, spec["q_start"], spec["q_goal"], qd0=spec["qd0"],
                                qdd0=spec["qdd0"], forecast=fc, static=static,
                                params=planner.ReplanParams(**spec["params"]), num_segments=K,
                                t_max=t_max)


def read_problem(path):
    """The JSON value of a problem file (host only, nothing compiled).

    Raises:
        ValueError: naming --problem and the file: it cannot be read (missing, a folder, no
            permission), is not UTF-8 text, or is not valid JSON.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"--problem {path}: cannot read it ({err.strerror or err})") from None
    except UnicodeDecodeError as err:
        raise ValueError(f"--problem {path}: not UTF-8 text ({err.reason})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"--problem {path}: not valid JSON ({err})") from None


def load_problem(path, robot, data=None) -> tuple:
    """``(problem, spec, data)`` of a problem file: :func:`build_problem` of :func:`parse_problem`
    (``data``: the file's JSON value if already read by :func:`read_problem`)."""
    if data is None:
        data = read_problem(path)
    spec = parse_problem(data, robot)
    return build_problem(spec, robot), spec, data


# --- solving and writing -----------------------------------------------------------------------

def plan_json(problem, solution, evaluation) -> dict:
    """The plan file's result fields (see the module docstring) for one solution."""
    plan = solution.plan
    durations = np.asarray(plan.durations, np.float64)
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    segments = [{"t0_s": float(t0), "duration_s": float(T),
                 "coefficients": np.asarray(plan.coeffs[k], np.float64).tolist()}
                for k, (t0, T) in enumerate(zip(starts, durations))]
    F = np.asarray(evaluation.F, np.float64)
    kinds = {k: float(v) for k, v in vars(evaluation.kinds).items()}
    return {
        "plan": {"num_segments": len(segments), "duration_s": float(durations.sum()),
                 "coefficients_are": "per segment, per joint: a0..a5 of q(tau) = sum_k a_k tau^k "
                                     "(rad), tau = t - t0_s in s, 0 <= tau <= duration_s",
                 "segments": segments},
        "x": np.asarray(solution.x, np.float64).tolist(),
        "objectives": {"S1": {"value": float(F[0]), "unit": "s", "is": "total time, eq. (11)"},
                       "S2": {"value": float(F[1]), "unit": "J", "is": "energy, eq. (12)"},
                       "S3": {"value": float(F[2]), "unit": "rad/s^3", "is": "RMS jerk, eq. (13)"}},
        "feasible": bool(solution.feasible),
        "violation": {"total": float(evaluation.violation), **kinds},
        "min_clearance_m": float(evaluation.min_clearance),
        "min_self_clearance_m": float(evaluation.min_self_clearance),
        "q_start": np.asarray(problem.q0, np.float64).tolist(),
        "q_goal": np.asarray(problem.qg, np.float64).tolist(),
    }


def check_arguments(args) -> object:
    """Check the options and read the problem file, before any work; returns its JSON value.

    Raises:
        ValueError: naming the option, its value and what is allowed: --particles and --archive
            integers >= 1, --iterations and --seed >= 0; --out a file path in a writable folder
            (not an existing folder); --problem a readable JSON file (its fields are checked next,
            by :func:`parse_problem`, before the planner is compiled).
    """
    from experiments import _args  # noqa: PLC0415

    _args.positive_int("--particles", args.particles)
    _args.positive_int("--archive", args.archive)
    _args.nonneg_int("--iterations", args.iterations)
    _args.nonneg_int("--seed", args.seed)
    _args.out_file("--out", args.out)
    return read_problem(args.problem)


def run(args: argparse.Namespace) -> int:
    data = check_arguments(args)
    import jax  # noqa: PLC0415

    jax.config.update("jax_enable_x64", not args.float32)
    import jax.numpy as jnp  # noqa: PLC0415

    import jaxplan  # noqa: PLC0415
    from jaxplan import moo, planner, provenance  # noqa: PLC0415

    robot = jaxplan.irb120()
    problem, _, data = load_problem(args.problem, robot, data)
    sizes = dict(num_particles=args.particles, archive_size=args.archive, num_iterations=args.iterations)
    x0 = jnp.asarray(planner.straight_line_x(problem), robot.dtype)[None]
    t0 = time.perf_counter()
    sol = planner.solve_jit(jax.random.PRNGKey(args.seed), problem, x0=x0,
                            x0_valid=jnp.ones((1,), bool), optimizer=args.optimizer, **sizes)
    ev = jax.jit(planner.evaluate_full)(problem, sol.x)
    out = plan_json(problem, sol, jax.block_until_ready(ev))
    wall = time.perf_counter() - t0
    config = {"problem_file": str(args.problem), "optimizer": args.optimizer, **sizes,
              "float32": bool(args.float32)}
    out["optimizer"] = {"name": args.optimizer, "label": moo.LABELS[args.optimizer], **sizes,
                        "seed": args.seed, "wall_s_with_compile": wall}
    out["problem"] = data
    out["provenance"] = provenance.metadata(config, seed=args.seed)
    provenance.write_json(args.out, out)
    status = "feasible" if out["feasible"] else "NOT feasible"
    print(f"jaxplan plan: {status}, S1 {out['objectives']['S1']['value']:.3f} s, min clearance "
          f"{out['min_clearance_m'] * 1000:.1f} mm; wrote {args.out}")
    return 0
