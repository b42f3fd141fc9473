"""Shared fixtures; two XLA CPU devices so that splitting runs over devices is exercised."""

import os
import tempfile

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
# one compilation per distinct program for the whole session (and the commands it starts):
# tests build the same trainers many times over, each a new closure that jit alone would compile
# again; the cache is this session's own, so nothing carries over between sessions, unless
# JAX_COMPILATION_CACHE_DIR names one (.ci/run's, which its suites share one after another)
RUN = os.environ.get("PYTEST_XDIST_TESTRUNUID")  # one cache for the workers of one run
CACHE = (
    os.path.join(tempfile.gettempdir(), f"offer-tests-xla-{RUN}")
    if RUN
    else tempfile.mkdtemp(prefix="offer-tests-xla-")
)
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

import jax  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

import offer  # noqa: E402

# under CI (CI=true) every property test draws the same examples on every run, so that only a
# change can turn CI red; elsewhere they draw fresh ones, and pytest -m full runs the whole fuzz
# with fresh draws (docs/testing.md)
settings.register_profile("ci", derandomize=True)
settings.load_profile("ci" if os.environ.get("CI", "").lower() == "true" else "default")


@pytest.fixture(scope="session")
def unaliased():
    return offer.make("mountain-car-unaliased")


@pytest.fixture(scope="session")
def aliased():
    return offer.make("mountain-car-aliased")


@pytest.fixture
def key():
    return jax.random.PRNGKey(0)
