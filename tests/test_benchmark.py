"""The rare-event benchmark: its spec, equal budgets, the ranking rule and the report end to end.

``benchmarks/rare-events.toml`` is the benchmark; ``offer.studies.benchmark`` writes its report.
"""

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from offer.cli import main
from offer.core.algorithm import algorithms
from offer.core.learner import episodes_per_iteration
from offer.errors import InputError
from offer.experiment.sweep.local import cell_configs, load_spec, split_entry
from offer.studies.benchmark import (
    Method,
    at_steps,
    difference,
    equal_steps,
    ranking,
    steps_text,
    steps_to,
)
from offer.studies.benchmark_tables import _floats, _read_floats
from offer.tasks.loading import load_task

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "benchmarks" / "rare-events.toml"


def test_the_benchmark_spec_parses_with_equal_episode_budgets(monkeypatch):
    monkeypatch.chdir(ROOT)  # the example task is named relative to the repository
    spec = load_spec(SPEC)
    assert len(spec.tasks) == 9 and "examples/cartpole_wind.py:make_task" in spec.tasks
    assert {split_entry(a)[0] for a in spec.algos} == set(algorithms())
    assert "offer+robust" in spec.algos and spec.runs == 48 and spec.seeds == (0,)
    assert spec.budget == "episodes" and set(spec.thresholds) == set(spec.tasks)
    # each task: the six, then OFFER robust, each under the paper's learner, PGPE and PPO
    assert len(spec.cells()) == 6 * len(spec.tasks)
    budgets = {task: load_task(task).defaults.episodes for task in spec.tasks}
    for cell in spec.cells():
        configs = cell_configs(spec, cell)
        default = budgets[cell.task]
        assert {c.episodes * episodes_per_iteration(c) for c in configs} == {default}, cell.name
        assert {c.eval_every * episodes_per_iteration(c) for c in configs} == {500}, cell.name
        robust = cell.params.get("preset") == "robust"
        assert sorted(c.algo for c in configs) == (["offer"] if robust else sorted(algorithms()))
        if robust:
            assert (configs[0].defensive, configs[0].trust_ratio) == (0.1, 3.0)
        learner = cell.params.get("learner", "paper")
        assert {c.learner for c in configs} == {learner}
        if learner != "paper":  # 50 pairs or episodes per iteration, EPOpt's batch too
            assert {c.batch_size for c in configs} == {50}


def test_the_ppo_tasks_spec_pairs_each_task_s_learners_at_equal_episodes(monkeypatch):
    """benchmarks/ppo-tasks.toml (docs/ppo/README.md): offer and pg under the paper's learner
    and PPO, every task at its 10,000 episodes (PPO: 200 iterations of 50), a threshold each."""
    monkeypatch.chdir(ROOT)
    spec = load_spec(ROOT / "benchmarks" / "ppo-tasks.toml")
    assert spec.algos == ("offer", "pg") and set(spec.thresholds) == set(spec.tasks)
    assert len(spec.cells()) == 2 * len(spec.tasks) == 8
    for cell in spec.cells():
        configs = cell_configs(spec, cell)
        learner = cell.params.get("learner", "paper")
        assert {c.learner for c in configs} == {learner}, cell.name
        assert {c.episodes * episodes_per_iteration(c) for c in configs} == {10_000}, cell.name
        assert {episodes_per_iteration(c) for c in configs} == {50 if learner == "ppo" else 1}


def test_the_ppo_cartpole_levers_spec_varies_the_step_and_the_discount_alone(monkeypatch):
    """benchmarks/ppo-cartpole-levers.toml (docs/ppo/README.md): offer and pg under PPO on both
    cartpoles at their 10,000 episodes, four steps at gamma = 1 and two at 0.99, seed 1."""
    monkeypatch.chdir(ROOT)
    spec = load_spec(ROOT / "benchmarks" / "ppo-cartpole-levers.toml")
    assert spec.algos == ("offer", "pg") and spec.seeds == (1,) and len(spec.tasks) == 2
    points = set()
    for cell in spec.cells():
        configs = cell_configs(spec, cell)
        assert {c.learner for c in configs} == {"ppo"}, cell.name
        assert {c.episodes * episodes_per_iteration(c) for c in configs} == {10_000}, cell.name
        (point,) = {(c.adam_lr, c.gamma) for c in configs}
        points.add(point)
    assert points == {
        (3e-4, 1.0),
        (3e-3, 1.0),
        (1e-2, 1.0),
        (3e-2, 1.0),
        (3e-3, 0.99),
        (3e-2, 0.99),
    }


