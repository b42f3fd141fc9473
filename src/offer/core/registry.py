"""A table of named components (the samplers, the learners): filled by ``register`` from the
packages that define them, which the core never imports; those built-in packages are loaded by
module name on the first lookup (as entry points are loaded), so the table is full however
``offer`` was imported."""

from __future__ import annotations

import importlib
from typing import Generic, Protocol, TypeVar


class Named(Protocol):
    """What a registry holds: anything with a ``name`` (an ``Algorithm``, a ``Learner``)."""

    name: str


T = TypeVar("T", bound=Named)


class Registry(Generic[T]):
    """Components by name, in the order of registration; ``builtin`` is the package whose
    import registers the built-in ones."""

    def __init__(self, builtin: str) -> None:
        self.builtin = builtin
        self.table: dict[str, T] = {}

    def register(self, component: T) -> T:
        """Add ``component`` to the table under its name."""
        self.table[component.name] = component
        return component

    def full(self) -> dict[str, T]:
        """The table, the built-in components loaded first."""
        importlib.import_module(self.builtin)
        return self.table

    def names(self) -> tuple[str, ...]:
        """The registered names, in the order of registration."""
        return tuple(self.full())

    def get(self, name: str) -> T:
        """The component called ``name`` (``Config.validated`` has checked that it exists)."""
        return self.full()[name]
