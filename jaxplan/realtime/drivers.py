"""Drivers of the loop: :func:`run` (one ``lax.scan``), :func:`run_batch` (over scenarios),
:func:`run_timed` (frame by frame from Python, timed) and :func:`problem_at`.

Every driver builds the :class:`~jaxplan.realtime.loop.Loop` on the host (:func:`make_loop`) and
passes it to a module-level jitted function as an argument, so a second call with the same
static shapes does not trace again.
"""

from __future__ import annotations

import functools
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import _exported, planner
from jaxplan._checks import bad_value, is_concrete
from jaxplan.prediction.camera import Camera, _check_key
from jaxplan.realtime import compact
from jaxplan.realtime.config import Config
from jaxplan.realtime.loop import Loop, make_loop
from jaxplan.realtime.trace import Trace
from jaxplan.robot import NUM_JOINTS, Robot
from jaxplan.scenarios import Scenario


def _check_inputs(key, scenario, config, robot, *, batched: bool, what: str = "scenario") -> None:
    """The host checks of every driver, before anything is traced or compiled: ``key`` one PRNG
    key, ``scenario`` a Scenario (a batch, leaves with a leading axis, where ``batched``),
    ``config`` None or a Config, ``robot`` None or a Robot, and the scenario's numbers."""
    if key is not None:
        _check_key("key", key)
    if not isinstance(scenario, Scenario):
        kind = "a batch of jaxplan.scenarios.Scenario (leaves with a leading axis)" if batched else \
            "one jaxplan.scenarios.Scenario"
        raise bad_value(what, type(scenario), kind)
    if config is not None and not isinstance(config, Config):
        raise bad_value("config", type(config), "None or a jaxplan.realtime.Config")
    if robot is not None and not isinstance(robot, Robot):
        raise bad_value("robot", type(robot), "None or a jaxplan Robot")
    lead = np.shape(scenario.q_start)[:-1]
    if batched and (len(lead) != 1 or lead[0] < 1):
        raise ValueError(f"{what} must be a batch of scenarios (q_start of shape (B, {NUM_JOINTS}), B >= 1), "
                         f"got q_start of shape {np.shape(scenario.q_start)}; run takes one scenario")
    if not batched and lead != ():
        raise ValueError(f"{what} must be one scenario (q_start of shape ({NUM_JOINTS},)), got q_start of "
                         f"shape {np.shape(scenario.q_start)}; run_batch takes a batch")
    _check_scenario(what, scenario, Config() if config is None else config, lead)


def _check_scenario(what: str, sc: Scenario, config: Config, lead: tuple) -> None:
    """Shapes always; values where concrete: finite start and goal, radii finite and > 0 for the
    unmasked obstacles, the camera's dropout probability in [0, 1) and its rate ``frame_rate``."""
    num_o = np.shape(sc.obstacle_radius)[-1] if np.ndim(sc.obstacle_radius) else -1
    for name, shape in (("q_start", (NUM_JOINTS,)), ("q_goal", (NUM_JOINTS,)), ("obstacle_radius", (num_o,)),
                        ("obstacle_mask", (num_o,))):
        if tuple(np.shape(getattr(sc, name))) != lead + shape:
            raise ValueError(f"{what}.{name} must have shape {lead + shape}, got {np.shape(getattr(sc, name))}")
    for name in ("q_start", "q_goal"):
        v = getattr(sc, name)
        if is_concrete(v) and not np.all(np.isfinite(np.asarray(v, float))):
            raise bad_value(f"{what}.{name}", v, "finite (rad)")
    r, mask = sc.obstacle_radius, sc.obstacle_mask
    if is_concrete((r, mask)):
        r, mask = np.asarray(r, float), np.asarray(mask, bool)
        if not np.all(np.isfinite(r)) or np.any(mask & ~(r > 0)):
            raise bad_value(f"{what}.obstacle_radius", r, "finite, and > 0 for every unmasked obstacle (m)")
    cam = sc.camera
    if not isinstance(cam, Camera):
        raise bad_value(f"{what}.camera", type(cam), "a jaxplan.prediction.camera.Camera")
    drop = np.asarray(cam.dropout_prob, float) if is_concrete(cam.dropout_prob) else 0.0
    if not np.all((drop >= 0) & (drop < 1)):
        raise bad_value(f"{what}.camera.dropout_prob", cam.dropout_prob, "in [0, 1)")
    if is_concrete(cam.rate_hz) and np.any(~(np.abs(np.asarray(cam.rate_hz, float) - config.frame_rate) <= 1e-9)):
        raise ValueError(f"{what}.camera.rate_hz must equal Config.frame_rate = {config.frame_rate} Hz "
                         f"(one loop step per camera frame), got {cam.rate_hz}")


