"""``offer.train_and_save``: one Python call writes a results directory every command reads."""

import json
import textwrap

import numpy as np
import pytest

import offer
from offer.cli import main
from offer.tasks.loading import load_task

TASK = """
    import jax.numpy as jnp
    from typing import NamedTuple
    import offer
    from offer.envvars import Bernoulli, Product
    from offer.features import Linear
    from offer.policies import LinearSoftmax

    class S(NamedTuple):
        x: object
        rare: object
        done: object

    class Walk:
        max_steps = 12

        def reset(self, key, z):
            return S(jnp.zeros(()), z["rare"], jnp.array(False))

        def step(self, key, state, action):
            x = state.x + (action - 0.5)
            done = x >= 3.0
            return S(x, state.rare, done), 1.0 + 9.0 * state.rare, done

        def observation(self, state):
            return jnp.stack([state.x, state.rare])

    def make_task():
        features = Linear((0.0, 0.0), (3.0, 1.0))
        return offer.Task(
            "walk", Walk(), Product(rare=Bernoulli(0.1)), features,
            LinearSoftmax(features.dim, 2),
        )
"""
CONFIG = offer.Config(algo="offer", episodes=20, eval_every=10, eval_episodes=4)


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("api") / "walk_task.py"
    path.write_text(textwrap.dedent(TASK))
    return f"{path}:make_task"


@pytest.mark.slow
def test_the_directory_is_read_by_plot_evaluate_and_config_replay(spec, tmp_path, capsys):
    out = tmp_path / "res"
    curves, _ = offer.train_and_save(load_task(spec), [CONFIG], 2, 0, out, spec=spec)
    assert main(["plot", str(out)]) == 0 and (out / "figure.png").is_file()
    assert main(["evaluate", str(out)]) == 0
    evaluation = json.loads(next((out / "evaluations").iterdir()).read_text())
    summary = offer.load_results(out)["summary"]
    for algo in ("offer",):
        got = evaluation["algos"][algo]["penalty"]["mean"]
        assert got == pytest.approx(summary[algo]["penalty"]["mean"], rel=1e-6)
    again = tmp_path / "again"
    assert main(["run", "--config", str(out / "config.json"), "--out", str(again)]) == 0
    assert (again / "curves.csv").read_text() == (out / "curves.csv").read_text()
    policy = offer.load_policy(out, "offer", 1)
    assert np.isclose(float(np.sum(policy.dist(np.zeros(2)))), 1.0)


@pytest.mark.slow
def test_a_task_made_only_in_python_says_how_to_make_it_loadable(spec, tmp_path, capsys):
    out = tmp_path / "python-only"
    curves, timings = offer.train_and_save(load_task(spec), CONFIG, 2, 0, out)  # no spec
    assert list(curves) == ["offer"] and list(timings) == ["offer"]  # one Config, not a list
    assert main(["plot", str(out)]) == 0
    assert main(["evaluate", str(out)]) == 2
    err = capsys.readouterr().err
    assert "'walk' was made in Python" in err and "spec='FILE.py:FUNCTION'" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_second_writer_is_refused_with_the_holders_pid(spec, tmp_path):
    """While one writer holds the directory's lock, another train_and_save is refused (before
    anything of the directory is touched) and names the holder; once it is free, it runs."""
    import fcntl

    from offer.experiment.lock import LockedError

    out = tmp_path / "busy"
    out.mkdir()
    with open(out / ".lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.write("4242")
        held.flush()
        with pytest.raises(LockedError, match="being written by process 4242"):
            offer.train_and_save(load_task(spec), CONFIG, 1, 0, out, spec=spec)
        assert sorted(p.name for p in out.iterdir()) == [".lock"]
    offer.train_and_save(load_task(spec), CONFIG, 1, 0, out, spec=spec)
    assert (out / "summary.json").is_file()
    assert not (out / ".lock").exists(), "a finished writer leaves no lock file behind"
