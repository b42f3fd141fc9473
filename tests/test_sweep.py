"""``offer sweep`` and ``offer compare``: specs, the local backend, resume and the report.

The Ray backend's tests are in ``test_sweep_ray.py`` (``-m ray``)."""

import csv
import json
import shutil

import pytest

from offer.cli import main
from offer.experiment.stats import fmt, fmt_like
from offer.experiment.sweep.local import Index, SweepStopped, parse_spec, prepare, run_local
from testkit.sweeps import TINY


def rows_without_timing(path):
    """compare.csv's rows without the columns that differ between runs (time, location)."""
    with open(path) as f:
        return [
            {k: v for k, v in row.items() if k not in ("wall_s", "path")}
            for row in csv.DictReader(f)
        ]


@pytest.mark.parametrize(
    "text, message",
    [
        ('tasks = ["robot-arm"]\nspeed = 3', "unknown sweep key(s) speed"),
        ('tasks = ["robot-arm"]\n[grid]\nalhpa = [0.1]', "unknown Config field(s) alhpa"),
        ('tasks = ["robot-arm"]\n[grid]', "[grid] is empty"),
        ('tasks = ["robot-arm"]\n[grid]\nalpha = []', "alpha must be a non-empty list"),
        ('tasks = ["robot-arm"]\n[grid]\nalpha = ["fast"]', "alpha = 'fast' is not a number"),
        ('tasks = ["robot-arm"]\n[grid]\nalpha = [-0.1]', "alpha must be > 0"),
        ('tasks = ["robot-arm"]\n[config]\nepisodes = 2.5', "episodes = 2.5 is not an integer"),
        ('tasks = ["robot-arm"]\n[config]\nalgo = "pg"', "unknown Config field(s) algo"),
        ('tasks = ["robot-arm"]\nruns = 0', "runs must be an integer >= 1"),
        ('tasks = ["robot-arm"]\nseeds = "0"', "seeds must be a non-empty list of integers"),
        ('tasks = ["robot-arm"]\nalgos = ["ppo"]', "algos must be a non-empty list"),
        ('tasks = ["no-such-task"]', "task 'no-such-task': unknown task"),
        ("tasks = []", "tasks must be a non-empty list"),
        ('tasks = ["robot-arm"', "is not valid TOML"),
        (
            'tasks = ["robot-arm"]\n[config]\nq_min = 0.3\n[grid]\nproposal_init = [0.2, 0.6]',
            "proposal_init must be a probability in [q_min, 1 - q_min]",
        ),
        (
            'tasks = ["robot-arm"]\n[config]\npolicy = "cnn"',
            "policy = 'cnn'; choose from linear, mlp, residual",
        ),
        ('tasks = ["robot-arm"]\n[grid]\nhidden = [[0]]', "hidden = [0] is not a list of widths"),
        (
            'tasks = ["mountain-car-unaliased"]\n[config]\npolicy = "residual"',
            "a linear Gaussian controller",
        ),
        (
            'tasks = ["robot-arm"]\n[config]\nhidden = [8]',
            "hidden applies to an MLP or residual policy",
        ),
    ],
)
def test_a_bad_spec_gets_one_line_and_exit_2(tmp_path, capsys, text, message):
    spec = tmp_path / "sweep.toml"
    spec.write_text(text)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out").exists()  # nothing ran, nothing was written


def test_the_grid_is_a_cartesian_product_named_from_its_parameters():
    spec = parse_spec(
        {
            "tasks": ["a", "b"],
            "seeds": [0, 1, 2],
            "grid": {"alpha": [0.03, 0.1], "proposal_lr": [0.02]},
            "cells": [{"alpha": 0.5, "critic": "ac"}],
        }
    )
    cells = spec.cells()
    assert len(cells) == 2 * 3 * 3
    assert cells[0].name == "a--alpha=0.03--proposal_lr=0.02--seed=0"
    assert {c.name for c in cells if c.params.get("critic")} == {
        f"{t}--alpha=0.5--critic=ac--seed={s}" for t in "ab" for s in range(3)
    }
    files = parse_spec({"tasks": ["exp/v1/tasks.py:make", "exp/v2/tasks.py:make"]}).cells()
    assert len({c.name for c in files}) == 2 and files[0].name.startswith("tasks.make-")


def test_another_sweeps_directory_is_refused(tmp_path, capsys):
    spec = tmp_path / "sweep.toml"
    spec.write_text(TINY)
    prepare(spec, tmp_path / "out")
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("seeds = [0, 1]", "seeds = [5]"))
    assert main(["sweep", str(other), "--out", str(tmp_path / "out")]) == 2
    assert "holds another sweep" in capsys.readouterr().err
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "curves.csv").write_text("mine")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "results")]) == 2
    assert "holds no sweep" in capsys.readouterr().err


