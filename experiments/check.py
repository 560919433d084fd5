"""Build the IRB 120 and run FK, IK, clearance and inverse dynamics on a batch; print a short report.

A real end-to-end exercise of the foundation, not a benchmark: it draws a batch of random
in-limit configurations, runs forward kinematics, closed-form IK of the resulting flange poses
(round-trip error and how many branches are valid), the envelope's clearance to a few spherical
obstacles, and MJX inverse dynamics, cross-checked against MuJoCo's C ``mj_inverse`` on a
subset. Compile time is reported apart from run time.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--batch", type=int, default=1024, help="number of random configurations (default 1024)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--float32", action="store_true", help="run in float32 (default float64)")
    p.add_argument("--json", default=None, help="also write the report to this JSON file")


def _job(robot, q, qd, qdd, obstacles):
    """FK, IK round trip, clearance, self-clearance and inverse dynamics of a batch (jitted)."""
    import jax.numpy as jnp  # noqa: PLC0415

    import jaxplan  # noqa: PLC0415
    from jaxplan import dynamics, envelope, kinematics  # noqa: PLC0415

    T = jaxplan.fk(robot, q)
    q_ik, valid = jaxplan.ik(robot, T[:, 6])
    T_back = kinematics.flange(robot, q_ik)
    err = jnp.max(jnp.abs(T_back - T[:, None, 6]), axis=(-2, -1))
    roundtrip = jnp.max(jnp.where(valid, err, 0.0))
    clear = jaxplan.clearance(robot, q, obstacles)
    self_clear = envelope.self_clearance(robot, q)
    tau = dynamics.inverse_dynamics(robot, q, qd, qdd)
    return T, valid, roundtrip, clear, self_clear, tau


def _mj_inverse(robot, q, qd, qdd, k):
    """MuJoCo's C ``mj_inverse`` of the first ``k`` states: ``(k, 6)`` N m."""
    import mujoco  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from jaxplan import dynamics  # noqa: PLC0415

    model = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot))
    data = mujoco.MjData(model)
    ref = np.empty((k, 6))
    qn, qdn, qddn = (np.asarray(x, np.float64) for x in (q, qd, qdd))
    for i in range(k):
        data.qpos[:], data.qvel[:], data.qacc[:] = qn[i], qdn[i], qddn[i]
        mujoco.mj_inverse(model, data)
        ref[i] = data.qfrc_inverse
    return ref


def _lines(report, home, k, backend) -> list[str]:
    r = report
    return [
        f"jaxplan check: {r['robot']}, batch {r['batch']}, {r['dtype']}, {backend}",
        f"  home flange (m)              {home}  (ABB: [0.374, 0.0, 0.63])",
        f"  IK solved / branches valid   {r['ik_solved_fraction']:.3f} / {r['ik_branches_valid_mean']:.2f} of 8",
        f"  IK round-trip max error      {r['ik_roundtrip_max_err']:.2e}",
        f"  clearance min / colliding    {r['clearance_min_m']:.4f} m / {100 * r['clearance_colliding_fraction']:.1f} %",
        f"  self-collision               {100 * r['self_collision_fraction']:.1f} % of configurations",
        f"  |tau| max                    {r['tau_abs_max_Nm']:.2f} N m",
        f"  tau vs MuJoCo mj_inverse     {r['tau_vs_mj_inverse_rel_err']:.1e} relative ({k} states)",
        f"  compile / run                {r['compile_s']:.2f} s / {1000 * r['run_s']:.2f} ms",
    ]


def check_arguments(args: argparse.Namespace) -> None:
    """Check the options before any work.

    Raises:
        ValueError: naming the option, its value and what is allowed: --batch an integer >= 1,
            --seed >= 0, --json (when given) a file path in a writable folder.
    """
    from experiments import _args  # noqa: PLC0415

    _args.positive_int("--batch", args.batch)
    _args.nonneg_int("--seed", args.seed)
    if args.json:
        _args.out_file("--json", args.json)


def run(args: argparse.Namespace) -> int:
    check_arguments(args)
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    import jax.numpy as jnp
    import numpy as np

    import jaxplan
    from jaxplan import envelope, provenance

    robot = jaxplan.irb120()
    rng = np.random.default_rng(args.seed)
    n = args.batch
    q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 6))
    qd = rng.uniform(-1, 1, (n, 6)) * np.asarray(robot.qd_max)
    qdd = rng.uniform(-1, 1, (n, 6)) * np.asarray(robot.qdd_max)
    dtype = robot.dtype
    q, qd, qdd = (jnp.asarray(x, dtype) for x in (q, qd, qdd))
    obstacles = envelope.Obstacles.spheres(
        jnp.asarray([[0.35, 0.0, 0.45], [0.0, 0.4, 0.3], [-0.3, -0.3, 0.6]], dtype),
        jnp.asarray([0.08, 0.05, 0.1], dtype))
    t0 = time.perf_counter()
    compiled = jax.jit(_job).lower(robot, q, qd, qdd, obstacles).compile()
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    T, valid, roundtrip, clear, self_clear, tau = jax.block_until_ready(compiled(robot, q, qd, qdd, obstacles))
    t_run = time.perf_counter() - t0
    # Cross-check inverse dynamics with MuJoCo's C library on a subset.
    k = min(n, 64)
    ref = _mj_inverse(robot, q, qd, qdd, k)
    tau_err = float(np.abs(np.asarray(tau[:k]) - ref).max() / np.abs(ref).max())
    home = np.asarray(jaxplan.fk(robot, jnp.zeros(6, dtype))[6, :3, 3])
    report = {
        "robot": robot.name,
        "batch": n,
        "dtype": str(np.dtype(dtype)),
        "home_flange_m": home.tolist(),
        "ik_branches_valid_mean": float(np.asarray(valid).sum(-1).mean()),
        "ik_solved_fraction": float(np.asarray(valid).any(-1).mean()),
        "ik_roundtrip_max_err": float(roundtrip),
        "clearance_min_m": float(np.min(clear)),
        "clearance_colliding_fraction": float(np.mean(np.asarray(clear) < 0)),
        "self_collision_fraction": float(np.mean(np.asarray(self_clear) < 0)),
        "tau_abs_max_Nm": float(np.abs(np.asarray(tau)).max()),
        "tau_vs_mj_inverse_rel_err": tau_err,
        "compile_s": t_compile,
        "run_s": t_run,
    }
    print("\n".join(_lines(report, np.round(home, 6).tolist(), k, jax.default_backend())))
    ok = (np.allclose(home, [0.374, 0.0, 0.63], atol=1e-5) and report["ik_solved_fraction"] == 1.0
          and tau_err < (1e-6 if dtype == jnp.float64 else 1e-3))
    print("  status                       " + ("OK" if ok else "FAILED"))
    if args.json:
        provenance.write_json(args.json, {"report": report, "meta": provenance.metadata(vars_clean(args), args.seed)})
    return 0 if ok else 1


def vars_clean(args: argparse.Namespace) -> dict:
    return {k: v for k, v in vars(args).items() if not k.startswith("_")}


if __name__ == "__main__":
    import sys

    from jaxplan.cli import main

    sys.exit(main(["check", *sys.argv[1:]]))
