"""What training learned, kept: every run's final state as an orbax checkpoint, and loaders.

``<out>/params/<algo>/`` holds, for every run (a leading axis), the policy parameters
``theta``, the proposal's parameters ``psi`` and the ``RunState`` of Alg. 3 (PRNG keys, H_M,
Adam's state, the critic's state; not the f* statistics, which only training uses), written by
``orbax-checkpoint`` (atomic: a checkpoint is complete or absent). Loading needs only ``offer``
and the task: the results directory's ``config.json`` names it (a built-in or registered name,
or the ``file.py:function`` / ``module:function`` it was loaded from).
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from offer.envvars import Product, importance_weight
from offer.tasks import Task, with_policy

PARAMS = "params"


def params_dir(out: str | Path, algo: str) -> Path:
    """Where an algorithm's final parameters live in a results directory."""
    return Path(out).resolve() / PARAMS / algo


def _leaves(tree: Any) -> dict[str, Any]:
    """The non-empty leaves of a tree, keyed by their paths: orbax cannot save zero-size arrays
    (a task without discrete variables has no f* statistics, say)."""
    return {
        re.sub(r"\W+", "_", jax.tree_util.keystr(path)).strip("_"): x
        for path, x in jax.tree_util.tree_flatten_with_path(tree)[0]
        if np.size(x)
    }


def _refill(abstract: Any, stored: dict[str, Any]) -> Any:
    """The tree of ``abstract`` from ``_leaves``' dict, its zero-size leaves made anew."""
    paths, treedef = jax.tree_util.tree_flatten_with_path(abstract)
    leaves = []
    for path, x in paths:
        key = re.sub(r"\W+", "_", jax.tree_util.keystr(path)).strip("_")
        leaves.append(stored[key] if np.prod(x.shape) else np.zeros(x.shape, x.dtype))
    return jax.tree.unflatten(treedef, leaves)


def save_params(out: str | Path, algo: str, state: Any) -> Path:
    """Write the final ``RunState`` of every run (and its theta and psi) under ``out``."""
    import orbax.checkpoint as ocp

    path = params_dir(out, algo)
    if path.exists():
        shutil.rmtree(path)  # the caller has checked that ``out`` may be written
    path.parent.mkdir(parents=True, exist_ok=True)
    kept = {k: v for k, v in state._asdict().items() if k != "grad_norms"}  # training's only
    tree = {"theta": state.theta, "psi": state.psi, "state": kept}
    checkpointer = ocp.StandardCheckpointer()
    checkpointer.save(path, jax.device_get(tree))
    checkpointer.wait_until_finished()
    return path


def restore_params(out: str | Path, algo: str) -> dict[str, Any]:
    """The saved tree as plain dicts of arrays: ``theta`` (runs, ...), ``psi``, ``state``."""
    import orbax.checkpoint as ocp

    path = params_dir(out, algo)
    if not path.is_dir():
        found = sorted(p.name for p in path.parent.iterdir()) if path.parent.is_dir() else []
        unfinished = (Path(out) / CHECKPOINTS / algo).is_dir()
        raise FileNotFoundError(
            f"{Path(out)} holds no saved parameters for {algo!r}"
            + (f" (it has: {', '.join(found)})" if found else "")
            + (f"; its run has not finished: offer run --resume {out}" if unfinished else "")
        )
    return ocp.StandardCheckpointer().restore(path)


def task_of(out: str | Path) -> Task:
    """The task a results directory was trained on, from its config.json."""
    from offer.loading import load_task

    config = json.loads((Path(out) / "config.json").read_text())
    task = load_task(config.get("task_spec", config["task"]))
    if "policy" in config:
        task = with_policy(task, config["policy"])
    variables = config.get("envvars", {}).get("variables", {})
    flags = {n: v["p"] for n, v in variables.items() if v.get("family") == "bernoulli"}
    return task.with_p(**flags) if flags else task  # the true p the run was trained under


def _run(values: np.ndarray, run: int, out: str | Path) -> np.ndarray:
    if not 0 <= run < values.shape[0]:
        raise IndexError(f"{out} has runs 0..{values.shape[0] - 1}, not {run}")
    return values[run]


@dataclass(frozen=True, eq=False)
class SavedPolicy:
    """A trained policy: ``act(obs, key) -> action`` on the task's raw observations."""

    task: Task
    theta: Any  # the policy's parameters (an array for linear policies, else a pytree)

    def act(self, obs: jax.Array, key: jax.Array) -> jax.Array:
        """An action drawn from pi_theta(.|obs)."""
        return _act(self, jnp.asarray(obs, jnp.float32), key)

    def dist(self, obs: jax.Array) -> jax.Array:
        """pi(.|obs): action probabilities (softmax) or the mean action (Gaussian)."""
        idx, val = self.task.features(jnp.asarray(obs, jnp.float32))
        noise = self.task.policy.noise(jax.random.PRNGKey(0), 1)[0]
        return self.task.policy.act(self.theta, idx, val, noise)[1]


