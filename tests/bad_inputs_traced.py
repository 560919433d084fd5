"""Catalogue cases, area ``traced``: non-finite data inside traced code never pass as "no obstacle".

``clearance`` ignores only masked obstacles (NaN = -inf, a sphere at inf = +inf); the Kalman
filter treats a non-finite measurement or a bad covariance as a missed frame, gates outliers
(counted) and restarts after a run of them; the KF model constructor rejects bad numbers on the
host; the loop flags a frame with a non-finite obstacle unsafe and stops the robot. The loop
cases share one compiled run (same config and shapes, the scenario's values differ).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan import envelope, metrics, realtime, scenarios
from jaxplan.prediction import kalman

from bad_inputs_common import flags, rejects

NAN, INF = float("nan"), float("inf")
DT = 1.0 / 30.0
FINITE = [0.4, 0.0, 0.63]  # on the tool at home: the finite obstacle touches the robot


@functools.lru_cache(maxsize=None)
def _robot():
    return jaxplan.irb120()


def _clear(centres, radii, mask=None):
    centres = jnp.asarray(centres, float)
    radii = jnp.asarray(radii, float)
    mask = jnp.ones(radii.shape, bool) if mask is None else jnp.asarray(mask)
    obs = envelope.Obstacles(a=centres, b=centres, radius=radii, mask=mask)
    fn = lambda q: jaxplan.clearance(_robot(), q, obs)  # noqa: E731
    return float(fn(jnp.zeros(6))), np.asarray(jax.grad(fn)(jnp.zeros(6)))


def _finite_only():
    return _clear([FINITE], [0.05])


def _clearance_inf_beside_finite():
    want, g_want = _finite_only()
    for far in ([INF, 0.0, 0.0], [-INF, INF, 0.0]):
        got, g = _clear([FINITE, far], [0.05, 0.1])
        assert got == want, (far, got, want)
        np.testing.assert_array_equal(g, g_want)


def _clearance_unknown(centre, radius):
    def check():
        got, g = _clear([FINITE, centre], [0.05, radius])
        assert got == -INF, got
        assert np.isfinite(g).all(), g

    return check


def _clearance_masked_nan_ignored():
    want, _ = _finite_only()
    got, g = _clear([FINITE, [NAN, NAN, NAN]], [0.05, NAN], mask=[True, False])
    assert got == want and np.isfinite(g).all(), (got, g)


# --- the Kalman filter ---------------------------------------------------------------------------

def _model():
    return kalman.ca_model(DT, jerk_std=2.0, meas_std=0.01)


@functools.lru_cache(maxsize=None)
def _step():
    return jax.jit(lambda s, z, R: kalman.track_step(_model(), s, z, R))


def _tracked():
    """A track after 10 frames of an obstacle near (0.5, 0.1, 0.3) moving 3 cm/s, and its R."""
    m, state = _model(), kalman.track_init()
    for k in range(10):
        state = _step()(state, jnp.array([0.5, 0.1, 0.3]) + 0.001 * k, m.R)
    return state, m.R


def _predicted(state):
    return kalman.kf_predict(_model(), state.x, state.P)


def _kf_missed(z=None, R_of=None):
    """The frame is a missed one: the state is the prediction, nothing is gated."""

    def check():
        state, R = _tracked()
        zz = jnp.array([0.51, 0.11, 0.31]) if z is None else jnp.asarray(z, float)
        RR = R if R_of is None else R_of(R)
        new = _step()(state, zz, RR)
        x, P = _predicted(state)
        np.testing.assert_allclose(new.x, x, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(new.P, P, rtol=1e-12, atol=1e-18)
        assert int(new.gated) == 0 and bool(new.started)
        assert np.linalg.eigvalsh(np.asarray(new.P)).min() > 0

    return check


def _kf_outlier_gated():
    state, R = _tracked()
    new = _step()(state, jnp.array([1e30, 0.0, 0.0]), R)
    assert int(new.gated) == 1 and int(new.streak) == 1
    x, _ = _predicted(state)
    np.testing.assert_allclose(new.x, x, rtol=1e-12, atol=1e-15)
    assert np.abs(np.asarray(new.x[:3]) - [0.51, 0.11, 0.31]).max() < 0.01  # sane, not 8.7e27
    # the scanned filters gate the same outlier
    zs = jnp.asarray(np.r_[np.full((10, 3), [0.5, 0.1, 0.3]), [[1e30, 0.0, 0.0]]])
    xs, _, _ = kalman.kf_track(_model(), zs)
    assert np.abs(np.asarray(xs[-1, :3]) - [0.5, 0.1, 0.3]).max() < 0.01
    x0, P0 = kalman.kf_init(_model(), zs[0])
    xs, _ = kalman.kf_filter(_model(), x0, P0, zs[1:])
    assert np.abs(np.asarray(xs[-1, :3]) - [0.5, 0.1, 0.3]).max() < 0.01


def _kf_restart_after_rejections():
    state, R = _tracked()
    jump = jnp.array([2.0, 0.0, 0.0])
    for k in range(kalman.RESTART_AFTER - 1):
        state = _step()(state, jump, R)
        assert int(state.gated) == k + 1 and int(state.streak) == k + 1
        assert np.abs(np.asarray(state.x[:3]) - [0.5, 0.1, 0.3]).max() < 0.05  # still predicting
    state = _step()(state, jump, R)
    assert int(state.gated) == kalman.RESTART_AFTER and int(state.streak) == 0
    np.testing.assert_array_equal(np.asarray(state.x[:3]), np.asarray(jump))  # restarted there
    np.testing.assert_array_equal(np.asarray(state.x[3:]), 0.0)


def _kf_unstarted_bad_frames_do_not_start():
    state = kalman.track_init()
    m = _model()
    for z, R in (([NAN, 0, 0], m.R), ([INF, 0, 0], m.R), ([0.5, 0, 0], -m.R)):
        state = _step()(state, jnp.asarray(z, float), R)
    assert not bool(state.started) and np.isnan(np.asarray(state.x)).all()


def _ca(**kw):
    args = dict(dt=DT, jerk_std=2.0, meas_std=0.01)
    args.update(kw)
    dt = args.pop("dt")
    return lambda: kalman.ca_model(dt, **args)


# --- the loop ------------------------------------------------------------------------------------

_CONFIG = dict(num_frames=42, num_segments=2, num_particles=4, archive_size=4, num_iterations=2,
               horizon_points=5, num_samples=4)
_BAD_FROM_S = 0.2  # the mid-run case: the obstacle's truth turns NaN from here on (s; moving)


@functools.lru_cache(maxsize=None)
def _scenario():
    return scenarios.paper_task(robot=_robot())


_KINDS = ("finite", "nan-position", "inf-position", "nan-radius", "nan-mid-run")


def _bad(sc, kind: str):
    """``sc`` with its obstacle made non-finite as ``kind`` says."""
    p, v, r = np.array(sc.obstacle_p), np.array(sc.obstacle_v), np.array(sc.obstacle_radius)
    if kind == "nan-position":
        p[:], v[:] = NAN, NAN
    elif kind == "inf-position":
        p[:], v[:] = INF, 0.0
    elif kind == "nan-radius":
        r[:] = NAN
    elif kind == "nan-mid-run":
        i = int(round(_BAD_FROM_S / sc.truth_dt))
        p[i:], v[i:] = NAN, NAN
    return dataclasses.replace(sc, obstacle_p=jnp.asarray(p), obstacle_v=jnp.asarray(v),
                               obstacle_radius=jnp.asarray(r))


@functools.lru_cache(maxsize=None)
def _runs():
    """One batched loop run over every kind (one compile): kind -> its frames (numpy).

    Through :func:`jaxplan.realtime.batch_fn`, the traced runner: ``run`` rejects a concrete
    NaN radius on the host, and traced code must stay safe where no host check can see."""
    sc = scenarios.paper_task(robot=_robot())
    batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[_bad(sc, k) for k in _KINDS])
    loop = realtime.make_loop(_robot(), sc, realtime.Config(**_CONFIG))
    keys = jnp.stack([jax.random.PRNGKey(0)] * len(_KINDS))
    frames = jax.tree_util.tree_map(np.asarray, realtime.batch_fn("map")(loop, keys, batch).frames)
    return {k: jax.tree_util.tree_map(lambda x: x[i], frames) for i, k in enumerate(_KINDS)}


def _run(kind: str):
    return _runs()[kind]


def _loop_stops_from_the_start(kind: str, true_clearance: float | None):
    """Unsafe on every frame, a stop at frame 0 and the robot stays at rest. The true clearance
    is -inf (NaN obstacle), or, for ``None`` (at inf), +-inf: +inf where the interpolated truth is
    at infinity, -inf at the truth grid's own times (its Hermite weights give inf * 0 = NaN)."""

    def check():
        f = _run(kind)
        assert f.unsafe.all(), f.unsafe
        assert f.fallback[0] and f.fallback.sum() == 1 and not f.replanned.any()
        assert np.isneginf(f.predicted_clearance).all()
        if true_clearance is None:
            assert np.isinf(f.true_clearance).all() and np.isposinf(f.true_clearance).any()
        else:
            np.testing.assert_array_equal(f.true_clearance, true_clearance)
        assert np.abs(f.qd).max() < 1e-9 and np.abs(f.q - f.q[0]).max() < 1e-9  # stays at rest
        assert not np.isnan(f.forecast_means).any() and not f.forecast_mask.any()
        counts = metrics.loop_counts(f)
        assert counts["unsafe_frames"] == len(f.t) and counts["replans"] == 0

    return check


