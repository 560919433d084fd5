"""EvoX's NSGA-II (PyTorch) on UF1-UF10: the GPU peer of the UF comparison (``uf-comparison
--algorithms evox_nsga2``).

EvoX 1.x (``evox.algorithms.NSGA2``: SBX, polynomial mutation, tournament selection and
non-dominated sorting with crowding, all tensorised) runs on the torch port of UF
(``experiments/_torch_uf.py``, checked against pygmo) on one device, float32 by default. Two
ways to run the seeds:

* ``mode="vmap"`` (default): the seeds' workflows stacked into one state
  (``torch.func.stack_module_state``) and stepped together by ``evox.core.vmap`` of
  ``evox.core.use_state(workflow.step)`` with ``randomness="different"`` -- how EvoX runs many
  instances at once (its HPO wrapper does the same); ``compile=True`` wraps that step in
  ``evox.core.compile`` (``torch.compile``).
* ``mode="loop"``: one seed after another, ``workflow.init_step()`` then ``workflow.step()``
  per generation, as EvoX's tutorials run it.

The final population's first non-dominated front is scored on the host like every other
algorithm of the study (``uf_study.platemo_hv``, ``uf_study.igd_host``).
"""

from __future__ import annotations

import time

import numpy as np

from experiments import _torch_uf, uf_study

MODES = ("vmap", "loop")
SOURCES = uf_study.SOURCES + (__file__, _torch_uf.__file__)  # the chunks' computing code (= _uf_peers._evox_sources())


def _workflow(k: int, pop: int, n: int, seed: int, device, dtype):
    import torch  # noqa: PLC0415
    from evox.algorithms import NSGA2  # noqa: PLC0415
    from evox.core import Problem  # noqa: PLC0415
    from evox.workflows import StdWorkflow  # noqa: PLC0415

    class UF(Problem):
        def evaluate(self, pop_x: torch.Tensor) -> torch.Tensor:
            return _torch_uf.evaluate(k, pop_x)

    torch.manual_seed(int(seed))  # NSGA2 draws its initial population when built
    lo, hi = _torch_uf.bounds(k, n, dtype=dtype, device=device)
    algo = NSGA2(pop_size=pop, n_objs=_torch_uf.num_objectives(k), lb=lo, ub=hi, device=device)
    return StdWorkflow(algo, UF(), device=device)


def _first_front(fit: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """The rank-0 rows of a final population (all rows if ranks are missing)."""
    ok = np.isfinite(fit).all(axis=1)
    front = ok & (rank == rank[ok].min()) if ok.any() else ok
    return fit[front]


def _run_loop(k, seeds, generations, pop, n, device, dtype):
    import torch  # noqa: PLC0415

    sets, wall = [], 0.0
    for s in seeds:
        wf = _workflow(k, pop, n, s, device, dtype)
        t0 = time.perf_counter()
        wf.init_step()
        for _ in range(generations):
            wf.step()
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        wall += time.perf_counter() - t0
        a = wf.algorithm
        sets.append(_first_front(a.fit.detach().cpu().double().numpy(), a.rank.detach().cpu().numpy()))
    return sets, wall, 0.0


def _run_vmap(k, seeds, generations, pop, n, device, dtype, compile_step: bool):
    import torch  # noqa: PLC0415
    from evox.core import compile as evox_compile  # noqa: PLC0415
    from evox.core import use_state, vmap  # noqa: PLC0415

    flows = [_workflow(k, pop, n, s, device, dtype) for s in seeds]
    params, buffers = torch.func.stack_module_state(flows)
    state = {**params, **buffers}
    init = vmap(use_state(flows[0].init_step), randomness="different")
    step = vmap(use_state(flows[0].step), randomness="different")
    if compile_step:
        init, step = evox_compile(init, fullgraph=True), evox_compile(step, fullgraph=True)
    sync = torch.cuda.synchronize if torch.cuda.is_available() else (lambda: None)
    t0 = time.perf_counter()
    state = step(init(state))  # the first calls compile (timed apart)
    sync()
    t1 = time.perf_counter()
    for _ in range(generations - 1):
        state = step(state)
    sync()
    t2 = time.perf_counter()
    fit = state["algorithm.fit"].detach().cpu().double().numpy()
    rank = state["algorithm.rank"].detach().cpu().numpy()
    return [_first_front(fit[i], rank[i]) for i in range(len(seeds))], t2 - t1, t1 - t0


def evox_nsga2_runs(k: int, seeds, evaluations: int, pop: int, archives: list | None = None, *,
                    n: int = 30, mode: str = "vmap", compile_step: bool = False, device=None,
                    dtype=None) -> tuple[list, list, list, float, float]:
    """EvoX NSGA-II (pop ``pop``) on UFk for each seed at ``evaluations`` evaluations per run.

    ``archives``: a list that receives each run's final first front ``(n_i, m)`` float64.

    Returns:
        (hv, igd, evaluations, run seconds, first-step seconds): per-seed HV (PlatEMO
        normalisation) and IGD, evaluations per run (``pop`` times one plus the generations),
        the wall time of the optimiser runs (``mode="vmap"``: all seeds at once, its first step
        apart: that holds any compile), and that first step's time (0 for ``"loop"``).

    Raises:
        ValueError: an unknown ``mode`` or a budget below two populations.
    """
    import torch  # noqa: PLC0415

    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    generations = (int(evaluations) - int(pop)) // int(pop)
    if generations < 1:
        raise ValueError(f"evaluations must be >= {2 * pop} (two populations of {pop}), got {evaluations}")
    device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    dtype = dtype or torch.float32
    uf_study.front(k)  # the true front for IGD, outside the timing
    if mode == "loop":
        sets, wall, first = _run_loop(k, seeds, generations, pop, n, device, dtype)
    else:
        sets, wall, first = _run_vmap(k, seeds, generations, pop, n, device, dtype, compile_step)
    if archives is not None:
        archives.extend(np.asarray(F, np.float64) for F in sets)
    hv = [uf_study.platemo_hv(F, k) for F in sets]
    ig = [uf_study.igd_host(F, k) for F in sets]
    return hv, ig, [pop * (1 + generations)] * len(seeds), wall, first
