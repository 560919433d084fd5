"""Benchmark FK, clearance and inverse-dynamics throughput at batch 1, 1k, 100k (writes results/bench/core.json).

Side by side in one run: jaxplan's jitted FK against a vectorised numpy DH product, and MJX
inverse dynamics against a Python loop over MuJoCo's C ``mj_inverse``. Compile time is reported
apart from run time (median of repeated runs). The clearance case is the full envelope (7
capsules) against 4 spherical obstacles. Prints a markdown table.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--batches", default="1,1000,100000", help="comma-separated batch sizes (default 1,1000,100000)")
    p.add_argument("--float32", action="store_true", help="float32 (default float64)")
    p.add_argument("--out", default="results/bench/core.json", help="result JSON (default results/bench/core.json)")
    p.add_argument("--mj-loop-max", type=int, default=100_000,
                   help="largest batch for the C mj_inverse loop (default 100000)")


def _numpy_fk(robot_np, q):
    """Vectorised numpy standard-DH FK: ``q (n, 6)`` -> ``(n, 7, 4, 4)``."""
    import numpy as np

    d, a, alpha, offset = robot_np
    n = q.shape[0]
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    out = [T]
    for i in range(6):
        th = q[:, i] + offset[i]
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        A = np.zeros((n, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a[i] * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a[i] * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d[i]
        A[:, 3, 3] = 1.0
        T = T @ A
        out.append(T)
    return np.stack(out, axis=1)


def _row(n, rng, robot, robot_np, obstacles, mj_loop, mj_loop_max):
    """Throughput of FK (jax, numpy), clearance, MJX inverse dynamics and the C loop at batch ``n``."""
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    import jaxplan  # noqa: PLC0415
    from experiments._timing import compile_and_time, time_host  # noqa: PLC0415
    from jaxplan import dynamics  # noqa: PLC0415

    q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 6))
    qd = rng.uniform(-1, 1, (n, 6)) * np.asarray(robot.qd_max)
    qdd = rng.uniform(-1, 1, (n, 6)) * np.asarray(robot.qdd_max)
    qj, qdj, qddj = (jnp.asarray(x, robot.dtype) for x in (q, qd, qdd))
    print(f"batch {n}: fk", flush=True)
    fk = compile_and_time(jaxplan.fk, robot, qj)
    fk_np = time_host(_numpy_fk, robot_np, q)
    print(f"batch {n}: clearance", flush=True)
    cl = compile_and_time(jaxplan.clearance, robot, qj, obstacles)
    print(f"batch {n}: inverse dynamics", flush=True)
    inv = compile_and_time(dynamics.inverse_dynamics, robot, qj, qdj, qddj, repeats=3)
    mj = time_host(mj_loop, q, qd, qdd, repeats=1 if n > 10_000 else 3) if n <= mj_loop_max else None
    return {
        "batch": n,
        "fk": {**fk, "per_s": n / fk["run_s"]},
        "fk_numpy": {"run_s": fk_np, "per_s": n / fk_np},
        "clearance": {**cl, "per_s": n / cl["run_s"]},
        "inverse_dynamics": {**inv, "per_s": n / inv["run_s"]},
        "mj_inverse_loop": None if mj is None else {"run_s": mj, "per_s": n / mj},
    }


def _table(rows) -> str:
    def fmt(x):
        return "-" if x is None else f"{x:,.0f}"

    head = ("| batch | FK jax /s | FK numpy /s | clearance /s | inv. dyn. MJX /s | mj_inverse C loop /s "
            "| compile FK / clear. / inv. (s) |")
    lines = [head, "|" + "---|" * 7]
    for r in rows:
        mj = r["mj_inverse_loop"]
        lines.append(
            f"| {r['batch']:,} | {fmt(r['fk']['per_s'])} | {fmt(r['fk_numpy']['per_s'])} | "
            f"{fmt(r['clearance']['per_s'])} | {fmt(r['inverse_dynamics']['per_s'])} | "
            f"{fmt(None if mj is None else mj['per_s'])} | {r['fk']['compile_s']:.2f} / "
            f"{r['clearance']['compile_s']:.2f} / {r['inverse_dynamics']['compile_s']:.2f} |")
    return "\n".join(lines)


def check_arguments(args: argparse.Namespace) -> list[int]:
    """Check the options before any work; returns the batch sizes.

    Raises:
        ValueError: naming the option, its value and what is allowed: --batches comma-separated
            integers >= 1, --mj-loop-max >= 0, --out a file path in a writable folder.
    """
    from experiments import _args  # noqa: PLC0415
    from experiments._args import int_list  # noqa: PLC0415

    batches = int_list("--batches", args.batches)
    _args.nonneg_int("--mj-loop-max", args.mj_loop_max)
    _args.out_file("--out", args.out)
    return batches


def run(args: argparse.Namespace) -> int:
    batches = check_arguments(args)
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    import jax.numpy as jnp
    import mujoco
    import numpy as np

    import jaxplan
    from jaxplan import dynamics, envelope, provenance

    robot = jaxplan.irb120()
    robot_np = [np.asarray(x, np.float64) for x in (robot.dh_d, robot.dh_a, robot.dh_alpha, robot.theta_offset)]
    obstacles = envelope.Obstacles.spheres(
        jnp.asarray([[0.35, 0.0, 0.45], [0.0, 0.4, 0.3], [-0.3, -0.3, 0.6], [0.2, -0.3, 0.2]], robot.dtype),
        jnp.asarray([0.08, 0.05, 0.1, 0.06], robot.dtype))
    model = mujoco.MjModel.from_xml_string(dynamics.mjcf(robot))
    data = mujoco.MjData(model)

    def mj_loop(q, qd, qdd):
        out = np.empty_like(q)
        for i in range(q.shape[0]):
            data.qpos[:], data.qvel[:], data.qacc[:] = q[i], qd[i], qdd[i]
            mujoco.mj_inverse(model, data)
            out[i] = data.qfrc_inverse
        return out

    rng = np.random.default_rng(0)
    rows = [_row(n, rng, robot, robot_np, obstacles, mj_loop, args.mj_loop_max) for n in batches]
    table = _table(rows)
    print(table)
    meta = provenance.metadata({k: v for k, v in vars(args).items() if not k.startswith("_")}, seed=0)
    provenance.write_json(args.out, {"rows": rows, "table_markdown": table, "meta": meta})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    import sys

    from jaxplan.cli import main

    sys.exit(main(["bench-core", *sys.argv[1:]]))
