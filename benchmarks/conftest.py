import pytest

from suites import demos as demo_files
from suites.envs.cartpole import make_cartpole
from suites.experts import load_expert


@pytest.fixture(scope="session")
def cartpole_demos():
    policy, _ = load_expert("cartpole", "ppo")
    return demo_files.collect(policy, make_cartpole(), 2000, 0, {"task": "cartpole"})
