"""The tables of samplers and learners: the built-in ones load on the first lookup, in their
order; a component a user registers is listed after them, found by name, and selectable in a
Config; an unknown name is refused with the choices."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from offer.core import algorithm, learner
from offer.core.config import Config, ConfigError


@pytest.mark.parametrize(
    ("registry", "field", "builtin"),
    [
        (
            algorithm.ALGORITHMS,
            "algo",
            ("active-is", "epopt", "fixed-is", "offer", "oversample", "pg"),
        ),
        (learner.LEARNERS, "learner", ("paper", "pgpe", "ppo")),
    ],
)
def test_a_registered_component_is_listed_found_and_selectable(registry, field, builtin):
    assert registry.names() == builtin
    mine = SimpleNamespace(name="mine")
    try:
        assert registry.register(mine) is mine
        assert registry.names() == (*builtin, "mine")
        assert registry.get("mine") is mine
        assert getattr(Config().replace(**{field: "mine"}), field) == "mine"
    finally:
        del registry.table["mine"]
    with pytest.raises(ConfigError, match=f"unknown {field} 'mine'; choose from {builtin[0]}"):
        Config().replace(**{field: "mine"})
