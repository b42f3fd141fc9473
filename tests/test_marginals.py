"""Each discrete value's own penalty where the strata are finer (a continuous variable's cells,
or several discrete variables): the p-weighted mean of its cells, in every table."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.cli.common import penalties
from offer.envvars import Bernoulli, Categorical, Normal, Product
from offer.experiment.plots import figure_of
from offer.experiment.results import marginals
from offer.experiment.saved import evaluate_saved
from offer.features import Linear
from offer.policies import LinearSoftmax
from testkit.user_tasks import Dock, NamedDock


def _by_hand(ev: Product, penalty: np.ndarray) -> dict[str, float]:
    """E[penalty | value] from the strata's names and p, one value at a time."""
    names, p = ev.stratum_names(), ev.stratum_p()
    out = {}
    for label in ev.marginal_names():
        if label.startswith("no-"):  # an unlabelled flag at 0: its name is not in the stratum's
            has = np.array([label[3:] not in n.split("+") for n in names])
        else:
            has = np.array([label in n.split("+") for n in names])
        out[label] = float(np.sum(p[has] * penalty[has]) / np.sum(p[has]))
    return out


@pytest.mark.parametrize(
    "ev",
    [
        Product(heavy=Bernoulli(0.05, labels=("light", "heavy")), dg=Normal(0.0, 1.0)),
        Product(gust=Bernoulli(0.01), payload=Categorical((0.7, 0.2, 0.1)), wind=Normal(0.0, 1.0)),
        Product(a=Bernoulli(0.2), b=Bernoulli(0.3)),
    ],
)
def test_each_value_is_the_p_weighted_mean_of_its_cells(ev):
    penalty = np.random.default_rng(0).exponential(100.0, size=(3, ev.n_strata))
    got = marginals_of(ev, penalty)
    for run in range(3):
        expected = _by_hand(ev, penalty[run])
        assert list(expected) == list(ev.marginal_names())
        np.testing.assert_allclose([got[k][run] for k in expected], list(expected.values()))


def marginals_of(ev: Product, penalty: np.ndarray) -> dict[str, np.ndarray]:
    values = marginals(ev, penalty)
    return {k: values[:, i] for i, k in enumerate(ev.marginal_names())}


def test_no_marginals_where_the_strata_are_the_values():
    assert Product(rare=Bernoulli(0.1)).marginal_names() == ()
    assert Product(wind=Normal(0.0, 1.0)).marginal_names() == ()
    many = Product(rare=Bernoulli(0.1), wind=Normal(0.0, 1.0, shape=(2,)))  # 1152 > 256 cells
    assert many.n_strata == 2 and many.marginal_names() == ()


class Heavy(NamedDock):
    def step(self, key, state, action):
        z = state.z
        penalty = 1.0 + 50.0 * z["heavy"] + jnp.abs(z["dg"])
        return Dock(z, jnp.array(True)), penalty, jnp.array(True)


@pytest.mark.slow
def test_summary_curves_evaluate_figure_and_the_closing_line_report_each_value(tmp_path):
    ev = Product(heavy=Bernoulli(0.05, labels=("light", "heavy")), dg=Normal(0.0, 1.0))
    task = offer.Task("payload", Heavy(), ev, Linear((0.0,), (1.0,)), LinearSoftmax(2, 2))
    config = offer.Config(algo="pg", episodes=4, eval_every=2, eval_episodes=2)
    offer.train_and_save(task, config, 2, 0, tmp_path / "res")
    results = offer.load_results(tmp_path / "res")
    row = results["summary"]["pg"]
    cells = np.array([row[f"penalty_{n}"]["mean"] for n in ev.stratum_names()])
    expected = _by_hand(ev, cells)
    for label in ("light", "heavy"):
        assert row[f"marginal_{label}"]["mean"] == pytest.approx(expected[label], rel=1e-6)
        assert f"marginal_{label}" in results["curves"]
    assert row["marginal_heavy"]["mean"] - row["marginal_light"]["mean"] == pytest.approx(
        50.0, abs=1.0
    )  # E|dg| is the same in both: 1 + 50 + E|dg| against 1 + E|dg|, up to the cells' draws
    line = penalties(row)
    assert "given each value: light" in line and "heavy" in line and "dg@" not in line
    fig = figure_of(results)  # 48 cells: the figure draws each value's curve, not the cells'
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["PG baseline: combined", "PG baseline: light", "PG baseline: heavy"]
    ticks = [t.get_text() for t in fig.axes[2].get_xticklabels()]
    assert ticks == ["combined", "light", "heavy"]
    assert json.loads((tmp_path / "res" / "config.json").read_text())["envvars"]
    evaluated = evaluate_saved(tmp_path / "res", task=task)["algos"]["pg"]
    for label in ("light", "heavy"):
        assert evaluated[f"marginal_{label}"]["mean"] == pytest.approx(
            row[f"marginal_{label}"]["mean"], rel=1e-6
        )