def _loop_stops_when_an_obstacle_turns_nan():
    f = _run("nan-mid-run")
    first = int(np.flatnonzero(f.unsafe)[0])
    assert abs(f.t[first] - _BAD_FROM_S) < 1.5 / 30, f.t[first]
    assert f.unsafe[first:].all() and not f.unsafe[:first].any()
    assert np.abs(f.qd[first]).max() > 0.01  # it was moving
    assert not f.fallback[:first].any() and not f.replanned.any()  # nothing adopted before
    assert f.fallback[first] and f.fallback[first:].sum() == 1
    assert np.isneginf(f.true_clearance[first:]).all() and np.isneginf(f.predicted_clearance[first:]).all()
    assert np.abs(f.qd[-5:]).max() < 1e-6, np.abs(f.qd[-5:]).max()  # stopped
    assert np.abs(f.q[-1] - f.q[-5]).max() < 1e-6


def _loop_finite_scenario_is_not_unsafe():
    f = _run("finite")
    assert not f.unsafe.any() and not f.gated.any()
    missed = np.isnan(f.z).any(axis=-1)[:, 0]
    started = np.flatnonzero(~missed)[0]
    assert missed[started:].any()  # the camera's dropouts: missed frames the KF predicts through
    assert np.isfinite(f.estimate[started:]).all() and np.isfinite(f.true_clearance).all()


