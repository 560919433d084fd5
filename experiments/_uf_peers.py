"""The peers of ``jaxplan uf-comparison`` (algorithms that are not ours) and the chunk plumbing the
comparison shares with them: one chunk per (peer, UF function), resumable
(``experiments/_chunks.py``), its final sets in an npz beside it.

Peers:

* ``pymoo_nsga2``: pymoo's NSGA-II, objective our jitted JAX UF (``uf_study.pymoo_nsga2_runs``).
* ``pymoo_nsga2_numpy``: pymoo's NSGA-II, objective a plain numpy UF (``uf_study.pymoo_nsga2_numpy_runs``).
* ``evox_nsga2``: EvoX's NSGA-II on PyTorch, objective a torch UF, on the GPU where there is one
  (``experiments/_evox_uf.py``); needs ``torch`` and ``evox`` (not in the test install).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Callable

from experiments import _chunks, uf_study
from experiments._log import log

UFS = range(1, 11)


def _evox_runner(k, seeds, evaluations, pop, archives=None):
    from experiments import _evox_uf  # noqa: PLC0415

    hv, ig, ev, wall, first = _evox_uf.evox_nsga2_runs(k, seeds, evaluations, pop, archives)
    return hv, ig, ev, wall, first


def _evox_sources() -> tuple:
    """``experiments/_evox_uf.py``'s ``SOURCES``, named without importing it (it imports torch)."""
    here = Path(__file__).parent
    return uf_study.SOURCES + (str(here / "_evox_uf.py"), str(here / "_torch_uf.py"))


@dataclasses.dataclass(frozen=True)
class Peer:
    """How a peer runs: ``runner(k, seeds, evaluations, pop, archives) -> (hv, igd, evaluations,
    run seconds[, first-step seconds])``, the sources its chunks depend on, its label, the packages
    its provenance records and the sentence the report says about its objective."""

    runner: Callable
    sources: Callable[[], tuple]
    label: str
    packages: tuple
    objective: str
    config: dict = dataclasses.field(default_factory=dict)  # replaces / adds keys of the chunk config


PEERS = {
    "pymoo_nsga2": Peer(uf_study.pymoo_nsga2_runs, lambda: uf_study.SOURCES, "NSGA-II (pymoo)", ("moocore", "pymoo"),
                        "its objective is our jitted JAX UF functions in {dtype} (`jax.jit(jax.vmap(uf(k).fn))`), "
                        "called once per generation and handed to pymoo as float64."),
    "pymoo_nsga2_numpy": Peer(uf_study.pymoo_nsga2_numpy_runs, lambda: uf_study.NUMPY_SOURCES,
                              "NSGA-II (pymoo, numpy UF)", ("moocore", "pymoo"),
                              "its objective is a plain vectorised numpy port of UF1-UF10 in float64 "
                              "(`experiments/_numpy_uf.py`, checked against pygmo), called once per generation: "
                              "no JAX in its loop.", {"objective": "numpy float64"}),
    "evox_nsga2": Peer(_evox_runner, _evox_sources, "NSGA-II (EvoX)", ("moocore", "torch", "evox"),
                       "EvoX 1.x's tensorised NSGA-II on PyTorch (pop as ours, its default operators), its objective "
                       "a torch port of UF1-UF10 in float32 (`experiments/_torch_uf.py`, checked against pygmo), all "
                       "seeds of a function stepped together by `evox.core.vmap` on the GPU.",
                       {"objective": "torch float32", "evox_mode": "vmap"}),
}


def runs_validator(seeds: list[int], nested: bool):
    """Structure check of a chunk: ``runs[k][metric]`` (``nested``) or ``chunk[metric]``: len(seeds) numbers."""

    def numbers(v) -> bool:
        return (isinstance(v, list) and len(v) == len(seeds)
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v))

    def validate(d: dict) -> str | None:
        if not nested:  # a peer's chunk of one UF function
            bad = [m for m in ("hv", "igd", "evaluations") if not numbers(d.get(m))]
            if bad:
                return f"{bad} are not {len(seeds)} numbers"
            return None if isinstance(d.get("run_s"), (int, float)) else "no run_s"
        runs, timing = d.get("runs"), d.get("timing")
        if not isinstance(runs, dict) or sorted(runs) != sorted(str(k) for k in UFS):
            return "runs are not for UF1-UF10"
        bad = [f"{k}/{m}" for k, r in runs.items() for m in ("hv", "igd", "evaluations")
               if not (isinstance(r, dict) and numbers(r.get(m)))]
        if bad:
            return f"runs {bad[:3]} are not {len(seeds)} numbers"
        if not isinstance(timing, dict) or not all(isinstance(t, dict) and {"compile_s", "run_s"} <= set(t)
                                                   for t in timing.values()):
            return "no timing per objective group"
        return None

    return validate


def archive_path(chunk: Path) -> Path:
    """The final archives beside a chunk ``X.json``: ``X_archives.npz`` (objectives, NaN-padded;
    ours: ``uf<k>`` of shape (seeds, archive, m); a peer's per-function chunks: ``F`` (seeds, n, m)),
    written with the chunk, so that anyone can recompute the HV (``uf_study.platemo_hv``)."""
    return chunk.with_name(chunk.stem + "_archives.npz")


def _compute(alg: str, k: int, seeds, evaluations: int, pop: int, path: Path) -> dict:
    from jaxplan import provenance  # noqa: PLC0415

    sets = []
    hv, ig, ev, wall, *first = PEERS[alg].runner(k, seeds, evaluations, pop, archives=sets)
    provenance.write_npz(archive_path(path), F=uf_study.pad_sets(sets))
    log("uf-comparison", f"{alg} UF{k} {wall:.0f}s")
    out = {"hv": hv, "igd": ig, "evaluations": ev, "run_s": wall}
    return {**out, "compile_s": first[0]} if first else out


def run_peer(alg: str, config: dict, seeds: list[int], folder: Path, tag: str, evaluations: int, pop: int) -> dict:
    """Peer ``alg`` on UF1-UF10, one chunk per function (``folder/<alg>_<tag>/uf<k>.json``, reused
    when intact and its config, seeds and sources match); the assembled record is written as
    ``folder/<alg>_<tag>.json`` and returned."""
    from jaxplan import provenance  # noqa: PLC0415

    peer = PEERS[alg]
    config = {**{k: v for k, v in config.items() if k != "dtype_pymoo_objective" or alg == "pymoo_nsga2"},
              **peer.config}
    done = {"algorithm": alg, "runs": {}, "timing": {}}
    for k in UFS:
        path = folder / f"{alg}_{tag}" / f"uf{k}.json"
        r = _chunks.load_or_compute(path, {**config, "uf": k}, 0,
                                    functools.partial(_compute, alg, k, seeds, evaluations, pop, path),
                                    extra_packages=peer.packages, tag="uf-comparison",
                                    validate=runs_validator(seeds, nested=False), sources=peer.sources())
        done["runs"][str(k)] = {m: r[m] for m in ("hv", "igd", "evaluations")}
        done["timing"][str(k)] = {"run_s": r["run_s"], "compile_s": r.get("compile_s", 0.0)}
    done["meta"] = provenance.metadata(config, seed=0, extra_packages=peer.packages)
    provenance.write_json(folder / f"{alg}_{tag}.json", done)
    return done
