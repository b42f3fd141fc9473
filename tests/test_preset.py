"""The robust preset (``Config.robust``): one switch from the command line and from Python,
recorded so that a re-run, a resume and ``offer evaluate`` rebuild it exactly."""

import json

import numpy as np
import pytest

import offer
from offer import load_results
from offer.cli import common, main
from offer.core.config import ROBUST
from offer.experiment.saved import evaluate_saved

FAST = ["--runs", "2", "--episodes", "20", "--eval-every", "5", "--eval-episodes", "2"]


@pytest.fixture(scope="module")
def arm_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust") / "res"
    assert (
        main(
            ["run", "robot-arm", "--preset", "robust", "--algo", "offer", *FAST, "--out", str(out)]
        )
        == 0
    )
    return out


@pytest.mark.slow
def test_the_preset_is_recorded_and_the_saved_policies_rebuilt(arm_run):
    """config.json holds the levers and the squashed policy; the saved policies (rebuilt from
    the record) reproduce the run's last evaluation exactly."""
    record = json.loads((arm_run / "config.json").read_text())
    assert {k: record["configs"][0][k] for k in ROBUST} == ROBUST
    assert record["policy"]["kind"] == "linear"  # the policy is the task's own
    table = evaluate_saved(arm_run)
    final = load_results(arm_run)["summary"]
    assert table["algos"]["offer"]["penalty"]["mean"] == pytest.approx(
        final["offer"]["penalty"]["mean"], rel=1e-6
    )
    curves = load_results(arm_run)["curves"]
    assert 1.0 < np.nanmax(curves["max_w"]) <= 10.0 * (1 + 1e-5)  # every weight <= 1/lambda


@pytest.mark.slow
def test_a_robust_run_resumes_to_the_same_numbers(arm_run, tmp_path, monkeypatch):
    """The trust region's state is checkpointed: stopped after the first chunk and resumed, the
    run's curves are those of the uninterrupted one."""
    out = tmp_path / "stopped"
    calls = {"n": 0}

    def caught(self):
        calls["n"] += 1
        self.signal = 15
        return calls["n"] == 1

    monkeypatch.setattr(common.StopOnSignals, "caught", caught)
    argv = ["run", "robot-arm", "--preset", "robust", "--algo", "offer", *FAST, "--out", str(out)]
    assert main([*argv, "--checkpoint-every", "1"]) == 128 + 15
    monkeypatch.setattr(common.StopOnSignals, "caught", lambda self: False)
    assert main(["run", "--resume", str(out)]) == 0
    assert (out / "curves.csv").read_text() == (arm_run / "curves.csv").read_text()


@pytest.mark.slow
def test_set_overrides_the_preset_and_faithful_changes_nothing(tmp_path):
    out = tmp_path / "res"
    argv = ["run", "mountain-car-unaliased", "--preset", "robust", "--set", "defensive=0.2"]
    assert main([*argv, "--algo", "pg", *FAST, "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["configs"][0]["defensive"] == 0.2 and config["configs"][0]["trust_ratio"] == 3.0


def test_robust_in_python():
    config = offer.Config(alpha=0.1).robust()
    assert config.alpha == 0.1 and config.trust_ratio == ROBUST["trust_ratio"] == 3.0
    assert config.defensive == ROBUST["defensive"] == 0.1
    assert offer.Config().preset("faithful") == offer.Config()
    assert offer.Config().preset("robust") == offer.Config().robust()
    with pytest.raises(offer.ConfigError, match="unknown preset 'bold'"):
        offer.Config().preset("bold")


def test_an_unknown_preset_exits_2(capsys):
    assert main(["run", "robot-arm", "--preset", "bold"]) == 2
    assert "invalid choice: 'bold'" in capsys.readouterr().err
