"""Re-plan compaction (``batch_fn("compact")``) and the scenario axis sharded over devices.

The runs need their own process: the CPU shows 4 devices only with
``--xla_force_host_platform_device_count=4`` set before JAX starts. One subprocess runs the
same 4 random scenarios four ways (``map`` on one device, ``map`` sharded over 4, ``compact``
with one re-plan slot on one device, ``compact`` sharded with one slot per device) and checks
them against each other; four compiles of the loop, so it is marked slow. The host checks of
:func:`batch_fn` need no compile.
"""

import os
import subprocess
import sys
import textwrap

import pytest

from jaxplan import realtime

_SCRIPT = textwrap.dedent("""
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jaxplan
    from jaxplan import realtime, scenarios

    assert len(jax.devices()) == 4, jax.devices()
    robot = jaxplan.irb120()
    cfg = realtime.Config(num_frames=24, num_particles=4, archive_size=4, num_iterations=2, horizon_points=9)
    sc = scenarios.sample(jax.random.PRNGKey(11), 4, robot=robot)
    key = jax.random.PRNGKey(3)
    runs = {name: realtime.run_batch(key, sc, cfg, robot=robot, **kw) for name, kw in (
        ("map", dict(mode="map")), ("map4", dict(mode="map", num_devices=4)),
        ("compact1", dict(mode="compact", bucket=1)), ("compact4", dict(mode="compact", bucket=4, num_devices=4)))}
    assert len(runs["map4"].frames.t.sharding.device_set) == 4
    f = {k: jax.tree_util.tree_map(np.asarray, v.frames) for k, v in runs.items()}
    SENSED = ("t", "z", "estimate", "forecast_means", "forecast_sigma", "forecast_mask")

    def same(got, want, name):
        # sensed fields on every frame; every field up to each scenario's first trigger (from a
        # re-plan on, two XLA programs may round the swarm's arithmetic apart: tests/test_realtime.py)
        for b in range(4):
            hit = np.flatnonzero(want.triggered[b])
            until = int(hit[0]) if hit.size else want.t.shape[1]
            for field in realtime.Frame._fields:
                a, w = (np.asarray(getattr(x, field))[b].astype(float) for x in (got, want))
                upto = len(a) if field in SENSED else until + (field == "triggered")
                np.testing.assert_allclose(a[:upto], w[:upto], rtol=1e-12, atol=1e-12, err_msg=f"{name} {field} {b}")

    same(f["map4"], f["map"], "map4")
    same(f["compact4"], f["map"], "compact4")
    same(f["compact1"], f["map"], "compact1")
    assert not f["map"].deferred.any() and not f["compact4"].deferred.any()  # one scenario per slot
    c = f["compact1"]
    optimised = (c.replanned | c.fallback) & ~c.unsafe  # decisions that ran the optimiser
    assert optimised.sum(axis=0).max() <= 1, optimised.sum(axis=0)  # one slot per frame
    assert c.deferred.sum() > 0  # the scenarios competed for the slot
    assert not (c.deferred & (c.replanned | c.fallback)).any() and (c.triggered | ~c.deferred).all()
    # a scenario that waited gets the next free slot before one that did not
    for k in range(1, c.t.shape[1]):
        waiting = c.deferred[:, k - 1] & c.triggered[:, k] & ~c.unsafe[:, k]
        fresh = c.triggered[:, k] & ~c.deferred[:, k - 1]
        if waiting.any() and optimised[:, k].any():
            assert optimised[waiting, k].any() or not optimised[fresh, k].any(), k
    print("decided", optimised.sum(), "deferred", int(c.deferred.sum()))
""")


@pytest.mark.slow  # four compiles of the loop in a subprocess (~5 min on 2 cores)
def test_compaction_and_sharding_over_four_cpu_devices():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    done = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-6000:]
    assert "deferred" in done.stdout


@pytest.mark.parametrize("kwargs, match", [
    (dict(mode="pmap"), "batch mode"), (dict(mode="map", bucket=2), "compact"),
    (dict(mode="compact", bucket=0), "bucket"), (dict(mode="compact", bucket=1.5), "bucket"),
    (dict(mode="compact", bucket=True), "bucket"), (dict(mode="map", num_devices=0), "num_devices"),
    (dict(mode="vmap", num_devices=10_000), "num_devices"),
])
def test_batch_fn_rejects_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        realtime.batch_fn(**kwargs)


def test_compact_runner_is_made_once_per_bucket_and_sizes_its_bucket():
    assert realtime.batch_fn("compact", bucket=3) is realtime.batch_fn("compact", bucket=3)
    assert realtime.batch_fn("compact") is not realtime.batch_fn("compact", bucket=3)
    assert realtime.bucket_size(8, None) == 4 and realtime.bucket_size(9, None) == 5
    assert realtime.bucket_size(8, 100) == 8 and realtime.bucket_size(1, None) == 1
