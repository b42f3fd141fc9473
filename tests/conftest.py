"""Shared fixtures."""

import jax
import pytest

import offer


@pytest.fixture(scope="session")
def unaliased():
    return offer.make("mountain-car-unaliased")


@pytest.fixture(scope="session")
def aliased():
    return offer.make("mountain-car-aliased")


@pytest.fixture
def key():
    return jax.random.PRNGKey(0)
