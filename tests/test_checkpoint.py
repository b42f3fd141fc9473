"""Saved parameters: every run's final state in the results directory, loaded back."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.cli import main
from offer.experiment.checkpoint import restore_params

pytestmark = pytest.mark.slow  # long-running: CI runs it with -m slow

ARGS = ["--runs", "3", "--episodes", "30", "--eval-every", "20", "--eval-episodes", "2"]


@pytest.fixture(scope="module")
def arm_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm") / "res"
    assert main(["run", "robot-arm", *ARGS, "--seed", "5", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_saved_parameters_are_the_trained_ones(arm_results):
    task = offer.make("robot-arm")
    config = task.defaults.replace(algo="offer", episodes=30, eval_every=20, eval_episodes=2)
    curves = offer.train(task, config, runs=3, seed=5)
    saved = restore_params(arm_results, "offer")
    np.testing.assert_array_equal(saved["theta"], curves.final_state.theta)
    np.testing.assert_array_equal(saved["psi"], curves.final_state.psi)
    np.testing.assert_array_equal(
        saved["state"]["primary"]["h_mean"], curves.final_state.primary.h_mean
    )
    np.testing.assert_array_equal(saved["state"]["key"], curves.final_state.key)


def test_loaded_proposal_reports_the_final_q(arm_results):
    results = offer.load_results(arm_results)
    curves = results["curves"]
    for run in range(3):
        proposal = offer.load_proposal(arm_results, "offer", run)
        last = (curves["algo"] == "offer") & (curves["run"] == run) & (curves["episode"] == 30)
        assert proposal.report()["near"] == pytest.approx(float(curves["q_near"][last][0]), 1e-6)
        # log f and the weight agree with the family's own formulas
        q = proposal.report()["near"]
        assert float(jnp.exp(proposal.log_prob({"near": 1.0}))) == pytest.approx(q, 1e-5)
        assert float(proposal.weight({"near": 1.0})) == pytest.approx(0.02 / q, 1e-5)
    pg = offer.load_proposal(arm_results, "pg", 0)
    assert pg.report()["near"] == pytest.approx(0.02, 1e-6)  # PG keeps f = p


def test_loaded_policy_acts_like_the_task_policy(arm_results):
    policy = offer.load_policy(arm_results, "offer", 2)
    task = offer.make("robot-arm")
    theta = restore_params(arm_results, "offer")["theta"][2]
    state = task.env.reset(jax.random.PRNGKey(0), jnp.asarray([1.0]))
    obs = task.env.observation(state)
    key = jax.random.PRNGKey(3)
    idx, val = task.features(obs)
    expected, mean = task.policy.act(jnp.asarray(theta), idx, val, task.policy.noise(key, 1)[0])
    np.testing.assert_allclose(policy.act(obs, key), expected, rtol=1e-6)
    np.testing.assert_allclose(policy.dist(obs), mean, rtol=1e-6)


@pytest.mark.slow
def test_a_task_file_is_loaded_from_the_record(tmp_path):
    spec = "testkit.user_tasks:walk_task"
    out = tmp_path / "walk"
    assert main(["run", spec, *ARGS, "--out", str(out)]) == 0
    policy = offer.load_policy(out, "pg", 1)
    assert policy.task.name == "walk"
    assert int(policy.act(jnp.zeros((1,)), jax.random.PRNGKey(0))) in (0, 1)


def test_errors_name_the_problem(arm_results, tmp_path):
    with pytest.raises(FileNotFoundError, match="no saved parameters for 'ppo'.*offer, pg"):
        offer.load_policy(arm_results, "ppo")
    with pytest.raises(IndexError, match="runs 0..2, not 3"):
        offer.load_proposal(arm_results, "offer", 3)
    # an existing results directory with saved parameters is not overwritten without --force
    assert main(["run", "robot-arm", *ARGS, "--out", str(arm_results)]) == 2