def test_the_ranking_rule_on_paired_runs_in_closed_form():
    keys = [(0, r) for r in range(4)]
    best = np.array([10.0, 20.0, 30.0, 40.0])
    # d = (0, 2, 0, 2): mean 1, s.d. 2/sqrt(3), s.e. 1/sqrt(3) = 0.577: 1 <= 2 x 0.577, within
    near = best + np.array([0.0, 2.0, 0.0, 2.0])
    # d = (1, 1, 1, 0): mean 0.75, s.d. 0.5, s.e. 0.25: 0.75 > 2 x 0.25, not within
    far = best + np.array([1.0, 1.0, 1.0, 0.0])
    ranks = ranking({"a": best, "b": near, "c": far}, {"a": keys, "b": keys, "c": keys})
    assert ranks["a"].best and ranks["a"].within and ranks["a"].diff == 0.0
    assert ranks["b"].diff == pytest.approx(1.0) and ranks["b"].se == pytest.approx(3**-0.5)
    assert ranks["b"].within and ranks["b"].paired
    assert ranks["c"].diff == pytest.approx(0.75) and ranks["c"].se == pytest.approx(0.25)
    assert ranks["c"].within is False
    # unpaired (the spread of the runs themselves counts): s.e. sqrt(se_a^2 + se_c^2) = 18.3
    others = [(1, r) for r in range(4)]
    unpaired = ranking({"a": best, "c": far}, {"a": keys, "c": others})
    se = math.hypot(np.std(best, ddof=1) / 2, np.std(far, ddof=1) / 2)
    assert unpaired["c"].se == pytest.approx(se) and unpaired["c"].within
    assert not unpaired["c"].paired
    assert difference(best, far, paired=False) == pytest.approx((0.75, se))


def test_one_run_has_no_standard_error_to_rank_by():
    ranks = ranking({"a": np.array([1.0]), "b": np.array([2.0])}, {"a": [(0, 0)], "b": [(0, 0)]})
    assert ranks["a"].best and ranks["b"].within is None


def test_steps_to_a_threshold_are_the_first_point_at_or_below_it():
    penalty = np.array([[9.0, 5.0, 3.0, 4.0], [9.0, 8.0, 7.0, 6.0], [2.0, 9.0, 9.0, 9.0]])
    steps = np.array([[0, 100, 250, 400], [0, 90, 200, 310], [0, 120, 260, 380]])
    found = steps_to(penalty, steps, threshold=5.0)
    assert found.tolist() == [100.0, math.inf, 0.0]
    assert [steps_text(x) for x in (1_234_567.0, 45_600.0, 789.0, math.inf)] == [
        "1.23 M",
        "45.6 k",
        "789",
        "never",
    ]


