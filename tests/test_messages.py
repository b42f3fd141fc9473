"""Damaged results directories and unknown values give one line naming the file and the problem
(exit 2), or a correct figure: never a library's message, a traceback or a RuntimeWarning."""

import json
import warnings

import numpy as np
import pytest

from offer.cli import main
from offer.experiment import manifest
from offer.experiment.plots import figure_of, plot_results, seen_mean
from offer.experiment.results import RESULT_FILES, NotResultsError, load_results
from offer.experiment.saved import task_of
from testkit.results import RANGES, synthetic_results


@pytest.fixture
def results(tmp_path):
    return synthetic_results(tmp_path / "r", RANGES["one decade (700..900)"])


def damage(out, name: str, text: str) -> None:
    """Replace a results file and record it in the manifest (as if written so), so that what
    reads it meets the damage itself, not a checksum that no longer matches."""
    (out / name).write_text(text)
    manifest.record(out, *RESULT_FILES)


def one_line_error(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("offer: error: "), err
    return err


@pytest.mark.parametrize("name", ["config.json", "summary.json"])
def test_a_file_that_does_not_parse_is_named(results, name, capsys):
    text = (results / name).read_text()
    damage(results, name, text[:99] + '"cut')
    err = one_line_error(["plot", str(results)], capsys)
    assert f"{results / name} is not valid JSON (damaged or edited): " in err, err
    if name == "config.json":
        err = one_line_error(["evaluate", str(results)], capsys)
        assert f"{results / name} is not valid JSON (damaged or edited): " in err, err
        with pytest.raises(NotResultsError, match="config.json is not valid JSON"):
            task_of(results)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"envvars": "x"}, "envvars is not a table"),
        ({"envvars": {"variables": {"near": 3}}}, "envvars.variables is not a table"),
        ({"policy": [1]}, "policy is not a table"),
        ({"configs": [1]}, "configs is not a list of configs"),
        ({"configs": [{"algo": "offer", "eval_episodes": 0}]}, "eval_episodes must be an integer"),
    ],
)
def test_a_record_of_the_wrong_shape_is_named(results, change, words, capsys):
    record = {**json.loads((results / "config.json").read_text()), **change}
    damage(results, "config.json", json.dumps(record))
    if "configs" not in change:  # task_of needs no configs
        with pytest.raises(NotResultsError, match=words):
            task_of(results)
    err = one_line_error(["evaluate", str(results)], capsys)
    assert str(results / "config.json") in err and words in err, err


def test_a_curves_file_without_a_needed_column_is_named(results, capsys):
    lines = (results / "curves.csv").read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, c in enumerate(header) if c != "env_steps"]
    rows = [",".join(line.split(",")[i] for i in keep) for line in lines]
    damage(results, "curves.csv", "\n".join(rows) + "\n")
    err = one_line_error(["plot", str(results)], capsys)
    assert f"{results / 'curves.csv'} is damaged or edited: it has no column env_steps" in err


def test_a_record_without_task_or_variables_still_plots(results):
    record = json.loads((results / "config.json").read_text())
    del record["task"], record["envvars"]
    damage(results, "config.json", json.dumps(record))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert plot_results(results).is_file()


def test_fstar_before_its_values_are_seen_plots_what_is_known(results):
    """f* is NaN until a value is seen: no 'Mean of empty slice' warning, and the implied
    optimum is drawn at the points some run has it (nowhere when none has)."""
    res = load_results(results)
    curves = res["curves"]
    points = curves["episode"][(curves["algo"] == "offer") & (curves["run"] == 0)].size
    fstar = np.full(curves["fstar_near"].shape, np.nan)
    last = curves["episode"] == curves["episode"].max()
    fstar[last & (curves["run"] == 0)] = 0.25  # one run has seen it, at the last point
    for values, drawn in ((fstar, 1), (np.full_like(fstar, np.nan), 0)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            fig = figure_of({**res, "curves": {**curves, "fstar_near": values}})
        lines = [ln for ln in fig.axes[1].lines if "implied optimum" in ln.get_label()]
        assert len(lines) == drawn
        if drawn:
            assert lines[0].get_ydata().tolist() == [0.25] and points > 2


def test_a_figure_without_a_proposal_has_no_empty_legend(results):
    res = load_results(results)
    curves = {k: v for k, v in res["curves"].items() if not k.startswith(("q_", "fstar_"))}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = figure_of({**res, "curves": curves})
    assert fig.axes[1].get_legend() is None


def test_seen_mean_is_the_mean_of_the_finite_entries():
    x = np.array([[1.0, np.nan, np.nan], [3.0, 5.0, np.nan]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mean, seen = seen_mean(x)
    assert mean[:2].tolist() == [2.0, 5.0] and np.isnan(mean[2])
    assert seen.tolist() == [True, True, False]
