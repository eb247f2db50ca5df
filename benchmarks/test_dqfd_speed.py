"""DQfD training throughput on CartPole-v1 (env steps per second, one core).

Run: ``python -m pytest benchmarks/test_dqfd_speed.py`` (pytest-benchmark). No timing assertions.
``extra_info["env_steps_per_s"]``: the median over rounds of env steps / seconds of the interactive
phase (one update per env step at the default train_freq = 1); pre-training is timed on its own.
"""

from __future__ import annotations

import time

from baselines.dqfd import DQfD, DQfDConfig
from suites.envs.cartpole import make_cartpole

EPISODES = 20


def train(demos) -> dict:
    agent = DQfD(4, 2, DQfDConfig(), seed=0, demos=demos)
    t0 = time.perf_counter()
    agent.pretrain()
    t1 = time.perf_counter()
    records = list(agent.learn(make_cartpole(), EPISODES, seed=0))
    t2 = time.perf_counter()
    steps = records[-1].env_steps
    return {"env_steps": steps, "env_steps_per_s": steps / (t2 - t1),
            "pretrain_updates_per_s": agent.config.pretrain_steps / (t1 - t0)}


def test_dqfd_env_steps_per_second(benchmark, cartpole_demos):
    runs = []
    benchmark.pedantic(lambda: runs.append(train(cartpole_demos)), rounds=3, iterations=1)
    median = lambda key: sorted(r[key] for r in runs)[len(runs) // 2]
    benchmark.extra_info["episodes"] = EPISODES
    benchmark.extra_info["train_freq"] = DQfDConfig().train_freq
    benchmark.extra_info["env_steps"] = runs[0]["env_steps"]
    benchmark.extra_info["env_steps_per_s"] = median("env_steps_per_s")
    benchmark.extra_info["pretrain_updates_per_s"] = median("pretrain_updates_per_s")
