"""planner.solve and `jaxplan plan`: the hand wiring's numbers, vmap over keys and problems, one
compile, the plan file against evaluate_full, clear errors for bad input.

Small runs (6 particles, archive 6, 2 iterations, float64): compile time dominates, so every
problem here has the shapes of docs/plan_example.json and the command reuses the compiled
``solve_jit`` of the first tests (same sizes, same one-row warm start).
"""

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxplan
from experiments import plan as plan_cmd
from jaxplan import cli, moo
from jaxplan import planner as pl
from jaxplan import trajectory as tr

ROBOT = jaxplan.irb120()
SIZES = dict(num_particles=6, archive_size=6, num_iterations=2)
SOLVE = dict(optimizer="r2smmopso", **SIZES)  # as the command passes them: one jit cache entry
EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "plan_example.json"
KEYS = jax.random.split(jax.random.PRNGKey(2), 2)
COMPILES = []  # XLA compiles seen (jax.monitoring): a recompile shows as a new entry


def _count_compiles(event, duration_secs, **kwargs):
    if event == "/jax/core/compile/backend_compile_duration":
        COMPILES.append(duration_secs)


jax.monitoring.register_event_duration_secs_listener(_count_compiles)


@pytest.fixture(scope="module")
def problems():
    """Two problems of one shape: the example with its obstacles out of the way, warm-started on
    the straight line (feasible); the example moving at the start, cold (x0 masked off)."""
    example, _, _ = plan_cmd.load_problem(EXAMPLE, ROBOT)
    fc, st = example.forecast, example.static
    away = jnp.asarray([0.0, 0.0, 5.0])
    clear = dataclasses.replace(example, forecast=dataclasses.replace(fc, means=fc.means + away),
                                static=dataclasses.replace(st, a=st.a + away, b=st.b + away))
    moving = dataclasses.replace(example, qd0=jnp.asarray([0.2, -0.1, 0.1, 0.0, 0.1, 0.0]),
                                 qdd0=jnp.asarray([0.5, 0.0, -0.3, 0.0, 0.0, 0.2]))
    x0 = np.stack([pl.straight_line_x(p)[None] for p in (clear, moving)])
    return [clear, moving], jnp.asarray(x0), jnp.asarray([[True], [False]])


def _hand(key, problem, x0, x0_valid):
    """What solve does, written out: moo.Problem around evaluate, run, choose, decode."""
    mp = moo.Problem(fn=lambda x, p: pl.evaluate(p, x), lower=problem.lower, upper=problem.upper,
                     num_objectives=3, data=problem)
    state, _ = moo.r2smmopso.run(key, mp, moo.r2smmopso.Params(), x0=x0, x0_valid=x0_valid, **SIZES)
    X, F, valid = moo.archive(state)
    V = state.archive.violation
    i, feasible = pl.choose(F, V, valid)
    return pl.Solution(pl.decode(problem, X[i]), X[i], F[i], feasible, (X, F, V, valid))


@pytest.fixture(scope="module")
def looped(problems):
    """``solve_jit`` on each problem alone, and the number of XLA compiles after each call."""
    probs, x0, v0 = problems
    args = [(KEYS[j], problem, x0[j], v0[j]) for j, problem in enumerate(probs)]  # sliced first
    sols, compiles = [], []
    for key, problem, x, v in args:
        sols.append(jax.block_until_ready(pl.solve_jit(key, problem, x0=x, x0_valid=v, **SOLVE)))
        compiles.append(len(COMPILES))
    return sols, compiles


@pytest.fixture(scope="module")
def batched(problems):
    """One compile: vmap over (key, problem, x0) of solve, the hand wiring and evaluate_full."""
    probs, x0, v0 = problems
    batch = pl.stack_problems(probs)

    def one(key, problem, x0, x0_valid):
        sol = pl.solve(key, problem, x0=x0, x0_valid=x0_valid, **SOLVE)
        return sol, _hand(key, problem, x0, x0_valid), pl.evaluate_full(problem, sol.x)

    return jax.jit(jax.vmap(one, in_axes=(0, pl.problem_axes(batch), 0, 0)))(KEYS, batch, x0, v0)


def _leaves(tree):
    return [np.asarray(a) for a in jax.tree_util.tree_leaves(tree)]


@pytest.mark.slow  # the looped fixture's own compiles (~1 min): not in the CI command
def test_solve_jit_does_not_compile_again_for_a_new_key(looped):
    sols, compiles = looped
    assert compiles[1] == compiles[0] > 0
    assert sols[0].archive[0].shape == (6, 15) and sols[0].plan.coeffs.shape == (3, 6, 6)


