"""The numbers and pictures of ``jaxplan sweep``: one row per scenario, the summary, the plots.

A row (:func:`scenario_row`) is plain JSON: what the loop did (re-plans, fallback frames), what
MuJoCo saw (contacts and their cause, minimum distance, limits), the arrival against the
nominal duration, whether the obstacles left the workspace, and the outcome with a reason.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from jaxplan import metrics, provenance, scenarios

#: m: an obstacle farther than this (surface) from the robot's shoulder is out of the workspace
#: (the IRB 120 reaches 0.58 m from the shoulder; 0.12 m more for the tool and a margin)
WORKSPACE_RADIUS = 0.70
SHOULDER = (0.0, 0.0, 0.29)  # m, the base frame's joint-2 axis height


def _leave_time(sc) -> float:
    """Last time (s) an obstacle is inside the workspace (0 if never): after it, every obstacle
    stays out (its surface more than :data:`WORKSPACE_RADIUS` from the shoulder)."""
    p = np.asarray(sc.obstacle_p, float)  # (N, O, 3)
    r, mask = np.asarray(sc.obstacle_radius, float), np.asarray(sc.obstacle_mask, bool)
    inside = (np.linalg.norm(p - np.asarray(SHOULDER), axis=-1) - r < WORKSPACE_RADIUS) & mask
    k = np.flatnonzero(inside.any(axis=-1))
    return float(k[-1] * sc.truth_dt) if k.size else 0.0


def alarm_start(rep: dict, f, trigger_margin: float) -> int | None:
    """The frame at which the alarm before a run's first contact began: the first frame after
    the last one (at or before the contact) whose predicted clearance of the remaining plan was
    at least ``trigger_margin`` (0 if none was; the contact's own frame if it came with no
    alarm). None without a contact."""
    t0 = rep["first_contact_t"]
    if not rep["contacts"] or not np.isfinite(t0):
        return None
    pred, t = np.asarray(f.predicted_clearance, float), np.asarray(f.t, float)
    before = np.flatnonzero(t <= t0 + 1e-9)
    calm = before[pred[before] >= trigger_margin]
    start = int(calm[-1] + 1) if calm.size else 0
    return min(start, int(before[-1]) + 1) if before.size else 0


def warning(rep: dict, f, sc, frame_rate: float, trigger_margin: float) -> tuple[float, float]:
    """How much warning the loop had of a run's first contact, and how fast the obstacles came:
    ``(alarm_s, obstacle_speed)``.

    ``alarm_s``: the first contact's time less the start of the alarm that preceded it -- the
    first frame after the last one whose predicted clearance of the remaining plan was at least
    ``trigger_margin`` (0 s: no frame before the contact raised one). ``obstacle_speed``: the
    fastest obstacle's true speed at the first contact (m/s). Both NaN without a contact.
    """
    t0 = rep["first_contact_t"]
    start = alarm_start(rep, f, trigger_margin)
    if start is None:
        return float("nan"), float("nan")
    alarm = max(t0 - start / frame_rate, 0.0)
    k = min(int(round(t0 / float(sc.truth_dt))), np.asarray(sc.obstacle_v).shape[0] - 1)
    speed = np.linalg.norm(np.asarray(sc.obstacle_v, float)[k], axis=-1)[np.asarray(sc.obstacle_mask, bool)]
    return float(alarm), float(speed.max()) if speed.size else float("nan")


def _reason(rep: dict, fb_active: np.ndarray, f, frame_rate: float, arrived: bool, in_time: bool,
            leaves: bool) -> str:
    """Why a run is not a clean success ('' if it is)."""
    if rep["contacts"] > 0:
        k = min(int(rep["first_contact_t"] * frame_rate), fb_active.shape[0] - 1)
        state = "stopped by the fallback" if fb_active[k] else "on an optimised plan"
        first_seen = np.flatnonzero(np.all(np.isfinite(np.asarray(f.z)), axis=-1).any(axis=-1))
        if first_seen.size and np.asarray(f.true_clearance)[first_seen[0]] < 0:
            return "contact: obstacle already inside the envelope when first seen"
        who = "robot-caused" if rep["cause"] == "robot" else "obstacle-caused"
        return f"contact ({who}) while {state}"
    if not arrived:
        if not leaves:
            return "no arrival: the obstacles stay in the workspace"
        return "no arrival: stopped (fallback) at the end" if fb_active[-1] else "no arrival within the run"
    return "" if in_time else "late arrival"


def limit_excess(rep: dict, robot, tol: float = 1e-6) -> str:
    """Which Table 1/2 limits a run left (``''`` within all): the joint range, and per rate the
    worst joint and its peak over the limit, e.g. ``"q J5 +0.061 rad at 3.20 s; qddd J4 1.13x"``
    (from a :meth:`jaxplan.sim.Report.to_dict`'s ``q_in_range``, ``q_excess``, ``q_out_t`` and
    ``max_abs_qd/qdd/qddd``; a report without ``q_excess`` says ``q out of range``)."""
    out = []
    if not rep["q_in_range"]:
        if "q_excess" in rep:
            ex = np.asarray(rep["q_excess"], float)
            j = int(np.argmax(ex))
            out.append(f"q J{j + 1} +{ex[j]:.3g} rad at {rep['q_out_t']:.2f} s")
        else:
            out.append("q out of range")
    for name, lim in (("qd", robot.qd_max), ("qdd", robot.qdd_max), ("qddd", robot.qddd_max)):
        ratio = np.asarray(rep[f"max_abs_{name}"], float) / np.asarray(lim, float)
        j = int(np.argmax(ratio))
        if ratio[j] > 1 + tol:
            out.append(f"{name} J{j + 1} {ratio[j]:.3g}x")
    return "; ".join(out)


def scenario_row(index: int, trace, sc, rep: dict, robot, cfg) -> dict:
    """One scenario's outcome as plain JSON (``trace`` and ``sc`` unbatched, numpy leaves)."""
    f = trace.frames
    nominal = scenarios.nominal_duration(robot, sc.q_start, sc.q_goal)
    arrival = metrics.arrival_time(f.plan_t0, f.plan_durations, f.at_goal)
    run_s = (cfg.num_frames - 1) / cfg.frame_rate
    t_leave = _leave_time(sc)
    leaves = t_leave + nominal <= run_s
    arrived = bool(np.isfinite(arrival))
    deadline = max(2.0 * nominal, t_leave + nominal)
    in_time = arrived and arrival <= deadline + 1e-9
    fb_active = metrics.fallback_active(f)
    counts = metrics.loop_counts(f)
    alarm, obstacle_speed = warning(rep, f, sc, cfg.frame_rate, float(np.asarray(cfg.trigger_margin)))
    return {
        "index": index, "obstacles": int(np.sum(sc.obstacle_mask)),
        "nominal_s": nominal, "arrived": arrived, "arrival_s": float(arrival),
        "arrival_ratio": float(arrival / nominal) if arrived else float("nan"),
        "deadline_s": deadline, "arrived_in_time": bool(in_time),
        "obstacles_leave": bool(leaves), "leave_s": t_leave,
        "contacts": rep["contacts"], "cause": rep["cause"],
        "robot_caused_contacts": rep["robot_caused_contacts"],
        "obstacle_caused_contacts": rep["obstacle_caused_contacts"],
        "robot_caused_onsets": rep["robot_caused_onsets"],
        "max_approach_speed": rep["max_approach_speed"], "first_contact_t": rep["first_contact_t"],
        "alarm_s": alarm, "obstacle_speed": obstacle_speed,
        "min_distance_m": rep["min_distance"], "within_limits": rep["within_limits"],
        "limit_excess": limit_excess(rep, robot),
        "replans": counts["replans"], "fallbacks": counts["fallbacks"],
        "fallback_frames": counts["fallback_frames"], "triggered_frames": counts["triggered_frames"],
        # re-plans that waited a frame for a slot (--batch-mode compact; 0 otherwise)
        "deferred_frames": int(np.sum(f.deferred)) if getattr(f, "deferred", None) is not None else 0,
        "stopped_at_end": bool(fb_active[-1]),
        "reason": _reason(rep, fb_active, f, cfg.frame_rate, arrived, in_time, leaves),
    }


