"""What the benchmarks share: compile time apart from run time, and their list options."""

from __future__ import annotations

import time
from typing import Any, Callable

import jax
import numpy as np


def compile_and_time(fn: Callable, *args: Any, repeats: int = 5, min_time: float = 0.2,
                     static_argnums=()) -> dict[str, float]:
    """Jit ``fn``, time its compilation, then the median of repeated runs (seconds).

    Runs are repeated until ``repeats`` calls and at least ``min_time`` seconds have passed.
    """
    jitted = jax.jit(fn, static_argnums=static_argnums)
    t0 = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    t_compile = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))  # warm-up
    times = []
    start = time.perf_counter()
    while len(times) < repeats or (time.perf_counter() - start) < min_time:
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t)
        if len(times) > 1000:
            break
    return {"compile_s": t_compile, "run_s": float(np.median(times)), "runs": len(times)}


def time_host(fn: Callable, *args: Any, repeats: int = 3) -> float:
    """Median wall time (s) of a host (numpy / C loop) function."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t)
    return float(np.median(times))


