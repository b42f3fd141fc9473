"""Every figure a command writes is readable whatever the data's range: labelled ticks on every
penalty axis, a legend, axis labels; and ``offer compare``'s figure has a colour per algorithm,
legible parameter labels (no hashes) and a median per cell.

The figures are read back from matplotlib's artists after a draw (which formats the labels)."""

import hashlib
import json

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from offer.experiment.plots import colours_of, figure_of, penalty_scale, plot_results
from offer.experiment.results import load_results
from offer.experiment.sweep import compare as compare_mod
from offer.experiment.sweep.local import INDEX, Cell
from testkit.results import RANGES, synthetic_results

TASK_FILE = "exp/tasks.py:make"  # a task given as a file: its cells' names hold a hash
NAMES = {"offer": "OFFER", "pg": "PG baseline", "ac": "ac"}  # as the figure's labels name them
DIGEST = hashlib.sha1(TASK_FILE.encode()).hexdigest()[:6]


def labelled_ticks(axis) -> list[str]:
    """The non-empty, visible tick labels (major and minor) inside the axis's view limits."""
    lo, hi = sorted(axis.get_view_interval())
    slack = 1e-9 * max(abs(lo), abs(hi), 1.0)
    texts = []
    for minor in (False, True):
        locs = axis.get_ticklocs(minor=minor)
        ticks = axis.get_minor_ticks(len(locs)) if minor else axis.get_major_ticks(len(locs))
        for loc, tick in zip(locs, ticks, strict=True):
            label = tick.label1
            if lo - slack <= loc <= hi + slack and label.get_visible() and label.get_text():
                texts.append(label.get_text())
    return texts


def _check_penalty_axis(ax, axis_name="y"):
    axis = ax.yaxis if axis_name == "y" else ax.xaxis
    texts = labelled_ticks(axis)
    assert len(texts) >= 2, (ax.get_title(), axis.get_scale(), axis.get_view_interval(), texts)
    assert len(set(texts)) == len(texts), texts  # distinct: no '700' twice from rounding
    assert (ax.get_ylabel() if axis_name == "y" else ax.get_xlabel()).strip()
    offset = axis.get_offset_text().get_text()
    assert not offset, f"an offset ({offset}) makes the labels unreadable on their own"
    legend = ax.get_legend()
    assert legend is not None and legend.get_texts(), ax.get_title()
    assert all(t.get_fontsize() >= 8 for t in legend.get_texts())
    assert all(t.get_fontsize() >= 8 for t in axis.get_ticklabels())
    return texts


@pytest.mark.parametrize("name", list(RANGES))
def test_every_penalty_axis_of_the_results_figure_has_labelled_ticks(tmp_path, name):
    out = synthetic_results(tmp_path / "r", RANGES[name])
    fig = figure_of(load_results(out))
    fig.draw_without_rendering()
    ax_curve, ax_q, ax_runs = fig.axes
    for ax in (ax_curve, ax_runs):
        _check_penalty_axis(ax)
    assert ax_curve.get_xlabel().strip() and ax_q.get_legend() is not None
    assert len(labelled_ticks(ax_q.yaxis)) >= 2
    # the file is written from the same figure
    path = plot_results(out)
    assert path == out / "figure.png" and path.stat().st_size > 10_000


def test_the_scale_follows_the_data():
    assert penalty_scale([700, 900])[0] == "linear"  # < 2 decades
    assert penalty_scale([-20, -5])[0] == "linear"
    assert penalty_scale([5, 5])[0] == "linear"
    assert penalty_scale([0, 3])[0] == "linear"
    assert penalty_scale([1, 1e5]) == ("log", {})
    assert penalty_scale([0, 2.5, 1e5]) == ("symlog", {"linthresh": 1.0})
    assert penalty_scale([0, 0.03, 1e5]) == ("symlog", {"linthresh": 0.01})
    assert penalty_scale([np.nan, np.inf, 1.0, 2.0])[0] == "linear"


def test_each_algorithm_has_its_own_colour():
    colours = colours_of(["offer", "pg", "ac", "ppo", "offer"])
    assert list(colours) == ["offer", "pg", "ac", "ppo"]
    assert colours["offer"] == "tab:blue" and colours["pg"] == "black"
    assert len({to_rgba(c) for c in colours.values()}) == 4


# offer compare


def _sweep(root, penalties, algos=("offer", "pg")):
    """A sweep directory of the file task with cells alpha x seed, as ``offer sweep`` writes
    it (sweep.json and one results directory per cell); cell k gets ``penalties`` + 10 k."""
    cells = {}
    k = 0
    for alpha in (0.03, 0.1):
        for seed in (0, 1):
            cell = Cell(TASK_FILE, seed, {"alpha": alpha})
            assert DIGEST in cell.name
            synthetic_results(root / cell.name, penalties + 10.0 * k, algos, seed)
            cells[cell.name] = {
                "task": TASK_FILE,
                "seed": seed,
                "params": {"alpha": alpha},
                "status": "done",
            }
            k += 1
    (root / INDEX).write_text(json.dumps({"cells": cells}))
    return root


