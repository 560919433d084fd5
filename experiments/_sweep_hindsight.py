"""``jaxplan sweep --hindsight``: for every contact run, could a limit-respecting motion started
at the alarm have kept clear of the obstacles' true paths? (:func:`jaxplan.hindsight.escape_bound`)

The bound runs in the MuJoCo check workers (CPU, float64), one call per contact run, from the
state the loop recorded at the frame the alarm before the first contact began
(:func:`experiments._sweep_report.alarm_start`). Rows gain three columns; runs without a
contact get NaN (bounds) and False.
"""

from __future__ import annotations

import numpy as np

from experiments import _sweep_report

__all__ = ["COLUMNS", "annotate", "summarise"]

#: the columns ``--hindsight`` adds to scenarios.csv
COLUMNS = ("hindsight_clearance_m", "hindsight_stop_clearance_m", "hindsight_avoidable")

_FN = {}  # per worker process: the jitted bound


def _one(job: tuple) -> tuple[float, float]:
    """The bound of one contact run (in a worker): ``(best clearance, plain stop's)`` in m."""
    import jax

    from jaxplan import hindsight
    from jaxplan.robot import irb120

    q, qd, qdd, t0, sc = job
    if "fn" not in _FN:
        robot = irb120()
        _FN["fn"] = jax.jit(lambda sc, q, qd, qdd, t0: hindsight.escape_bound(robot, sc, q, qd, qdd, t0)[:2])
    as64 = jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64) if np.issubdtype(np.asarray(x).dtype, np.floating)
                                  else np.asarray(x), sc)
    best, stop = _FN["fn"](as64, *(np.asarray(x, np.float64) for x in (q, qd, qdd, t0)))
    return float(best), float(stop)


def annotate(rows: list[dict], singles: list[tuple], reports: list[dict], cfg, pool) -> None:
    """Add :data:`COLUMNS` to ``rows`` (in place): the bound from the alarm's first frame of each
    run with a contact, computed in ``pool``. ``singles``: per row ``(trace, scenario)`` (numpy)."""
    margin = float(np.asarray(cfg.trigger_margin))
    jobs, where = [], []
    for j, ((trace, sc), rep) in enumerate(zip(singles, reports)):
        k = _sweep_report.alarm_start(rep, trace.frames, margin)
        for name in COLUMNS:
            rows[j][name] = False if name == "hindsight_avoidable" else float("nan")
        if k is None:
            continue
        f = trace.frames
        k = min(k, np.shape(f.t)[0] - 1)
        jobs.append((f.q[k], f.qd[k], f.qdd[k], f.t[k], sc))
        where.append(j)
    for j, (best, stop) in zip(where, pool.map(_one, jobs)):
        rows[j].update(hindsight_clearance_m=best, hindsight_stop_clearance_m=stop, hindsight_avoidable=bool(best > 0))


def summarise(rows: list[dict]) -> dict:
    """Counts over the contact runs: how many a family motion from the alarm would have kept
    clear, by cause, and the bound's quantiles."""
    contact = [r for r in rows if r["contacts"] > 0]

    def count(rs):
        return {"runs": len(rs), "avoidable": sum(1 for r in rs if r["hindsight_avoidable"]),
                "plain_stop_avoidable": sum(1 for r in rs if r["hindsight_stop_clearance_m"] > 0)}

    return {"contact_runs": count(contact),
            "robot_caused": count([r for r in contact if r["cause"] == "robot"]),
            "obstacle_caused": count([r for r in contact if r["cause"] == "obstacle"]),
            "clearance_m": _sweep_report.quantiles(r["hindsight_clearance_m"] for r in contact),
            "rule": "best smallest clearance over 2.5 s of the jaxplan.hindsight family from the state at "
                    "the alarm's first frame, against the true obstacle paths (> 0: avoidable)"}
