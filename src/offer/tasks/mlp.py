"""A task with an MLP policy on its raw observations in place of its own (``with_mlp``)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from offer.core.task import Task, TaskError, observation_size
from offer.features import Raw
from offer.policies import MLP, Discrete, Gaussian, LinearGaussian, LinearSoftmax

MLP_DEFAULTS = {"hidden": (64, 64), "activation": "tanh", "normalize": True, "use_bias": True}
MLP_FIELDS = (*MLP_DEFAULTS, "log_std", "learn_std")  # with_mlp's arguments after the task


def with_mlp(
    task: Task,
    hidden: tuple[int, ...] = MLP_DEFAULTS["hidden"],
    activation: str = MLP_DEFAULTS["activation"],
    normalize: bool = MLP_DEFAULTS["normalize"],
    log_std: float | None = None,
    learn_std: bool = False,
    use_bias: bool = MLP_DEFAULTS["use_bias"],
) -> Task:
    """The task with an MLP policy on its raw observations (``features.Raw``) in place of its
    policy: a softmax over the same actions, or a Gaussian over the same action dimensions
    whose log-std defaults to that of the task's Gaussian (its sigma's log, else -0.5)."""
    old, where = task.policy, f"task {task.name!r}"
    if isinstance(old, LinearSoftmax) or (isinstance(old, MLP) and old.discrete):
        if log_std is not None or learn_std:
            raise TaskError(f"{where}: log_std and learn_std are for continuous actions only")
        actions: Discrete | Gaussian = Discrete(old.n_actions)
    elif isinstance(old, LinearGaussian | MLP):
        if log_std is None:
            log_std = old.actions.log_std if isinstance(old, MLP) else float(np.log(old.sigma))
        actions = Gaussian(old.n_actions, float(log_std), bool(learn_std))
    else:
        raise TaskError(
            f"{where}: with_mlp replaces a linear or MLP policy (it takes the action type from "
            f"it), not a {type(old).__name__}; build the MLP yourself: offer.policies.MLP"
        )
    n = observation_size(task)
    try:
        policy = MLP(n, actions, tuple(hidden), activation, bool(normalize), bool(use_bias))
    except (TypeError, ValueError) as err:
        raise TaskError(f"{where}: {err}") from None
    shape = "x".join(map(str, policy.hidden)) or "no hidden layer"
    return replace(
        task,
        features=Raw(n),
        policy=policy,
        description=f"{task.description} [policy: MLP {shape} on the raw observations]",
    )


def with_policy(task: Task, spec: dict[str, Any]) -> Task:
    """The task with the policy a record describes (``Policy.describe()``), e.g. an MLP put in
    place by ``offer run --policy mlp``; the task itself when its policy is that one."""
    if task.policy.describe() == spec:
        return task
    if not isinstance(spec, dict) or spec.get("kind") != "mlp":
        raise TaskError(
            f"task {task.name!r} now has the policy {task.policy.describe()}, not the recorded "
            f"{spec}"
        )
    return with_mlp(task, **mlp_fields(spec))


def mlp_fields(spec: dict[str, Any]) -> dict[str, Any]:
    """``with_mlp``'s arguments from an MLP's ``describe()`` (missing fields: the defaults)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("actions", {}), dict):
        raise TaskError(f"a recorded policy must be a table of an MLP's fields, got {spec!r}")
    unknown = set(spec) - {*MLP_DEFAULTS, "kind", "obs_dim", "actions"}
    if unknown:
        raise TaskError(f"unknown field(s) of the recorded policy: {', '.join(sorted(unknown))}")
    fields = {k: spec.get(k, v) for k, v in MLP_DEFAULTS.items()}
    if not isinstance(fields["hidden"], list | tuple):
        raise TaskError(f"the recorded policy's hidden must be a list of widths, got {spec}")
    actions = spec.get("actions", {})
    return {
        **fields,
        "hidden": tuple(fields["hidden"]),
        "log_std": actions.get("log_std"),
        "learn_std": actions.get("learn_std", False),
    }
