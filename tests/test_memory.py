"""The memory estimate of a run (``core/memory.py``) against what XLA and Python really allocate,
and the command line's refusal, before anything is allocated, of runs that cannot fit."""

import contextlib
import io
import re
import time
import tracemalloc

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.cli import main
from offer.core import memory
from offer.core.config import ConfigError
from offer.core.memory import (
    GIB,
    check_evaluation_memory,
    check_memory,
    estimate,
    footprint,
    run_estimate,
)
from offer.core.train import Curves, make_train
from offer.experiment.results import load_results, save_results

LOW, HIGH = 0.5, 4.0  # the estimate is within these factors of what is measured


def compiled_peak(task, config, runs: int) -> int:
    """Bytes XLA's buffer assignment gives one chunk of ``runs`` runs: its arguments, outputs
    and temporaries, less what the donated state shares with the outputs."""
    trainer = make_train(task, config)
    states = jax.eval_shape(jax.vmap(trainer.init), jax.ShapeDtypeStruct((runs, 2), jnp.uint32))
    stats = jax.jit(trainer.chunk, donate_argnums=0).lower(states).compile().memory_analysis()
    return (
        stats.temp_size_in_bytes
        + stats.argument_size_in_bytes
        + stats.output_size_in_bytes
        - stats.alias_size_in_bytes
    )


CASES = {  # a chunk whose peak is the evaluation's episodes, and one whose is training's
    "evaluation": ("mountain-car-unaliased", 8, {}),
    "training": ("mountain-car-unaliased", 8, {"eval_episodes": 1, "batch_size": 16}),
    "strata": ("robot-arm-continuous", 4, {}),  # 24 strata, each episode a copy of theta
    "network": ("helicopter-hover", 2, {"eval_episodes": 1, "batch_size": 4}),
}


def _case_task(name: str):
    task_name, runs, changes = CASES[name]
    task = offer.make(task_name)
    if name == "network":
        from offer.tasks.mlp import with_mlp

        task = with_mlp(task)
    return task, task.defaults.replace(**changes), runs


def check_chunk(name: str) -> None:
    task, config, runs = _case_task(name)
    need = run_estimate(task, config, runs)
    measured = compiled_peak(task, config, runs)
    ratio = need.device / measured
    print(f"{name}: estimate {need.device:,} B, XLA {measured:,} B, {ratio:.2f}x")
    assert LOW <= ratio <= HIGH, (name, need, measured)


@pytest.mark.slow
def test_the_estimate_is_near_the_compiled_peak_of_a_chunk():
    check_chunk("evaluation")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["training", "strata", "network"])
def test_the_estimate_is_near_the_compiled_peak_of_every_kind_of_chunk(name):
    check_chunk(name)


def test_the_estimate_of_the_rows_is_near_what_writing_and_reading_them_allocates(tmp_path):
    """curves.csv's rows as Python objects: the peak of saving and of loading them back."""
    task = offer.make("robot-arm-continuous")  # 24 strata: many columns
    ev, runs, points = task.envvars, 2, 2000
    rng = np.random.default_rng(0)

    def values(*shape):
        return rng.random((runs, points, *shape)).astype(np.float32)

    curves = Curves(
        "offer",
        np.arange(points) * 2,
        rng.integers(0, 10**6, (runs, points)),
        values(),
        values(ev.n_strata),
        values(),
        values(len(ev.report_names())),
        values(len(ev.fstar_names())),
        values(),
        values(),
        values(),
    ).named(task)
    need = estimate(footprint(task, task.defaults), runs, 1, 1, 1, points)
    tracemalloc.start()
    try:
        save_results(tmp_path / "r", task, {"configs": []}, [curves])
        saving = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        load_results(tmp_path / "r")
        loading = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    measured = max(saving, loading)
    print(f"rows: estimate {need.rows:,} B, measured {measured:,} B")
    assert LOW <= need.rows / measured <= HIGH, (need.rows, saving, loading)


def test_the_estimate_grows_with_each_lever():
    task = offer.make("mountain-car-unaliased")
    fp = footprint(task, task.defaults)
    base = estimate(fp, 4, 1, 10, 2, 41)
    assert estimate(fp, 8, 1, 10, 2, 41).total == 2 * base.total  # linear in runs
    assert estimate(fp, 4, 1, 20, 2, 41).evaluation == 2 * base.evaluation
    assert estimate(fp, 4, 64, 10, 2, 41).training == 64 * base.training
    assert estimate(fp, 4, 1, 10, 2, 82).rows == 2 * base.rows
    assert base.rollouts == max(base.training, base.evaluation)


