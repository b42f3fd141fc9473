"""Non-finite parameters or penalties stop training with one line naming where."""

import numpy as np
import pytest

import offer
from offer.cli import main
from offer.core.train import Snapshot
from offer.errors import NonFiniteError
from offer.experiment.checkpoint import CheckpointStore
from offer.experiment.run import check_finite
from testkit.user_tasks import Walk, walk_task


@pytest.mark.slow
def test_an_absurd_step_size_stops_with_one_line(tmp_path, capsys):
    out = tmp_path / "nan"
    args = ["run", "mountain-car-unaliased", "--runs", "2", "--episodes", "60"]
    args += ["--eval-every", "20", "--set", "alpha=3e38", "--algo", "offer", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    saved = offer.load_results(out)["curves"]  # the finite points before it are kept
    assert set(saved["episode"]) == {0} and np.isfinite(saved["penalty"]).all()
    assert "offer: run 0 has a non-finite theta (policy parameters)" in err
    assert "by episode 20" in err and "smaller step size" in err


@pytest.mark.slow
def test_a_task_whose_penalty_is_nan_is_named(tmp_path, capsys):
    """A user's task whose penalty is NaN in its rare event: the message names the penalty
    (not the step size), and nothing non-finite is taken for results."""
    import jax.numpy as jnp

    class NanWalk(Walk):
        def step(self, key, state, action):
            s, p, d = super().step(key, state, action)
            return s, jnp.where(state.z["rare"] > 0, jnp.nan, p), d

    task = walk_task(env=NanWalk())
    config = offer.Config(episodes=20, eval_every=10, eval_episodes=2)
    with pytest.raises(NonFiniteError, match="the task's penalty is NaN or inf.*penalty function"):
        offer.train_and_save(task, config, 2, 0, tmp_path / "nan")


@pytest.mark.slow
def test_the_message_names_the_run_quantity_and_the_kept_checkpoint(tmp_path):
    task = offer.make("robot-arm")
    config = task.defaults.replace(episodes=20, eval_every=10, eval_episodes=2)
    curves = offer.train(task, config, runs=3)
    points = [curves_point(curves, i) for i in range(curves.penalty.shape[1])]
    store = CheckpointStore(tmp_path, "offer")
    good = Snapshot(curves.final_state, points)
    store.save(good, {}, 0.0)
    check_finite(good, "offer", 20, store)  # all finite: nothing happens
    psi = np.array(curves.final_state.psi)
    psi[1, 0] = np.nan
    bad = Snapshot(curves.final_state._replace(psi=psi), points)
    with pytest.raises(
        NonFiniteError, match="run 1 has a non-finite psi.*episode 20.*checkpoint 2"
    ):
        check_finite(bad, "offer", 20, store)


def curves_point(curves, i):
    from offer.core.train import EvalPoint

    return EvalPoint(
        curves.env_steps[:, i],
        curves.penalty[:, i],
        curves.penalty_strata[:, i],
        curves.eval_se[:, i],
        curves.q[:, i],
        curves.fstar[:, i],
        curves.ess_fraction[:, i],
        curves.max_w[:, i],
        curves.mean_w2[:, i],
    )
