"""Training throughput (env steps/s on one core, from the episode records) for PPO and RLBNK."""

import pytest

from baselines.ppo import PPO, PPOConfig
from rlbnk.abstraction import Abstraction
from rlbnk.knowledge import KnowledgeModule
from rlbnk.policies import ConcatPolicy, SwitchPolicy
from suites.envs.cartpole import make_cartpole

STEPS = 20_000


def train_steps(guide_kind, demos):
    guide = None
    if guide_kind:
        ab = Abstraction(["x", "x_dot", "theta", "theta_dot"], [0.15, 0.8, 0.06, 0.0])
        km = KnowledgeModule.fit(ab, demos.obs, demos.actions, 2)
        guide = SwitchPolicy(km) if guide_kind == "switch" else ConcatPolicy(km)
    agent = PPO(4, 2, PPOConfig(), seed=0, guide=guide)
    for record in agent.learn(make_cartpole(), 10**6):
        if record.env_steps >= STEPS:
            return record.env_steps / record.wall_time


@pytest.mark.parametrize("guide_kind", [None, "switch", "concat"], ids=["ppo", "rlbnk_switch", "rlbnk_concat"])
def test_training_throughput(benchmark, guide_kind, cartpole_demos):
    rates = []
    benchmark.pedantic(lambda: rates.append(train_steps(guide_kind, cartpole_demos)), rounds=3, iterations=1)
    benchmark.extra_info["env_steps_per_s"] = sorted(rates)[len(rates) // 2]
