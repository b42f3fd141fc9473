"""Users' own tasks: the JAX protocol checked when a Task is built, and tasks loaded from code."""

import inspect
import re
import textwrap
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.cli import main
from offer.envvars import Bernoulli
from offer.features import Linear
from offer.policies import LinearSoftmax
from testkit.user_tasks import Dock, NamedDock, S, Walk, dock_task, walk_task


def test_a_plain_jax_task_trains():
    curves = offer.train(walk_task(), offer.Config(episodes=20, eval_every=10), runs=2)
    assert curves.penalty.shape == (2, 3)


class NoObservation:
    max_steps = 5

    def reset(self, key, z):
        return S(jnp.zeros((1,)), z, jnp.array(False))

    def step(self, key, state, action):
        return state, 0.0, state.done


class VectorPenalty(Walk):
    def step(self, key, state, action):
        s, p, d = super().step(key, state, action)
        return s, jnp.full((3,), p), d


class GrowingState(Walk):
    def step(self, key, state, action):
        s, p, d = super().step(key, state, action)
        return s._replace(x=jnp.concatenate([s.x, s.x])), p, d


class WrongZ(Walk):
    def reset(self, key, z):
        return S(jnp.zeros((1,)) + z["wind"], z, jnp.array(False))


class MatrixObservation(Walk):
    def observation(self, state):
        return state.x[None]


@pytest.mark.parametrize(
    ("env", "message"),
    [
        (NoObservation(), "no method\\(s\\) observation"),
        (VectorPenalty(), "penalty must be a scalar, got shape \\(3,\\)"),
        (GrowingState(), "a state of reset's shapes and dtypes"),
        (WrongZ(), "env.reset\\(key, z\\) with z a dict of \\['rare'\\].* failed: KeyError"),
        (MatrixObservation(), "observation\\(state\\) must return a vector"),
        (Walk(max_steps=0), "max_steps must be an int >= 1"),
    ],
)
def test_protocol_errors_name_the_method_and_shape(env, message):
    with pytest.raises(offer.TaskError, match=message):
        walk_task(env)


def test_features_and_policy_must_agree():
    with pytest.raises(offer.TaskError, match="features have dim 2 but the policy 7"):
        walk_task(policy=LinearSoftmax(7, 2))
    with pytest.raises(offer.TaskError, match="envvars must be an offer.envvars.Product"):
        walk_task(envvars=Bernoulli(0.1))


@pytest.mark.parametrize(
    ("chosen", "message"),
    [
        ({"ppo-x": {}}, "learner_defaults\\['ppo-x'\\]: unknown learner 'ppo-x'"),
        ({"pgpe": {"sigma": 0.1}}, "learner_defaults\\['pgpe'\\]: unknown config field"),
        ({"pgpe": {"adam_lr": -1.0}}, "adam_lr must be > 0"),
    ],
)
def test_a_task_s_learner_defaults_are_checked_when_it_is_built(chosen, message):
    with pytest.raises(offer.TaskError, match=message):
        walk_task(learner_defaults=chosen)


def test_a_task_s_learner_defaults_come_with_the_switch_and_yield_to_explicit_fields():
    """``with_learner``: the learner's defaults, then the task's for it, then what was given."""
    from offer.core.learner import with_learner

    task = walk_task(learner_defaults={"pgpe": {"adam_lr": 0.05, "batch_size": 5}})
    switched = task.defaults.replace(learner="pgpe")
    config = with_learner(switched, (), task.learner_defaults)
    assert (config.adam_lr, config.batch_size, config.primary) == (0.05, 5, "adam")
    assert config.episodes == task.defaults.episodes // 10  # 5 pairs: 10 episodes per iteration
    kept = with_learner(switched.replace(adam_lr=0.2), {"adam_lr"}, task.learner_defaults)
    assert (kept.adam_lr, kept.batch_size) == (0.2, 5)
    assert with_learner(switched).adam_lr == task.defaults.adam_lr  # without the task's


TASK_FILE = """
    from testkit.user_tasks import walk_task

    def make_task():
        return walk_task()

    def not_a_task():
        return 42

    def broken():
        raise RuntimeError("the simulator is not installed")

    VALUE = 3
"""


@pytest.fixture
def task_file(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(pytest.importorskip("pathlib").Path(__file__).parent.parent))
    path = tmp_path / "my_tasks.py"
    path.write_text(textwrap.dedent(TASK_FILE))
    return path


