"""The re-planning problem: decision vector <-> plan, objectives (eqs. 11-13), constraints, solve.

Layer 7 (``docs/design.md``, "Layers"; it imports nothing from ``scenarios`` or ``realtime``).
One :class:`ReplanProblem` is the robot's state now, the goal configuration, a forecast of the
obstacles over the horizon (:class:`Forecast`), limits and margins (:class:`ReplanParams`). A
decision vector ``x`` (default 15 numbers, see :func:`bounds`) is decoded into a
piecewise-quintic plan (:func:`decode`) and scored by :func:`evaluate` ->
``(F = (S1, S2, S3), violation)``: the function every optimiser particle calls. It is pure,
jittable and vmappable over particles (``x``) and over problems (:func:`problem_axes`,
:func:`stack_problems`). :func:`solve` runs an optimiser of :mod:`jaxplan.moo` on a problem and
returns the chosen plan (:func:`choose`); :func:`reference_plan` is the plan without
optimisation.

Modules: ``forecast`` (:class:`Forecast`), ``problem`` (the problem pytree, its box, decoding,
building and batching), ``evaluate`` (objectives and violations), ``reference`` (reference and
straight-line plans, :data:`LIFT_DIRECTION`), ``solve`` (:func:`solve`, :func:`choose`).

Deprecated aliases (a ``DeprecationWarning`` when used; they import :mod:`jaxplan.scenarios`
lazily): ``example_problem`` and ``paper_task_configurations`` are
:func:`jaxplan.scenarios.example_problem` and :func:`jaxplan.scenarios.paper_task_configurations`
(one paper task, in the work-object frame :data:`jaxplan.scenarios.PAPER_WOBJ`);
``PAPER_WORK_OBJECT``, ``PAPER_START_MM`` and ``PAPER_GOAL_MM`` are
``scenarios.PAPER_WOBJ``, ``scenarios.PAPER_START_MM`` and ``scenarios.PAPER_GOAL_MM``. (The
planner's old work object was (0.30, -0.25, 0.25) m; the one the real-time loop and every result
use is (0.30, -0.28, 0.25) m, and it is now the only one.)
"""

from __future__ import annotations

import warnings

from jaxplan.planner.evaluate import (
    ESCAPE_FRACTIONS,
    Evaluation,
    Violations,
    clearance_at,
    escape_shortfall,
    obstacle_clearances,
    ssm_clearance,
    evaluate,
    evaluate_batch,
    evaluate_full,
    evaluate_plan,
    evaluate_problems,
    fitness,
)
from jaxplan.planner.forecast import Forecast, make_forecast
from jaxplan.planner.problem import (
    MIN_DURATION,
    ReplanParams,
    ReplanProblem,
    bounds,
    decode,
    make_problem,
    problem_axes,
    replace_params,
    stack_problems,
)
from jaxplan.planner.reference import LIFT_DIRECTION, reference_plan, straight_line_x
from jaxplan.planner.solve import Solution, choose, solve, solve_jit

__all__ = [
    "Forecast", "make_forecast",
    "ReplanParams", "ReplanProblem", "bounds", "MIN_DURATION", "decode", "make_problem",
    "replace_params", "problem_axes", "stack_problems",
    "Violations", "Evaluation", "ESCAPE_FRACTIONS", "escape_shortfall", "clearance_at", "obstacle_clearances", "ssm_clearance", "evaluate_plan", "evaluate_full", "evaluate",
    "evaluate_batch", "evaluate_problems", "fitness",
    "LIFT_DIRECTION", "reference_plan", "straight_line_x",
    "choose", "Solution", "solve", "solve_jit",
]

# deprecated name -> its name in jaxplan.scenarios
_MOVED_TO_SCENARIOS = {
    "example_problem": "example_problem",
    "paper_task_configurations": "paper_task_configurations",
    "PAPER_WORK_OBJECT": "PAPER_WOBJ",
    "PAPER_START_MM": "PAPER_START_MM",
    "PAPER_GOAL_MM": "PAPER_GOAL_MM",
}


def __getattr__(name: str):
    """The deprecated aliases of names that moved to :mod:`jaxplan.scenarios` (with a warning)."""
    if name not in _MOVED_TO_SCENARIOS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    new = _MOVED_TO_SCENARIOS[name]
    warnings.warn(f"jaxplan.planner.{name} is deprecated: use jaxplan.scenarios.{new}",
                  DeprecationWarning, stacklevel=2)
    from jaxplan import scenarios  # noqa: PLC0415 - layer 8, imported only for the aliases

    return getattr(scenarios, new)
