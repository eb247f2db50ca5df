"""Evaluation of a fixed policy (the expert, the knowledge module alone): flat lines in the figures."""

from __future__ import annotations

import time
from typing import Callable, Iterator

import gymnasium as gym
import numpy as np

from baselines.records import EpisodeRecord, true_reward


def evaluate(act: Callable[[np.ndarray], int], env: gym.Env, episodes: int, seed: int,
             knowledge_share: float = 0.0) -> Iterator[EpisodeRecord]:
    """Run ``act`` for ``episodes`` episodes; the first reset is seeded with ``seed``."""
    start = time.perf_counter()
    env_steps = 0
    obs, _ = env.reset(seed=seed)
    for episode in range(1, episodes + 1):
        if episode > 1:
            obs, _ = env.reset()
        length = 0
        ret_true = ret_agent = 0.0
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            done = terminated or truncated
            length += 1
            ret_agent += float(reward)
            ret_true += true_reward(reward, info)
        env_steps += length
        yield EpisodeRecord(episode, env_steps, length, ret_true, ret_agent, knowledge_share,
                            time.perf_counter() - start)