def _act(policy: SavedPolicy, obs: jax.Array, key: jax.Array) -> jax.Array:
    idx, val = policy.task.features(obs)
    noise = policy.task.policy.noise(key, 1)[0]
    return policy.task.policy.act(policy.theta, idx, val, noise)[0]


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


def load_policy(out: str | Path, algo: str = "offer", run: int = 0) -> SavedPolicy:
    """Run ``run``'s final policy of ``algo`` in the results directory ``out``."""
    saved = restore_params(out, algo)["theta"]
    theta = jax.tree.map(lambda x: jnp.asarray(_run(np.asarray(x), run, out)), saved)
    return SavedPolicy(task_of(out), theta)


def load_proposal(out: str | Path, algo: str = "offer", run: int = 0) -> SavedProposal:
    """Run ``run``'s final proposal f_psi of ``algo`` in the results directory ``out``."""
    psi = _run(np.asarray(restore_params(out, algo)["psi"]), run, out)
    return SavedProposal(task_of(out).envvars, jnp.asarray(psi))


CHECKPOINTS = "checkpoints"
KEEP = 2  # checkpoints kept per algorithm: the latest, and one to fall back on


class CheckpointStore:
    """Checkpoints of one algorithm's training during a run: ``<out>/checkpoints/<algo>/<n>/``
    after ``n`` evaluation points, each the whole ``RunState`` and the points so far.

    orbax finalises a checkpoint only when it is completely written (a half-written one is
    never listed); ``latest`` also falls back to the previous one if the newest cannot be read
    (say, corrupted by hand).
    """

    def __init__(self, out: str | Path, algo: str, fresh: bool = False) -> None:
        import orbax.checkpoint as ocp

        self.path = Path(out).resolve() / CHECKPOINTS / algo
        if fresh and self.path.exists():
            shutil.rmtree(self.path)  # a new run: an older run's checkpoints must not be resumed
        self.manager = ocp.CheckpointManager(
            self.path, options=ocp.CheckpointManagerOptions(max_to_keep=KEEP, create=True)
        )

    def save(self, progress: Any) -> None:
        """Write a checkpoint after ``len(progress.points) - 1`` chunks (blocking)."""
        import orbax.checkpoint as ocp

        points = jax.tree.map(lambda *xs: np.stack(xs, axis=1), *progress.points)
        args = ocp.args.Composite(
            state=ocp.args.StandardSave(_leaves(jax.device_get(progress.state))),
            points=ocp.args.StandardSave({k: v for k, v in points._asdict().items() if v.size}),
        )
        self.manager.save(len(progress.points) - 1, args=args, force=True)
        self.manager.wait_until_finished()

    def latest(self, abstract_state: Any) -> Any | None:
        """The newest readable checkpoint as a ``train.Snapshot``; None if there is none; a
        ValueError if there are some but none can be read."""
        import orbax.checkpoint as ocp

        from offer.train import EvalPoint, Snapshot

        self.manager.reload()
        for step in sorted(self.manager.all_steps(), reverse=True):
            args = ocp.args.Composite(
                state=ocp.args.StandardRestore(_leaves(abstract_state)),
                points=ocp.args.StandardRestore(),
            )
            try:
                restored = self.manager.restore(step, args=args)
            except Exception as err:  # noqa: BLE001 - any unreadable checkpoint is skipped
                warnings.warn(
                    f"checkpoint {self.path / str(step)} is unreadable ({err}); "
                    "using the one before it",
                    stacklevel=2,
                )
                continue
            shape = np.shape(restored.points["penalty"])  # (runs, points); empty fields: (..., 0)
            stacked = EvalPoint(
                **{
                    k: np.asarray(restored.points.get(k, np.zeros((*shape, 0), np.float32)))
                    for k in EvalPoint._fields
                }
            )
            count = stacked.penalty.shape[1]
            points = [jax.tree.map(lambda x, i=i: x[:, i], stacked) for i in range(count)]
            return Snapshot(_refill(abstract_state, jax.device_get(restored.state)), points)
        if self.manager.all_steps():
            raise ValueError(
                f"no usable checkpoint in {self.path} (every one is unreadable: damaged, or "
                "written by an older offer); "
                "start the run again with --force"
            )
        return None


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
    from offer.evaluate import combine_strata, combined_se, evaluate_strata

    out = Path(out)
    record = json.loads((out / "config.json").read_text())
    task = task_of(out) if task is None else task
    task = task.with_p(**p) if p else task
    table: dict[str, Any] = {"p": p or {}, "algos": {}}
    for config in record["configs"]:
        algo = config["algo"]
        saved = restore_params(out, algo)
        n = int(episodes or config["eval_episodes"])
        theta = jax.tree.map(jnp.asarray, saved["theta"])
        if "last_eval_key" not in saved["state"]:
            raise ValueError(
                f"{out} was saved by an older offer, without the key of its last evaluation"
            )
        keys = jnp.asarray(saved["state"]["last_eval_key"])
        run = lambda k, th, n=n: evaluate_strata(k, task, th, n)  # noqa: E731
        strata = (run if getattr(task.env, "host", False) else jax.jit(run))(keys, theta)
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
        table["algos"][algo] = row
    return table
