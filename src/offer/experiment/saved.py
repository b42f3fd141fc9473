"""Saved policies and proposals: loading a results directory's final parameters, evaluating them.

Loading needs only ``offer`` and the task: the results directory's ``config.json`` names it (a
built-in or registered name, or the ``file.py:function`` / ``module:function`` it was loaded
from).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from numbers import Integral
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from offer.core.evaluate import combine_strata, combined_se, evaluate_strata
from offer.core.learner import trained_task
from offer.core.memory import check_evaluation_memory
from offer.core.task import Task, is_host, observation_size
from offer.envvars import Product, importance_weight
from offer.errors import InputError
from offer.experiment import manifest
from offer.experiment.checkpoint import restore_params
from offer.experiment.results import NotResultsError, marginals, read_json
from offer.tasks.loading import load_task, record_spec
from offer.tasks.mlp import with_policy


def read_record(out: str | Path) -> dict[str, Any]:
    """A results directory's config.json; ``NotResultsError`` naming it if it is missing, not
    valid JSON (damaged or edited) or not a record with tables of variables and policy."""
    path = Path(out) / "config.json"
    manifest.verify(Path(out), "config.json")
    record = read_json(path)
    if not isinstance(record, dict):
        raise NotResultsError(f"{path} is not the record of a run (damaged or edited)")
    for key in ("envvars", "policy"):
        if not isinstance(record.get(key, {}), dict):
            raise NotResultsError(f"{path}: {key} is not a table (damaged or edited)")
    variables = record.get("envvars", {}).get("variables", {})
    if not isinstance(variables, dict) or not all(isinstance(v, dict) for v in variables.values()):
        raise NotResultsError(f"{path}: envvars.variables is not a table (damaged or edited)")
    return record


def task_of(out: str | Path) -> Task:
    """The task a results directory was trained on, from its config.json."""
    config = read_record(out)
    task = load_task(record_spec(config))
    if "policy" in config:
        task = with_policy(task, config["policy"])
    variables = config.get("envvars", {}).get("variables", {})
    flags = {n: v["p"] for n, v in variables.items() if v.get("family") == "bernoulli"}
    return task.with_p(**flags) if flags else task  # the true p the run was trained under


class NoSuchRunError(InputError, IndexError):
    """A run number outside the results directory's runs."""


def _run(values: np.ndarray, run: int, out: str | Path) -> np.ndarray:
    if not 0 <= run < values.shape[0]:
        raise NoSuchRunError(f"{out} has runs 0..{values.shape[0] - 1}, not {run}")
    return values[run]


def observed_names(task: Task) -> tuple[str, ...]:
    """The variables an adapter's policy sees beside the environment's observation
    (``observe=``); () for a task whose environment puts what it observes in the observation."""
    return tuple(getattr(task.env, "observe", ()))


def policy_observation(
    task: Task, obs: Any, observed: dict[str, Any], size: int | None = None
) -> jax.Array:
    """The vector the task's features read: ``obs`` as the environment gives it, then the joint
    value of the observed variables given by name (as the adapters append it during training);
    or ``obs`` already with that value. Anything else is an ``InputError`` naming the problem.
    ``size`` is ``observation_size(task)`` where the caller knows it."""
    names = observed_names(task)
    size = observation_size(task) if size is None else size
    obs = np.asarray(obs, np.float32)
    if obs.ndim != 1:
        raise InputError(
            f"{task.name}: obs must be one observation (a vector), got shape {obs.shape}"
        )
    unknown = sorted(set(observed) - set(names))
    if unknown:
        seen = f"it sees {list(names)}" if names else "it sees no environment variable"
        raise InputError(f"{task.name}: the policy is not given {unknown}: {seen}")
    if obs.size == size and not observed:
        return jnp.asarray(obs)
    if not names or obs.size != size - 1:
        wanted = (
            f"{size - 1} (the environment's) and {list(names)} by name, or {size}"
            if names
            else str(size)
        )
        raise InputError(f"{task.name}: obs has {obs.size} entries; the policy takes {wanted}")
    missing = [n for n in names if n not in observed]
    if missing:
        raise InputError(
            f"{task.name}: the policy also sees {missing}: pass each by name, e.g. "
            f"act(obs, key, {missing[0]}=1)"
        )
    index, stride = 0, 1
    for name in names:
        count = task.envvars.members[name].n_strata
        value = float(observed[name])
        if value not in range(count):
            raise InputError(f"{task.name}: {name} takes the values 0..{count - 1}, not {value:g}")
        index, stride = index + stride * int(value), stride * count
    return jnp.asarray(np.append(obs, np.float32(index)))


