"""Fixtures the benchmarks share."""

import pytest

from rlbnk.abstraction import Abstraction
from rlbnk.knowledge import KnowledgeModule
from suites.envs.cartpole import make_cartpole
from suites.execution.demos import collect
from suites.experts import load_expert


@pytest.fixture(scope="session")
def cartpole_demos():
    policy, _ = load_expert("cartpole", "ppo")
    return collect(policy, make_cartpole(), 2000, 0, {"task": "cartpole"})


@pytest.fixture(scope="module")
def module(cartpole_demos):
    """The CartPole knowledge module at the paper's Table 2 thresholds."""
    ab = Abstraction(["x", "x_dot", "theta", "theta_dot"], [0.15, 0.8, 0.06, 0.0])
    return KnowledgeModule.fit(ab, cartpole_demos.obs, cartpole_demos.actions, 2)
