"""``offer run --policy residual`` (issue 42): the task's linear controller plus a network, first
class from the command line: the task's own widths and, with a learner, its settings for that
learner; recorded, reloaded, evaluated, re-run and resumed exactly; bad input in one line."""

import json

import jax
import numpy as np
import pytest

import offer
from offer.cli import main
from offer.cli import run as run_module
from offer.core.task import PolicyDefaults, learner_defaults_of
from offer.experiment.saved import evaluate_saved, load_policy
from offer.policies import Residual
from offer.tasks.builtin import GUST_RESIDUAL, HOVER_PGPE
from offer.tasks.mlp import RESIDUAL_HIDDEN, with_residual


@pytest.fixture
def resolved(monkeypatch, tmp_path):
    """``offer run ARGS`` up to training: the task and configs it would train (nothing runs)."""
    seen = {}

    def capture(task, configs, *args, **kwargs):
        seen["task"], seen["configs"] = task, configs

    monkeypatch.setattr(run_module, "run_experiment", capture)

    def resolve(*argv: str):
        assert main(["run", *argv, "--out", str(tmp_path / "never")]) == 0
        return seen["task"], {c.algo: c for c in seen["configs"]}

    return resolve


def test_the_bare_command_takes_the_tasks_widths_and_its_pgpe_settings(resolved):
    task, configs = resolved("helicopter-gust", "--policy", "residual", "--set", "learner=pgpe")
    assert isinstance(task.policy, Residual) and task.policy.network.hidden == (64, 64)
    assert GUST_RESIDUAL.fields["hidden"] == (64, 64)
    for config in configs.values():
        assert config.learner == "pgpe"
        for name, value in GUST_RESIDUAL.learners["pgpe"].items():
            assert getattr(config, name) == value
        assert config.episodes * 2 * config.batch_size == 10_000  # the task's budget in episodes
    assert task.policy.linear.describe() == offer.make("helicopter-gust").policy.describe()


def test_set_hidden_and_set_fields_win_over_the_tasks_own(resolved):
    argv = ["helicopter-gust", "--policy", "residual", "--set", "learner=pgpe"]
    task, configs = resolved(*argv, "--set", "hidden=16,8", "--set", "pgpe_sigma=0.003")
    assert task.policy.network.hidden == (16, 8)
    assert {c.pgpe_sigma for c in configs.values()} == {0.003}
    assert {c.adam_lr for c in configs.values()} == {GUST_RESIDUAL.learners["pgpe"]["adam_lr"]}


def test_a_task_without_its_own_widths_takes_the_package_default(resolved):
    task, configs = resolved("helicopter-hover", "--policy", "residual", "--set", "learner=pgpe")
    assert task.policy.network.hidden == RESIDUAL_HIDDEN
    assert {c.pgpe_sigma for c in configs.values()} == {HOVER_PGPE["pgpe_sigma"]}
    task, configs = resolved("robot-arm-continuous", "--policy", "residual")
    assert isinstance(task.policy, Residual) and configs["offer"].learner == "paper"


def test_the_settings_follow_the_policy_the_task_has():
    """``learner_defaults_of``: the residual's learner settings over the task's, only with it."""
    gust = offer.make("helicopter-gust")
    assert learner_defaults_of(gust) == {k: dict(v) for k, v in gust.learner_defaults.items()}
    mine = PolicyDefaults({"hidden": (4,)}, {"pgpe": {"adam_lr": 0.5}, "ppo": {"gamma": 0.9}})
    task = offer.Task(
        "t", gust.env, gust.envvars, gust.features, gust.policy,
        learner_defaults={"pgpe": {"pgpe_sigma": 0.01, "adam_lr": 0.1}},
        policy_defaults={"residual": mine},
    )  # fmt: skip
    assert learner_defaults_of(task) == {"pgpe": {"pgpe_sigma": 0.01, "adam_lr": 0.1}}
    residual = with_residual(task)
    assert residual.policy.network.hidden == (4,)
    assert learner_defaults_of(residual) == {
        "pgpe": {"pgpe_sigma": 0.01, "adam_lr": 0.5},
        "ppo": {"gamma": 0.9},
    }