def test_load_from_a_file_and_a_module(task_file):
    assert offer.load_task(f"{task_file}:make_task").name == "walk"
    assert offer.load_task("testkit.user_tasks:walk_task").name == "walk"
    assert offer.load_task("robot-arm").name == "robot-arm"


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("{file}:missing", "has no function 'missing'"),
        ("{file}:not_a_task", "returned int, not an offer.Task"),
        ("{file}:broken", "failed: RuntimeError: the simulator is not installed"),
        ("{file}:VALUE", "is not a function"),
        ("nowhere/tasks.py:make_task", "task file nowhere/tasks.py does not exist"),
        ("no_such_module_xyz:make_task", "importing module no_such_module_xyz failed"),
        ("no-such-task", "unknown task 'no-such-task'"),
    ],
)
def test_load_errors_are_one_line(task_file, spec, message, capsys):
    spec = spec.format(file=task_file)
    with pytest.raises(offer.TaskError, match=message):
        offer.load_task(spec)
    assert main(["run", spec, "--runs", "1", "--episodes", "10", "--eval-every", "10"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("offer: error:")


@pytest.mark.slow
def test_cli_runs_a_task_file(task_file, tmp_path, capsys):
    out = tmp_path / "res"
    code = main(
        [
            "run",
            f"{task_file}:make_task",
            "--runs",
            "2",
            "--episodes",
            "20",
            "--eval-every",
            "10",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    results = offer.load_results(out)
    assert results["config"]["task"] == "walk"
    assert set(results["curves"]["algo"]) == {"offer", "pg"}
    assert "eval_se" in results["curves"] and "eval_se" in results["summary"]["pg"]["penalty"]


def test_entry_point_tasks_are_listed_and_made(monkeypatch, capsys):
    import sys
    from importlib.metadata import EntryPoint

    tasks_module = sys.modules["offer.tasks.loading"]

    ep = EntryPoint("walk-plugin", "testkit.user_tasks:walk_task", "offer.tasks")
    monkeypatch.setattr(tasks_module, "entry_points", lambda group: [ep])
    assert "walk-plugin" in offer.tasks()
    assert offer.make("walk-plugin").name == "walk"
    assert main(["tasks"]) == 0
    assert "walk-plugin" in capsys.readouterr().out


class Reward(Walk):
    """The same walk with a reward (negative penalty) per step."""

    def step(self, key, state, action):
        s, p, d = super().step(key, state, action)
        return s, -p, d


@pytest.mark.slow
def test_negative_penalties_are_warned_about():
    with pytest.warns(UserWarning, match="non-negative penalties"):
        offer.train(walk_task(Reward()), offer.Config(episodes=10, eval_every=10), runs=1)


@pytest.mark.slow
@pytest.mark.parametrize("fields", [{"primary": "adam"}, {"learner": "ppo", "batch_size": 5}])
def test_negative_penalties_are_fine_without_alg4_s_curvature(fields):
    config = offer.Config(episodes=2, eval_every=2, **fields)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*non-negative penalties")
        offer.train(walk_task(Reward()), config, runs=1)


class IntState(Walk):
    def reset(self, key, z):
        return S(jnp.zeros((1,), jnp.int32), z, jnp.array(False))


def test_a_state_whose_dtype_changes_is_named():
    with pytest.raises(offer.TaskError, match="int32\\[1\\].*float32\\[1\\]"):
        walk_task(IntState())


def test_features_must_return_a_pair():
    class One(Linear):
        def __call__(self, obs):
            return super().__call__(obs)[0]

    with pytest.raises(offer.TaskError, match="must return \\(indices, values\\)"):
        walk_task(features=One((0.0,), (3.0,)))


def test_a_task_file_may_import_its_siblings(tmp_path):
    (tmp_path / "sibling_env_xyz.py").write_text("from testkit.user_tasks import walk_task\n")
    path = tmp_path / "uses_sibling.py"
    path.write_text(
        "def make_task():\n    import sibling_env_xyz\n    return sibling_env_xyz.walk_task()\n"
    )
    assert offer.load_task(f"{path}:make_task").name == "walk"


def test_replace_keeps_validating():
    with pytest.raises(offer.TaskError):
        replace(walk_task(), env=VectorPenalty())


def test_a_plain_jax_environment_gets_z_by_name():
    from offer.core.rollout import rollout

    task = dock_task()
    theta = task.policy.init(jax.random.PRNGKey(0))
    for flat in ([1.0, 2.0, 0.25], [0.0, 1.0, -1.5]):
        z = jnp.asarray(flat)
        traj = rollout(jax.random.PRNGKey(1), task, theta, z)
        expected = 100.0 * flat[0] + 10.0 * flat[1] + flat[2]
        assert float(traj.penalty.sum()) == pytest.approx(expected)
        state = jax.eval_shape(
            lambda k, z: task.env.reset(k, task.envvars.unflatten(z)), jax.random.PRNGKey(0), z
        )
        assert state.z["berth"].dtype == jnp.int32 and state.z["ice"].dtype == jnp.float32


def test_flat_z_gives_the_flat_vector():
    @dataclass(frozen=True)
    class FlatDock(NamedDock):
        flat_z = True

        def step(self, key, state, action):
            z = state.z
            penalty = 100.0 * z[0] + 10.0 * z[1] + z[2]
            return Dock(z, jnp.array(True)), penalty, jnp.array(True)

    from offer.core.rollout import rollout

    task = dock_task(FlatDock())
    traj = rollout(
        jax.random.PRNGKey(1),
        task,
        task.policy.init(jax.random.PRNGKey(0)),
        jnp.asarray([1.0, 2.0, 0.25]),
    )
    assert float(traj.penalty.sum()) == pytest.approx(120.25)


def test_an_error_in_the_users_reset_names_their_line():
    with pytest.raises(offer.TaskError) as err:
        walk_task(WrongZ())
    line = inspect.getsourcelines(WrongZ.reset)[1] + 1
    assert f"test_user_tasks.py:{line} in reset" in str(err.value)
    assert 'z["wind"]' in str(err.value)


@pytest.mark.slow
def test_the_docs_plain_jax_example_runs():
    """docs/your-own-simulator.md's plain JAX task, as printed, builds (z by name) and trains."""
    text = (Path(__file__).resolve().parents[1] / "docs/your-own-simulator.md").read_text()
    section = text[text.index("### Plain JAX") : text.index("### Penalties")]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    names: dict = {}
    exec(compile(code, "your-own-simulator.md", "exec"), names)
    curves = names["curves"]
    assert curves.penalty.shape == (4, 5)
    assert names["task"].envvars.stratum_names() == ("dry", "icy")
    assert np.all(np.isfinite(curves.penalty))
