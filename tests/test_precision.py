"""Every matrix product the loop traces runs at full float32 precision.

On NVIDIA GPUs JAX's default float32 matmul is TF32 (a 10-bit mantissa). With it, the camera's
measurement covariance came out asymmetric beyond the Kalman filter's check, every frame counted
as missed, and a float32 sweep on an H200 ran into obstacles in most runs (docs/design.md,
"Precision on a GPU"). A CPU computes the same numbers at any precision setting, so the property
is checked on the program itself: no ``dot_general`` in the traced loop (jaxplan's and MJX's
products) may keep the default precision.
"""

import collections

import jax
import jax.numpy as jnp
from jax.extend import core as jcore

import jaxplan
from jaxplan import prediction, realtime, scenarios


def _sub_jaxprs(params):
    for v in params.values():
        for x in v if isinstance(v, (tuple, list)) else (v,):
            if isinstance(x, jcore.ClosedJaxpr):
                yield x.jaxpr
            elif isinstance(x, jcore.Jaxpr):
                yield x


def _dot_precisions(jaxpr, out=None) -> collections.Counter:
    """Count of ``dot_general`` equations by precision, through every sub-program."""
    out = collections.Counter() if out is None else out
    for e in jaxpr.eqns:
        if e.primitive.name == "dot_general":
            p = e.params["precision"]
            out["default" if p is None or any(q is None or q == jax.lax.Precision.DEFAULT for q in p)
                else "highest" if all(q == jax.lax.Precision.HIGHEST for q in p) else str(p)] += 1
        for sub in _sub_jaxprs(e.params):
            _dot_precisions(sub, out)
    return out


def test_the_precision_check_can_fail():
    def f(a):
        return jax.lax.cond(a[0, 0] > 0, lambda: a @ a, lambda: jnp.matmul(a, a, precision="highest"))

    counts = _dot_precisions(jax.make_jaxpr(f)(jnp.eye(3, dtype=jnp.float32)).jaxpr)
    assert counts == {"default": 1, "highest": 1}


def test_every_product_of_the_float32_loop_is_full_precision():
    robot = jaxplan.irb120(jnp.float32)
    sc = scenarios.paper_task(robot=robot)
    cfg = realtime.Config(num_frames=3, num_particles=4, archive_size=4, num_iterations=2, horizon_points=5)
    jaxpr = jax.make_jaxpr(lambda k: realtime.run(k, sc, cfg, robot=robot))(jax.random.PRNGKey(0))
    counts = _dot_precisions(jaxpr.jaxpr)
    assert counts["highest"] > 50  # the Kalman filter, the forecast, the envelope, MJX, the optimiser
    assert set(counts) == {"highest"}, counts


def _tf32(x):
    """Round float32 to TF32 (10-bit mantissa, to nearest even): what a GPU multiplies by default."""
    i = jax.lax.bitcast_convert_type(x, jnp.uint32)
    i = (i + 0xFFF + ((i >> 13) & 1)) & jnp.uint32(0xFFFFE000)
    return jax.lax.bitcast_convert_type(i, jnp.float32)


def test_tf32_products_would_make_every_measurement_a_missed_frame():
    # the mechanism of the GPU failure, on the CPU: a covariance multiplied at TF32 fails the
    # filter's symmetry check (every frame a missed frame: the robot blind); the library's passes
    cam = prediction.camera.kinect(dtype=jnp.float32)
    for p in ([0.45, -0.1, 0.35], [0.6, 0.2, 0.5], [0.3, 0.0, 0.2]):
        p = jnp.asarray(p, jnp.float32)
        R = prediction.camera.measurement_cov(cam, p)
        assert R.dtype == jnp.float32 and bool(prediction.kalman.measurement_ok(p, R))
        stds, _ = prediction.camera.noise_std(cam, p)
        R_tf32 = jnp.matmul(_tf32(cam.R_world_cam * stds**2), _tf32(cam.R_world_cam.T))
        assert not bool(prediction.kalman.measurement_ok(p, R_tf32))
