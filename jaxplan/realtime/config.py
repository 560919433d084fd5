"""Settings of the real-time loop (:class:`Config`) and the names it accepts."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

import jax

from jaxplan import moo, planner
from jaxplan.trajectory import VIA_RULES
from jaxplan.prediction.kalman import GATE_CHI2, RESTART_AFTER
from jaxplan._checks import bad_value, floating_or_int, in_range, positive_int
from jaxplan._pytree import static_field
from jaxplan.planner.problem import _host_value

#: obstacle prediction strategies: the Kalman forecast, or the obstacle held where last seen
PREDICTIONS = ("kf", "static")

#: the optimiser registry (an alias of :data:`jaxplan.moo.OPTIMIZERS`)
OPTIMIZERS = moo.OPTIMIZERS


#: the static sizes of :class:`Config` (ints >= 1)
_SIZES = ("num_frames", "horizon_points", "num_particles", "archive_size", "num_iterations",
          "num_segments", "num_samples", "kf_restart_after", "improve_period")
#: the static model numbers of :class:`Config` (finite, > 0) and their units
_STATIC_POSITIVE = (("frame_rate", "Hz"), ("horizon", "s"), ("t_min", "s"), ("t_max", "s"),
                    ("meas_std", "m"), ("fallback_closing_speed", "m/s"))
#: the traced numbers of :class:`Config`: (field, lower bound 0 open, unit)
_TRACED_RULES = (("trigger_margin", False, "m"), ("jerk_std", True, "m s^-2.5"),
                 ("velocity_decay", False, "1/s"), ("accel_decay", False, "1/s"),
                 ("sigma_cap", False, "m"), ("fallback_hysteresis", False, "factor"),
                 ("fallback_velocity_decay", False, "1/s"))


def _default_replan() -> planner.ReplanParams:
    return planner.ReplanParams(margin=0.05, k_sigma=2.0, limit_scale=0.9)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Config:
    """Settings of the loop. Traced (sweepable without a new compile): ``replan``,
    ``trigger_margin``, ``jerk_std``, ``velocity_decay``, ``accel_decay``, ``sigma_cap``,
    ``fallback_hysteresis``, ``fallback_velocity_decay``, ``hold_braking``, ``fallback_retry``,
    ``fallback_brake``, ``choice_weights``, ``opt``.
    Static: everything that sets a shape or picks code, and the model constants ``meas_std``,
    ``t_max`` and ``fallback_closing_speed``.

    Attributes:
        replan: :class:`jaxplan.planner.ReplanParams` (margin, k_sigma, limit_scale, ...).
        trigger_margin: re-plan when the remaining plan's predicted clearance is below this (m).
        jerk_std: the KF's white-jerk process noise (m s^-2.5), eqs. (3)-(8) of the paper.
        velocity_decay, accel_decay: rates (1/s) of the forecast's damped extrapolation
            (:func:`jaxplan.prediction.kalman.damped_transition`); 0 and 0 is the paper's
            constant-acceleration forecast.
        sigma_cap: the forecast sigma used for the chance constraint is capped here (m): a
            constant-acceleration forecast's sigma grows like t^2 (and t^3 from the jerk noise),
            so seconds ahead it would inflate a hand-sized obstacle to metres and make every plan
            infeasible; the cap bounds the inflation to ``k_sigma * sigma_cap``.
        fallback_hysteresis: a fallback in progress is kept while what is left of it scores at
            most this factor times the best new fallback candidate
            (:func:`jaxplan.realtime.fallback_score`); 0 = a new fallback every frame.
        fallback_velocity_decay: the velocity decay (1/s) of the forecast the fallback is chosen
            against (default 0: the obstacle keeps its velocity, as ISO/TS 15066 speed and
            separation monitoring assumes of a person; the optimiser's plans keep
            ``velocity_decay``).
        hold_braking: a braking obstacle comes to rest in the forecasts (traced bool, default
            True): from the first lead time at which the extrapolated velocity points against
            the current one, the forecast holds the obstacle there
            (:func:`jaxplan.prediction.damped_forecast`). False is the plain damped
            extrapolation, in which a hand that stops after withdrawing is forecast to come back.
        fallback_closing_speed: the robot's own closing speed on an obstacle (m/s) that weighs
            as much in the fallback's score as touching the forecast at one lead time (static, so
            that the default compiles to the same program as the constant it replaced; default
            1e-4: 1 mm/s of closing weighs ten such touches;
            :func:`jaxplan.realtime.fallback_score`). Smaller puts ISO/TS 15066's "do not move
            toward a person" further ahead of making room (evasion).
        fallback_retry: while a fallback stop is the active plan, every frame re-plans (traced
            bool, default True): the robot resumes as soon as the optimiser finds a feasible
            plan, braking or not. False re-plans from a stop only when its forecast clearance
            falls under ``trigger_margin`` or when the robot has come to rest away from the goal
            (a stop of 1 s then always costs its whole second).
        choice_weights: the weights ``(S1, S2, S3)`` of the rule that picks the plan to execute
            from the archive (:func:`jaxplan.planner.choose`: normalised Tchebycheff, traced;
            three finite numbers >= 0, not all 0; default ``(2, 1, 1)``). Equal weights pick the
            member nearest the ideal point; a larger S1 weight prefers faster plans.
        opt: the optimiser's ``Params`` (default: the module's defaults).
        optimizer: a name of :data:`jaxplan.moo.OPTIMIZERS` ("r2smmopso", "mmopso", ...).
        prediction: "kf" (Kalman forecast) or "static" (obstacle held at its last measurement).
        frame_rate: camera frames per second (must equal the scenario camera's rate).
        num_frames: frames simulated.
        horizon: forecast horizon (s); horizon_points: forecast grid size.
        num_particles, archive_size, num_iterations: optimiser sizes per re-plan.
        num_segments, num_samples: of the re-planning problem (see ``planner.make_problem``).
        t_min: shortest segment (s).
        warm_start: seed each re-plan with the previous archive.
        t_max: duration bound (s) of :func:`template_problem`'s box; every frame's problem
            replaces it by ``max(2 T_ref, 1 s, 2 t_min)`` of the current state (``T_ref``: the
            rest-to-rest time to the goal), so the loop's problems do not depend on it.
        kf_gate: the Kalman filter's innovation gate (traced): a measurement whose normalised
            innovation squared exceeds it is rejected (:func:`jaxplan.prediction.track_step`;
            default :data:`jaxplan.prediction.GATE_CHI2` = 100, a 10-sigma innovation; ``inf``
            = no gate).
        kf_restart_after: that many gated measurements in a row restart the track there (static).
        evasion_steps: how far (rad) the fallback may move its rest point away from the forecast
            obstacles (:func:`jaxplan.realtime.fallback_plan`'s candidates; static). Larger steps
            let the robot move away faster; on 8 dev scenarios (sweep seed 1001) adding 0.6 and
            1.0 changed no contact, so the default stays the paper task's.
        replan_latency_frames: a re-plan's latency budget in camera frames (static int >= 0,
            default 1): a re-plan decided at frame k plans from the state the robot will have
            on its current plan at frame k + L (and from the forecast shifted by L frames), and
            the loop adopts the new plan (or the fallback stop) only at that frame; until then
            the robot keeps to its current plan and no other re-plan starts. The plain stop of
            an unsafe frame needs no optimiser and starts at once. 0 is the idealised
            loop in which a re-plan takes no time. A real controller must finish the re-plan in
            L frames: :func:`jaxplan.realtime.run_timed` measures whether it does.
        improve_ratio: a re-plan to arrive sooner (static, >= 1; default 1.25; ``inf``: never,
            and the loop is the program it was before the option existed).
            On an optimised plan with nothing else triggering, every ``improve_period`` frames,
            the loop re-plans when one quintic from the current state to the goal in 1 / factor
            of what is left of the plan stays within ``replan.limit_scale`` of Table 2 (a faster
            move exists, obstacles aside), and chooses among the feasible members this factor
            faster (duration times the factor at most what is left of the active plan at
            adoption), by the usual rule. With none the active plan stays (no fallback:
            it is still clear of the forecast). A plan made to wait for an obstacle, or to detour round
            it, otherwise ran to its end after the obstacle had gone.
        improve_period: frames between two checks for an improving re-plan (static int >= 1,
            default 15: twice a second at 30 Hz).
        via_rule: how a plan's via velocities and accelerations follow from its vias and
            durations (static; :data:`jaxplan.trajectory.VIA_RULES`): ``"parabola"`` (default,
            the paper's rule), or ``"min_jerk"``, the quintic spline of least integrated squared
            jerk (:mod:`jaxplan.min_jerk`), under which vias on one quintic give back that
            quintic, so the improving re-plan's seeds decode to the faster move it checked.
        fallback_brake: the fallback may brake (traced bool; ``None``, the default: on where
            ``num_segments >= 3``, off otherwise, see :attr:`brake_on`; True needs
            ``num_segments >= 3``): the jerk-limited brake of :func:`jaxplan.brake.brake_plan`
            (three phases of constant jerk using Table 2's acceleration and jerk, times
            ``replan.limit_scale``; up to 1.9 times shorter than the quintic stop) is one more
            candidate of :func:`jaxplan.realtime.fallback_choice`, and an unsafe frame's plain stop
            (:func:`jaxplan.realtime.plain_stop`) brakes where that stops sooner.
        fallback_escape: the fallback may escape (static bool, default False, so that the
            default loop compiles to the program it was before the option): where the
            fallback's own choice is forecast to be hit within 2.5 s, the best of a wider family
            of stops (rest points moved up to 1 rad along each joint axis and away from the
            obstacle; :func:`jaxplan.realtime.escape_choice`) is taken if it is forecast to keep
            clear, and an escape is kept while it is (:mod:`jaxplan.realtime.escape`).
        meas_std: the KF model's own measurement std (m), used only for a frame that brings no
            covariance; the loop's inputs always carry the camera's depth-dependent ``R``
            (:func:`jaxplan.prediction.camera.measurement_covs`), so the loop does not read it.

    Raises:
        ValueError: naming the field, its value and what is allowed: an unknown ``optimizer`` or
            ``prediction``; a size that is not an int >= 1 (no bools, no floats); a static number
            (frame_rate, horizon, t_min, t_max, meas_std) that is not finite and > 0, or
            ``t_max <= t_min``; a ``warm_start`` that is not a bool; a ``replan`` that is not a
            ReplanParams, or its ``limit_scale`` not in (0, 1]; ``jerk_std`` not finite and > 0
            (0 would make the filter trust its model and never re-plan); ``trigger_margin``,
            ``velocity_decay``, ``accel_decay`` or ``sigma_cap`` not finite and >= 0 (a NaN
            trigger margin switches avoidance off); ``improve_ratio`` not a number >= 1 (or
            inf); a ``via_rule`` not in :data:`jaxplan.trajectory.VIA_RULES`; ``hold_braking``,
            ``fallback_retry``, ``fallback_brake`` or ``fallback_escape`` not a bool (``fallback_brake`` True needs
            ``num_segments >= 3``); ``opt`` not None or the optimiser's ``Params``. The traced fields are checked only where concrete (a study may vmap
            over them).
    """

    replan: planner.ReplanParams = dataclasses.field(default_factory=_default_replan)
    trigger_margin: Any = 0.05
    jerk_std: Any = 2.0
    velocity_decay: Any = 2.0
    accel_decay: Any = 2.0
    sigma_cap: Any = 0.02
    fallback_hysteresis: Any = 1.25
    fallback_velocity_decay: Any = 0.0
    fallback_closing_speed: float = static_field(1e-4)
    hold_braking: Any = True
    fallback_retry: Any = True
    choice_weights: Any = (2.0, 1.0, 1.0)
    opt: Any = None
    optimizer: str = static_field("r2smmopso")
    prediction: str = static_field("kf")
    frame_rate: float = static_field(30.0)
    num_frames: int = static_field(300)
    horizon: float = static_field(3.0)
    horizon_points: int = static_field(25)
    num_particles: int = static_field(24)
    archive_size: int = static_field(24)
    num_iterations: int = static_field(16)
    num_segments: int = static_field(3)
    num_samples: int = static_field(8)
    t_min: float = static_field(0.15)
    warm_start: bool = static_field(True)
    t_max: float = static_field(4.0)
    meas_std: float = static_field(0.01)
    kf_gate: Any = GATE_CHI2
    kf_restart_after: int = static_field(RESTART_AFTER)
    evasion_steps: tuple = static_field((0.0, 0.1, 0.2, 0.35))
    replan_latency_frames: int = static_field(1)
    improve_ratio: float = static_field(1.25)
    improve_period: int = static_field(15)
    via_rule: str = static_field("parabola")
    fallback_brake: Any = None
    fallback_escape: bool = static_field(False)

    def __post_init__(self):
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"Config.optimizer must be one of {sorted(OPTIMIZERS)}, got {self.optimizer!r}")
        if self.prediction not in PREDICTIONS:
            raise ValueError(f"Config.prediction must be one of {PREDICTIONS}, got {self.prediction!r}")
        for name in _SIZES:
            positive_int(f"Config.{name}", getattr(self, name))
        for name, unit in _STATIC_POSITIVE:
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise bad_value(f"Config.{name}", v, f"a real number > 0 ({unit}; static)")
            in_range(f"Config.{name}", v, 0.0, lo_open=True, unit=unit)
        lat = self.replan_latency_frames
        if isinstance(lat, (bool, np.bool_)) or not isinstance(lat, (int, np.integer)) or lat < 0:
            raise bad_value("Config.replan_latency_frames", lat, "an int >= 0 (camera frames; static)")
        steps = self.evasion_steps
        if (not isinstance(steps, tuple) or not steps or steps[0] != 0.0
                or not all(isinstance(v, (int, float)) and np.isfinite(v) and v >= 0 for v in steps)):
            raise bad_value("Config.evasion_steps", steps, "a tuple of finite numbers >= 0 (rad) starting with 0.0")
        if not self.t_max > self.t_min:
            raise bad_value("Config.t_max", self.t_max, f"> Config.t_min = {self.t_min} (s)")
        r = self.improve_ratio
        if isinstance(r, (bool, np.bool_)) or not isinstance(r, (int, float, np.integer, np.floating)) or not r >= 1.0:
            raise bad_value("Config.improve_ratio", r, "a real number >= 1 (static; inf: no re-plans to arrive sooner)")
        if not isinstance(self.warm_start, (bool, np.bool_)):
            raise bad_value("Config.warm_start", self.warm_start, "a bool")
        if not isinstance(self.fallback_escape, (bool, np.bool_)):
            raise bad_value("Config.fallback_escape", self.fallback_escape, "a bool (static)")
        if self.via_rule not in VIA_RULES:
            raise bad_value("Config.via_rule", self.via_rule, "one of " + ", ".join(map(repr, VIA_RULES)))
        self._check_traced()

    def _check_traced(self):
        """The sweepable fields, where concrete (tracers and JAX's pytree placeholders pass)."""
        if not isinstance(self.replan, planner.ReplanParams):
            raise bad_value("Config.replan", type(self.replan), "a jaxplan.planner.ReplanParams")
        if _host_value(self.replan.limit_scale):  # the loop drives the robot: no limits beyond Table 2
            in_range("Config.replan.limit_scale", self.replan.limit_scale, 0.0, 1.0, lo_open=True,
                     unit="factor on Table 2's limits")
        for name, lo_open, unit in _TRACED_RULES:
            v = getattr(self, name)
            if _host_value(v):
                floating_or_int(f"Config.{name}", v)
                in_range(f"Config.{name}", v, 0.0, lo_open=lo_open, unit=unit)
        for name in ("hold_braking", "fallback_retry", "fallback_brake"):
            v = getattr(self, name)
            if not (v is None and name == "fallback_brake") and _host_value(v) and (isinstance(v, str) or np.asarray(v).dtype != np.bool_):
                raise bad_value(f"Config.{name}", v, "a bool (traced: a study may vmap over it)")
        if self.fallback_brake is not None and _host_value(self.fallback_brake) and bool(np.asarray(self.fallback_brake)) and self.num_segments < 3:
            raise bad_value("Config.fallback_brake", self.fallback_brake,
                            f"False with num_segments = {self.num_segments} (the brake has three phases: num_segments >= 3)")
        w = self.choice_weights
        if isinstance(w, (tuple, list)) and all(_host_value(v) for v in w) or _host_value(w):
            arr = np.asarray(w, dtype=float) if not isinstance(w, str) else None
            if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or not np.any(arr > 0):
                raise bad_value("Config.choice_weights", w, "three finite numbers >= 0 (S1, S2, S3), not all 0")
        if _host_value(self.kf_gate):
            floating_or_int("Config.kf_gate", self.kf_gate)
            if not float(np.asarray(self.kf_gate)) > 0:  # inf allowed: no gate
                raise bad_value("Config.kf_gate", self.kf_gate, "> 0 (normalised innovation squared; inf = no gate)")
        params = moo.optimizer(self.optimizer).Params
        if self.opt is not None and not isinstance(self.opt, params):
            raise bad_value("Config.opt", type(self.opt),
                            f"None or a jaxplan.moo.{self.optimizer}.Params (Config.optimizer = {self.optimizer!r})")

    @property
    def brake_on(self):
        """Whether the fallback may brake: ``fallback_brake``, or where it is ``None`` (the
        default) ``num_segments >= 3`` (a Python bool, fixed when the loop is traced)."""
        return self.num_segments >= 3 if self.fallback_brake is None else self.fallback_brake

    def optimizer_params(self):
        """The optimiser's ``Params``: ``opt``, or the optimiser module's defaults."""
        return moo.optimizer(self.optimizer).Params() if self.opt is None else self.opt