def _run(loop: Loop, key, scenario: Scenario) -> Trace:
    inputs = loop.inputs(key, scenario)
    state = loop.init(key, scenario)

    def step(carry, frame_inputs):  # the scenario stays out of the carry (it does not change)
        state, frame = loop.step(carry._replace(scenario=scenario), frame_inputs)
        return state._replace(scenario=None), frame

    _, frames = jax.lax.scan(step, state._replace(scenario=None), inputs)
    return Trace(frames=frames, latency_s=jnp.full((loop.config.num_frames,), jnp.nan, loop.robot.dtype),
                 frame_rate=loop.config.frame_rate)


def _run_parts(key, scenario: Scenario, config: Config, robot: Robot, template) -> Trace:
    # the jitted arguments in this order: XLA's program, and so the last bits of a run, depend on it
    return _run(Loop(robot=robot, config=config, template=template), key, scenario)


_run_jit = jax.jit(_run_parts)


def run(key, scenario: Scenario, config: Config | None = None, *, robot: Robot | None = None) -> Trace:
    """Run the closed loop on one scenario (jitted; one ``lax.scan`` of ``loop.step`` over frames).

    Args:
        key: PRNG key (camera noise, dropouts, optimiser).
        scenario: one (unbatched) :class:`jaxplan.scenarios.Scenario`.
        config: :class:`Config` (default ``Config()``).
        robot: the robot (default IRB 120 in the scenario's dtype).

    Returns:
        :class:`Trace`.

    Raises:
        ValueError: before anything compiles: ``key`` not one PRNG key, ``scenario`` not one
            Scenario (a batch goes to :func:`run_batch`), ``config`` not a Config, ``robot`` not
            a Robot; a scenario with a non-finite start or goal, an unmasked obstacle radius that
            is not finite and > 0, a camera dropout probability outside [0, 1) or a camera rate
            other than ``config.frame_rate``.
    """
    _check_inputs(key, scenario, config, robot, batched=False)
    loop = make_loop(robot, scenario, config)
    return _run_jit(key, scenario, loop.config, loop.robot, loop.template)


def _map_runs(loop: Loop, keys, scenarios: Scenario) -> Trace:
    return jax.lax.map(lambda ks: _run(loop, ks[0], ks[1]), (keys, scenarios))


def _vmap_runs(loop: Loop, keys, scenarios: Scenario) -> Trace:
    return jax.vmap(lambda ks: _run(loop, ks[0], ks[1]))((keys, scenarios))


#: how :func:`run_batch` spreads runs over scenarios: "map" (``lax.map``, one after the other;
#: the re-plan's ``lax.cond`` stays a cond), "vmap" (all in lock-step; the cond becomes a
#: select and every frame pays for a re-plan) or "compact" (in lock-step, and only the
#: triggered scenarios pay: re-plan compaction, ``jaxplan/realtime/compact.py``)
_LOCAL = {"map": _map_runs, "vmap": _vmap_runs}
_BATCH = {"map": jax.jit(_map_runs), "vmap": jax.jit(_vmap_runs)}
BATCH_MODES = ("map", "vmap", "compact")
#: the mesh axis the scenarios are sharded over (:func:`batch_fn` with ``num_devices``)
MESH_AXIS = "scenarios"


def _local_runner(mode: str, bucket: int | None):
    return functools.partial(compact._compact_runs, bucket=bucket) if mode == "compact" else _LOCAL[mode]