def test_bad_policy_defaults_are_refused_when_the_task_is_built():
    gust = offer.make("helicopter-gust")
    parts = (gust.env, gust.envvars, gust.features, gust.policy)
    bad = PolicyDefaults({}, {"pgpe": {"pgpe_sigma": -1.0}})
    with pytest.raises(offer.TaskError, match=r"policy_defaults\['residual'\]\['pgpe'\]"):
        offer.Task("t", *parts, policy_defaults={"residual": bad})
    with pytest.raises(offer.TaskError, match="must be a PolicyDefaults"):
        offer.Task("t", *parts, policy_defaults={"residual": {"hidden": (4,)}})


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["mountain-car-unaliased", "--policy", "residual"], "--policy residual: task"),
        (["mountain-car-unaliased", "--policy", "residual"], "a linear Gaussian controller"),
        (
            ["helicopter-gust", "--policy", "residual", "--set", "activation=relu"],
            "--set activation applies to --policy mlp; the residual network takes hidden",
        ),
        (["helicopter-gust", "--set", "hidden=8"], "--set hidden applies to --policy mlp"),
        (["helicopter-gust", "--policy", "residual", "--set", "hidden=x"], "widths like 64,64"),
    ],
)
def test_bad_residual_arguments_exit_2_with_one_line(argv, message, capsys, tmp_path):
    out = tmp_path / "x"
    assert main(["run", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


# a tiny real run: 2 runs x 2 iterations of 2 pairs of 600-step flights, 64x64 network
TINY = ["--runs", "2", "--episodes", "8", "--eval-every", "4", "--eval-episodes", "2"]
RUN = ["helicopter-gust", "--policy", "residual", "--set", "learner=pgpe", "--set", "batch_size=2"]
RUN += ["--algo", "offer", *TINY]


@pytest.fixture(scope="module")
def residual_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("residual") / "res"
    assert main(["run", *RUN, "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_the_network_is_recorded_reloaded_and_evaluated_to_its_numbers(residual_run):
    record = json.loads((residual_run / "config.json").read_text())
    assert record["policy"]["kind"] == "residual"
    assert record["policy"]["network"]["hidden"] == [64, 64]
    (config,) = record["configs"]
    assert (config["learner"], config["pgpe_sigma"], config["adam_lr"]) == ("pgpe", 0.002, 2e-4)
    saved = load_policy(residual_run, "offer", run=1)
    assert isinstance(saved.task.policy, Residual) and saved.task.policy.network.hidden == (64, 64)
    table = evaluate_saved(residual_run)  # the saved networks give the last evaluation exactly
    final = offer.load_results(residual_run)["summary"]
    assert table["algos"]["offer"]["penalty"]["mean"] == pytest.approx(
        final["offer"]["penalty"]["mean"], rel=1e-6
    )
    env = offer.to_gymnasium(saved.task)  # the saved controller flies the exported env
    obs, _ = env.reset(seed=0)
    key, done, steps = jax.random.PRNGKey(0), False, 0
    while not done and steps < 50:
        key, sub = jax.random.split(key)
        action = np.asarray(saved.act(obs, sub))
        assert action.shape == (4,) and np.all(np.isfinite(action))
        obs, _, terminated, truncated, _ = env.step(action)
        done, steps = terminated or truncated, steps + 1
    assert steps == 50 or done


@pytest.mark.slow
def test_rerun_from_the_record_and_resume_give_the_same_curves(residual_run, tmp_path):
    again = tmp_path / "again"
    assert main(["run", "--config", str(residual_run / "config.json"), "--out", str(again)]) == 0
    assert (again / "curves.csv").read_text() == (residual_run / "curves.csv").read_text()
    assert main(["evaluate", str(again)]) == 0
    assert main(["run", "--resume", str(again)]) == 0  # finished: nothing changes
    assert (again / "curves.csv").read_text() == (residual_run / "curves.csv").read_text()