def test_cells_chosen_by_a_pattern_that_matches_none_get_one_line_and_exit_2(tmp_path, capsys):
    spec = tmp_path / "sweep.toml"
    spec.write_text(TINY)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--cells", "*seed=0", "robot-arm*"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--cells robot-arm* matches none of the cells" in err[0], err
    assert "mountain-car-unaliased--alpha=0.03--seed=0" in err[0]  # the names to choose from
    assert not out.exists()


@pytest.mark.slow
def test_a_local_sweep_resumes_with_only_the_rest_and_the_same_report(tmp_path, capsys):
    """An uninterrupted 4-cell sweep, and one stopped after two cells then run again: the
    second run trains only the last two (the first two keep their timestamps), and the two
    reports are the same; a cell that fails is recorded and the exit status counts it."""
    spec_path = tmp_path / "sweep.toml"
    spec_path.write_text(TINY)
    assert main(["sweep", str(spec_path), "--out", str(tmp_path / "whole")]) == 0
    assert main(["compare", str(tmp_path / "whole")]) == 0
    whole = rows_without_timing(tmp_path / "whole" / "compare.csv")
    assert len(whole) == 8 and {r["alpha"] for r in whole} == {"0.03", "0.05"}

    # run in two parts by name (--cells) into one directory: the same report
    parts = str(tmp_path / "by-name")
    assert main(["sweep", str(spec_path), "--out", parts, "--cells", "*alpha=0.03*"]) == 0
    status = json.loads((tmp_path / "by-name" / "sweep.json").read_text())["cells"]
    assert sorted(r["status"] for r in status.values()) == ["done", "done", "pending", "pending"]
    assert all(("alpha=0.03" in n) == (r["status"] == "done") for n, r in status.items())
    assert main(["sweep", str(spec_path), "--out", parts, "--cells", "*alpha=0.05--seed=?"]) == 0
    assert main(["compare", parts]) == 0
    assert rows_without_timing(tmp_path / "by-name" / "compare.csv") == whole

    spec, out, index = prepare(spec_path, tmp_path / "parts")
    finished = []
    with pytest.raises(SweepStopped, match="after 2 of 4 cells"):
        run_local(spec, out, index, finished.append, stop=lambda: len(finished) >= 4)
    first = json.loads((out / "sweep.json").read_text())["cells"]
    assert [r["status"] for r in first.values()] == ["done", "done", "pending", "pending"]
    spec, out, index = prepare(spec_path, out)
    log: list[str] = []
    assert run_local(spec, out, index, log.append, stop=lambda: False) == 0
    assert (
        sum("skipped" in line for line in log) == 2 and sum("running" in line for line in log) == 2
    )
    second = json.loads((out / "sweep.json").read_text())["cells"]
    for name in list(first)[:2]:
        assert second[name]["finished"] == first[name]["finished"]
    assert main(["compare", str(out)]) == 0
    assert rows_without_timing(out / "compare.csv") == whole

    # a done cell whose directory was deleted, and one whose curves were damaged, are not taken
    # as done: both are computed again (to the same numbers), the others skipped
    cells = list(first)
    shutil.rmtree(out / cells[0])
    with open(out / cells[1] / "curves.csv", "r+b") as fh:
        fh.truncate(100)
    assert main(["compare", str(out)]) == 2
    assert "run the sweep again" in capsys.readouterr().err
    spec, out, index = prepare(spec_path, out)
    log.clear()
    assert run_local(spec, out, index, log.append, stop=lambda: False) == 0
    again = [line for line in log if "running again" in line]
    assert len(again) == 2 and sum("skipped" in line for line in log) == 2
    assert "missing" in again[0] and "curves.csv" in again[1]
    assert main(["compare", str(out)]) == 0
    assert rows_without_timing(out / "compare.csv") == whole

    # stopped inside the first cell (after its first chunk): that cell resumes from its
    # checkpoint and the report is the uninterrupted one's
    from offer.experiment.run import Interrupted

    spec, out, index = prepare(spec_path, tmp_path / "mid")
    calls: list[int] = []

    def stop_mid() -> bool:  # asked before the cell, then after each chunk
        calls.append(1)
        return len(calls) >= 2

    with pytest.raises(Interrupted):
        run_local(spec, out, index, log.append, stop_mid)
    first_cell = spec.cells()[0].name
    assert json.loads((out / "sweep.json").read_text())["cells"][first_cell]["status"] == (
        "interrupted"
    )
    spec, out, index = prepare(spec_path, out)
    assert run_local(spec, out, index, log.append, stop=lambda: False) == 0
    assert json.loads((out / "sweep.json").read_text())["cells"][first_cell]["resumed"] is True
    assert main(["compare", str(out)]) == 0
    assert rows_without_timing(out / "compare.csv") == whole

    broken = tmp_path / "broken.toml"
    broken.write_text(TINY.replace("[grid]\nalpha = [0.03, 0.05]", "[grid]\nalpha = [0.05]"))
    capsys.readouterr()
    (tmp_path / "fail").mkdir()
    (tmp_path / "fail" / "sweep.toml").write_text(broken.read_text())
    blocker = tmp_path / "fail" / "mountain-car-unaliased--alpha=0.05--seed=0"
    blocker.write_text("a file where the cell's directory should be")
    assert main(["sweep", str(broken), "--out", str(tmp_path / "fail")]) == 11  # 10 + 1 failed
    cells = json.loads((tmp_path / "fail" / "sweep.json").read_text())["cells"]
    assert cells[blocker.name]["status"] == "failed" and cells[blocker.name]["error"]
    assert cells["mountain-car-unaliased--alpha=0.05--seed=1"]["status"] == "done"
    assert "1 of 2 cells done; 1 failed" in capsys.readouterr().out


