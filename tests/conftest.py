"""Shared fixtures; two XLA CPU devices so that splitting runs over devices is exercised."""

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax  # noqa: E402
import pytest  # noqa: E402

import offer  # noqa: E402


@pytest.fixture(scope="session")
def unaliased():
    return offer.make("mountain-car-unaliased")


@pytest.fixture(scope="session")
def aliased():
    return offer.make("mountain-car-aliased")


@pytest.fixture
def key():
    return jax.random.PRNGKey(0)
