"""The real-time adaptive planner: the paper's Fig. 4 loop, one camera frame at a time.

Layer 8 (with ``scenarios``); design notes in docs/design.md, "The real-time loop".

``loop = make_loop(robot, scenario, config)`` builds the :class:`Loop`; ``state =
loop.init(key, scenario)`` and ``state, frame = loop.step(state, inputs)`` run it (pure,
jittable, vmappable; ``loop.inputs(key, scenario)`` simulates the camera, a real robot feeds its
own :class:`FrameInputs`). Per frame ``k`` (time ``t_k = k / frame_rate``):

1. advance the robot along its active plan to ``t_k`` -> state (q, qd, qdd);
2. take the camera measurement of every obstacle (truth + depth-dependent noise, dropouts);
3. Kalman update (:func:`jaxplan.prediction.track_step`: constant-acceleration model, eqs. 3-8;
   a NaN frame is predict-only; a track starts at an obstacle's first seen frame) -- or, for the
   ``"static"`` strategy, hold the last measurement (the obstacle is assumed not to move);
4. forecast every obstacle over ``horizon`` s (mean and covariance of the filtered state; the
   extrapolation may damp velocity and acceleration, :func:`jaxplan.prediction.damped_forecast`,
   so that measurement noise on a resting obstacle does not grow into metres over the horizon;
   with both decay rates 0 it is the paper's constant-acceleration forecast);
5. check the remaining plan: its clearance at the forecast times, radii inflated by
   ``k_sigma * sigma(t)``; a re-plan is triggered if it drops under ``trigger_margin``, if the
   robot stands still away from the goal (after a fallback), or on every frame of a fallback stop
   (``fallback_retry``: resume as soon as a plan is found);
6. re-plan from the current (q, qd, qdd) with the chosen optimiser (R2SMMOPSO by default),
   warm-started from the previous archive; choose the feasible archive member nearest the ideal
   point (normalised Tchebycheff, weights ``Config.choice_weights``, by default time twice,
   :func:`jaxplan.planner.choose`); the new plan
   starts at the current state, so q, qd and qdd are continuous at the splice by construction.
   If nothing feasible was found: the safe fallback (:func:`fallback_choice`: decelerate to rest
   within the limits, or brake and turn back, the rest point moved away from the obstacle where
   that scores better against a forecast in which the obstacle keeps its velocity; with
   ``Config.brake_on``, the default, the jerk-limited brake is one more candidate), flagged; a
   fallback in progress is kept unless a new one scores ``fallback_hysteresis`` times better.

Drivers: :func:`run` is one ``lax.scan`` of ``loop.step``; the re-plan sits in a ``lax.cond``,
so on one scenario it only runs on the frames that need it. Under ``jax.vmap`` a ``lax.cond``
with a batched predicate becomes a ``select`` that evaluates *both* branches on every frame, i.e.
the optimiser would run on every frame of every scenario. :func:`run_batch` therefore maps
scenarios with ``lax.map`` (sequential, the cond stays a cond) by default, which is what a CPU
wants; ``vectorize=True`` uses ``vmap`` instead (every frame pays for a re-plan, but all
scenarios run in parallel: worth it on a GPU with many scenarios); ``mode="compact"`` runs them
in lock-step and gives the optimiser only to the triggered ones, a bucket of a static size per
frame (re-plan compaction, ``jaxplan/realtime/compact.py``); :func:`batch_fn` gives the jitted
runner of each mode, on one device or sharded over several (``num_devices``). Per-frame wall-clock latency cannot be measured inside a scan:
:func:`run_timed` runs the same ``loop.step``, compiled once, from Python and times each frame.

Public names (a contract): make_loop, Loop, LoopState, FrameInputs; run, run_batch, run_timed,
batch_fn, BATCH_MODES, problem_at; (added) MESH_AXIS, compact_step, bucket_size, BUCKET_FRACTION,
Prepared; Config, PREDICTIONS, OPTIMIZERS (an alias of
``jaxplan.moo.OPTIMIZERS``); Frame, Trace; choose, stop_plan, plain_stop, fallback_plan, fallback_choice, fallback_score, seed_candidates,
SEED_DIRECTIONS, forecast_clearance, initial_plan, template_problem, improving, escape_choice,
escape_clearance, ESCAPE_STEPS, ESCAPE_WINDOW (``choose`` is
:func:`jaxplan.planner.choose`, re-exported).
"""

from jaxplan.planner import choose
from jaxplan.realtime.config import OPTIMIZERS, PREDICTIONS, Config
from jaxplan.realtime.trace import Frame, Trace
from jaxplan.realtime.policy import (
    SEED_DIRECTIONS,
    fallback_choice,
    fallback_plan,
    fallback_score,
    forecast_clearance,
    initial_plan,
    plain_stop,
    seed_candidates,
    stop_plan,
)
from jaxplan.realtime.frame_step import improving
from jaxplan.realtime.escape import ESCAPE_STEPS, ESCAPE_WINDOW, escape_choice, escape_clearance
from jaxplan.realtime.loop import FrameInputs, Loop, LoopState, Prepared, make_loop, template_problem
from jaxplan.realtime.compact import BUCKET_FRACTION, bucket_size, compact_step
from jaxplan.realtime.drivers import BATCH_MODES, MESH_AXIS, batch_fn, problem_at, run, run_batch, run_timed

__all__ = [
    "make_loop", "Loop", "LoopState", "FrameInputs",
    "run", "run_batch", "run_timed", "batch_fn", "BATCH_MODES", "MESH_AXIS", "problem_at",
    "compact_step", "bucket_size", "BUCKET_FRACTION", "Prepared",
    "Config", "PREDICTIONS", "OPTIMIZERS", "Frame", "Trace",
    "choose", "stop_plan", "plain_stop", "fallback_plan", "fallback_choice", "fallback_score", "seed_candidates", "SEED_DIRECTIONS", "forecast_clearance",
    "initial_plan", "template_problem", "improving",
    "escape_choice", "escape_clearance", "ESCAPE_STEPS", "ESCAPE_WINDOW",
]