@functools.lru_cache(maxsize=None)
def _sharded(mode: str, bucket: int | None, num_devices: int):
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    mesh = jax.sharding.Mesh(np.asarray(jax.local_devices()[:num_devices]), (MESH_AXIS,))
    per_device = None if bucket is None else -(-bucket // num_devices)
    fn = jax.shard_map(_local_runner(mode, per_device), mesh=mesh, in_specs=(P(), P(MESH_AXIS), P(MESH_AXIS)),
                       out_specs=P(MESH_AXIS), check_vma=False)
    rep, split = NamedSharding(mesh, P()), NamedSharding(mesh, P(MESH_AXIS))
    return jax.jit(fn, in_shardings=(rep, split, split), out_shardings=split)


def batch_fn(mode: str = "map", *, bucket: int | None = None,
             num_devices: int | None = None) -> Callable[[Loop, jax.Array, Scenario], Trace]:
    """The jitted batch runner ``fn(loop, keys (B,), scenarios (B, ...)) -> Trace (B, F, ...)``.

    Made once per mode (and bucket, device count): calling it again with the same shapes does
    not trace again; ``fn.lower(loop, keys, scenarios).compile()`` times the compile apart.

    Args:
        mode: one of :data:`BATCH_MODES`.
        bucket: ``"compact"`` only: the re-plan bucket's slots (static; None:
            ``ceil(compact.BUCKET_FRACTION * B)``); with several devices, the total, split evenly.
        num_devices: None or 1: one device (the default one). ``n`` > 1: the scenario axis is
            sharded over the first ``n`` of this process's ``jax.local_devices()`` (``jax.shard_map`` over a 1-D mesh
            with axis :data:`MESH_AXIS`; B must be a multiple of ``n``); every device runs its
            scenarios with ``mode`` (compaction per device), so a run's frames are those of the
            one-device run (for ``"compact"``: where no re-plan was deferred).

    Raises:
        ValueError: an unknown mode, a bucket that is not a positive int, or a device count
            that is not an int in ``[1, len(jax.devices())]``.
    """
    if mode not in BATCH_MODES:
        raise ValueError(f"batch mode must be one of {BATCH_MODES}, got {mode!r}")
    if bucket is not None and (isinstance(bucket, bool) or not isinstance(bucket, (int, np.integer)) or bucket < 1):
        raise bad_value("bucket", bucket, "None or a positive int (re-plan slots per frame)")
    if bucket is not None and mode != "compact":
        raise ValueError(f"bucket is for the 'compact' batch mode only, got it with mode {mode!r}")
    available = len(jax.local_devices())
    if num_devices is not None and (isinstance(num_devices, bool) or not isinstance(num_devices, (int, np.integer))
                                    or not 1 <= num_devices <= available):
        raise bad_value("num_devices", num_devices, f"None or an int in [1, {available}] (jax.local_devices())")
    bucket = None if bucket is None else int(bucket)
    if num_devices is not None and num_devices > 1:
        return _sharded(mode, bucket, int(num_devices))
    return compact.compact_fn(bucket) if mode == "compact" else _BATCH[mode]


def run_batch(key, scenarios: Scenario, config: Config | None = None, *, robot: Robot | None = None,
              vectorize: bool = False, mode: str | None = None, bucket: int | None = None,
              num_devices: int | None = None) -> Trace:
    """Run a batch of scenarios (leaves with a leading axis); one key per scenario from ``key``.

    ``vectorize=False`` (default): ``lax.map`` -- sequential, each re-plan runs only when
    triggered. ``vectorize=True``: ``jax.vmap`` -- parallel, but the re-plan's ``lax.cond``
    becomes a select and runs on every frame. ``mode`` (overrides ``vectorize``): one of
    :data:`BATCH_MODES`; ``"compact"`` runs in lock-step and gives the optimiser to at most
    ``bucket`` triggered scenarios per frame. ``num_devices``: shard the scenarios over that many
    devices (see :func:`batch_fn`).

    Returns:
        :class:`Trace` with leaves ``(B, F, ...)``.

    Raises:
        ValueError: as :func:`run`, for ``scenarios`` that is not a batch (leaves with a leading
            axis B >= 1, e.g. :func:`jaxplan.scenarios.sample`), checked before anything compiles;
            as :func:`batch_fn`; a batch that is not a multiple of ``num_devices``.
    """
    _check_inputs(key, scenarios, config, robot, batched=True, what="scenarios")
    fn = batch_fn(mode or ("vmap" if vectorize else "map"), bucket=bucket, num_devices=num_devices)
    B = scenarios.q_start.shape[0]
    if num_devices and B % num_devices:
        raise ValueError(f"a batch of {B} scenarios cannot be split over {num_devices} devices: "
                         "use a multiple of the device count")
    first = jax.tree_util.tree_map(lambda x: x[0], scenarios)
    loop = make_loop(robot, first, config)
    keys = jax.random.split(key, B)
    return fn(loop, keys, scenarios)


def _start(loop: Loop, key, scenario: Scenario):
    return loop.init(key, scenario), loop.inputs(key, scenario)


_start_jit = jax.jit(_start)
def _step(loop: Loop, state, inputs):
    return loop.step(state, inputs)



def run_timed(key, scenario: Scenario, config: Config | None = None, *, robot: Robot | None = None,
              progress=None) -> tuple[Trace, dict]:
    """:func:`run` frame by frame from Python, timing every frame (the real-time latency).

    The same ``loop.step`` as :func:`run`, compiled once (the compile is timed apart) and
    called once per frame. With the persistent compilation cache on (every ``jaxplan`` command
    turns it on), the traced step is kept on disk as well (``jaxplan/_exported.py``), so a
    second process skips both tracing and compiling.

    Args:
        progress: optional callable ``progress(k, num_frames)`` (e.g. to draw a progress bar).

    Returns:
        ``(trace, timing)`` with ``timing = {"compile_s", "latency_s" (F,), "traced_from_disk"}``
        (the last: the traced step was loaded from the cache).

    Raises:
        ValueError: as :func:`run`, or a ``progress`` that is not callable.
    """
    _check_inputs(key, scenario, config, robot, batched=False)
    if progress is not None and not callable(progress):
        raise bad_value("progress", type(progress), "None or a callable progress(k, num_frames)")
    loop = make_loop(robot, scenario, config)
    num_frames = loop.config.num_frames
    state, inputs = _start_jit(loop, key, scenario)
    first = jax.tree_util.tree_map(lambda x: x[0], inputs)
    t0 = time.perf_counter()
    # with the CLI's compilation cache on, a later process loads the traced step too
    compiled, loaded = _exported.compiled(_step, loop, state, first, name="loop_step")
    compile_s = time.perf_counter() - t0
    frames, lat = [], []
    for k in range(num_frames):
        inp = jax.tree_util.tree_map(lambda x: x[k], inputs)
        t0 = time.perf_counter()
        state, frame = compiled(loop, state, inp)
        jax.block_until_ready(frame.plan_t0)
        lat.append(time.perf_counter() - t0)
        frames.append(frame)
        if progress is not None:
            progress(k + 1, num_frames)
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *frames)
    trace = Trace(frames=stacked, latency_s=jnp.asarray(lat), frame_rate=loop.config.frame_rate)
    return trace, {"compile_s": compile_s, "latency_s": np.asarray(lat), "traced_from_disk": loaded}


