"""Bad-input catalogue, area ``cli``: every subcommand's options and output paths.

Each case runs ``jaxplan ARGV`` in this process and expects exit code 2 with one error line that
names the option (``jaxplan CMD: error: ...``, no traceback). The checks run before any work, so
each case takes well under a second: none compiles or runs anything. Cases that need an existing
file or folder build it in a fresh temporary folder (``TMP`` in their argv).
"""

from __future__ import annotations

import importlib
import json
import os
import tempfile
from pathlib import Path

from bad_inputs_common import Case, cli_rejects, flags

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = json.loads((ROOT / "docs" / "plan_example.json").read_text())


def _in_tmp(name: str, argv: list[str], option: str, match: str | None = None, *,
            files: dict[str, str] | None = None, folders: tuple[str, ...] = ()) -> Case:
    """:func:`cli_rejects` with ``TMP`` in ``argv`` replaced by a fresh temporary folder holding
    ``files`` (name -> text) and ``folders``."""

    def check():
        with tempfile.TemporaryDirectory() as tmp:
            for sub in folders:
                (Path(tmp) / sub).mkdir(parents=True)
            for sub, text in (files or {}).items():
                (Path(tmp) / sub).write_text(text)
            cli_rejects(name, [a.replace("TMP", tmp) for a in argv], option, match).check()

    return Case(name, check)


def _problem(**change) -> str:
    """The example problem file with some keys changed (None: removed), as JSON text."""
    data = {k: v for k, v in {**EXAMPLE, **change}.items() if v is not None}
    return json.dumps(data)


def _plan(problem_text: str, name: str, option: str, match: str) -> Case:
    return _in_tmp(f"cli/plan-{name}", ["plan", "--problem", "TMP/p.json", "--out", "TMP/plan.json"],
                   option, match, files={"p.json": problem_text})


LOOP = ["--out", "TMP/out", "--md", "TMP/t.md"]  # table3 / fig9 outputs inside the case's folder

