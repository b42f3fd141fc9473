"""Whole runs: reproducibility, the PG baseline's fixed proposal, evaluation weights, learning."""

import dataclasses

import numpy as np
import pytest

import offer
from offer.envs import MountainCar, MountainCarParams

SMALL = offer.Config(episodes=40, eval_every=20, eval_episodes=4)


@pytest.fixture(scope="module")
def short_task():
    task = offer.make("mountain-car-unaliased")
    return dataclasses.replace(task, env=MountainCar(MountainCarParams(max_steps=100)))


@pytest.mark.slow  # the regression cases (default suite) guard the same: stored numbers per run
def test_same_seed_same_curves_different_seed_different(short_task):
    a = offer.train(short_task, SMALL, runs=3, seed=7)
    b = offer.train(short_task, SMALL, runs=3, seed=7)
    c = offer.train(short_task, SMALL, runs=3, seed=8)
    for field in ("env_steps", "penalty", "penalty_strata", "q"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.penalty, c.penalty)
    assert not np.array_equal(a.q, c.q)
    # runs within one call are independent draws, not copies
    assert len({tuple(row) for row in a.penalty}) == 3


def test_curves_shapes_and_pg_keeps_f_equal_p(short_task):
    curves = offer.train(short_task, SMALL.replace(algo="pg"), runs=2, seed=0)
    assert curves.episode.tolist() == [0, 20, 40]
    assert curves.penalty.shape == (2, 3) and curves.penalty_strata.shape == (2, 3, 2)
    np.testing.assert_allclose(curves.q, 0.01, rtol=1e-5)
    assert np.all(curves.env_steps[:, 0] == 0)
    assert np.all(np.diff(curves.env_steps, axis=1) >= 20)  # at least a step per episode
    assert np.all(np.diff(curves.env_steps, axis=1) <= 20 * 100)
    # the combined value is the p-weighted mean of the strata
    np.testing.assert_allclose(
        curves.penalty,
        0.99 * curves.penalty_strata[..., 0] + 0.01 * curves.penalty_strata[..., 1],
        rtol=1e-5,
    )


@pytest.mark.slow
def test_offer_moves_the_proposal_towards_rare_events(short_task):
    curves = offer.train(short_task, SMALL, runs=4, seed=0)
    assert np.all(curves.q[:, 0, 0] == pytest.approx(0.5, abs=1e-6))
    assert np.all(curves.q[:, -1, 0] > 0.5)


@pytest.mark.slow
def test_any_episode_count_ends_with_an_evaluation(short_task):
    """episodes need not be a multiple of eval_every: the last evaluation is at the end, and the
    points before it are those of a run with a multiple (the same seed, the same numbers)."""
    long = offer.train(short_task, SMALL.replace(episodes=SMALL.eval_every * 2 + 7), runs=2)
    short = offer.train(short_task, SMALL.replace(episodes=SMALL.eval_every * 2), runs=2)
    e = SMALL.eval_every
    np.testing.assert_array_equal(long.episode, [0, e, 2 * e, 2 * e + 7])
    np.testing.assert_array_equal(long.penalty[:, :3], short.penalty)
    np.testing.assert_array_equal(long.q[:, :3], short.q)
    assert np.all(long.env_steps[:, 3] > long.env_steps[:, 2])
    few = offer.train(short_task, SMALL.replace(episodes=3, eval_every=10), runs=1)
    np.testing.assert_array_equal(few.episode, [0, 3])


def test_bad_runs_and_config_are_refused(short_task):
    with pytest.raises(ValueError, match="runs must be >= 1"):
        offer.train(short_task, SMALL, runs=0)
    with pytest.raises(offer.ConfigError, match="unknown config field"):
        SMALL.replace(learning_rate=1.0)


@pytest.mark.slow
def test_pg_learns_normal_events_and_offer_beats_it_combined():
    """The paper's qualitative finding at a small budget, judged by standard errors over runs."""
    task = offer.make("mountain-car-unaliased")
    config = offer.Config(episodes=2000, eval_every=500)
    runs = 16
    pg = offer.train(task, config.replace(algo="pg"), runs=runs, seed=3)
    of = offer.train(task, config, runs=runs, seed=3)

    def se(x):
        return x.std(ddof=1) / np.sqrt(runs)

    normal_drop = pg.penalty_strata[:, 0, 0] - pg.penalty_strata[:, -1, 0]
    assert normal_drop.mean() > 4 * se(normal_drop)  # PG learns normal events
    gap = pg.penalty[:, -1] - of.penalty[:, -1]
    assert gap.mean() > 4 * np.sqrt(se(pg.penalty[:, -1]) ** 2 + se(of.penalty[:, -1]) ** 2)


def test_curves_name_their_strata_q_and_fstar_columns(tmp_path):
    from offer.experiment.results import curves_of_results

    task = offer.make("mountain-car-unaliased")
    config = offer.Config(episodes=4, eval_every=2, eval_episodes=1)
    curves = offer.train_and_save(task, config, 1, 0, tmp_path / "r")[0]["offer"]
    assert curves.strata == ("normal", "rare") == task.envvars.stratum_names()
    assert curves.q_names == ("rare",) and curves.fstar_names == ("rare",)
    assert curves.penalty_strata.shape[-1] == len(curves.strata)
    loaded = curves_of_results(tmp_path / "r")["offer"]
    assert (loaded.strata, loaded.q_names) == (curves.strata, curves.q_names)
