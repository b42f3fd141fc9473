"""The scripts under docs/ that the docs tell users to run, each at a tiny budget: the task
ablations (loaded as ``offer run FILE.py:FUNCTION`` does), the arm's sweep spec and its table,
and the mountain car's f* window script."""

import contextlib
import io
import json
import math
import re
import runpy
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import offer
import offer.cli
from offer.experiment.results import curves_of_results
from offer.experiment.sweep.local import load_spec

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
ARM = "docs/robot-arm/ablations.py"
TINY = dict(episodes=2, eval_every=2, eval_episodes=1)


def finite(curves) -> bool:
    """Whether a run's curves (penalties and proposal) are all finite."""
    return all(np.isfinite(x).all() for x in (curves.penalty, curves.penalty_strata, curves.q))


@pytest.mark.slow
def test_helicopter_uncontrolled_wind_trains():
    """The wind is drawn from p (no proposal parameters), the gust's proposal is still learned."""
    gust = offer.make("helicopter-gust")
    task = offer.load_task(f"{DOCS}/helicopter/ablation.py:uncontrolled_wind")
    assert task.name == "helicopter-gust-uncontrolled-wind"
    wind = task.envvars.members["wind"]
    assert type(wind).__name__ == "Uncontrolled" and wind.variable == gust.envvars.members["wind"]
    assert task.envvars.members["gust"] == gust.envvars.members["gust"]
    assert task.envvars.psi_size == gust.envvars.members["gust"].psi_size < gust.envvars.psi_size
    curves = offer.train(task, task.defaults.replace(**TINY), runs=1)
    assert curves.penalty.shape == (1, 2) and finite(curves)


@pytest.mark.slow
def test_robot_arm_ablation_tasks():
    """separate_features unshares the tile coding; graded_penalty charges a near miss (only)."""
    arm = offer.make("robot-arm")
    separate = offer.load_task(f"{REPO}/{ARM}:separate_features")
    assert separate.name == "robot-arm-separate" and separate.env == arm.env
    assert arm.features.shared is True and separate.features.shared is False
    assert separate.features == replace(arm.features, shared=False)
    curves = offer.train(separate, separate.defaults.replace(**TINY), runs=1)
    assert curves.penalty.shape == (1, 2) and finite(curves)
    graded = offer.load_task(f"{REPO}/{ARM}:graded_penalty")  # trained in arm_sweep
    assert graded.name == "robot-arm-graded" and graded.features == arm.features
    # arm straight at -0.7 rad: its tip at x = 1.5 cos 0.7 = 1.15, 0.05 short of the near wall
    state = arm.env.reset(None, jnp.ones(1))._replace(q=jnp.array([-0.7, 0.0, 0.0]))
    still = jnp.zeros(3)
    faithful, ablated = (float(t.env.step(None, state, still)[1]) for t in (arm, graded))
    assert 0 < ablated - faithful <= 20.0  # NEAR_MISS, linear in the 0.05 gap of a 0.3 margin
    far = state._replace(z=jnp.zeros(1))
    assert float(graded.env.step(None, far, still)[1]) == float(arm.env.step(None, far, still)[1])


def test_arm_ablations_spec(monkeypatch):
    """ablations.toml, from the repository root as the README runs it: 3 tasks x 3 points."""
    monkeypatch.chdir(REPO)
    spec = load_spec("docs/robot-arm/ablations.toml")
    assert spec.tasks == (
        "robot-arm",
        f"{ARM}:separate_features",
        f"{ARM}:graded_penalty",
    )
    assert spec.runs == 48 and spec.points == ({}, {"q_min": 0.2}, {"critic": "ac"})
    assert len(spec.cells()) == 9  # "9 cells" in docs/robot-arm/README.md


