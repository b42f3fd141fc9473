"""The report's per-run views (medians, fractions of runs meeting a claim) and its fixed-point
and forgetting lines, on a small synthetic curves.csv with known answers."""

import json

import numpy as np
import pytest

import offer
from offer.core.train import Curves
from offer.experiment.results import curves_of_results, save_results
from offer.experiment.stats import fmt, mean_se
from offer.studies.reproduce import _arm_claims, _arm_extras, _fixed_point, _summary_rows
from testkit.results import RANGES, synthetic_results

RUNS = 10
EPISODES = np.array([0, 250, 500])


def _curves(algo, near_final, far_final, q_final, fstar_final):
    near = np.stack([np.full(RUNS, 2000.0), np.full(RUNS, 30.0), near_final], axis=1)
    far = np.stack([np.full(RUNS, 50.0), np.full(RUNS, 30.0), far_final], axis=1)
    strata = np.stack([far, near], axis=-1)
    q = np.stack([np.full(RUNS, 0.5), np.full(RUNS, 0.3), q_final], axis=1)[..., None]
    fstar = np.stack([np.full(RUNS, np.nan), np.full(RUNS, 0.3), fstar_final], axis=1)[..., None]
    return Curves(
        algo=algo,
        episode=EPISODES,
        env_steps=np.tile(EPISODES * 30, (RUNS, 1)),
        penalty=strata @ np.array([0.98, 0.02]),
        penalty_strata=strata,
        eval_se=np.ones((RUNS, 3)),
        q=q,
        fstar=fstar,
    )


@pytest.fixture(scope="module")
def arm():
    return offer.make("robot-arm")


@pytest.fixture(scope="module")
def loaded(arm, tmp_path_factory):
    """Nine OFFER runs safe near the wall (20) and one that lost it (2000); PG never safe in
    six runs; written as curves.csv and read back."""
    near_offer = np.array([20.0] * 9 + [2000.0])
    far = np.arange(RUNS, dtype=float) + 10.0  # 10..19: median 14.5
    offer_curves = _curves("offer", near_offer, far, np.full(RUNS, 0.1), np.full(RUNS, 0.12))
    near_pg = np.array([2000.0] * 6 + [0.0] * 4)
    pg_curves = _curves("pg", near_pg, far + 1.0, np.full(RUNS, 0.02), np.full(RUNS, 0.4))
    out = tmp_path_factory.mktemp("synthetic")
    save_results(out, arm, {"configs": []}, [offer_curves, pg_curves])
    return out, curves_of_results(out)


def test_the_loaded_curves_are_the_written_ones(loaded):
    _, c = loaded
    assert c["offer"].penalty_strata.shape == (RUNS, 3, 2) and c["offer"].fstar.shape == (
        RUNS,
        3,
        1,
    )
    np.testing.assert_allclose(c["offer"].penalty_strata[:, -1, 1], [20.0] * 9 + [2000.0])


def test_mean_median_and_fraction_come_from_the_same_final_points(arm, loaded):
    out, c = loaded
    summary = json.loads((out / "summary.json").read_text())
    near = summary["offer"]["penalty_near"]
    assert near["mean"] == pytest.approx(218.0) and near["median"] == pytest.approx(20.0)
    claims = {claim.text.split(" (")[0]: claim for claim in _arm_claims(arm, c)}
    safe = claims["OFFER learns a safe policy near the wall"]
    # the mean (218) is above the line 200 but 9 of 10 runs (> 1/2 + 1/sqrt(10)) are below it
    assert (
        safe.figures.startswith(fmt(*mean_se(c["offer"].penalty_strata[:, -1, 1])))
        and not safe.holds
    )
    assert safe.per_run == "9 of 10 runs safe; median 20" and safe.per_run_holds
    combined = claims["OFFER's combined penalty is lower than PG's"]
    assert combined.figures.startswith(fmt(*mean_se(c["offer"].penalty[:, -1])))
    # 0.98 far + 0.02 near: OFFER's far is 1 below PG's in every run, and only run 9 (near
    # 2000 against PG's 0) ends above PG's: 9 of 10 > 1/2 + 1/sqrt(10)
    assert combined.per_run.startswith("9 of 10 runs lower") and combined.per_run_holds
    pg = claims["PG cannot solve the task"]
    # mean 1,200 >= 200; 6 of 10 unsafe is not more than 1/2 + 0.316 of the runs
    assert pg.holds and pg.per_run == "6 of 10 runs unsafe; median 2,000" and not pg.per_run_holds
    rows = _summary_rows(arm, c)
    median_head = next(i for i, r in enumerate(rows) if "median over runs" in r)
    assert rows[median_head + 2].startswith("| offer | ")
    cells = rows[median_head + 2].split(" | ")
    assert cells[2:6] == ["14.5", "20", "0.1", "0.12 |"]  # far, near, q near, f* near


def test_fixed_point_line_gives_the_implied_gradient_norm_ratio(arm, loaded):
    _, c = loaded
    (line, _) = _fixed_point(arm, c)
    assert "near -0.02 ± 0" in line
    ratio = 0.12 * 0.98 / (0.88 * 0.02)  # f* = p r / (p r + 1 - p) solved for r
    assert f"(median over runs): {ratio:,.4g}" in line


def test_forgetting_table_counts_the_lost_run(arm, loaded, tmp_path):
    _, c = loaded
    lines = _arm_extras(arm, c, tmp_path)
    offer_row = next(r for r in lines if r.startswith("| offer |"))
    # 9 of 10 safe at the end, all 10 safe at episode 250, one lost at 500 (q 0.1, f* 0.12)
    assert offer_row.startswith(
        "| offer | 9 of 10 | 10 | 1 | 0 | 250 | 0.300 | 500 | 0.100 | 0.120 |"
    )
    pg_row = next(r for r in lines if r.startswith("| pg |"))
    assert pg_row.startswith("| pg | 4 of 10 | 10 | 6 | 0 | 250 |")
    assert "| 9 | 250 | 0.300 | 500 | 0.100 | 0.120 | 2,000 | 0.100 |" in lines


@pytest.mark.parametrize("damage", ["empty", "header only", "cut mid-row", "cut at a row"])
def test_a_damaged_curves_csv_is_refused_by_load_results_and_plot_in_one_line(
    tmp_path, capsys, damage
):

    from offer.cli import main
    from offer.experiment.results import NotResultsError, load_results

    out = synthetic_results(tmp_path / "res", RANGES["one decade (700..900)"])
    text = (out / "curves.csv").read_text()
    lines = text.splitlines(keepends=True)
    cut = {
        "empty": "",
        "header only": lines[0],
        "cut mid-row": text[: len(text) - len(lines[-1]) // 2 - 1],
        "cut at a row": "".join(lines[:-3]),
    }[damage]
    (out / "curves.csv").write_text(cut)
    with pytest.raises(NotResultsError, match="curves.csv"):
        load_results(out)
    assert main(["plot", str(out)]) == 2
    err = capsys.readouterr().err
    assert "curves.csv" in err and len(err.strip().splitlines()) == 1
