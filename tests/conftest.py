"""Fixtures the test modules share."""

import signal
import threading
import warnings

import numpy as np
import pytest

from suites.envs.cartpole import make_cartpole
from suites.execution.demos import collect
from suites.experts import load_expert

# pytest started in the background by a script (`pytest ... &`) inherits SIGINT ignored, and so would
# every run a test starts, which would then sit through the Ctrl-C test's signal; a terminal's Ctrl-C
# is what the tests mean to send
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN and threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def installed(tmp_path_factory):
    """A wheel of this checkout in a fresh venv, used from another folder (tests/installed.py); the
    tests that use it share ``xdist_group("install")``, so one worker builds it once."""
    from installed import install

    return install(tmp_path_factory.mktemp("install"))


@pytest.fixture(scope="session")
def cartpole_expert():
    """The shipped PPO expert of CartPole and its metadata."""
    return load_expert("cartpole", "ppo")


@pytest.fixture(scope="session")
def cartpole_demos(cartpole_expert):
    """2000 pairs from the shipped PPO expert, as the suite collects them."""
    policy, _ = cartpole_expert
    return collect(policy, make_cartpole(), 2000, 0, {"task": "cartpole", "expert": "ppo"})


@pytest.fixture()
def rng():
    return np.random.default_rng(1234)


@pytest.fixture()
def no_warnings():
    """Any warning fails the test (``pytestmark = pytest.mark.usefixtures("no_warnings")``):
    degenerate inputs must not spam warnings."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def pytest_collection_modifyitems(config, items):
    """The end-to-end runs (marked slow) first: under xdist, a minutes-long test handed out last is
    the whole run's tail, while short tests fill the gaps beside long ones."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