CASES = [
    # demo: the two crashes after the work (FileExistsError after 50 s; /proc), then the sizes
    _in_tmp("cli/demo-out-is-an-existing-file", ["demo", "--out", "TMP/f"], "--out", "existing file",
            files={"f": "x"}),
    cli_rejects("cli/demo-out-unwritable-proc", ["demo", "--out", "/proc/demo"], "--out", "not writable"),
    _in_tmp("cli/demo-out-under-a-file", ["demo", "--out", "TMP/f/demo"], "--out", "is a file",
            files={"f": "x"}),
    _in_tmp("cli/demo-output-file-is-a-folder", ["demo", "--out", "TMP"], "--out", "existing folder",
            folders=("summary.json",)),
    _in_tmp("cli/demo-frames-1", ["demo", "--out", "TMP", "--frames", "1"], "--frames", ">= 2"),
    _in_tmp("cli/demo-particles-0", ["demo", "--out", "TMP", "--particles", "0"], "--particles", ">= 1"),
    _in_tmp("cli/demo-iterations-negative", ["demo", "--out", "TMP", "--iterations", "-3"], "--iterations", ">= 1"),
    _in_tmp("cli/demo-seed-negative", ["demo", "--out", "TMP", "--seed", "-1"], "--seed", ">= 0"),
    cli_rejects("cli/demo-optimizer-unknown", ["demo", "--optimizer", "pso"], "--optimizer", "invalid choice"),
    cli_rejects("cli/demo-frames-not-an-integer", ["demo", "--frames", "ten"], "--frames", "invalid int"),
    # table3 (the loop studies' shared options are checked once, in _loop_study)
    _in_tmp("cli/table3-sim-rate-0", ["table3", *LOOP, "--sim-rate", "0"], "--sim-rate", r"\[30.0, inf\]"),
    _in_tmp("cli/table3-sim-rate-nan", ["table3", *LOOP, "--sim-rate", "nan"], "--sim-rate", "finite"),
    _in_tmp("cli/table3-seeds-0", ["table3", *LOOP, "--seeds", "0"], "--seeds", ">= 1"),
    _in_tmp("cli/table3-seed0-negative", ["table3", *LOOP, "--seed0", "-2"], "--seed0", ">= 0"),
    _in_tmp("cli/table3-frames-1", ["table3", *LOOP, "--frames", "1"], "--frames", ">= 2"),
    _in_tmp("cli/table3-particles-0", ["table3", *LOOP, "--particles", "0"], "--particles", ">= 1"),
    _in_tmp("cli/table3-horizon-0", ["table3", *LOOP, "--horizon", "0"], "--horizon", "> 0"),
    _in_tmp("cli/table3-via-rule-unknown", ["table3", *LOOP, "--via-rule", "spline"], "--via-rule", "parabola, min_jerk"),
    _in_tmp("cli/table3-set-unknown", ["table3", *LOOP, "--set", "speed=2"], "--set", "NAME=VALUE"),
    _in_tmp("cli/table3-set-brake-not-a-bool", ["table3", *LOOP, "--set", "fallback_brake=maybe"], "--set", "true or false"),
    _in_tmp("cli/table3-set-weights-not-numbers", ["table3", *LOOP, "--set", "choice_weights=2,x,1"], "--set",
            "three numbers"),
    _in_tmp("cli/table3-set-margin-negative", ["table3", *LOOP, "--set", "trigger_margin=-1"], "trigger_margin"),
    _in_tmp("cli/table3-via-rule-twice", ["table3", *LOOP, "--via-rule", "min_jerk", "--set", "via_rule=min_jerk"],
            "--via-rule", "once"),
    _in_tmp("cli/table3-horizon-points-1", ["table3", *LOOP, "--horizon-points", "1"], "--horizon-points", ">= 2"),
    _in_tmp("cli/table3-md-is-a-folder", ["table3", "--out", "TMP/out", "--md", "TMP/md"], "--md",
            "existing folder", folders=("md",)),
    _in_tmp("cli/table3-out-is-a-file", ["table3", "--out", "TMP/f", "--md", ""], "--out", "existing file",
            files={"f": "x"}),
    # fig8, fig9
    _in_tmp("cli/fig8-segments-0", ["fig8", "--out", "TMP", "--segments", "0"], "--segments", ">= 1"),
    _in_tmp("cli/fig8-seed-negative", ["fig8", "--out", "TMP", "--seed", "-1"], "--seed", ">= 0"),
    _in_tmp("cli/fig8-out-is-a-file", ["fig8", "--out", "TMP/f"], "--out", "existing file", files={"f": "x"}),
    _in_tmp("cli/fig9-strategy-unknown", ["fig9", *LOOP, "--strategies", "kf+pso"], "--strategies", "subset of"),
    _in_tmp("cli/fig9-strategies-empty", ["fig9", *LOOP, "--strategies", ","], "--strategies", "subset of"),
    _in_tmp("cli/fig9-timed-seeds-negative", ["fig9", *LOOP, "--timed-seeds", "-1"], "--timed-seeds", ">= 0"),
    _in_tmp("cli/fig9-md-is-a-folder", ["fig9", "--out", "TMP/out", "--md", "TMP"], "--md", "existing folder"),
    _in_tmp("cli/fig9-archive-0", ["fig9", *LOOP, "--archive", "0"], "--archive", ">= 1"),
    _in_tmp("cli/uf-comparison-report-only-without-runs", ["uf-comparison", "--out", "TMP", "--report-only"],
            "--report-only", "stored runs"),
    _in_tmp("cli/abc-study-report-only-without-chunks", ["abc-study", "--out", "TMP", "--report-only"],
            "--report-only", "stored chunk"),
    # readings
    _in_tmp("cli/readings-unknown", ["readings", "--out", "TMP", "--readings", "default,eq15"], "--readings", "subset of"),
    _in_tmp("cli/readings-repeated", ["readings", "--out", "TMP", "--readings", "eq14,eq14"], "--readings",
            "without repeats"),
    _in_tmp("cli/readings-report-only-without-chunks", ["readings", "--out", "TMP", "--report-only"],
            "--report-only", "stored chunk"),
    _in_tmp("cli/readings-budget-too-small", ["readings", "--out", "TMP", "--evaluations", "60"], "--evaluations",
            ">= "),
    # frozen
    _in_tmp("cli/frozen-report-only-without-chunks", ["frozen", "--out", "TMP", "--md", "", "--report-only"],
            "--report-only", "stored chunk"),
    _in_tmp("cli/frozen-optimizer-unknown", ["frozen", *LOOP, "--optimizers", "pso"], "--optimizers", "subset of"),
    _in_tmp("cli/frozen-optimizer-repeated", ["frozen", *LOOP, "--optimizers", "mopso,mopso"], "--optimizers",
            "without repeats"),
    _in_tmp("cli/frozen-budget-too-small", ["frozen", *LOOP, "--evaluations", "20"], "--evaluations", "too small"),
    _in_tmp("cli/frozen-no-problems", ["frozen", *LOOP, "--paper-problems", "0", "--random-problems", "0"],
            "--paper-problems", ">= 1"),
    _in_tmp("cli/frozen-runs-0", ["frozen", *LOOP, "--runs", "0"], "--runs", ">= 1"),
    _in_tmp("cli/frozen-random-seed-negative", ["frozen", *LOOP, "--random-seed", "-1"], "--random-seed", ">= 0"),
    _in_tmp("cli/frozen-md-is-a-folder", ["frozen", "--out", "TMP/out", "--md", "TMP"], "--md", "existing folder"),
    # plan: the problem file (missing, not JSON, wrong shapes: docs/plan.md) and the plan file
    cli_rejects("cli/plan-problem-missing", ["plan", "--problem", "/nonexistent/p.json", "--out", "/tmp/x.json"],
                "--problem", "cannot read"),
    _plan("{\"q_start\": [0, 0", "problem-not-json", "--problem", "not valid JSON"),
    _plan("[1, 2, 3]", "problem-not-an-object", "problem", "must be a JSON object"),
    _plan(_problem(q_start=[0.0] * 5), "q-start-5-angles", "problem.q_start", "6 numbers"),
    _plan(_problem(obstacles=[{"center": [0.3, 0.1], "radius": 0.05}]), "obstacle-center-2d",
          "problem.obstacles[0].center", "3 numbers"),
    _plan(_problem(q_goal=None), "goal-missing", "q_goal", "exactly one of"),
    _plan(_problem(num_segments=0), "num-segments-0", "problem.num_segments", ">= 1"),
    _in_tmp("cli/plan-out-is-a-folder", ["plan", "--problem", "TMP/p.json", "--out", "TMP"], "--out",
            "existing folder", files={"p.json": _problem()}),
    _in_tmp("cli/plan-problem-is-a-folder", ["plan", "--problem", "TMP", "--out", "TMP/plan.json"], "--problem",
            "cannot read"),
    _in_tmp("cli/plan-iterations-negative", ["plan", "--problem", "TMP/p.json", "--out", "TMP/plan.json",
                                             "--iterations", "-1"], "--iterations", ">= 0", files={"p.json": _problem()}),
    _in_tmp("cli/plan-particles-0", ["plan", "--problem", "TMP/p.json", "--out", "TMP/plan.json",
                                     "--particles", "0"], "--particles", ">= 1", files={"p.json": _problem()}),
    # check, benchmarks
    cli_rejects("cli/check-batch-0", ["check", "--batch", "0"], "--batch", ">= 1"),
    cli_rejects("cli/check-seed-negative", ["check", "--seed", "-5"], "--seed", ">= 0"),
    _in_tmp("cli/bench-core-mj-loop-max-negative", ["bench-core", "--mj-loop-max", "-1", "--out", "TMP/c.json"],
            "--mj-loop-max", ">= 0"),
    _in_tmp("cli/bench-evaluate-problems-empty", ["bench-evaluate", "--problems", ",", "--out", "TMP/e.json"],
            "--problems", "integers >= 1"),
    _in_tmp("cli/check-json-is-a-folder", ["check", "--batch", "2", "--json", "TMP"], "--json", "existing folder"),
    _in_tmp("cli/bench-core-batches-not-integers", ["bench-core", "--batches", "1,x", "--out", "TMP/c.json"],
            "--batches", "integers >= 1"),
    _in_tmp("cli/bench-core-out-is-a-folder", ["bench-core", "--batches", "1", "--out", "TMP"], "--out",
            "existing folder"),
    _in_tmp("cli/bench-evaluate-nodes-0", ["bench-evaluate", "--nodes", "4,0", "--out", "TMP/e.json"],
            "--nodes", "integers >= 1"),
    _in_tmp("cli/bench-evaluate-chunk-0", ["bench-evaluate", "--chunk", "0", "--out", "TMP/e.json"],
            "--chunk", ">= 1"),
    _in_tmp("cli/bench-evaluate-parts-folder-is-a-file", ["bench-evaluate", "--out", "TMP/e.json"], "--out",
            "existing file", files={"e_parts": "x"}),
    _in_tmp("cli/bench-replan-pairs-of-unequal-length", ["bench-replan", "--particles", "32,64", "--iterations", "20",
                                                         "--out", "TMP/r.json"], "--particles", "same length"),
    _in_tmp("cli/bench-replan-runs-1", ["bench-replan", "--runs", "1", "--out", "TMP/r.json"], "--runs", ">= 2"),
    _in_tmp("cli/bench-compile-level-4", ["bench-compile", "--levels", "1,4", "--out", "TMP/c.json"], "--levels",
            "0..3"),
    _in_tmp("cli/bench-compile-level-twice", ["bench-compile", "--levels", "3,3", "--out", "TMP/c.json"],
            "--levels", "distinct"),
    _in_tmp("cli/demo-latency-frames-negative", ["demo", "--latency-frames", "-1", "--out", "TMP/demo"],
            "--latency-frames", ">= 0"),
    _in_tmp("cli/bench-prediction-repeats-0", ["bench-prediction", "--repeats", "0", "--out", "TMP/p.json"],
            "--repeats", ">= 1"),
    _in_tmp("cli/bench-prediction-horizon-negative", ["bench-prediction", "--horizon", "-1", "--out", "TMP/p.json"],
            "--horizon", "> 0"),
    _in_tmp("cli/bench-prediction-weights-is-a-folder", ["bench-prediction", "--lstm-weights", "TMP",
                                                         "--out", "TMP/p.json"], "--lstm-weights", "not a file"),
    _in_tmp("cli/bench-prediction-weights-not-a-weights-file", ["bench-prediction", "--lstm-weights", "TMP/w.npz",
                                                                "--out", "TMP/p.json"], "--lstm-weights",
            "not an LSTM weights file", files={"w.npz": "junk"}),
    _in_tmp("cli/bench-realtime-repeats-0", ["bench-realtime", "--repeats", "0", "--out", "TMP/r.json"],
            "--repeats", ">= 1"),
    _in_tmp("cli/bench-realtime-mode-unknown", ["bench-realtime", "--modes", "map,pmap", "--out", "TMP/r.json"],
            "--modes", "subset of map,vmap"),
    _in_tmp("cli/bench-realtime-bucket-0", ["bench-realtime", "--modes", "compact", "--bucket", "0", "--out",
                                            "TMP/r.json"], "--bucket", ">= 1"),
    _in_tmp("cli/bench-realtime-devices-not-dividing", ["bench-realtime", "--batches", "1,8", "--devices", "3",
                                                        "--out", "TMP/r.json"], "--devices", "divide every batch"),
    # prediction (Fig. 7)
    _in_tmp("cli/prediction-dropout-above-1", ["prediction", "--out", "TMP", "--dropout", "1.5"], "--dropout",
            r"\[0, 1\)"),
    _in_tmp("cli/prediction-model-unknown", ["prediction", "--out", "TMP", "--models", "cv,teleport"], "--models",
            "subset of"),
    _in_tmp("cli/prediction-same-seeds", ["prediction", "--out", "TMP", "--seed", "3", "--train-seed", "3"],
            "--train-seed", "must differ"),
    _in_tmp("cli/prediction-horizon-under-a-frame", ["prediction", "--out", "TMP", "--horizon", "0.001"],
            "--horizon", "half a frame"),
    _in_tmp("cli/prediction-duration-too-short", ["prediction", "--out", "TMP", "--duration", "1"],
            "--duration", "cover the windows"),
    _in_tmp("cli/prediction-arima-order-bad", ["prediction", "--out", "TMP", "--arima-order", "2,1"],
            "--arima-order", "p,d,0"),
    _in_tmp("cli/prediction-jerk-grid-bad", ["prediction", "--out", "TMP", "--jerk-grid", "1,-2"],
            "--jerk-grid", "> 0"),
    _in_tmp("cli/prediction-rate-0", ["prediction", "--out", "TMP", "--rate", "0"], "--rate", "> 0"),
    _in_tmp("cli/prediction-latency-beyond-the-run", ["prediction", "--out", "TMP", "--latency", "20"],
            "--latency", r"\[0.0, 10.0\]"),
    _in_tmp("cli/prediction-lstm-weights-not-a-weights-file", ["prediction", "--out", "TMP", "--no-arima",
                                                               "--lstm-weights", "TMP/w.npz"], "--lstm-weights",
            "not an LSTM weights file", files={"w.npz": "junk"}),
    _in_tmp("cli/prediction-lstm-weights-missing", ["prediction", "--out", "TMP", "--no-arima",
                                                    "--lstm-weights", "TMP/none.npz"], "--lstm-weights",
            "not found"),
]