@dataclass(frozen=True, eq=False)
class SavedPolicy:
    """A trained policy: ``act(obs, key, **observed) -> action`` on the environment's own
    observations, with the variables the policy sees (``observe=``) given by name."""

    task: Task
    theta: Any  # the policy's parameters (an array for linear policies, else a pytree)

    @cached_property
    def size(self) -> int:
        """The length of the observations the task's features read (traced once)."""
        return observation_size(self.task)

    def act(self, obs: Any, key: jax.Array, **observed: Any) -> jax.Array:
        """An action drawn from pi_theta(.|obs, observed variables)."""
        return _act(self, policy_observation(self.task, obs, observed, self.size), key)

    def dist(self, obs: Any, **observed: Any) -> jax.Array:
        """pi(.|obs, observed variables): action probabilities (softmax) or the mean action
        (Gaussian; squashed into the bounds for a squashed policy)."""
        idx, val = self.task.features(policy_observation(self.task, obs, observed, self.size))
        noise = self.task.policy.noise(jax.random.PRNGKey(0), 1)[0]
        dist = self.task.policy.act(self.theta, idx, val, noise)[1]
        return dist if self.task.policy.discrete else self.task.policy.env_action(dist)


def _act(policy: SavedPolicy, obs: jax.Array, key: jax.Array) -> jax.Array:
    idx, val = policy.task.features(obs)
    noise = policy.task.policy.noise(key, 1)[0]
    pi = policy.task.policy
    return pi.env_action(pi.act(policy.theta, idx, val, noise)[0])


@dataclass(frozen=True, eq=False)
class SavedProposal:
    """A learned proposal f_psi over the task's environment variables."""

    envvars: Product
    psi: jax.Array

    def sample(self, key: jax.Array) -> dict[str, jax.Array]:
        """z ~ f_psi, as a dict by name."""
        return self.envvars.unflatten(self.envvars.sample_f(key, self.psi))

    def log_prob(self, z: dict[str, Any]) -> jax.Array:
        """log f_psi(z) for z given as a dict by name."""
        return self.envvars.log_f(self.psi, self.envvars.flatten(z))

    def weight(self, z: dict[str, Any]) -> jax.Array:
        """The importance weight p(z)/f_psi(z)."""
        flat = self.envvars.flatten(z)
        return importance_weight(self.envvars.log_p(flat), self.envvars.log_f(self.psi, flat))

    def report(self) -> dict[str, float]:
        """The reported parameters (probabilities, or mean and std), as ``q_<name>`` reads."""
        values = np.asarray(self.envvars.report(self.psi))
        return dict(zip(self.envvars.report_names(), values.tolist(), strict=True))


def learner_of(out: str | Path, algo: str) -> str:
    """The learner ``algo`` was trained with in the results directory ``out`` (config.json;
    results from before learners were an axis: the paper's)."""
    configs = read_record(out).get("configs", [])
    found = [c for c in configs if isinstance(c, dict) and c.get("algo") == algo]
    return str(found[0].get("learner", "paper")) if found else "paper"


def load_policy(out: str | Path, algo: str = "offer", run: int = 0) -> SavedPolicy:
    """Run ``run``'s final policy of ``algo`` in the results directory ``out``."""
    saved = restore_params(out, algo)["theta"]
    theta = jax.tree.map(lambda x: jnp.asarray(_run(np.asarray(x), run, out)), saved)
    return SavedPolicy(trained_task(task_of(out), learner_of(out, algo)), theta)


