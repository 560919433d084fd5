"""The frozen-problem comparison as a picture (HV box plots) and as markdown (``jaxplan frozen``)."""

from __future__ import annotations

import numpy as np

from jaxplan import moo, provenance

_SOURCE_TEXT = {"all": "all problems", "paper": "paper-task problems", "random": "random-scenario problems"}


def figure(hv, solvable, order, path) -> None:
    """Box plots of the per-problem median HV, one box per optimiser and variant."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    med = np.median(hv[:, solvable], axis=-1)
    fig, ax = plt.subplots(figsize=(1.2 * len(order) + 2, 4))
    ax.boxplot([m for m in med], showmeans=True)
    ax.set_xticks(range(1, len(order) + 1),
                  [f"{moo.LABELS.get(n, n)}\n{v}" for v, n in order], fontsize=8)
    ax.set_ylabel("normalised archive hypervolume\n(per-problem median over runs)")
    ax.set_title(f"Frozen re-plan problems ({int(solvable.sum())} with a feasible front): equal budgets")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    provenance.savefig(fig, path, dpi=120)
    plt.close(fig)


def _fmt_p(t: dict) -> str:
    p, sign = t.get("p_holm", float("nan")), ""
    if np.isfinite(p) and p < 0.05:
        sign = " (+)" if t["median_diff"] > 0 or (t["median_diff"] == 0 and t["wins"] > t["losses"]) else " (−)"
    return "n/a" if not np.isfinite(p) else f"{p:.3g}{sign}"


def _table(s: dict, variants: list[str]) -> list[str]:
    names = list(s["per_method"][variants[0]])
    L = ["| variant | optimiser | HV mean ± std | HV median | mean rank | runs with HV 0 "
         "| R2SMMOPSO vs it: wins / losses / ties, Holm p |", "|---|---|---|---|---|---|---|"]
    for v in variants:
        for n in names:
            m = s["per_method"][v][n]
            t = s["tests"][v].get(f"r2smmopso_vs_{n}")
            cmp = "—" if t is None else f"{t['wins']} / {t['losses']} / {t['ties']}, {_fmt_p(t)}"
            L.append(f"| {v} | {moo.LABELS.get(n, n)} | {m['hv_mean']:.3f} ± {m['hv_std']:.3f} | "
                     f"{m['hv_median']:.3f} | {m['mean_rank']:.2f} | {m['zero_hv_runs']} / {m['runs']} | {cmp} |")
    fr = ", ".join(f"{v}: p = {s['tests'][v]['friedman_p']:.3g}" for v in variants if "friedman_p" in s["tests"][v])
    if fr:
        L += ["", f"Friedman test (are the optimisers alike?): {fr}."]
    if s["ablation"]:
        L += ["", "Ablation, seeded against unseeded (per optimiser; wins = problems where the structured seeds "
              "give the larger HV): " + "; ".join(
                  f"{moo.LABELS.get(n, n)} {t['wins']} / {t['losses']} / {t['ties']}, Holm p {_fmt_p(t)}"
                  for n, t in s["ablation"].items()) + "."]
    return L


def markdown(result: dict, out: str) -> str:
    """The markdown summary of ``results.json``."""
    variants = ["seeded", "unseeded"]
    meta = result["problems"]
    counts = {src: sum(m["source"] == src for m in meta) for src in ("paper", "random")}
    runs = {src: len({m["run"] for m in meta if m["source"] == src}) for src in ("paper", "random")}
    cfg = result["provenance"]["config"]
    iters = ", ".join(f"{moo.LABELS.get(n, n)} {i}" for n, i in result["iterations"].items())
    evals = sorted({e for v in result["evaluations"].values() for e in v})
    L = ["# Fig. 9, frozen problems: the optimisers on the same recorded re-plan problems", "",
         f"Command: `{result['command']}`", "",
         f"{len(meta)} re-plan problems recorded from the default closed loop (KF + R2SMMOPSO, "
         f"{cfg['particles']} particles, archive {cfg['archive']}, {cfg['iterations']} iterations): "
         f"{counts['paper']} from {runs['paper']} paper-task runs (seeds from {cfg['paper_seed0']}) and "
         f"{counts['random']} from {runs['random']} random scenarios (`scenarios.sample`, seed {cfg['random_seed']}), "
         f"at most {cfg['per_run']} per run. Each optimiser solved each problem {cfg['runs']} times with "
         f"{cfg['particles']} particles, archive {cfg['archive']} and a budget of {cfg['evaluations']} evaluations "
         f"besides the warm-start rows (iterations: {iters}; evaluations per solve, warm start included: {evals}). "
         "*Seeded*: the loop's structured seeds (`realtime.seed_candidates`) as the warm start; *unseeded*: as many "
         "rows uniform in the box (the ablation). HV: normalised per problem by the pooled front of every run, "
         "reference 1.1 (moocore, exact); per problem the median over runs; tests on those medians, paired by "
         "problem (Wilcoxon signed-rank, two-sided, Holm-corrected; (+) R2SMMOPSO better, (−) worse, at 5 %). "
         f"Per-run numbers: `{out}/results.csv`; figure `{out}/frozen.png`.", "",
         f"Scale: a run whose archive holds the pooled front's ideal point scores 1.1³ = {1.1 ** 3:.3f}; one "
         "without a feasible member 0. A problem where no run of any optimiser found a feasible plan has no front "
         "and is left out of the tests (the loop falls back to its stop there); the loop's own re-plan had found a "
         f"feasible plan on {sum(m['loop_feasible'] for m in meta)} of the {len(meta)} problems (with its previous "
         "archive as a further warm start, which a frozen problem does not have).", ""]
    for key in ("all", "paper", "random"):
        s = result["summary"].get(key)
        if s is None:
            continue
        L += [f"## {_SOURCE_TEXT[key]} ({s['solvable']} of {s['problems']} with a feasible front)", ""]
        L += _table(s, variants) + [""]
    ch = result["summary"].get("chosen")
    if ch:
        L += ["## The plan each optimiser would execute", "",
              "The archive member the loop's rule picks (`planner.choose`: normalised, nearest the ideal point), "
              "per problem the median over runs, then the median over the problems with a feasible front:", "",
              "| optimiser / variant | S1 (s) | S2 (J) | S3 (rad/s³) | problems |", "|---|---|---|---|---|"]
        L += [f"| {k} | {v['S1_s']:.2f} | {v['S2_J']:.2f} | {v['S3']:.2f} | {v['problems']} |" for k, v in ch.items()]
        L += [""]
    t = result["timing"]
    L += ["Wall time per optimiser and variant (one jitted call over every problem and run; compile apart), "
          f"device {result['provenance']['device'].get('device_kind', '?')} ({result['provenance']['device'].get('processor', '?')}): "
          + "; ".join(f"{k} {v['run_s']:.1f} s (compile {v['compile_s']:.1f} s)" for k, v in t.items()) + ".", "",
          f"Code: report written at git commit {result['provenance']['git_commit']}; solves made at "
          f"{', '.join(result.get('solves_made_at', ['?']))}.", ""]
    return "\n".join(L)
