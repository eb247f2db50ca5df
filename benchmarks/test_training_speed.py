"""Training throughput of one block of S seeds on one core: env steps/s (all seeds' steps / seconds),
for PPO, RLBNK-switch, RLBNK-concat and DQfD at S = 1, 5, 10, 20, with the ratio to S = 1 measured
in the same session; SB3's PPO and DQN on the same CartPole when stable-baselines3 is installed
(``pip install -c requirements.lock -e ".[test,sb3]"``), else skipped.

Run ``python -m pytest benchmarks/test_training_speed.py`` (pin it to one core with ``taskset -c 0``
for the per-core figure). No timing assertions: the numbers are in ``extra_info``.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from rlbnk_baselines.ppo import PPO, PPOConfig
from rlbnk.policies import ConcatPolicy, SwitchPolicy
from suites.envs.vector import VectorCartPole

SEEDS = [1, 5, 10, 20]
PPO_STEPS = 20_000  # per seed: 10 updates of 2000 steps each
DQFD_STEPS = 3_000  # per seed, after pre-training (timed apart)
RATES: dict[str, dict[int, float]] = {}


def steps_per_second(learn, seeds: int, steps_per_seed: int) -> float:
    """Run a learner's (seed, record) stream until every seed has ``steps_per_seed`` env steps."""
    latest = np.zeros(seeds, dtype=np.int64)
    start = time.perf_counter()
    for i, record in learn:
        latest[i] = record.env_steps
        if latest.min() >= steps_per_seed:
            break
    return latest.sum() / (time.perf_counter() - start)


def record(benchmark, name: str, seeds: int, rates: list[float], **extra) -> None:
    rate = sorted(rates)[len(rates) // 2]
    RATES.setdefault(name, {})[seeds] = rate
    benchmark.extra_info.update({"seeds_per_block": seeds, "env_steps_per_s": rate, **extra})
    if 1 in RATES[name]:
        benchmark.extra_info["ratio_to_S1"] = rate / RATES[name][1]


@pytest.mark.parametrize("seeds", SEEDS)
@pytest.mark.parametrize("kind", ["ppo", "rlbnk_switch", "rlbnk_concat"])
def test_ppo_block_throughput(benchmark, kind, seeds, module):
    def run():
        guide = {"ppo": None, "rlbnk_switch": SwitchPolicy(module), "rlbnk_concat": ConcatPolicy(module)}[kind]
        agent = PPO(4, 2, PPOConfig(), seeds=list(range(seeds)), guide=guide)
        rates.append(steps_per_second(agent.learn(VectorCartPole(seeds), 10**6), seeds, PPO_STEPS))

    rates: list[float] = []
    benchmark.pedantic(run, rounds=3, iterations=1)
    record(benchmark, kind, seeds, rates)


def dqfd_rates(seeds: int, demos, backend: str = "numba") -> tuple[float, float]:
    """(env steps/s over DQFD_STEPS per seed after pre-training, pre-training seed-updates/s) of one
    DQfD block (also the learner's side of benchmarks/test_dqfd_reference.py)."""
    from rlbnk_baselines.dqfd import DQfD, DQfDConfig

    agent = DQfD(4, 2, DQfDConfig(backend=backend), seeds=list(range(seeds)), demos=demos)
    t0 = time.perf_counter()
    agent.pretrain()
    pretrain = seeds * agent.config.pretrain_steps / (time.perf_counter() - t0)
    return steps_per_second(agent.learn(VectorCartPole(seeds), 10**6), seeds, DQFD_STEPS), pretrain


@pytest.mark.parametrize("seeds", SEEDS)
def test_dqfd_block_throughput(benchmark, seeds, cartpole_demos):
    def run():
        rate, updates = dqfd_rates(seeds, cartpole_demos)
        rates.append(rate)
        pretrain.append(updates)

    rates: list[float] = []
    pretrain: list[float] = []
    benchmark.pedantic(run, rounds=3, iterations=1)
    record(benchmark, "dqfd", seeds, rates, pretrain_updates_per_s=sorted(pretrain)[1])


def sb3_rate(benchmark, make_model, steps: int) -> None:
    """env steps/s of ``make_model(sb3, gym, torch).learn(steps)``, one torch thread, median of 3."""
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import torch

    torch.set_num_threads(1)
    rates = []

    def run():
        model = make_model(sb3, gym, torch)
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps)
        rates.append(steps / (time.perf_counter() - t0))

    benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info.update({"env_steps_per_s": sorted(rates)[1], "version": sb3.__version__})


def test_sb3_ppo_cartpole(benchmark):
    """stable-baselines3's PPO (its CartPole defaults: 1 env, n_steps 2048, 10 epochs, minibatch 64)."""
    sb3_rate(benchmark, lambda sb3, gym, torch: sb3.PPO("MlpPolicy", gym.make("CartPole-v1"), seed=0, device="cpu",
                                                        verbose=0), 8_192)


def test_sb3_dqn_one_update_per_step(benchmark):
    """stable-baselines3's DQN with one gradient update per env step (DQfD's schedule), batch 64."""
    sb3_rate(benchmark, lambda sb3, gym, torch: sb3.DQN(
        "MlpPolicy", gym.make("CartPole-v1"), seed=0, device="cpu", verbose=0, train_freq=1, gradient_steps=1,
        learning_starts=0, batch_size=64, policy_kwargs={"net_arch": [64, 64], "activation_fn": torch.nn.Tanh}),
        3_000)