def wilson(k: int, n: int, z: float = 1.96) -> list[float]:
    """95 % Wilson score interval of a rate ``k / n`` (``[lo, hi]``; ``[0, 1]`` for n = 0)."""
    if n == 0:
        return [0.0, 1.0]
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [max(0.0, centre - half), min(1.0, centre + half)]


def _rate(rows: list[dict], pred) -> dict:
    n = len(rows)
    k = sum(1 for r in rows if pred(r))
    return {"count": k, "of": n, "rate": k / n if n else float("nan"), "ci95": wilson(k, n)}


def _quantiles(values, qs=(0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 1.0)) -> dict:
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    return {f"q{int(round(q * 100)):02d}": (float(np.quantile(v, q)) if v.size else None) for q in qs}


quantiles = _quantiles  # the finite values' quantiles as {"q00": ..., "q50": ..., "q100": ...}


def summarise(rows: list[dict], cfg) -> dict:
    """The sweep's outcome rates (exact counts, 95 % Wilson intervals) and distributions."""
    leaving = [r for r in rows if r["obstacles_leave"]]
    return {
        "scenarios": len(rows), "frames_per_run": cfg.num_frames, "frame_rate_hz": cfg.frame_rate,
        "contact_runs": _rate(rows, lambda r: r["contacts"] > 0),
        "robot_caused_contact_runs": _rate(rows, lambda r: r["cause"] == "robot"),
        "robot_caused_onset_runs": _rate(rows, lambda r: r["robot_caused_onsets"] > 0),
        "obstacle_caused_contact_runs": _rate(rows, lambda r: r["cause"] == "obstacle"),
        "contact_runs_not_safe_stop": _rate(
            rows, lambda r: r["contacts"] > 0 and "stopped by the fallback" not in r["reason"]),
        "safe_stop_runs": _rate(rows, lambda r: r["fallback_frames"] > 0),
        "stopped_at_end_runs": _rate(rows, lambda r: r["stopped_at_end"]),
        "goal_reached": _rate(rows, lambda r: r["arrived"]),
        "obstacles_leave": _rate(rows, lambda r: r["obstacles_leave"]),
        "goal_reached_where_obstacles_leave": _rate(leaving, lambda r: r["arrived"]),
        "in_time_where_obstacles_leave": _rate(leaving, lambda r: r["arrived_in_time"]),
        "limit_violation_runs": _rate(rows, lambda r: not r["within_limits"]),
        "min_distance_m": _quantiles(r["min_distance_m"] for r in rows),
        "arrival_ratio": _quantiles(r["arrival_ratio"] for r in rows),
        # the warning a robot-caused contact run had, and how fast its obstacle came (warning())
        "robot_caused_alarm_s": _quantiles(r["alarm_s"] for r in rows if r["cause"] == "robot"),
        "robot_caused_obstacle_speed": _quantiles(r["obstacle_speed"] for r in rows if r["cause"] == "robot"),
        # the robot's own closing speed at its contacts (m/s; above sim.APPROACH_TOL by definition)
        "robot_caused_approach_speed": _quantiles(r["max_approach_speed"] for r in rows if r["cause"] == "robot"),
        "per_scenario_mean": {k: float(np.mean([r[k] for r in rows])) for k in
                              ("replans", "fallbacks", "fallback_frames", "triggered_frames",
                               "deferred_frames")},
        "reasons": {why: sum(1 for r in rows if r["reason"] == why) for why in sorted({r["reason"] for r in rows})},
        "deadline_rule": "arrival <= max(2 x nominal, leave time + nominal), nominal = rest-to-rest at 0.5 x limits",
    }