def load_proposal(out: str | Path, algo: str = "offer", run: int = 0) -> SavedProposal:
    """Run ``run``'s final proposal f_psi of ``algo`` in the results directory ``out``."""
    psi = _run(np.asarray(restore_params(out, algo)["psi"]), run, out)
    return SavedProposal(task_of(out).envvars, jnp.asarray(psi))


def _configs_of(out: Path, record: dict[str, Any], episodes: int | None) -> dict[str, int]:
    """Each recorded algorithm's evaluation episodes per stratum (``episodes`` if given);
    ``NotResultsError`` naming config.json where its configs are not offer's."""
    path, configs = out / "config.json", record.get("configs")
    if not isinstance(configs, list) or not all(
        isinstance(c, dict) and isinstance(c.get("algo"), str) for c in configs
    ):
        raise NotResultsError(f"{path}: configs is not a list of configs (damaged or edited)")
    found = {}
    for config in configs:
        n = episodes or config.get("eval_episodes")
        if isinstance(n, bool) or not isinstance(n, Integral) or n < 1:
            raise NotResultsError(
                f"{path}: {config['algo']}'s eval_episodes must be an integer >= 1, got "
                f"{n!r} (damaged or edited)"
            )
        found[config["algo"]] = int(n)
    return found


def evaluate_saved(
    out: str | Path,
    p: dict[str, float] | None = None,
    episodes: int | None = None,
    task: Any | None = None,
) -> dict[str, Any]:
    """Evaluate every algorithm's saved final policies under the run's own true p (or under other
    true probabilities ``p``): per algorithm, the combined and per-stratum penalties (mean and s.e.
    over runs, and the evaluation's own s.e.), with ``episodes`` per stratum (default: the run's).

    The keys are those of the run's own last evaluation, so with the run's p and episodes this
    reproduces it exactly; under another p the same episodes are combined with the new p.
    ``task`` evaluates the policies on another task with the same policy and variables (say, the
    faithful penalty of a task whose penalty was changed for training).
    """
    out = Path(out)
    configs = _configs_of(out, read_record(out), episodes)
    task = task_of(out) if task is None else task
    task = task.with_p(**p) if p else task
    table: dict[str, Any] = {"p": p or {}, "algos": {}}
    for algo, n in configs.items():
        saved = restore_params(out, algo)
        theta = jax.tree.map(jnp.asarray, saved["theta"])
        mine = trained_task(task, learner_of(out, algo))
        if "last_eval_key" not in saved["state"]:
            raise InputError(
                f"{out} was saved by an older offer, without the key of its last evaluation"
            )
        keys = jnp.asarray(saved["state"]["last_eval_key"])
        check_evaluation_memory(mine, int(keys.shape[0]), n)
        run = lambda k, th, n=n, mine=mine: evaluate_strata(k, mine, th, n)  # noqa: E731
        strata = (run if is_host(task.env) else jax.jit(run))(keys, theta)
        combined = np.asarray(combine_strata(task, strata.mean))
        se = np.asarray(combined_se(task, strata.var, n))
        runs = combined.shape[0]

        def mean_se(x: np.ndarray, runs: int = runs) -> dict[str, float]:
            spread = float(np.std(x, ddof=1) / np.sqrt(runs)) if runs > 1 else float("nan")
            return {"mean": float(np.mean(x)), "se": spread}

        row = {
            "runs": runs,
            "episodes_per_stratum": n,
            "penalty": {**mean_se(combined), "eval_se": float(np.sqrt(np.sum(se**2)) / runs)},
            "per_run": combined.tolist(),
        }
        for s, label in enumerate(task.envvars.stratum_names()):
            per_run = np.asarray(strata.mean)[:, s]
            row[f"penalty_{label}"] = {**mean_se(per_run), "per_run": per_run.tolist()}
        by_value = marginals(task.envvars, np.asarray(strata.mean))
        for m, label in enumerate(task.envvars.marginal_names()):
            row[f"marginal_{label}"] = {
                **mean_se(by_value[:, m]),
                "per_run": by_value[:, m].tolist(),
            }
        table["algos"][algo] = row
    return table