@pytest.fixture(scope="module")
def arm_sweep(tmp_path_factory) -> Path:
    """ablations.toml at a tiny budget, swept from the repository root: its faithful and graded
    tasks (the table re-evaluates graded cells; ``--gradients`` reads a robot-arm one), the
    default point, OFFER only. The sweep's directory."""
    tmp = tmp_path_factory.mktemp("arm-ablations")
    tasks = tomllib.loads((DOCS / "robot-arm/ablations.toml").read_text())["tasks"]
    tasks = [t for t in tasks if not t.endswith(":separate_features")]  # trained above
    spec = tmp / "tiny.toml"
    spec.write_text(
        f"tasks = {json.dumps(tasks)}\nalgos = ['offer']\nruns = 2\n"
        "[config]\nepisodes = 4\neval_every = 2\neval_episodes = 1\n"
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(REPO)
        assert offer.cli.main(["sweep", str(spec), "--out", str(tmp / "sweep")]) == 0
    return tmp / "sweep"


def run_script(path: Path, *args: str) -> str:
    """``python path *args``, in this process; what it prints."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", [str(path), *args])
        with contextlib.redirect_stdout(io.StringIO()) as out:
            runpy.run_path(str(path), run_name="__main__")
    return out.getvalue()


@pytest.mark.slow
def test_arm_ablations_table(arm_sweep):
    """``python docs/robot-arm/ablations.py SWEEP`` prints one row per cell, finite numbers."""
    cells = json.loads((arm_sweep / "sweep.json").read_text())["cells"]
    assert len(cells) == 2 and all(c["status"] == "done" for c in cells.values())
    for name in cells:
        assert finite(curves_of_results(arm_sweep / name)["offer"])
    rows = run_script(REPO / ARM, str(arm_sweep)).splitlines()
    assert rows[0].startswith("| cell | algo | combined |") and rows[1].startswith("|---|")
    faithful, graded = [row.split(" | ") for row in rows[2:] if row]
    assert faithful[:2] == ["| robot-arm", "offer"] and faithful[-1] == " |"  # not re-evaluated
    assert "graded_penalty" in graded[0] and graded[1] == "offer"
    assert re.fullmatch(r"[\d,.]+ \([0-2] safe\) \|", graded[-1])  # on the faithful penalty
    assert all("nan" not in cell for row in (faithful, graded) for cell in row)


@pytest.mark.slow
def test_arm_gradient_norms(arm_sweep):
    """``python docs/robot-arm/ablations.py --gradients DIR`` on a robot-arm results directory:
    one row a run, finite squared norms and fractions of saturated steps."""
    (cell,) = [c for c in arm_sweep.iterdir() if c.name.startswith("robot-arm--")]
    rows = json.loads(run_script(REPO / ARM, "--gradients", str(cell)))
    assert [r["run"] for r in rows] == [0, 1]
    for row in rows:
        assert all(math.isfinite(row[k]) and row[k] >= 0 for k in ("g2_far", "g2_near"))
        assert all(0 <= row[k] <= 1 for k in ("saturated_far", "saturated_near"))


@pytest.mark.slow
def test_fstar_window():
    """``python docs/mountain-car/fstar_window.py 2 4``: both intervals' lines, finite q."""
    lines = run_script(DOCS / "mountain-car/fstar_window.py", "2", "4").splitlines()
    assert len(lines) == 6
    for head, every in zip(lines[::3], (250, 2500), strict=True):
        found = re.match(rf"intervals of {every}: q (\S+) ± (\S+), f\* ", head)
        assert found and 0 < float(found[1]) < 1 and math.isfinite(float(found[2]))
    assert all(line.startswith("  f* over training: [") for line in lines[1::3])
    assert all(line.startswith("  q over training:  [") for line in lines[2::3])


LEVERS = ["pg", "offer-defensive", "offer-defensive-trust-squashed", "pg-trust-residual"]


@pytest.mark.parametrize(
    "names",
    [  # the slow suite: PG's row and the defensive one paired with it; -m full: the policies too
        pytest.param(LEVERS[:2], marks=pytest.mark.slow, id="two"),
        pytest.param(LEVERS, marks=pytest.mark.full, id="four"),
    ],
)
def test_helicopter_levers(tmp_path, names):
    """``python docs/helicopter/levers.py 2 4 --rows ...``: one JSON line per row asked for,
    its levers and policy applied."""
    out = run_script(DOCS / "helicopter/levers.py", "2", "4", "--rows", *names)
    rows = [json.loads(line) for line in out.splitlines()]
    assert [
        (r["row"], r["algo"], r.get("defensive"), r.get("trust_ratio"), r["policy"]) for r in rows
    ] == [
        ("pg", "pg", None, None, "linear"),
        ("offer-defensive", "offer", 0.1, None, "linear"),
        ("offer-defensive-trust-squashed", "offer", 0.1, 3.0, "squashed"),
        ("pg-trust-residual", "pg", None, 3.0, "residual"),
    ][: len(names)]
    for r in rows:
        assert len(r["expected"]) == 2 and all(math.isfinite(x) for x in r["expected"])
        assert all(0 <= c <= 1 for c in r["crashed_gust"])
    assert rows[0]["max_w"] == 1.0  # PG: w = 1
    assert rows[1]["max_w"] <= 10.0 * (1 + 1e-5)  # defensive 0.1: w <= 1/lambda
    saved = tmp_path / "levers.jsonl"
    saved.write_text(out)
    printed = run_script(DOCS / "helicopter/levers.py", "--table", str(saved)).splitlines()
    assert len(printed) == 2 + len(names)
    assert "s.e.)" in printed[3]  # offer-defensive paired with pg


PGPE_ROWS = {  # a row's (algo, learner, policy)
    "pgpe-pg-lr-0.0002": ("pg", "pgpe", "linear"),
    "pgpe-offer-lr-0.0002": ("offer", "pgpe", "linear"),
    "pgpe-pg-residual-64-sigma-0.001": ("pg", "pgpe", "residual-64"),
    "pgpe-offer-residual-64-sigma-0.001": ("offer", "pgpe", "residual-64"),
    "pgpe-offer-sigma-0.001-lr-0.0002-pgust-0.04": ("offer", "pgpe", "linear"),
    "ppo-pg-lr-3e-06": ("pg", "ppo", "linear"),
    "ppo-offer-lr-3e-06": ("offer", "ppo", "linear"),
}


@pytest.mark.parametrize(
    "names",
    [  # the slow suite: the network's PGPE pair and OFFER-PPO; -m full: every kind of row
        pytest.param([*list(PGPE_ROWS)[2:4], "ppo-offer-lr-3e-06"], marks=pytest.mark.slow, id="3"),
        pytest.param(list(PGPE_ROWS), marks=pytest.mark.full, id="every-kind"),
    ],
)
def test_pgpe_helicopter_rows(tmp_path, names):
    """``python docs/pgpe/helicopter.py 2 200 --rows ...``: the start and PGPE rows (one
    iteration of 100 episodes here), each its sampler and policy, then their table, each OFFER
    row paired with PG's of the same levers; a frontier row trained at its own P(gust)."""
    names = ["start", *names]
    out = run_script(DOCS / "pgpe/helicopter.py", "2", "200", "--rows", *names)
    rows = [json.loads(line) for line in out.splitlines()]
    assert [r["row"] for r in rows] == names
    assert "algo" not in rows[0]  # the baseline controller, untrained
    assert [(r["algo"], r["learner"], r["policy"]) for r in rows[1:]] == [
        PGPE_ROWS[n] for n in names[1:]
    ]
    for r in rows[1:]:
        assert r["curve_episode"][-1] == 200
        assert len(r["curve_calm"]) == len(r["curve_gust"]) == 2  # per run
        assert len(r["curve_calm"][0]) == len(r["curve_episode"])
        assert ("std_final" in r) == (r["learner"] == "ppo")
        assert r.get("p_gust") == (0.04 if r["row"].endswith("-pgust-0.04") else None)
        if r["learner"] == "ppo":  # the learned std starts at the task's sigma, 0.02; 4 steps
            assert all(abs(s - 0.02) < 1e-3 for s in r["std_final"])
    for r in rows:
        assert len(r["expected"]) == 2 and all(math.isfinite(x) for x in r["expected"])
    saved = tmp_path / "pgpe.jsonl"
    saved.write_text(out)
    printed = run_script(DOCS / "pgpe/helicopter.py", "--table", str(saved)).splitlines()
    assert len(printed) == 2 + len(names)
    for name, line in zip(names, printed[2:], strict=True):
        paired = "-offer-" in name and name.replace("-offer-", "-pg-") in names
        assert ("%" in line.split("|")[-2]) == paired, line


ALLOCATION_ROWS = [
    ("pg", "iid", 0.001),
    ("pg", "systematic", 0.001),
    ("offer", "iid", 0.001),
    ("offer", "systematic", 0.001),
    ("offer", "iid", 0.25),
    ("offer", "systematic", 0.25),
]


@pytest.mark.parametrize(
    "flags",
    [  # the slow suite: the floor's two rows (both allocations); -m full: all six
        pytest.param(["--floor"], marks=pytest.mark.slow, id="floor"),
        pytest.param([], marks=pytest.mark.full, id="every-row"),
    ],
)
def test_ppo_allocation_rows(tmp_path, flags):
    """``python docs/ppo/allocation.py 2 100``: every row its sampler, allocation and floor (pg's
    proposal is p, a floored proposal stays inside [q_min, 1 - q_min]), then the table with each
    systematic row paired with its iid row and each floor row with its floorless row."""
    out = run_script(DOCS / "ppo/allocation.py", "2", "100", *flags)
    rows = [json.loads(line) for line in out.splitlines()]
    expected = ALLOCATION_ROWS[4:] if flags else ALLOCATION_ROWS
    assert [(r["algo"], r["allocation"], r["q_min"]) for r in rows] == expected
    for r in rows:
        if r["algo"] == "pg":
            assert r["q_gust_range"] == pytest.approx([0.01, 0.01], rel=1e-5)
        if r["q_min"] == 0.25:
            low, high = r["q_gust_range"]
            assert 0.25 - 1e-6 <= low and high <= 0.75 + 1e-6
        assert len(r["expected"]) == 2 and all(math.isfinite(x) for x in r["expected"])
    start = json.loads(run_script(DOCS / "ppo/allocation.py", "2", "--start"))
    assert start["algo"] == "start" and len(start["calm"]) == 2
    saved = tmp_path / "allocation.jsonl"
    saved.write_text(out + json.dumps(start) + "\n")
    printed = run_script(DOCS / "ppo/allocation.py", "--table", str(saved)).splitlines()
    cells = [line.split("|")[-3:-1] for line in printed[2:]]
    assert len(cells) == len(rows) + 1
    paired = [[")" in c for c in pair] for pair in cells]  # "(k s.e.)" or "(identical runs)"
    # systematic rows pair with their iid row; floor rows with their floorless row, if run
    floors = [[False, not flags], [True, not flags]]
    assert paired == ([] if flags else [[False, False], [True, False]] * 2) + floors + [
        [False, False]
    ]


@pytest.mark.slow
def test_robust_table(tmp_path):
    """``python docs/robust/table.py 2 robot-arm --episodes 500``: faithful and robust rows of
    OFFER and PG (and squashing alone), the arm's lost runs counted, and the table printed."""
    out = run_script(DOCS / "robust/table.py", "2", "robot-arm", "--episodes", "500")
    rows = [json.loads(line) for line in out.splitlines()]
    assert [(r["preset"], r["algo"]) for r in rows] == [
        (p, a) for p in ("faithful", "robust", "squashed") for a in ("offer", "pg")
    ]
    assert all(0 <= r["lost"] <= r["safe_at_end"] + r["lost"] <= 2 for r in rows)
    saved = tmp_path / "rows.jsonl"
    saved.write_text(out)
    printed = run_script(DOCS / "robust/table.py", "--table", str(saved))
    assert printed.count("| robot-arm |") == 6 and "s.e.)" in printed


@pytest.mark.slow
def test_robust_rows_from_a_report(tmp_path, monkeypatch):
    """``docs/robust/table.py --from-report``: each panel's faithful and robust rows, read back
    from an ``offer reproduce`` report (a tiny one, panel a), with the final penalties it saved."""
    from offer.experiment.results import curves_of_results
    from offer.studies import reproduce as study

    tiny = {"runs": 2, "episodes": 20, "eval_every": 10, "eval_episodes": 2}
    monkeypatch.setattr(study, "QUICK", tiny)
    study.reproduce(tmp_path, quick=True, panels=study.PANELS[:1], lean=True)
    out = run_script(DOCS / "robust/table.py", "--from-report", str(tmp_path))
    rows = [json.loads(line) for line in out.splitlines()]
    assert [(r["preset"], r["algo"]) for r in rows] == [
        ("faithful", "offer"),
        ("faithful", "pg"),
        ("robust", "offer"),
        ("robust", "pg"),
    ]
    saved = curves_of_results(tmp_path / "panel-a" / "robust")["offer"].penalty[:, -1]
    np.testing.assert_allclose(rows[2]["penalty"], saved)


def test_the_wind_pages_significance_table_is_the_scripts_output_on_the_benchmark():
    """``python docs/example-cartpole-wind/significance.py docs/benchmark/runs.csv`` prints the
    table that the page shows, row for row, and each method's part from the strong winds is the
    p-weighted sum of its strata beyond 2 std, never more than the whole."""
    pytest.importorskip("gymnax")
    page = (DOCS / "example-cartpole-wind" / "README.md").read_text()
    script = DOCS / "example-cartpole-wind" / "significance.py"
    printed = run_script(script, str(DOCS / "benchmark" / "runs.csv")).splitlines()
    rows = [line for line in printed if line.startswith("| ") and "---" not in line][1:]
    assert len(rows) == 21 and printed[0] == "P(|w| > 2) = 0.0455"
    for row in rows:
        shown = row.replace("|w|", "\\|w\\|")
        assert shown in page, row
        cells = [c.strip() for c in row.strip("|").split("|")]
        total, strong = float(cells[2].split(" ± ")[0]), float(cells[3])
        assert 0 <= strong <= total * 1.001, row


def _row(name: str, algo: str | None, policy: str, calm: list, crashed: list, **more) -> dict:
    """A row of docs/pgpe/helicopter.py with the fields the plots read (two runs, 3 points)."""
    row = {"row": name, "policy": policy, "runs": 2, "calm": calm, "crashed_gust": crashed}
    curve = {k: [[3000.0, 2000.0, 1000.0]] * 2 for k in ("curve", "curve_calm", "curve_gust")}
    curve["curve_episode"] = [0, 5000, 10000]
    return {**row, **({} if algo is None else {"algo": algo}), **curve, **more}


def test_the_frontier_joins_offers_rows_by_controller_in_order_of_their_gust_weight(tmp_path):
    """``docs/helicopter/frontier.py``: each frontier is one controller's OFFER rows (its row at
    the task's P(gust) and those trained at another), sorted by P(gust); PG's rows and a single
    point are no frontier; the figure and the curves' figure are written."""
    rows = [
        _row("start", None, "linear", [679.0, 679.0], [0.4, 0.4]),
        _row("lin-pgust-0.04", "offer", "linear", [900.0, 1100.0], [0.1, 0.2], p_gust=0.04),
        _row("lin", "offer", "linear", [700.0, 800.0], [0.3, 0.2]),
        _row("lin-pgust-0.0025", "offer", "linear", [600.0, 600.0], [0.5, 0.3], p_gust=0.0025),
        _row("net", "offer", "residual-64", [650.0, 650.0], [0.2, 0.2]),
        _row("net-pgust-0.02", "offer", "residual-64", [700.0, 660.0], [0.1, 0.1], p_gust=0.02),
        _row("pg-net", "pg", "residual-64", [300.0, 400.0], [0.5, 0.4]),
        _row("fixed", "offer", "residual-32", [640.0, 640.0], [0.2, 0.2]),
    ]
    saved = tmp_path / "rows.jsonl"
    saved.write_text("".join(json.dumps(r) + "\n" for r in rows))
    frontier = runpy.run_path(str(DOCS / "helicopter/frontier.py"))
    found = frontier["frontiers"](rows)
    expected = {
        ("linear", "lin"): [(0.0025, 0.4, 600.0), (0.01, 0.25, 750.0), (0.04, 0.15, 1000.0)],
        ("residual network", "net"): [(0.01, 0.2, 650.0), (0.02, 0.1, 680.0)],
    }
    assert list(found) == list(expected)
    for key, points in expected.items():
        np.testing.assert_allclose(found[key], points)
    run_script(DOCS / "helicopter/frontier.py", str(tmp_path / "frontier.png"), str(saved))
    run_script(DOCS / "helicopter/curves.py", str(tmp_path / "curves.png"), str(saved))
    for name in ("frontier.png", "curves.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_the_actions_table_gives_the_network_s_gain_on_the_gains():
    """``docs/helicopter/actions.py``'s table: where r = c a the gain is 1 + c with all of r's
    energy along a; where r is orthogonal to a the gain is 1 with none; each stratum's steps are
    shared out over the bins of the error's size (which bin by EDGES)."""
    actions = runpy.run_path(str(DOCS / "helicopter/actions.py"))
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 4))
    orthogonal = np.stack([a[:, 1], -a[:, 0], a[:, 3], -a[:, 2]], axis=1)
    size = np.array([[0.1], [0.3], [0.3], [3.0], [5.0], [5.0]])
    flown = {
        "calm": {"size": size, "a": a, "r": 0.5 * a},
        "gust": {"size": size, "a": a, "r": orthogonal},
    }
    lines = actions["table"](flown)
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines.splitlines()[2:]]
    assert [(r[0], r[1], r[2]) for r in rows] == [
        (edge, stratum, share)
        for edge, share in (
            ("[0, 0.25)", "16.7%"),
            ("[0.25, 0.5)", "33.3%"),
            ("[2, 4)", "16.7%"),
            ("[4, inf)", "33.3%"),
        )
        for stratum in ("calm", "gust")
    ]
    assert {(r[1], r[5], r[6]) for r in rows} == {("calm", "1.50", "100%"), ("gust", "1.00", "0%")}
    # r linear in phi (with its bias entry): all of its variance explained; r drawn apart from
    # phi: about (entries of phi - 1) / steps of it, by chance; the two pooled: some of it
    phi = np.concatenate([rng.normal(size=(500, 3)), np.ones((500, 1))], axis=1)
    r = {"calm": phi @ rng.normal(size=(4, 4)), "gust": rng.normal(size=(500, 4))}
    share = actions["linear_share"]({k: {"phi": phi, "r": v} for k, v in r.items()})
    found = dict(part.split() for part in share.split(": ")[1].split(", "))
    assert found["calm"] == "100%" and int(found["gust"][:-1]) <= 2, share
    assert 2 < int(found["both"][:-1]) < 100, share