CASES = [
    flags("traced/clearance-inf-beside-finite", _clearance_inf_beside_finite),
    flags("traced/clearance-nan-obstacle", _clearance_unknown([NAN, 0.0, 0.5], 0.1)),
    flags("traced/clearance-nan-radius", _clearance_unknown([1.0, 0.0, 0.5], NAN)),
    flags("traced/clearance-inf-radius", _clearance_unknown([1.0, 0.0, 0.5], INF)),
    flags("traced/clearance-nan-beside-inf", _clearance_unknown([NAN, INF, 0.5], 0.1)),
    flags("traced/clearance-masked-nan-ignored", _clearance_masked_nan_ignored),
    flags("traced/kf-nan-measurement", _kf_missed(z=[NAN, 0.1, 0.3])),
    flags("traced/kf-inf-measurement", _kf_missed(z=[0.5, -INF, 0.3])),
    flags("traced/kf-negative-definite-R", _kf_missed(R_of=lambda R: -R)),
    flags("traced/kf-nan-R", _kf_missed(R_of=lambda R: R.at[1, 1].set(NAN))),
    flags("traced/kf-asymmetric-R", _kf_missed(R_of=lambda R: R.at[0, 1].set(1e-4))),
    flags("traced/kf-singular-R", _kf_missed(R_of=lambda R: R.at[2, 2].set(0.0))),
    flags("traced/kf-1e30-outlier-gated", _kf_outlier_gated),
    flags("traced/kf-consecutive-rejections-restart", _kf_restart_after_rejections),
    flags("traced/kf-bad-frames-do-not-start-a-track", _kf_unstarted_bad_frames_do_not_start),
    rejects("traced/ca-model-jerk-std-nan", _ca(jerk_std=NAN), "jerk_std", "finite and > 0"),
    rejects("traced/ca-model-jerk-std-negative", _ca(jerk_std=-1.0), "jerk_std", "> 0"),
    rejects("traced/ca-model-dt-zero", _ca(dt=0.0), "dt", "> 0"),
    rejects("traced/ca-model-dt-nan", _ca(dt=NAN), "dt", "finite"),
    rejects("traced/ca-model-meas-std-negative", _ca(meas_std=np.array([0.01, -0.01, 0.01])),
            "meas_std", "> 0"),
    rejects("traced/ca-model-jerk-std-bool", _ca(jerk_std=True), "jerk_std", "real numbers"),
    flags("traced/loop-finite-scenario-not-unsafe", _loop_finite_scenario_is_not_unsafe),
    flags("traced/loop-nan-obstacle-position", _loop_stops_from_the_start("nan-position", -INF)),
    flags("traced/loop-inf-obstacle-position", _loop_stops_from_the_start("inf-position", None)),
    flags("traced/loop-nan-radius", _loop_stops_from_the_start("nan-radius", -INF)),
    flags("traced/loop-obstacle-turns-nan-mid-run", _loop_stops_when_an_obstacle_turns_nan),
]