def problem_at(trace: Trace, scenario: Scenario, config: Config, frame: int, *,
               robot: Robot | None = None) -> planner.ReplanProblem:
    """The re-planning problem the loop built at ``frame`` (state and forecast as recorded).

    Use it to compare plans on exactly the problem the optimiser saw, e.g. the non-optimised
    reference plan (:func:`jaxplan.planner.reference_plan`) against the chosen one
    (``trace.frames.chosen_x[frame]``) for the paper's Table 3. Same as
    ``make_loop(robot, scenario, config).problem_at(trace, scenario, frame)``.

    Raises:
        ValueError: ``trace`` not one run's :class:`Trace`, ``frame`` not an int in
            ``[0, num_frames)``, or the other arguments as for :func:`run`.
    """
    _check_inputs(None, scenario, config, robot, batched=False)
    if not isinstance(trace, Trace) or np.ndim(trace.frames.t) != 1:
        shown = type(trace) if not isinstance(trace, Trace) else f"frames of shape {np.shape(trace.frames.t)}"
        raise bad_value("trace", shown, "one run's jaxplan.realtime.Trace (frames (F, ...); index a batch first)")
    num = int(np.shape(trace.frames.t)[0])
    if isinstance(frame, (bool, np.bool_)) or not isinstance(frame, (int, np.integer)) or not 0 <= frame < num:
        raise bad_value("frame", frame, f"an integer in [0, {num}) (the trace's frames)")
    return make_loop(robot, scenario, config).problem_at(trace, scenario, frame)