def test_the_floor_table_pairs_every_row_with_the_best_by_run():
    """``docs/benchmark/cartpole_floor.py``'s table: each row minus ``fixed-is``'s, the mean
    and s.e. of the per-run differences (by hand: 1, 3 and 5 -> +3.0 ± 1.2), blank for the best."""
    floor = runpy.run_path(str(DOCS / "benchmark/cartpole_floor.py"))
    best = {"row": "fixed-is", "q_min": 0.001, "expected": [10.0, 20.0, 30.0]}
    other = {"row": "offer-q-min-0.25", "q_min": 0.25, "expected": [11.0, 23.0, 35.0]}
    for r in (best, other):
        r |= {"calm": r["expected"], "gust": r["expected"], "q_gust_final": [0.5, 0.5, 0.5]}
    lines = floor["table"]([best, other]).splitlines()
    assert lines[2].endswith("| 0.50 |  |")
    se = np.std([1.0, 3.0, 5.0], ddof=1) / np.sqrt(3)  # 1.15
    assert lines[3].endswith(f"| +3.0 ± {se:.1f} ({3 / se:.1f} s.e.) |"), lines[3]
    assert "| 20.0 ± 5.8 |" in lines[2]  # mean 20, s.e. 10 / sqrt(3)


@pytest.mark.slow
def test_floor_rows():
    """``python docs/benchmark/cartpole_floor.py 2 20 fixed-is offer-q-min-0.25``: each row
    its sampler and floor (the floored proposal inside [q_min, 1 - q_min]); an unknown row is
    refused naming the rows."""
    path = DOCS / "benchmark/cartpole_floor.py"
    out = run_script(path, "2", "20", "fixed-is", "offer-q-min-0.25")
    rows = [json.loads(line) for line in out.splitlines()]
    assert [(r["algo"], r["q_min"]) for r in rows] == [("fixed-is", 0.001), ("offer", 0.25)]
    assert all(0.25 - 1e-6 <= q <= 0.75 + 1e-6 for q in rows[1]["q_gust_final"])
    assert all(len(r["expected"]) == 2 and all(map(math.isfinite, r["expected"])) for r in rows)
    with pytest.raises(SystemExit, match="unknown row"):
        run_script(path, "2", "no-such-row")