@pytest.mark.parametrize("name", list(RANGES))
def test_compare_figure_has_labelled_ticks_and_a_legend(tmp_path, name):
    rows = compare_mod.rows_of([_sweep(tmp_path / "s", RANGES[name])])
    fig = compare_mod.figure_of(rows)
    fig.draw_without_rendering()
    ax_cells, ax_curves = fig.axes
    _check_penalty_axis(ax_cells, "x")
    _check_penalty_axis(ax_curves, "y")


def test_compare_figure_colours_labels_and_medians(tmp_path):
    penalty = np.array([[1.0, 1.0, 800.0], [1.0, 1.0, 820.0], [1.0, 1.0, 900.0], [1.0, 1.0, 2e3]])
    algos = ("offer", "pg", "ac")  # an algorithm plots.COLOURS does not know
    rows = compare_mod.rows_of([_sweep(tmp_path / "s", penalty, algos)])
    fig = compare_mod.figure_of(rows)
    fig.draw_without_rendering()
    ax_cells, ax_curves = fig.axes
    labels = [t.get_text() for t in ax_cells.get_yticklabels()]
    assert len(labels) == len(rows) == 4 * 3
    # a label of the parameters that differ between cells, then the algorithm; no hash
    assert {lab.rsplit(" (", 1)[0] for lab in labels} == {
        f"alpha={a}, seed={s}" for a in ("0.03", "0.1") for s in (0, 1)
    }
    texts = [*labels, *(t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts())]
    texts += [ax.get_title() for ax in fig.axes]
    assert not [t for t in texts if DIGEST in t or "tasks.make" in t], texts
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            assert all(t.get_fontsize() >= 8 for t in axis.get_ticklabels()), ax.get_title()
    # the row at y = i is rows[i]: its mean marker has its algorithm's colour, one per algorithm
    colour_of: dict[str, set] = {}
    means = [line for line in ax_cells.lines if line.get_marker() == "o"]
    for line in means:
        for x, y in zip(line.get_xdata(), line.get_ydata(), strict=True):
            r = rows[int(y)]
            assert x == pytest.approx(r["penalty_mean"])
            assert labels[int(y)].endswith(f"({NAMES[r['algo']]})")
            colour_of.setdefault(r["algo"], set()).add(to_rgba(line.get_color()))
    assert set(colour_of) == set(algos) and all(len(c) == 1 for c in colour_of.values())
    assert len({next(iter(c)) for c in colour_of.values()}) == len(algos)
    # a median marker per cell and algorithm, at the row's median
    medians = {
        int(y): x
        for line in ax_cells.lines
        if line.get_marker() == "D"
        for x, y in zip(line.get_xdata(), line.get_ydata(), strict=True)
    }
    assert sorted(medians) == list(range(len(rows)))
    for i, r in enumerate(rows):
        assert medians[i] == pytest.approx(r["penalty_median"])
    legend = [t.get_text() for t in ax_cells.get_legend().get_texts()]
    assert "median over runs" in legend and any("OFFER" in t for t in legend)
    # the curves of the best cells: each in its algorithm's colour
    for line in ax_curves.lines:
        algo = next(a for a in algos if line.get_label().endswith(f"({NAMES[a]})"))
        assert to_rgba(line.get_color()) == next(iter(colour_of[algo]))


def test_compare_table_writes_fmt_numbers_and_medians(tmp_path):
    penalty = np.array([[1.0, 1.0, 800.0], [1.0, 1.0, 820.0], [1.0, 1.0, 900.0], [1.0, 1.0, 2e3]])
    rows = compare_mod.rows_of([_sweep(tmp_path / "s", penalty)])
    text = compare_mod.table(rows)
    best = rows[0]  # cell 0: finals 800, 820, 900, 2000 in some order; mean 1,130
    assert best["penalty_mean"] == pytest.approx(1130.0)
    assert f"| {best['cell']} | {best['algo']} | 1,130 ± 290 (median 860) |" in text
    assert "e+" not in text and "±nan" not in text


def test_compare_labels_a_results_directory_by_its_name(tmp_path):
    penalty = RANGES["one decade (700..900)"]
    named = (("a", 0), ("b", 1))
    dirs = [synthetic_results(tmp_path / name, penalty, seed=seed) for name, seed in named]
    rows = compare_mod.rows_of(dirs)
    assert sorted(compare_mod.labels_of(rows)) == [
        "a (OFFER)",
        "a (PG baseline)",
        "b (OFFER)",
        "b (PG baseline)",
    ]