SWEEP = ["sweep", "--out", "TMP/sweep"]
CASES += [
    _in_tmp("cli/sweep-scenarios-0", [*SWEEP, "--scenarios", "0"], "--scenarios", ">= 1"),
    _in_tmp("cli/sweep-chunk-0", [*SWEEP, "--chunk", "0"], "--chunk", ">= 1"),
    _in_tmp("cli/sweep-frames-1", [*SWEEP, "--frames", "1"], "--frames", ">= 2"),
    _in_tmp("cli/sweep-sim-rate-0", [*SWEEP, "--sim-rate", "0"], "--sim-rate", "> 0"),
    _in_tmp("cli/sweep-workers-negative", [*SWEEP, "--workers", "-1"], "--workers", ">= 0"),
    _in_tmp("cli/sweep-latency-frames-negative", [*SWEEP, "--latency-frames", "-2"], "--latency-frames", ">= 0"),
    _in_tmp("cli/sweep-out-is-a-file", ["sweep", "--out", "TMP/f"], "--out", "existing file", files={"f": "x"}),
    cli_rejects("cli/sweep-batch-mode-unknown", ["sweep", "--batch-mode", "pmap"], "--batch-mode", "invalid choice"),
    _in_tmp("cli/sweep-set-unknown", [*SWEEP, "--set", "swarm=3"], "--set", "NAME=VALUE with NAME one of"),
    _in_tmp("cli/sweep-set-not-a-number", [*SWEEP, "--set", "trigger_margin=wide"], "--set trigger_margin",
            "a number"),
    _in_tmp("cli/sweep-set-hold-braking-not-a-bool", [*SWEEP, "--set", "hold_braking=2"], "--set hold_braking",
            "true or false"),
    _in_tmp("cli/sweep-set-fallback-retry-not-a-bool", [*SWEEP, "--set", "fallback_retry=maybe"],
            "--set fallback_retry", "true or false"),
    _in_tmp("cli/sweep-set-fallback-brake-not-a-bool", [*SWEEP, "--set", "fallback_brake=hard"],
            "--set fallback_brake", "true or false"),
    _in_tmp("cli/sweep-set-fallback-escape-not-a-bool", [*SWEEP, "--set", "fallback_escape=maybe"],
            "--set fallback_escape", "true or false"),
    _in_tmp("cli/sweep-set-choice-weights-not-numbers", [*SWEEP, "--set", "choice_weights=fast"],
            "--set choice_weights", "three numbers"),
    _in_tmp("cli/sweep-set-choice-weights-two", [*SWEEP, "--set", "choice_weights=1,2"],
            "Config.choice_weights", "three finite numbers"),
    _in_tmp("cli/sweep-set-evasion-steps-not-numbers", [*SWEEP, "--set", "evasion_steps=0,far"],
            "--set evasion_steps", "comma-separated rad steps"),
    _in_tmp("cli/sweep-set-evasion-steps-no-zero", [*SWEEP, "--set", "evasion_steps=0.1,0.2"],
            "Config.evasion_steps", "starting with 0.0"),
    _in_tmp("cli/sweep-set-via-rule-unknown", [*SWEEP, "--set", "via_rule=cubic"], "Config.via_rule",
            "'parabola', 'min_jerk'"),
    _in_tmp("cli/sweep-set-out-of-range", [*SWEEP, "--set", "replan.limit_scale=1.5"],
            "Config.replan.limit_scale", "<= 1.0"),
    _in_tmp("cli/sweep-set-fallback-closing-speed-negative", [*SWEEP, "--set", "fallback_closing_speed=-1e-5"],
            "Config.fallback_closing_speed", "> 0"),
    _in_tmp("cli/sweep-set-escape-tol-negative", [*SWEEP, "--set", "replan.escape_tol=-1"],
            "ReplanParams.escape_tol", ">= 0"),
    _in_tmp("cli/sweep-bucket-without-compact", [*SWEEP, "--bucket", "2"], "--bucket", "compact only"),
    _in_tmp("cli/sweep-chunk-not-a-multiple-of-devices", [*SWEEP, "--chunk", "8", "--devices", "3"], "--chunk",
            "multiple of --devices"),
    _in_tmp("cli/sweep-processes-without-coordinator", [*SWEEP, "--num-processes", "2"], "--coordinator",
            "HOST:PORT"),
    _in_tmp("cli/sweep-process-id-out-of-range", [*SWEEP, "--num-processes", "2", "--process-id", "2",
                                                  "--coordinator", "localhost:1234"], "--process-id", r"\[0, 2\)"),
    _in_tmp("cli/sweep-num-processes-0", [*SWEEP, "--num-processes", "0"], "--num-processes", ">= 1"),
]


def _defaults_pass():
    """The counterpart: every command's defaults pass its checks (from the repository root)."""
    from jaxplan import cli

    from experiments import _prediction_report
    from jaxplan.prediction import motion

    extra = {"plan": ["--problem", "docs/plan_example.json", "--out", "plan_out.json"]}
    here = os.getcwd()
    os.chdir(ROOT)
    try:
        for name in ("demo", "plan", "check", "bench-core", "bench-evaluate", "bench-replan", "bench-compile", "prediction", "bench-prediction",
                     "bench-realtime", "table3", "fig8", "fig9", "frozen", "readings", "sweep"):
            module = cli.COMMANDS[name]
            args = cli.build_parser(name).parse_args([name, *extra.get(name, [])])
            if name == "prediction":
                _prediction_report.check_arguments(args, motion.MODELS)
            else:
                importlib.import_module(module).check_arguments(args)
    finally:
        os.chdir(here)


CASES.append(flags("cli/defaults-pass-every-check", _defaults_pass))
