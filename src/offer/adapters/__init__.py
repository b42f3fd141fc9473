"""Simulators we did not write, as ``offer.Task``s: gymnax (jitted) and Gymnasium (host loop).

``gymnax(...)`` keeps everything in JAX: z enters through the env's ``EnvParams``.
``gymnasium(...)`` steps many sub-environments on the host and runs the policy and the
learning step jitted. Both take the task's environment variables as an
``offer.envvars.Product`` and an ``apply`` that makes z (a dict by name) part of the
simulator. The libraries are optional extras, imported only when an adapter is called
(``pip install 'offer[gymnax]'`` or ``'offer[gymnasium]'``).
"""

from __future__ import annotations

from typing import Any


def gymnax(env_or_id: Any, envvars: Any, apply: Any, **kwargs: Any) -> Any:
    """A gymnax environment as a Task; see ``offer.adapters.gymnax_adapter.make_task``."""
    from offer.adapters.gymnax_adapter import make_task

    return make_task(env_or_id, envvars, apply, **kwargs)


def gymnasium(env_id_or_factory: Any, envvars: Any, apply: Any, **kwargs: Any) -> Any:
    """A Gymnasium environment as a Task; see ``offer.adapters.gymnasium_adapter.make_task``."""
    from offer.adapters.gymnasium_adapter import make_task

    return make_task(env_id_or_factory, envvars, apply, **kwargs)


def to_gymnasium(task: Any, seed: int | None = None) -> Any:
    """A JAX task as a ``gymnasium.Env``; see ``offer.adapters.export.to_gymnasium``."""
    from offer.adapters.export import to_gymnasium as export

    return export(task, seed)


__all__ = ["gymnasium", "gymnax", "to_gymnasium"]