@pytest.mark.slow
def test_compare_reads_plain_results_directories(tmp_path, capsys):
    fast = ["--runs", "2", "--episodes", "10", "--eval-every", "5", "--eval-episodes", "2"]
    for name, alpha in (("a", "0.03"), ("b", "0.1")):
        out = str(tmp_path / name)
        assert (
            main(["run", "mountain-car-aliased", *fast, "--set", f"alpha={alpha}", "--out", out])
            == 0
        )
    assert (
        main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "c")])
        == 0
    )
    rows = rows_without_timing(tmp_path / "c" / "compare.csv")
    assert sorted((r["cell"], r["algo"]) for r in rows) == [
        ("a", "offer"),
        ("a", "pg"),
        ("b", "offer"),
        ("b", "pg"),
    ]
    penalties = [float(r["penalty_mean"]) for r in rows]
    assert penalties == sorted(penalties)  # sorted within the task
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    row = next(r for r in rows if r["cell"] == "a" and r["algo"] == "pg")
    assert float(row["penalty_mean"]) == pytest.approx(summary["pg"]["penalty"]["mean"])
    assert float(row["penalty_median"]) == pytest.approx(summary["pg"]["penalty"]["median"])
    table = (tmp_path / "c" / "compare.md").read_text()
    pg = summary["pg"]["penalty"]  # the median rounded as fmt rounds the mean beside it
    assert f"{fmt(pg['mean'], pg['se'])} (median {fmt_like(pg['median'], pg['se'])})" in table
    assert (tmp_path / "c" / "compare.png").stat().st_size > 10_000
    assert main(["compare", str(tmp_path / "nothing")]) == 2
    assert "holds neither results" in capsys.readouterr().err


def test_the_index_keeps_finished_cells_across_runs(tmp_path):
    spec = parse_spec({"tasks": ["x"], "grid": {"alpha": [0.1, 0.2]}})
    index = Index(tmp_path, spec, "text")
    name = spec.cells()[0].name
    index.update(name, {"status": "done", "finished": 1.0})
    again = Index(tmp_path, spec, "text")
    assert again.data["cells"][name]["status"] == "done"
    assert again.data["cells"][spec.cells()[1].name]["status"] == "pending"
    other = spec.cells()[1].name
    again.update(other, {"status": "failed", "error": "E: boom"})
    again.update(other, {"status": "done", "finished": 2.0})
    assert again.data["cells"][other] == {
        "task": "x",
        "seed": 0,
        "params": {"alpha": 0.2},
        "status": "done",
        "finished": 2.0,
    }


def test_the_ray_backend_without_ray_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "ray", None)  # as if not installed
    spec = tmp_path / "sweep.toml"
    spec.write_text(TINY)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--backend", "ray"]) == 2
    err = capsys.readouterr().err
    assert "pip install -e '.[ray]'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--address", "auto"]) == 2
    assert "--address is for --backend ray" in capsys.readouterr().err


