"""``offer run --policy mlp``: the network is recorded, reloaded, re-run and resumed exactly."""

import json

import jax
import numpy as np
import pytest

from offer import cli, load_results
from offer.checkpoint import evaluate_saved, load_policy
from offer.cli import main
from offer.policies import MLP

FAST = ["--runs", "2", "--episodes", "20", "--eval-every", "5", "--eval-episodes", "2"]
MLP_RUN = ["mountain-car-unaliased", "--policy", "mlp", "--set", "hidden=8,4", *FAST]


@pytest.fixture(scope="module")
def mlp_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mlp") / "res"
    assert main(["run", *MLP_RUN, "--set", "primary=adam", "--out", str(out)]) == 0
    return out


def test_the_network_is_recorded_and_reloaded(mlp_run):
    record = json.loads((mlp_run / "config.json").read_text())
    assert record["policy"]["kind"] == "mlp" and record["policy"]["hidden"] == [8, 4]
    assert record["policy"]["actions"] == {"kind": "discrete", "n": 3}
    assert {c["primary"] for c in record["configs"]} == {"adam"}
    saved = load_policy(mlp_run, "offer", run=1)
    assert isinstance(saved.task.policy, MLP) and saved.task.policy.hidden == (8, 4)
    assert saved.theta["net"]["hidden_0"]["kernel"].shape == (3, 8)
    pi = saved.dist(np.asarray([-0.5, 0.0, 1.0], np.float32))
    np.testing.assert_allclose(np.sum(pi), 1.0, rtol=1e-6)
    # the saved networks reproduce the run's last evaluation exactly
    table = evaluate_saved(mlp_run)
    final = load_results(mlp_run)["summary"]
    for algo in ("offer", "pg"):
        assert table["algos"][algo]["penalty"]["mean"] == pytest.approx(
            final[algo]["penalty"]["mean"], rel=1e-6
        )


def test_rerun_from_the_record_gives_the_same_curves(mlp_run, tmp_path):
    out = tmp_path / "again"
    assert main(["run", "--config", str(mlp_run / "config.json"), "--out", str(out)]) == 0
    assert (out / "curves.csv").read_text() == (mlp_run / "curves.csv").read_text()


def test_an_interrupted_network_run_resumes_to_the_same_numbers(mlp_run, tmp_path, monkeypatch):
    out = tmp_path / "stopped"

    def caught(self):
        self.signal = 15
        return True

    monkeypatch.setattr(cli.StopOnSignals, "caught", caught)
    argv = ["run", *MLP_RUN, "--set", "primary=adam", "--checkpoint-every", "1"]
    assert main([*argv, "--out", str(out)]) == 143
    monkeypatch.undo()
    assert main(["run", "--resume", str(out)]) == 0
    assert (out / "curves.csv").read_text() == (mlp_run / "curves.csv").read_text()
    a, b = load_policy(out, "pg", 1), load_policy(mlp_run, "pg", 1)
    for x, y in zip(jax.tree.leaves(a.theta), jax.tree.leaves(b.theta), strict=True):
        np.testing.assert_array_equal(x, y)


def test_a_gaussian_network_keeps_the_tasks_exploration(tmp_path):
    out = tmp_path / "arm"
    argv = ["run", "robot-arm", "--policy", "mlp", "--set", "learn_std=true", "--set", "hidden=4"]
    assert main([*argv, *FAST, "--algo", "pg", "--out", str(out)]) == 0
    spec = json.loads((out / "config.json").read_text())["policy"]
    assert spec["actions"] == {
        "kind": "gaussian",
        "n": 3,
        "log_std": pytest.approx(np.log(0.2)),
        "learn_std": True,
    }
    saved = load_policy(out, "pg")
    assert saved.theta["log_std"].shape == (3,)
    assert set(saved.task.policy.describe()) >= {"hidden", "activation", "normalize"}


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--set", "hidden=8"], "--set hidden applies to --policy mlp"),
        (["--policy", "mlp", "--set", "hidden=8,x"], "--set hidden expects widths"),
        (["--policy", "mlp", "--set", "activation=swish"], "unknown activation 'swish'"),
        (["--policy", "mlp", "--set", "normalize=maybe"], "--set normalize expects true or false"),
        (["--policy", "mlp", "--set", "curvature=hessian"], "curvature='hessian' needs"),
        (["--policy", "mlp", "--set", "primary=sgd"], "unknown primary 'sgd'"),
        (["--policy", "cnn"], "invalid choice: 'cnn'"),
    ],
)
def test_bad_policy_arguments_exit_2_with_one_line(extra, message, capsys, tmp_path):
    out = tmp_path / "x"
    assert main(["run", "mountain-car-unaliased", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