def speed(chunks: list[dict]) -> dict:
    """Loop throughput over the chunks computed (compile apart) and the MuJoCo check time."""
    t = [c["timing"] for c in chunks]
    run_s = sum(x["run_s"] for x in t)
    frames = sum(x["scenario_frames"] for x in t)
    return {"scenario_frames": frames, "loop_run_s": run_s,
            "scenario_frames_per_s": frames / run_s if run_s > 0 else None,
            "compile_s": sum(x["compile_s"] for x in t), "mujoco_check_s": sum(x["check_s"] for x in t),
            "device": provenance.device_info()}


COLUMNS = ("index", "obstacles", "nominal_s", "arrived", "arrival_s", "arrival_ratio", "deadline_s",
           "arrived_in_time", "obstacles_leave", "leave_s", "contacts", "cause", "robot_caused_contacts",
           "obstacle_caused_contacts", "robot_caused_onsets", "max_approach_speed", "first_contact_t", "alarm_s", "obstacle_speed", "min_distance_m",
           "within_limits", "limit_excess", "replans", "fallbacks", "fallback_frames", "triggered_frames", "deferred_frames",
           "stopped_at_end", "reason", "motion_models")


def write_csv(path: Path, rows: list[dict], extra: tuple = ()) -> None:
    """scenarios.csv: :data:`COLUMNS`, then ``extra`` (e.g. ``--hindsight``'s)."""
    buf = io.StringIO()
    columns = COLUMNS + tuple(extra)
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]) for k in columns})
    provenance.write_text(path, buf.getvalue())