def test_a_run_that_does_not_fit_is_refused_with_both_figures_and_what_to_lower(monkeypatch):
    task = offer.make("mountain-car-unaliased")
    need = run_estimate(task, task.defaults, 48)
    monkeypatch.setattr(memory, "device_available", lambda: None)
    monkeypatch.setattr(memory, "host_available", lambda: need.total // 4)
    with pytest.raises(ConfigError) as err:
        check_memory(task, [task.defaults], 48)
    text = str(err.value)
    assert f"{need.total / GIB:.3g} GiB" in text and f"{need.total // 4 / GIB:.3g} GiB" in text
    assert re.search(r"lower runs \(at most about 1[12] fit\)", text), text
    monkeypatch.setattr(memory, "host_available", lambda: need.total)
    check_memory(task, [task.defaults], 48)  # fits: nothing said
    # an accelerator: its memory holds the state and rollouts, the host the rows
    monkeypatch.setattr(memory, "device_available", lambda: need.device // 2)
    with pytest.raises(ConfigError, match="of accelerator memory"):
        check_memory(task, [task.defaults], 48)


def test_an_evaluation_that_does_not_fit_is_refused(monkeypatch):
    task = offer.make("mountain-car-unaliased")
    monkeypatch.setattr(memory, "device_available", lambda: None)
    monkeypatch.setattr(memory, "host_available", lambda: 10 * GIB)
    check_evaluation_memory(task, 48, 10)
    with pytest.raises(ConfigError, match=r"lower the episodes per stratum \(--episodes, at most"):
        check_evaluation_memory(task, 48, 10**7)


def run_cli(argv: list[str]) -> tuple[int, str, float]:
    err = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue(), time.perf_counter() - start


def test_the_command_line_refuses_huge_runs_at_once_and_writes_nothing(tmp_path):
    """runs = 10**9 in a TOML record, --runs 10**9, and huge episodes or evaluation episodes:
    one line, exit 2, in seconds, and no results directory (nothing allocated or written)."""
    record = tmp_path / "huge.toml"
    record.write_text('task = "mountain-car-unaliased"\nruns = 1000000000\n')
    out = tmp_path / "out"
    small = ["--episodes", "4", "--eval-every", "2", "--out", str(out)]
    cases = {
        "toml runs": (["run", "--config", str(record), *small], "1,000,000,000 run(s)"),
        "--runs": (["run", "robot-arm", "--runs", "1000000000", *small], "GiB free"),
        "episodes=1e12": (["run", "robot-arm", "--set", "episodes=1e12"], "at most 2,147,483,647"),
        "episodes=1e30": (["run", "robot-arm", "--set", "episodes=1e30"], "at most"),
        "eval_episodes": (
            ["run", "robot-arm", "--runs", "2", "--set", "eval_episodes=2000000000", *small],
            "lower eval_episodes",
        ),
        "batch_size": (
            ["run", "robot-arm", "--runs", "2", "--set", "batch_size=2000000000", *small],
            "lower batch_size",
        ),
    }
    for name, (argv, words) in cases.items():
        code, err, seconds = run_cli(argv)
        assert code == 2, (name, err)
        assert err.count("\n") == 1 and err.startswith("offer: error: "), (name, err)
        assert words in err, (name, err)
        assert seconds < 5.0, (name, seconds)
        assert not out.exists(), name


def test_a_sweep_whose_cell_cannot_fit_is_refused_before_any_cell_runs(tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        'tasks = ["robot-arm"]\nalgos = ["offer"]\nruns = 1000000000\nseeds = [0, 1]\n'
        "[config]\nepisodes = 4\neval_every = 2\n"
    )
    code, err, _ = run_cli(["sweep", str(spec), "--out", str(tmp_path / "sweep")])
    assert code == 2 and err.count("\n") == 1, err
    assert "cell robot-arm--seed=0: 1,000,000,000 run(s) of offer" in err, err
    assert not (tmp_path / "sweep").exists()
