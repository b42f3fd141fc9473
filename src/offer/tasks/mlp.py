"""A task with another policy in place of its own: an MLP on its raw observations
(``with_mlp``), a residual network on its linear controller (``with_residual``), its Gaussian's
actions squashed into the environment's bounds (``with_squashed``); and the policy a record
describes (``with_policy``)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from offer.core.task import PolicyDefaults, Task, TaskError, observation_size
from offer.features import Raw
from offer.policies import (
    MLP,
    Discrete,
    Gaussian,
    LinearGaussian,
    LinearSoftmax,
    Residual,
    Squashed,
)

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
    if isinstance(old, LinearSoftmax | MLP) and old.discrete:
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


RESIDUAL_HIDDEN = (32, 32)  # a task without its own residual widths (``policy_defaults``)
RESIDUAL_FIELDS = ("hidden",)  # with_residual's arguments after the task


def with_residual(task: Task, hidden: tuple[int, ...] | None = None) -> Task:
    """The task with its linear Gaussian controller plus a residual MLP (``hidden`` layers, tanh,
    normalised inputs) on the same features, whose output starts at zero; ``hidden`` defaults
    to the task's own widths for it (``policy_defaults["residual"]``), else RESIDUAL_HIDDEN."""
    old = task.policy
    if not isinstance(old, LinearGaussian):
        raise TaskError(
            f"task {task.name!r}: a residual network is added to a linear Gaussian controller "
            f"(continuous actions), and this task's policy is a {type(old).__name__}"
        )
    if hidden is None:
        own = task.policy_defaults.get("residual", PolicyDefaults()).fields
        hidden = tuple(own.get("hidden", RESIDUAL_HIDDEN))
    network = MLP(old.dim, Gaussian(old.n_actions, float(np.log(old.sigma))), tuple(hidden))
    shape = "x".join(map(str, network.hidden)) or "no hidden layer"
    return replace(
        task,
        policy=Residual(old, network),
        description=f"{task.description} [policy: linear + residual MLP {shape}]",
    )


POLICY_KINDS = ("linear", "mlp", "residual")  # offer run --policy, a sweep cell's policy


def with_policy_kind(task: Task, kind: str, **fields: Any) -> Task:
    """The task with a policy of ``kind`` (POLICY_KINDS) and its fields in place of its own:
    ``linear`` the task's own, ``mlp`` ``with_mlp``, ``residual`` ``with_residual``."""
    if kind == "mlp":
        return with_mlp(task, **fields)
    if kind == "residual":
        other = sorted(set(fields) - set(RESIDUAL_FIELDS))
        if other:
            raise TaskError(
                f"{', '.join(other)} applies to an MLP policy; the residual network takes "
                f"{', '.join(RESIDUAL_FIELDS)}"
            )
        return with_residual(task, **fields)
    if kind != "linear":
        raise TaskError(f"unknown policy {kind!r}; choose from {', '.join(POLICY_KINDS)}")
    if fields:
        raise TaskError(f"{', '.join(sorted(fields))} applies to an MLP or residual policy")
    return task


def with_squashed(task: Task) -> Task:
    """The task with its Gaussian's actions squashed by tanh into the environment's
    ``action_bounds`` (``policies.Squashed``); the task itself if they are squashed already."""
    old, where = task.policy, f"task {task.name!r}"
    if isinstance(old, Squashed):
        return task
    if old.discrete:
        raise TaskError(f"{where}: squashing is for continuous actions; this policy's are discrete")
    bounds = getattr(task.env, "action_bounds", None)
    low, high = bounds(old.n_actions) if bounds else (None, None)
    if low is None or not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise TaskError(
            f"{where}: squashing needs finite action bounds, and the environment gives none "
            f"(define action_bounds(n), as offer.Environment does)"
        )
    return replace(
        task,
        policy=Squashed(old, tuple(low), tuple(high)),
        description=f"{task.description} [actions squashed into their bounds]",
    )


def can_squash(task: Task) -> bool:
    """Whether ``with_squashed`` applies: continuous actions and finite bounds."""
    try:
        with_squashed(task)
    except TaskError:
        return False
    return True


def with_policy(task: Task, spec: dict[str, Any]) -> Task:
    """The task with the policy a record describes (``Policy.describe()``), e.g. an MLP put in
    place by ``offer run --policy mlp``; the task itself when its policy is that one."""
    if task.policy.describe() == spec:
        return task
    kind = spec.get("kind") if isinstance(spec, dict) else None
    if kind == "mlp":
        return with_mlp(task, **mlp_fields(spec))
    if kind == "squashed":
        rebuilt = with_squashed(with_policy(task, spec.get("policy")))
    elif kind == "residual" and isinstance(spec.get("network"), dict):
        hidden = spec["network"].get("hidden", RESIDUAL_HIDDEN)
        if not isinstance(hidden, list | tuple) or not all(_is_int(w) for w in hidden):
            raise TaskError(
                f"the recorded residual network's hidden must be a list of widths (integers), "
                f"got {hidden!r}"
            )
        rebuilt = with_residual(task, tuple(hidden))
    else:
        rebuilt = task
    if rebuilt.policy.describe() != spec:
        raise TaskError(
            f"task {task.name!r} now has the policy {task.policy.describe()}, not the recorded "
            f"{spec}"
        )
    return rebuilt


def mlp_fields(spec: dict[str, Any]) -> dict[str, Any]:
    """``with_mlp``'s arguments from an MLP's ``describe()`` (missing fields: the defaults)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("actions", {}), dict):
        raise TaskError(f"a recorded policy must be a table of an MLP's fields, got {spec!r}")
    unknown = set(spec) - {*MLP_DEFAULTS, "kind", "obs_dim", "actions"}
    if unknown:
        raise TaskError(f"unknown field(s) of the recorded policy: {', '.join(sorted(unknown))}")
    fields = {k: spec.get(k, v) for k, v in MLP_DEFAULTS.items()}
    if not isinstance(fields["hidden"], list | tuple) or not all(
        _is_int(w) for w in fields["hidden"]
    ):
        raise TaskError(
            f"the recorded policy's hidden must be a list of widths (integers), got "
            f"{fields['hidden']!r}"
        )
    if not isinstance(fields["activation"], str):
        raise TaskError(
            f"the recorded policy's activation must be a name, got {fields['activation']!r}"
        )
    actions = spec.get("actions", {})
    flags = {**fields, "learn_std": actions.get("learn_std", False)}
    for name in ("normalize", "use_bias", "learn_std"):
        if not isinstance(flags[name], bool):
            raise TaskError(
                f"the recorded policy's {name} must be true or false, got {flags[name]!r}"
            )
    log_std = actions.get("log_std")
    if log_std is not None and not (_is_number(log_std) and np.isfinite(log_std)):
        raise TaskError(f"the recorded policy's log_std must be a finite number, got {log_std!r}")
    return {
        **fields,
        "hidden": tuple(fields["hidden"]),
        "log_std": log_std,
        "learn_std": flags["learn_std"],
    }


def _is_int(value: Any) -> bool:
    """Whether a recorded value is an integer (not a bool, not a float)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    """Whether a recorded value is a number (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool)