def plots(out: Path, rows: list[dict]) -> None:
    """clearance_cdf.png, arrival_ratio.png, outcomes.png (by obstacle count and motion model)."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    d = np.sort([r["min_distance_m"] for r in rows])
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.step(d * 1e3, np.arange(1, d.size + 1) / d.size, where="post")
    ax.axvline(0.0, color="r", lw=0.8)
    ax.set(xlabel="minimum robot-obstacle distance in MuJoCo (mm)", ylabel="fraction of runs",
           title=f"{len(rows)} random scenarios")
    provenance.savefig(fig, out / "clearance_cdf.png")
    plt.close(fig)
    ratio = [r["arrival_ratio"] for r in rows if r["arrived"]]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.hist(ratio, bins=20)
    ax.set(xlabel="arrival time / nominal duration", ylabel="runs",
           title=f"arrived {len(ratio)}/{len(rows)}")
    provenance.savefig(fig, out / "arrival_ratio.png")
    plt.close(fig)
    _outcome_bars(plt, out, rows)


def outcome(r: dict) -> str:
    if r["cause"] == "robot":
        return "robot-caused contact"
    if r["cause"] == "obstacle":
        return "obstacle-caused contact"
    return "arrived" if r["arrived"] else "safe, not arrived"


OUTCOMES = ("arrived", "safe, not arrived", "obstacle-caused contact", "robot-caused contact")


def _outcome_bars(plt, out: Path, rows: list[dict]) -> None:
    """outcomes.png: the outcome fractions by obstacle count, and by motion model (the runs with an
    obstacle of that model)."""
    models = sorted({m for r in rows for m in r["motion_models"].split("+")})
    panels = (("obstacles in the scenario", [str(g) for g in sorted({r["obstacles"] for r in rows})],
               lambda r, g: str(r["obstacles"]) == g),
              ("an obstacle's motion model", models, lambda r, g: g in r["motion_models"].split("+")))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, (xlabel, groups, member) in zip(axes, panels):
        bottom = np.zeros(len(groups))
        for name in OUTCOMES:
            frac = np.array([np.mean([outcome(r) == name for r in rows if member(r, g)]) for g in groups])
            ax.bar(groups, frac, bottom=bottom, label=name)
            bottom += frac
        ax.set(xlabel=xlabel, ylabel="fraction of runs", title="outcomes")
        ax.tick_params(axis="x", labelsize=7, labelrotation=15)
    axes[0].legend(fontsize=7)
    provenance.savefig(fig, out / "outcomes.png")
    plt.close(fig)


_ROWS = (("contact_runs", "runs with a MuJoCo robot-obstacle contact"),
         ("robot_caused_contact_runs", "... robot-caused (the robot closing on the obstacle)"),
         ("robot_caused_onset_runs", "... ... of which the robot ran into an obstacle (a contact began robot-caused)"),
         ("obstacle_caused_contact_runs", "... obstacle-caused (robot at rest or moving away)"),
         ("contact_runs_not_safe_stop", "contact runs not in a fallback stop at the first contact"),
         ("safe_stop_runs", "runs that used a fallback stop"),
         ("stopped_at_end_runs", "runs stopped (fallback) at the end"),
         ("goal_reached", "goal reached within the run"),
         ("obstacles_leave", "scenarios whose obstacles leave the workspace in time"),
         ("goal_reached_where_obstacles_leave", "goal reached, where the obstacles leave"),
         ("in_time_where_obstacles_leave", "... within the deadline, where the obstacles leave"),
         ("limit_violation_runs", "runs outside Table 1/2 limits somewhere (dense check)"))


def markdown(s: dict, command: str) -> str:
    """``summary.md``: the rates as a table (exact counts and 95 % Wilson intervals), the reasons."""
    L = [f"# Random scenarios: {s['scenarios']} runs of `jaxplan sweep`", "", f"Command: `{command}`", "",
         f"{s['frames_per_run']} frames at {s['frame_rate_hz']:.0f} Hz per run; deadline: {s['deadline_rule']}.", "",
         "| outcome | count | rate | 95 % interval |", "|---|---|---|---|"]
    for key, label in _ROWS:
        x = s[key]
        rate = "n/a" if x["of"] == 0 else f"{100 * x['rate']:.1f} %"
        L.append(f"| {label} | {x['count']} / {x['of']} | {rate} | {100 * x['ci95'][0]:.1f}-{100 * x['ci95'][1]:.1f} % |")
    q = s["min_distance_m"]
    L += ["", "MuJoCo minimum distance over each run (m), quantiles over runs: "
          + ", ".join(f"{k} {v:.3f}" for k, v in q.items() if v is not None), "",
          _warning_line(s), "",
          "Per scenario (means): " + ", ".join(f"{k.replace('_', ' ')} {v:.1f}" for k, v in s["per_scenario_mean"].items()),
          "", "| reason (scenarios.csv) | runs |", "|---|---|"]
    L += [f"| {why or 'clean success'} | {n} |" for why, n in s["reasons"].items()]
    if "hindsight" in s:
        L += ["", _hindsight_line(s["hindsight"])]
    return "\n".join(L) + "\n"


def _hindsight_line(h: dict) -> str:
    """summary.md's line on ``--hindsight`` (``experiments._sweep_hindsight.summarise``)."""
    c, r, o = h["contact_runs"], h["robot_caused"], h["obstacle_caused"]
    return (f"With hindsight ({h['rule']}): {c['avoidable']} of {c['runs']} contact runs were avoidable by a "
            f"motion of the family ({r['avoidable']} of {r['runs']} robot-caused, {o['avoidable']} of {o['runs']} "
            f"obstacle-caused; by the plain stop alone {c['plain_stop_avoidable']}).")