@pytest.mark.parametrize(
    "text, message",
    [
        ('tasks = ["robot-arm"]\nalgos = ["offer+fast"]', "unknown preset 'fast'"),
        ('tasks = ["robot-arm"]\nalgos = ["ppo+robust"]', "algos must be a non-empty list"),
        ('tasks = ["robot-arm"]\nbudget = "steps"', "budget must be one of 'iterations'"),
        ('tasks = ["robot-arm"]\n[thresholds]\nmountain-car-aliased = 1', "not among the tasks"),
        ('tasks = ["robot-arm"]\n[thresholds]\nrobot-arm = "low"', "is not a finite number"),
        (
            'tasks = ["robot-arm"]\nalgos = ["epopt"]\nbudget = "episodes"\n[config]\n'
            "episodes = 100\neval_every = 30",
            "epopt's eval_every = 30 is not a multiple of its batch_size 20",
        ),
    ],
)
def test_a_bad_preset_budget_or_threshold_gets_one_line_and_exit_2(tmp_path, capsys, text, message):
    spec = tmp_path / "sweep.toml"
    spec.write_text(text)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out").exists()


def test_an_algos_entry_with_a_preset_trains_in_a_cell_of_its_own():
    from offer.experiment.sweep.local import cell_configs, method_name

    spec = parse_spec(
        {
            "tasks": ["robot-arm"],
            "algos": ["offer", "pg", "offer+robust", "pg+robust"],
            "config": {"episodes": 40},
            "grid": {"alpha": [0.03, 0.1]},
        }
    )
    names = [c.name for c in spec.cells()]
    assert names == [
        "robot-arm--alpha=0.03--seed=0",
        "robot-arm--alpha=0.1--seed=0",
        "robot-arm--alpha=0.03--preset=robust--seed=0",
        "robot-arm--alpha=0.1--preset=robust--seed=0",
    ]
    plain, robust = spec.cells()[0], spec.cells()[2]
    assert [c.algo for c in cell_configs(spec, plain)] == ["offer", "pg"]
    configs = cell_configs(spec, robust)
    assert [(c.algo, c.defensive, c.trust_ratio, c.alpha) for c in configs] == [
        ("offer", 0.1, 3.0, 0.03),
        ("pg", 0.1, 3.0, 0.03),
    ]
    assert [c.defensive for c in cell_configs(spec, plain)] == [0.0, 0.0]
    assert method_name("offer", robust.params) == "offer+robust"
    assert method_name("offer", plain.params) == "offer"
    only = parse_spec({"tasks": ["robot-arm"], "algos": ["offer+robust"]})
    assert [c.name for c in only.cells()] == ["robot-arm--preset=robust--seed=0"]
    # the preset comes before [config] and the cell's fields, which override it
    over = parse_spec(
        {"tasks": ["robot-arm"], "algos": ["offer+robust"], "config": {"defensive": 0.2}}
    )
    assert cell_configs(over, over.cells()[0])[0].defensive == 0.2


def test_an_episode_budget_divides_each_algorithms_episodes_by_its_batch():
    from offer.experiment.sweep.local import cell_configs

    fields = {"tasks": ["robot-arm"], "algos": ["offer", "epopt", "active-is"]}
    fields["config"] = {"episodes": 400, "eval_every": 100}
    by_iterations = cell_configs(parse_spec(fields), parse_spec(fields).cells()[0])
    assert [(c.episodes, c.eval_every, c.batch_size) for c in by_iterations] == [
        (400, 100, 1),
        (400, 100, 20),
        (400, 100, 1),
    ]
    spec = parse_spec({**fields, "budget": "episodes"})
    configs = cell_configs(spec, spec.cells()[0])
    assert [(c.episodes, c.eval_every, c.batch_size) for c in configs] == [
        (400, 100, 1),
        (20, 5, 20),
        (400, 100, 1),
    ]
    assert {c.episodes * c.batch_size for c in configs} == {400}
    assert spec.thresholds == {}
    assert parse_spec({**fields, "thresholds": {"robot-arm": 20}}).thresholds == {"robot-arm": 20.0}


