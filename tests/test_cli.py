"""The command line: errors name the problem and exit 2; results are never overwritten."""

import json
import os

import pytest

import offer
from offer import load_results
from offer.cli import main
from testkit.reproduce import TINY, check_report
from testkit.results import RANGES, synthetic_results

FAST = ["--runs", "2", "--episodes", "20", "--eval-every", "10", "--eval-episodes", "2"]


@pytest.mark.parametrize(
    "argv,message",
    [
        (["run", "no-such-task"], "unknown task 'no-such-task'"),
        (["run", "mountain-car-aliased", "--algo", "offer,sarsa"], "unknown algo 'sarsa'"),
        (["run", "mountain-car-aliased", "--runs", "0"], "--runs must be >= 1"),
        (["run", "mountain-car-aliased", "--runs", "-3"], "--runs must be >= 1"),
        (["run", "mountain-car-aliased", "--episodes", "0"], "episodes must be >= 1"),
        (["run", "mountain-car-aliased", "--p", "rare=1.5"], "outside [0, 1]"),
        (["run", "mountain-car-aliased", "--p", "rare=-0.1"], "outside [0, 1]"),
        (["run", "mountain-car-aliased", "--p", "rare=0"], "its value 1 never happens"),
        (["run", "mountain-car-aliased", "--seed", "123456789012345678901"], "--seed must be in"),
        (["run", "mountain-car-aliased", "--set", "episodes=1e30"], "episodes must be at most"),
        (["run", "mountain-car-aliased", "--set", "episodes=1e12"], "episodes must be at most"),
        (["run", "mountain-car-aliased", "--set", "episodes=2000000000"], "evaluation points"),
        (["run", "mountain-car-aliased", "--set", "episodes=100.9"], "episodes must be int"),
        (["run", "mountain-car-aliased", "--p", "rare=1"], "its value 0 never happens"),
        (["run", "mountain-car-aliased", "--set", "proposal_init=1.2"], "proposal_init"),
        (["run", "mountain-car-aliased", "--set", "q_min=2"], "q_min"),
        (["run", "mountain-car-aliased", "--set", "alpha=fast"], "alpha must be float"),
        (["run", "mountain-car-aliased", "--runs", "many"], "invalid int value"),
        (["plot", "/nonexistent/results"], "not a results directory"),
        ([], "required"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, message, capsys, tmp_path):
    assert main(argv + (["--out", str(tmp_path / "x")] if argv[:1] == ["run"] else [])) == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_run_writes_results_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["run", "mountain-car-unaliased", *FAST, "--out", str(out), "--seed", "4"]) == 0
    for name in ("config.json", "curves.csv", "summary.json", "figure.png"):
        assert (out / name).stat().st_size > 0
    res = load_results(out)
    curves = res["curves"]
    assert set(curves["algo"]) == {"offer", "pg"}
    assert len(curves["algo"]) == 2 * 2 * 3  # algos x runs x evaluation points
    assert {"penalty", "penalty_normal", "penalty_rare", "q_rare", "env_steps"} <= set(curves)
    assert res["config"]["seed"] == 4 and res["config"]["runs"] == 2
    assert res["config"]["versions"]["jax"]
    summary = res["summary"]
    assert set(summary) == {"offer", "pg"}
    final_pg = curves["penalty"][(curves["algo"] == "pg") & (curves["episode"] == 20)]
    assert summary["pg"]["penalty"]["mean"] == pytest.approx(final_pg.mean())

    before = {f: os.stat(out / f).st_mtime_ns for f in ("config.json", "curves.csv")}
    assert main(["run", "mountain-car-unaliased", *FAST, "--out", str(out)]) == 2
    assert "already holds results" in capsys.readouterr().err
    assert before == {f: os.stat(out / f).st_mtime_ns for f in before}

    assert (
        main(
            [
                "run",
                "mountain-car-unaliased",
                *FAST,
                "--algo",
                "pg",
                "--out",
                str(out),
                "--force",
                "--seed",
                "5",
            ]
        )
        == 0
    )
    res = load_results(out)
    assert set(res["curves"]["algo"]) == {"pg"} and res["config"]["seed"] == 5

    figure = tmp_path / "again.png"
    assert main(["plot", str(out), "--out", str(figure)]) == 0
    assert figure.stat().st_size > 0


def test_tasks_lists_both_mountain_cars(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "mountain-car-unaliased" in out and "mountain-car-aliased" in out


@pytest.mark.slow
def test_config_json_is_fully_resolved(tmp_path):
    out = tmp_path / "r"
    assert (
        main(
            [
                "run",
                "mountain-car-aliased",
                *FAST,
                "--algo",
                "offer",
                "--out",
                str(out),
                "--set",
                "alpha=0.05",
                "--p",
                "rare=0.02",
            ]
        )
        == 0
    )
    config = json.loads((out / "config.json").read_text())
    (resolved,) = config["configs"]
    assert resolved["alpha"] == 0.05 and resolved["episodes"] == 20
    assert config["envvars"]["variables"]["rare"]["p"] == 0.02
    assert config["task"] == "mountain-car-aliased"


@pytest.mark.full
@pytest.mark.parametrize(
    ("budget", "letters"),
    [  # every panel tiny, and every panel at --quick's own budget (4 x 500, six minutes); the
        # slow suite checks three panels' report at a tiny budget, the uninterrupted run of
        # tests/test_reproduce_resume.py (the files and tables do not depend on the budget)
        pytest.param(TINY, "abcdef", id="tiny"),
        pytest.param(None, "abcdef", id="quick"),
    ],
)
def test_reproduce_quick_writes_every_file_of_the_report(
    tmp_path, capsys, monkeypatch, budget, letters
):
    from offer.studies import reproduce as study

    if budget is not None:
        monkeypatch.setattr(study, "QUICK", budget)
    monkeypatch.setattr(study, "PANELS", tuple(p for p in study.PANELS if p.letter in letters))
    out = tmp_path / "report"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    check_report(out, letters)
    assert main(["reproduce", "--quick", "--out", str(out)]) == 2
    assert "already holds a report" in capsys.readouterr().err


def test_unusable_output_directory_is_refused_before_training(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["run", "mountain-car-aliased", *FAST, "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err


def test_reproduce_force_replaces_only_its_own_files(tmp_path):
    from offer.studies.reproduce import reproduce

    out = tmp_path / "report"
    (out / "panel-a").mkdir(parents=True)
    (out / "panel-a" / "curves.csv").write_text("old")
    (out / "panel-b.png").write_text("old")
    (out / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="already holds a report"):
        reproduce(out, panels=())
    reproduce(out, force=True, panels=())
    assert not (out / "panel-a").exists() and not (out / "panel-b.png").exists()
    assert (out / "notes.txt").read_text() == "mine" and (out / "report.md").exists()


@pytest.mark.slow
def test_reproduce_lean_keeps_what_a_reader_needs(tmp_path, monkeypatch):
    """--lean: each panel's record, curves and summary and its figure once; no resume
    checkpoints, no final parameters (docs/reproduction commits what --lean writes)."""
    from offer.studies import reproduce as study

    tiny = {"runs": 2, "episodes": 20, "eval_every": 10, "eval_episodes": 2}
    monkeypatch.setattr(study, "QUICK", tiny)
    monkeypatch.setattr(study, "PANELS", study.PANELS[:1])
    full, lean = tmp_path / "full", tmp_path / "lean"
    study.reproduce(full, quick=True, panels=study.PANELS)
    study.reproduce(lean, quick=True, panels=study.PANELS, lean=True)
    assert {p.name for p in (full / "panel-a").iterdir()} >= {"checkpoints", "params", "figure.png"}
    files = {"config.json", "run.json", "curves.csv", "summary.json", "manifest.json"}
    assert {p.name for p in (lean / "panel-a").iterdir()} == files | {"robust"}
    assert {p.name for p in (lean / "panel-a" / "robust").iterdir()} == files
    assert (lean / "panel-a.png").stat().st_size > 10_000
    for name in files - {"config.json", "run.json", "manifest.json"}:  # the same numbers
        for part in ("panel-a", "panel-a/robust"):
            assert (lean / part / name).read_bytes() == (full / part / name).read_bytes()
    assert "Beyond the paper: the robust preset" in (lean / "report.md").read_text()
    assert main(["plot", str(lean / "panel-a")]) == 0  # what is kept still plots


def test_a_bug_is_not_reported_as_bad_input(monkeypatch):
    """Exit status 2 is for InputError alone: any other exception propagates (a traceback)."""
    from offer.experiment import plots

    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(plots, "plot_results", lambda *a: broken(a))
    with pytest.raises(ZeroDivisionError):
        main(["plot", "anywhere"])
    monkeypatch.setattr(plots, "plot_results", lambda *a: (_ for _ in ()).throw(OSError("disk")))
    with pytest.raises(OSError, match="disk"):
        main(["plot", "anywhere"])


@pytest.mark.parametrize(("field", "meant"), [("alhpa", "alpha"), ("hiden", "hidden")])
def test_a_misspelled_field_gets_the_close_match(field, meant, tmp_path, capsys):
    assert (
        main(["run", "mountain-car-unaliased", "--set", f"{field}=1", "--out", str(tmp_path / "x")])
        == 2
    )
    assert f"did you mean {meant!r}?" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_config_replace_suggests_the_close_field():
    with pytest.raises(offer.ConfigError, match="proposal_lrr \\(did you mean 'proposal_lr'\\?\\)"):
        offer.Config().replace(proposal_lrr=0.1)


def test_help_builds_every_parser_without_importing_jax():
    """``offer --help`` (and ``import offer``) load JAX only when a command needs it."""
    import subprocess
    import sys

    code = (
        "import sys; import offer; from offer.cli.main import build_parser; "
        "build_parser().format_help(); "
        "print(sorted(m for m in ('jax', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert offer.tasks()[0] == "mountain-car-unaliased" and callable(offer.tasks)


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("episodes", "1e4", 10_000),
        ("episodes", 300, 300),
        ("episodes", 300.0, 300),
        ("alpha", 1, 1.0),
        ("episodes", 100.9, "must be int"),
        ("episodes", True, "must be int"),
        ("episodes", "1e30", "at most"),
        ("alpha", "nan", "must be float"),
        ("alpha", float("inf"), "must be float"),
        ("algo", 7, "must be str"),
    ],
)
def test_config_values_are_never_rounded_silently(field, value, expected):
    if isinstance(expected, str):
        with pytest.raises(offer.ConfigError, match=expected):
            offer.Config().replace(**{field: value})
    else:
        got = getattr(offer.Config().replace(**{field: value}), field)
        assert got == expected and type(got) is type(expected)


def test_resume_names_what_it_was_given_once(tmp_path, capsys):
    (tmp_path / "run.json").write_text("{}")
    assert main(["run", "mountain-car-aliased", "--resume", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "leave out the task 'mountain-car-aliased' (only --checkpoint-every may" in err
    assert err.count("task") == 1
    argv = ["run", "mountain-car-aliased", "--resume", str(tmp_path), "--runs", "2", "--seed", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "leave out the task 'mountain-car-aliased', --runs and --seed (only" in err
    assert main(["run", "--resume", str(tmp_path), "--runs", "2"]) == 2
    assert "leave out --runs (only --checkpoint-every may be given" in capsys.readouterr().err


def test_plot_says_the_name_it_writes(tmp_path, capsys):

    out = synthetic_results(tmp_path / "res", RANGES["one decade (700..900)"])
    capsys.readouterr()
    assert main(["plot", str(out), "--out", str(tmp_path / "fig")]) == 0
    said = capsys.readouterr().out.strip()
    assert said == str(tmp_path / "fig.png") and (tmp_path / "fig.png").is_file()