def _warning_line(s: dict) -> str:
    """summary.md's line on the warning robot-caused contact runs had (:func:`warning`)."""
    if s["robot_caused_contact_runs"]["count"] == 0:
        return "Robot-caused contact runs: none."

    def q(key, fmt):
        return ", ".join(f"{k} {v:{fmt}}" for k, v in s[key].items() if v is not None)
    return (f"Robot-caused contact runs, quantiles over runs: warning before the first contact (s) "
            f"{q('robot_caused_alarm_s', '.2f')}; the fastest obstacle's speed then (m/s) "
            f"{q('robot_caused_obstacle_speed', '.2f')}; the robot's own closing speed at contact (m/s) "
            f"{q('robot_caused_approach_speed', '.3f')}")


def print_summary(s: dict) -> None:
    def r(name):
        x = s[name]
        return f"{x['count']}/{x['of']} ({100 * x['rate']:.1f} %, 95 % CI {100 * x['ci95'][0]:.1f}-{100 * x['ci95'][1]:.1f})"

    print(f"{s['scenarios']} random scenarios, {s['frames_per_run']} frames each:")
    for name in ("contact_runs", "robot_caused_contact_runs", "robot_caused_onset_runs",
                 "obstacle_caused_contact_runs", "safe_stop_runs",
                 "goal_reached", "goal_reached_where_obstacles_leave", "in_time_where_obstacles_leave",
                 "limit_violation_runs"):
        print(f"  {name.replace('_', ' ')}: {r(name)}")
    print(f"  min distance quantiles (m): {s['min_distance_m']}")


def valid_chunk(payload: dict) -> str | None:
    """Why a chunk's payload is malformed (None if it is fine)."""
    rows = payload.get("rows")
    if not isinstance(rows, list) or not rows or not isinstance(payload.get("timing"), dict):
        return "no rows or no timing"
    missing = [k for k in COLUMNS if any(k not in r for r in rows)]
    if missing:
        return f"rows without {missing[:3]}"
    if [r["index"] for r in rows] != payload.get("indices"):
        return "rows and indices differ"
    return None