@pytest.mark.slow
def test_compare_counts_episodes_per_run_for_a_batched_algorithm(tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        'tasks = ["robot-arm"]\nalgos = ["pg", "epopt"]\nruns = 2\nbudget = "episodes"\n'
        "[config]\nepisodes = 40\neval_every = 20\neval_episodes = 2\n"
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 0
    assert main(["compare", str(tmp_path / "out")]) == 0
    with open(tmp_path / "out" / "compare.csv") as f:
        rows = {r["algo"]: r for r in csv.DictReader(f)}
    assert {a: (r["episodes"], r["batch_size"]) for a, r in rows.items()} == {
        "pg": ("40", "1"),
        "epopt": ("40", "20"),
    }
    assert "stopped" not in (tmp_path / "out" / "compare.md").read_text()


def test_a_learner_in_the_grid_brings_its_defaults_and_the_task_s_budget():
    """``learner = ["paper", "pgpe"]`` in the grid: the pgpe cell gets 50 pairs and Adam, and
    the task's 10,000 episodes (eval every 250) become 100 iterations (eval every 2); an
    explicit [config] value is kept; with ``budget = "episodes"`` both count episodes."""
    from offer.experiment.sweep.local import cell_configs

    spec = parse_spec({"tasks": ["robot-arm"], "grid": {"learner": ["paper", "pgpe"]}})
    paper, pgpe = (cell_configs(spec, cell)[0] for cell in spec.cells())
    assert (paper.learner, paper.episodes, paper.batch_size) == ("paper", 10_000, 1)
    assert (pgpe.learner, pgpe.batch_size, pgpe.primary) == ("pgpe", 50, "adam")
    assert (pgpe.episodes, pgpe.eval_every) == (100, 2)
    kept = parse_spec(
        {"tasks": ["robot-arm"], "config": {"episodes": 30}, "grid": {"learner": ["pgpe"]}}
    )
    assert cell_configs(kept, kept.cells()[0])[0].episodes == 30
    counted = parse_spec(
        {
            "tasks": ["robot-arm"],
            "budget": "episodes",
            "config": {"episodes": 2000, "eval_every": 200, "batch_size": 10},
            "grid": {"learner": ["pgpe"]},
        }
    )
    config = cell_configs(counted, counted.cells()[0])[0]
    assert (config.episodes, config.eval_every, config.batch_size) == (100, 10, 10)


@pytest.mark.parametrize(
    "params, method, parts, label",
    [
        ({}, "offer", ("offer", "", "paper"), "OFFER"),
        ({"learner": "paper"}, "offer", ("offer", "", "paper"), "OFFER"),
        ({"preset": "robust"}, "offer+robust", ("offer", "robust", "paper"), "OFFER (robust)"),
        ({"learner": "pgpe"}, "offer+pgpe", ("offer", "", "pgpe"), "OFFER (PGPE)"),
        (
            {"learner": "pgpe", "preset": "robust", "alpha": 0.1},
            "offer+robust+pgpe",
            ("offer", "robust", "pgpe"),
            "OFFER (robust, PGPE)",
        ),
        (
            {"learner": "pgpe", "policy": "residual", "hidden": [64, 64]},
            "offer+pgpe+residual-64x64",
            ("offer", "", "pgpe"),
            "OFFER (PGPE, residual-64x64)",
        ),
        ({"policy": "residual"}, "offer+residual", ("offer", "", "paper"), "OFFER (residual)"),
        ({"policy": "linear"}, "offer", ("offer", "", "paper"), "OFFER"),
    ],
)
def test_a_cell_s_learner_names_its_methods_apart(params, method, parts, label):
    """A cell under another learner gives methods of their own (``offer+pgpe``), which the
    benchmark takes apart again and labels; the paper's learner stays unnamed."""
    from offer.experiment.sweep.local import method_name, split_method
    from offer.studies.benchmark import label_of

    assert method_name("offer", params) == method
    assert split_method(method) == parts
    assert label_of(method) == label


@pytest.mark.slow  # a network trained end to end (23 s); the default suite checks names and errors
def test_a_cell_s_policy_is_trained_and_recorded(tmp_path):
    """``policy = "residual"`` and ``hidden`` in a cell: the cell's task has that network (its
    record says so), the cell is named from both, and its methods carry the policy."""
    from offer.experiment.sweep.local import cell_configs, cell_task, load_spec, method_name

    spec = tmp_path / "sweep.toml"
    spec.write_text(
        'tasks = ["robot-arm"]\nalgos = ["offer"]\nruns = 1\n'
        "[config]\nepisodes = 2\neval_every = 2\neval_episodes = 1\n"
        '[[cells]]\npolicy = "residual"\nhidden = [8]\n'
    )
    plain, cell = load_spec(spec).cells()  # no [grid]: its one empty point, then the cell
    assert (plain.name, cell.name) == (
        "robot-arm--seed=0",
        "robot-arm--hidden=8--policy=residual--seed=0",
    )
    assert load_spec(spec).cells()[0].params == {}
    assert cell_task(load_spec(spec), cell).policy.network.hidden == (8,)
    assert [c.algo for c in cell_configs(load_spec(spec), cell)] == ["offer"]
    assert method_name("offer", cell.params) == "offer+residual-8"
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    record = json.loads((out / cell.name / "config.json").read_text())
    assert record["policy"]["kind"] == "residual" and record["policy"]["network"]["hidden"] == [8]
    plain_record = json.loads((out / plain.name / "config.json").read_text())
    assert plain_record["policy"]["kind"] == "linear"
