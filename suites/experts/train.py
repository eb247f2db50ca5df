"""Train a PPO expert with the suite's own PPO and save it beside this module.

``python -m suites expert train cartpole [--seed 0]``: PPO (paper settings) on the default
CartPole-v1; every 20 episodes the greedy policy is evaluated on 20 episodes, and training stops at
the first evaluation where all 20 reach the time limit. The saved file records the seed, the training
budget used and the greedy return over 100 evaluation episodes.
"""

from __future__ import annotations

import numpy as np

from baselines.expert import evaluate
from baselines.ppo import PPO, PPOConfig
from suites.envs.cartpole import make_cartpole
from suites.experts import save_trained, weights_path

EVAL_SEED = 10_000  # evaluation episodes never share seeds with training


def greedy_returns(agent: PPO, episodes: int, seed: int) -> np.ndarray:
    policy = agent.policy(0)
    return np.array([r.true_return for _, r in evaluate(policy.act_batch, make_cartpole(), episodes, [seed])])


def train_cartpole_expert(seed: int = 0, max_episodes: int = 3000, log=print) -> dict:
    agent = PPO(4, 2, PPOConfig(), seeds=[seed])
    target = 500.0
    for _, record in agent.learn(make_cartpole(), max_episodes):
        if record.episode % 20 == 0:
            check = greedy_returns(agent, 20, EVAL_SEED)
            log(f"episode {record.episode}: greedy return {check.mean():.1f} (min {check.min():.0f})")
            if check.min() >= target:
                break
    final = greedy_returns(agent, 100, EVAL_SEED + 1)
    meta = {
        "trained_by": "baselines.ppo (paper settings)",
        "seed": seed,
        "train_episodes": record.episode,
        "train_env_steps": record.env_steps,
        "eval_episodes": 100,
        "eval_return_mean": float(final.mean()),
        "eval_return_min": float(final.min()),
    }
    path = weights_path("cartpole", "ppo")
    save_trained(path, agent.policy(0).actor, meta)
    log(f"saved {path.name}: greedy return {final.mean():.1f} +- {final.std():.1f} over 100 episodes")
    return meta