def test_a_directory_that_is_no_sweep_gets_one_line_and_exit_2(tmp_path, capsys):
    assert main(["benchmark", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a sweep's directory" in err[0]


def _toml(table: dict, prefix: str = "") -> str:
    """A spec's tables back as TOML (values in JSON's spelling, which TOML reads the same)."""
    lines = [
        f"{json.dumps(k)} = {json.dumps(v)}" for k, v in table.items() if not isinstance(v, dict)
    ]
    for key, sub in table.items():
        if isinstance(sub, dict):
            lines += [f"[{prefix}{key}]", _toml(sub, f"{prefix}{key}.")]
        if isinstance(sub, list) and sub and all(isinstance(t, dict) for t in sub):
            lines = [line for line in lines if not line.startswith(f"{json.dumps(key)} =")]
            lines += [part for t in sub for part in (f"[[{prefix}{key}]]", _toml(t))]
    return "\n".join(lines)


TINY_TASKS = ["mountain-car-unaliased", "robot-arm"]
FOUR = ("offer", "pg", "epopt", "offer+robust")  # the paper's pair, a peer, the robust preset


@pytest.mark.parametrize(
    ("tasks", "algos", "learners"),
    [  # the slow suite: one task's sections with four of the seven methods under the paper's
        # learner and PGPE (each method and learner is its own training; 72 of them cost ten
        # minutes); -m full: two tasks, every method under all three learners
        pytest.param(
            TINY_TASKS[1:], FOUR, ("pgpe",), marks=pytest.mark.slow, id="one-task-four-methods"
        ),
        pytest.param(TINY_TASKS, None, ("pgpe", "ppo"), marks=pytest.mark.full, id="two-tasks"),
    ],
)
def test_the_benchmark_runs_end_to_end_at_a_tiny_budget(tmp_path, capsys, tasks, algos, learners):
    spec = tomllib.loads(SPEC.read_text())
    spec["tasks"], spec["runs"] = tasks, 2
    if algos is not None:
        spec["algos"] = [a for a in spec["algos"] if a in algos]
    spec["config"] = {"episodes": 40, "eval_every": 20, "eval_episodes": 2}
    assert spec["cells"] == [{"learner": "pgpe"}, {"learner": "ppo"}]
    # 10 draws per iteration (EPOpt keeps 1 in 10): 20 episodes under PGPE, 10 under PPO
    spec["cells"] = [{"learner": lr, "batch_size": 10} for lr in learners]
    spec["thresholds"] = {t: v for t, v in spec["thresholds"].items() if t in tasks}
    path = tmp_path / "tiny.toml"
    path.write_text(_toml(spec))
    # in two parts, as across sessions: the learners' cells, then the paper's in another sweep
    part, out, report_dir = tmp_path / "part", tmp_path / "sweep", tmp_path / "report"
    assert main(["sweep", str(path), "--out", str(part), "--cells", "*learner=p*"]) == 0
    paper = [f"{t}--{p}seed=0" for t in tasks for p in ("", "preset=robust--")]
    assert main(["sweep", str(path), "--out", str(out), "--cells", *paper]) == 0
    assert main(["benchmark", str(part), "--out", str(tmp_path / "tables")]) == 0
    left_out = f"{2 * len(tasks)} cell(s) not done, left out"  # the paper's cells, robust too
    assert left_out in (tmp_path / "tables" / "report.md").read_text()
    assert main(["benchmark", str(tmp_path / "tables"), str(out), "--out", str(report_dir)]) == 0
    methods = spec["algos"] + [f"{a}+{lr}" for lr in learners for a in spec["algos"]]
    # equal budgets, from the results: episodes per run = iterations x batch_size, per task
    for task in tasks:
        per_run = {}
        for cell in [*out.glob(f"{task}--*"), *part.glob(f"{task}--*")]:
            for c in json.loads((cell / "config.json").read_text())["configs"]:
                spread = 2 if c["learner"] == "pgpe" else 1  # a pair per draw
                per_run[(cell.name, c["algo"])] = c["episodes"] * c["batch_size"] * spread
        assert len(per_run) == len(methods) and set(per_run.values()) == {40}, per_run
        assert per_run[(f"{task}--seed=0", "epopt")] == 40
        assert per_run[(f"{task}--batch_size=10--learner=pgpe--preset=robust--seed=0", "offer")]
    text = (report_dir / "report.md").read_text()
    assert "| task | best: expected penalty | within 2 s.e. | best: CVaR_0.1 |" in text
    assert "| best at equal env steps | within 2 s.e. |" in text
    assert "A reduced budget" in text and "Equal budgets" in text
    for task in tasks:
        assert f"## {task}" in text and (report_dir / f"{task}.png").stat().st_size > 10_000
        section = text.split(f"## {task}")[1].split("\n## ")[0]
        for method in methods:
            assert sum(line.startswith(f"| {method} |") for line in section.splitlines()) == 3
        assert "| CVaR_0.1 |" in section and "| expected penalty − best |" in section
        assert "At equal environment steps: " in section
    assert '"robot-arm" = 20' in text  # the spec, and the arm's threshold from it
    assert "Threshold: an evaluated penalty of 20 or less (the spec's [thresholds])" in text
    with open(report_dir / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(tasks) * len(methods) * 2
    # the final penalties are the runs' own last evaluations: summary.json's means
    summary = json.loads((out / "robot-arm--seed=0" / "summary.json").read_text())
    for algo, s in summary.items():
        mine = [
            float(r["penalty"]) for r in rows if r["task"] == "robot-arm" and r["method"] == algo
        ]
        assert np.mean(mine) == pytest.approx(s["penalty"]["mean"], rel=1e-5)
    for r in rows:  # CVaR_0.1 is a mean over the worst tenth: never below the mean
        assert math.isfinite(float(r["cvar_0.1"]))
        assert float(r["cvar_0.1"]) >= float(r["penalty"]) * (1 - 1e-6)

    # the tables are what the report is made from: read back, the same report byte for byte;
    # and the report from the two sweeps themselves is the one made through part's tables
    tables = ["report.md", "runs.csv", "curves.csv", "benchmark.json"]
    for again in (["benchmark", str(report_dir)], ["benchmark", str(part), str(out)]):
        assert main([*again, "--out", str(tmp_path / "again")]) == 0
        for name in tables:
            assert (tmp_path / "again" / name).read_text() == (report_dir / name).read_text()
    capsys.readouterr()
    # a report's directory keeps its cells: overwriting it from fewer sources is refused, and
    # a cell in two sources is too
    assert main(["benchmark", str(out), "--out", str(report_dir)]) == 2
    lost = 2 * len(learners) * len(tasks)  # the learners' cells, faithful and robust
    assert f"holds a benchmark with {lost} cell(s) that none of the sources has" in (
        capsys.readouterr().err
    )
    assert main(["benchmark", str(report_dir), str(out), "--out", str(tmp_path / "x")]) == 2
    assert "is done in both" in capsys.readouterr().err


def test_equal_steps_is_the_fewest_final_steps_and_each_run_is_read_at_its_last_point_below():
    penalty = np.array([[9.0, 7.0, 5.0, 3.0], [8.0, 6.0, 4.0, 2.0]])
    steps = np.array([[0.0, 10.0, 20.0, 30.0], [0.0, 5.0, 50.0, 60.0]])
    np.testing.assert_array_equal(at_steps(penalty, steps, 20.0), [5.0, 6.0])  # 20 <= 20; 5
    np.testing.assert_array_equal(at_steps(penalty, steps, 4.9), [9.0, 8.0])  # the start
    np.testing.assert_array_equal(at_steps(penalty, steps, 1e9), [3.0, 2.0])  # the end
    a, b = Method("t", "t", "a"), Method("t", "t", "b")
    a.curve_steps = list(steps)
    b.curve_steps = [np.array([0.0, 7.0, 25.0, 26.0])]
    assert equal_steps([a, b]) == 26.0  # b's only run ends first; a's runs end at 30 and 60


@given(st.lists(st.floats(width=32), min_size=1, max_size=8), st.booleans())
def test_curves_csv_keeps_every_value_exact(values, widen):
    """A curve's values (a record's float32s, or float64s where a task gives them) come back
    from curves.csv's text as the same float64 numbers, nan, inf and -0.0 included."""
    x = np.asarray(values, dtype=float)
    if widen:  # float64 values that are no float32
        x = x * (1 + 2.0**-40)
    text, kind = _floats(x)
    assert kind == ("float32" if np.all((x.astype(np.float32) == x) | np.isnan(x)) else "float64")
    back = _read_floats(text, kind)
    np.testing.assert_array_equal(back, x)
    assert np.array_equal(np.signbit(back), np.signbit(x))


def _source(seed: int, runs: int = 2, eval_episodes: int | None = None, spec_runs: int = 2):
    """A one-cell, one-method Source of seed ``seed`` (synthetic values: seed x 10 + run)."""
    from offer.experiment.sweep.local import parse_spec
    from offer.studies.benchmark_tables import Source

    text = f'tasks = ["robot-arm"]\nalgos = ["offer"]\nruns = {spec_runs}\nseeds = [0, 1]\n'
    m = Method("robot-arm", "robot-arm", "offer", default_episodes=10_000, eval_episodes=100)
    m.keys = [(seed, r) for r in range(runs)]
    m.penalty = [10.0 * seed + r for r in range(runs)]
    m.cvar = [20.0 * seed + r for r in range(runs)]
    m.columns = {"penalty_none": list(m.penalty)}
    m.env_steps = [1000.0 + r for r in range(runs)]
    m.curve_steps = [np.array([0.0, 1000.0 + r]) for r in range(runs)]
    m.curve_penalty = [np.array([70.0, m.penalty[r]]) for r in range(runs)]
    m.episodes, m.wall_s = {10_000}, 1.5 + seed
    cell = f"robot-arm--seed={seed}"
    cells = {cell: {"task": "robot-arm", "seed": seed, "params": {}, "status": "done"}}
    return Source(
        parse_spec(tomllib.loads(text)), text, cells, [m], eval_episodes, [], [f"s{seed}"]
    )


def test_merging_joins_a_method_s_seeds_and_refuses_sources_that_do_not_belong_together():
    from offer.studies.benchmark_tables import BenchmarkError, merge

    joined = merge([_source(0), _source(1)], ["a", "b"])
    (m,) = joined.methods
    assert m.keys == [(0, 0), (0, 1), (1, 0), (1, 1)] and m.penalty == [0.0, 1.0, 10.0, 11.0]
    assert m.columns["penalty_none"] == m.penalty and m.cvar == [0.0, 1.0, 20.0, 21.0]
    assert len(m.curve_penalty) == 4 and m.wall_s == 1.5 + 2.5
    assert joined.done() == {"robot-arm--seed=0", "robot-arm--seed=1"}
    assert joined.sweeps == ["s0", "s1"]
    with pytest.raises(BenchmarkError, match="cell robot-arm--seed=0 is done in both a and b"):
        merge([_source(0), _source(0)], ["a", "b"])
    with pytest.raises(BenchmarkError, match="b and a come from different sweep specs"):
        merge([_source(0), _source(1, spec_runs=3)], ["a", "b"])
    with pytest.raises(BenchmarkError, match="evaluated the final policies differently"):
        merge([_source(0), _source(1, eval_episodes=50)], ["a", "b"])


def test_the_tables_read_back_as_the_source_they_were_written_from(tmp_path):
    from offer.studies.benchmark import _csv_rows
    from offer.studies.benchmark_tables import merge, read_tables, write_tables

    source = merge([_source(0), _source(1)], ["a", "b"])
    (m,) = source.methods
    m.curve_penalty[0] = np.array([70.0, 0.1])  # a float64 that is no float32, in one run
    m.penalty[1] = math.inf  # a crashed run's penalty
    reach = {"offer": np.array([1000.0, np.inf, 500.0, 1001.0])}
    write_tables(tmp_path, source, list(_csv_rows("robot-arm", source.methods, reach, 20.0)))
    back = read_tables(tmp_path)
    assert (back.spec, back.text, back.cells) == (source.spec, source.text, source.cells)
    assert (back.eval_episodes, back.versions, back.sweeps) == (None, [], ["s0", "s1"])
    (b,) = back.methods
    for name in ("task", "name", "method", "keys", "penalty", "columns", "cvar", "env_steps"):
        assert getattr(b, name) == getattr(m, name), name
    for name in ("episodes", "default_episodes", "wall_s", "eval_episodes"):
        assert getattr(b, name) == getattr(m, name), name
    curves = zip(b.curve_penalty + b.curve_steps, m.curve_penalty + m.curve_steps, strict=True)
    for got, want in curves:
        np.testing.assert_array_equal(got, want)
    (tmp_path / "curves.csv").write_text("task,method,seed,run,env_steps,penalty\n")
    with pytest.raises(InputError, match="runs.csv and curves.csv hold different runs"):
        read_tables(tmp_path)