def test_solve_is_the_hand_wiring(batched):
    sols, hand, _ = batched
    for a, b in zip(_leaves(sols), _leaves(hand)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow  # shares the looped fixture
def test_vmap_over_keys_and_problems_is_the_loop(batched, looped):
    sols = batched[0]
    for j, alone in enumerate(looped[0]):
        for a, b in zip(_leaves(jax.tree_util.tree_map(lambda v: v[j], sols)), _leaves(alone)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_plan_starts_at_the_state_and_ends_at_rest_at_the_goal(batched, problems):
    for j, problem in enumerate(problems[0]):
        plan = jax.tree_util.tree_map(lambda v: v[j], batched[0].plan)
        q, qd, qdd, _ = tr.sample(plan, jnp.asarray([0.0, float(plan.duration)]))
        for got, want in ((q[0], problem.q0), (qd[0], problem.qd0), (qdd[0], problem.qdd0),
                          (q[1], problem.qg), (qd[1], np.zeros(6)), (qdd[1], np.zeros(6))):
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-9)


def test_feasible_flag_is_a_zero_violation(batched):
    sols, _, evs = batched
    np.testing.assert_array_equal(np.asarray(sols.feasible), np.asarray(evs.violation) <= 0.0)
    np.testing.assert_allclose(sols.F, evs.F, rtol=1e-12)
    assert bool(sols.feasible[0])  # warm-started on a feasible line: the choice is feasible


@pytest.mark.parametrize("kwargs, match", [
    (dict(optimizer="pso"), "optimizer must be one of"),
    (dict(num_particles=0), "num_particles must be an int >= 1"),
    (dict(archive_size=2.5), "archive_size must be an int >= 1"),
    (dict(num_iterations=-1), "num_iterations must be an int >= 0"),
    (dict(optimizer="nsga2", params=moo.r2smmopso.Params()), "params must be a jaxplan.moo.nsga2.Params"),
    (dict(weights=(1.0, 1.0)), r"weights must have shape \(3,\)"),
])
def test_bad_arguments_raise_before_tracing(problems, kwargs, match):
    args = {**SIZES, **kwargs}
    for fn in (pl.solve, pl.solve_jit):
        with pytest.raises(ValueError, match=match):
            fn(jax.random.PRNGKey(0), problems[0][0], **args)


# --- jaxplan plan ------------------------------------------------------------------------------

def test_plan_command_writes_the_plan_of_its_x(tmp_path, looped):  # after looped: its compile
    out = tmp_path / "plan.json"
    argv = ["plan", "--problem", str(EXAMPLE), "--out", str(out), "--particles", "6",
            "--archive", "6", "--iterations", "2"]
    assert cli.main(argv) == 0
    got = json.loads(out.read_text())
    problem, _, _ = plan_cmd.load_problem(EXAMPLE, ROBOT)
    x = np.asarray(got["x"])
    ev = jax.jit(pl.evaluate_full)(problem, x)
    F = [got["objectives"][k]["value"] for k in ("S1", "S2", "S3")]
    np.testing.assert_allclose(F, ev.F, rtol=1e-12)
    assert got["feasible"] == bool(ev.violation <= 0.0)
    np.testing.assert_allclose(got["violation"]["total"], ev.violation, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got["violation"]["velocity"], ev.kinds.velocity, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got["min_clearance_m"], ev.min_clearance, rtol=1e-12)
    plan = pl.decode(problem, x)
    segs = got["plan"]["segments"]
    np.testing.assert_allclose([s["coefficients"] for s in segs], plan.coeffs, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([s["duration_s"] for s in segs], plan.durations, rtol=1e-15)
    assert got["problem"] == json.loads(EXAMPLE.read_text())
    assert set(got["provenance"]) >= {"config", "seed", "versions", "git_commit"}


@pytest.mark.parametrize("change, message", [
    ({"q_start": [0.0] * 5}, "problem.q_start must be a list of 6 numbers (rad)"),
    ({"q_goal": [0.0, 0.0, 2.0, 0.0, 0.0, 0.0]}, "problem.q_goal[2] = 2 rad is outside"),
    ({"obstacles": [{"center": [0.3, 0.0, 0.3], "radius": -0.1}]},
     "problem.obstacles[0].radius = -0.1 m: must be >= 0"),
    ({"params": {"margin": 0.02, "speed": 1.0}}, "problem.params: unknown key 'speed'"),
    ({"qd0": [0.0, float("nan"), 0.0, 0.0, 0.0, 0.0]}, "problem.qd0 = [0.0, nan"),
])
def test_plan_command_rejects_bad_input_in_one_line(tmp_path, capsys, change, message):
    data = {**json.loads(EXAMPLE.read_text()), **change}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    code = cli.main(["plan", "--problem", str(path), "--out", str(tmp_path / "p.json")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "p.json").exists()
