"""Weight diagnostics (core/diagnostics.py): ESS / n, the largest weight and mean w^2 against
NumPy, as training records them, and the warning on degenerate weights."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.core.diagnostics import (
    ESS_WARNING,
    ess_fraction,
    max_weight,
    mean_w2,
    weight_stats_add,
    weight_stats_init,
)
from offer.experiment.run import warn_if_degenerate

SHORT = {"episodes": 30, "eval_every": 10, "eval_episodes": 2}


def test_the_statistics_equal_numpy_on_stored_weights():
    w = np.random.default_rng(0).lognormal(0.0, 2.0, size=(7, 5)).astype(np.float32)
    stats = weight_stats_init()
    assert np.isnan(ess_fraction(stats)) and np.isnan(mean_w2(stats))
    for batch in w:
        stats = weight_stats_add(stats, jnp.asarray(batch))
    flat = w.ravel().astype(np.float64)
    np.testing.assert_allclose(
        ess_fraction(stats), flat.sum() ** 2 / (flat.size * (flat**2).sum()), rtol=1e-5
    )
    np.testing.assert_allclose(mean_w2(stats), (flat**2).mean(), rtol=1e-5)
    assert float(max_weight(stats)) == w.max()
    equal = weight_stats_add(weight_stats_init(), jnp.full(9, 3.0))
    assert float(ess_fraction(equal)) == pytest.approx(1.0)  # equal weights: every episode counts
    one = weight_stats_add(weight_stats_init(), jnp.asarray([1e6, 0.0, 0.0, 0.0]))
    assert float(ess_fraction(one)) == pytest.approx(0.25)  # one episode carries it all: 1/n
    huge = weight_stats_add(weight_stats_init(), jnp.asarray([1e20, 1.0, 1.0]))  # w^2 > float32
    assert float(ess_fraction(huge)) == pytest.approx(1 / 3, rel=1e-5)
    assert float(mean_w2(huge)) == np.inf and float(max_weight(huge)) == pytest.approx(1e20)


@pytest.mark.slow
def test_training_records_them_per_interval(unaliased):
    config = unaliased.defaults.replace(**SHORT)
    offer_c = offer.train(unaliased, config, runs=2, seed=0)
    pg = offer.train(unaliased, config.replace(algo="pg"), runs=2, seed=0)
    assert np.all(np.isnan(offer_c.ess_fraction[:, 0]))  # no episodes before the first point
    np.testing.assert_array_equal(pg.ess_fraction[:, 1:], 1.0)  # w = 1
    np.testing.assert_array_equal(pg.max_w[:, 1:], 1.0)
    ess = offer_c.ess_fraction[:, 1:]
    assert np.all((ess > 0) & (ess <= 1 + 1e-6))
    # q starts at 0.5 for P(rare) = 0.01: the normal episodes weigh 0.99 / (1 - q) >= 1.98
    assert np.all(offer_c.max_w[:, 1:] >= 0.99 / 0.5 * (1 - 1e-5))
    bounded = offer.train(unaliased, config.replace(defensive=0.5), runs=2, seed=0)
    assert np.all(bounded.max_w[:, 1:] <= 2.0 * (1 + 1e-5))  # w <= 1/lambda


@pytest.mark.slow
def test_the_warning_fires_on_degenerate_weights_and_not_on_the_faithful_task(unaliased):
    config = unaliased.defaults.replace(**SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_degenerate(unaliased, offer.train(unaliased, config, runs=2, seed=0))
    # f(rare) = 0.999 against p = 0.01: the odd normal episode (1 in 1,000) weighs 0.99 / 0.001
    # = 990 against 0.01 for the others, so over 2,000 episodes it carries nearly all the weight
    driven_config = config.replace(proposal_init=0.999, batch_size=20, episodes=200, eval_every=100)
    driven = offer.train(unaliased, driven_config, runs=2, seed=0)
    assert np.nanmin(driven.ess_fraction) < ESS_WARNING and np.nanmax(driven.max_w) > 500
    with pytest.warns(UserWarning, match=r"degenerated in \d of 2 run\(s\).*--preset robust"):
        warn_if_degenerate(unaliased, driven)


@pytest.mark.slow
def test_the_columns_are_written_and_read_back(tmp_path, unaliased):
    from offer.cli import main
    from offer.experiment.results import curves_of_results

    out = tmp_path / "res"
    args = ["--runs", "2", "--episodes", "20", "--eval-every", "10", "--eval-episodes", "2"]
    assert main(["run", "mountain-car-unaliased", *args, "--out", str(out)]) == 0
    back = curves_of_results(out)["offer"]
    summary = offer.load_results(out)["summary"]["offer"]
    assert summary["ess_fraction"]["median"] == pytest.approx(np.median(back.ess_fraction[:, -1]))
    assert np.all(np.isnan(back.ess_fraction[:, 0])) and np.all(back.max_w[:, 1:] > 1)


def test_the_warning_names_the_runs_below_the_threshold(unaliased):
    """warn_if_degenerate on hand-made curves: silent while the median run stays above
    ESS_WARNING (NaN at the first point is not a dip), one warning naming how many fell below."""
    from offer.core.train import Curves

    def curves(ess):
        ess = np.asarray(ess, np.float32)
        z = np.zeros(ess.shape)
        return Curves(
            "offer",
            np.arange(ess.shape[1]),
            z,
            z,
            z[..., None],
            z,
            z[..., None],
            z[..., :0],
            ess_fraction=ess,
            max_w=np.where(np.isnan(ess), np.nan, 3.0),
            mean_w2=z,
        )

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_degenerate(unaliased, curves([[np.nan, 0.5, 0.2], [np.nan, ESS_WARNING, 0.9]]))
        one_dip = [[np.nan, 0.5, 0.002], [np.nan, 0.3, 0.9], [np.nan, 0.4, 0.6]]
        warn_if_degenerate(unaliased, curves(one_dip))  # one run's dip: the median run is fine
    most = [[np.nan, 0.5, 0.002], [np.nan, 0.003, 0.9], [np.nan, 0.4, 0.6]]
    with pytest.warns(UserWarning, match=r"in 2 of 3 run\(s\).*lowest 0.002.*largest weight 3"):
        warn_if_degenerate(unaliased, curves(most))
