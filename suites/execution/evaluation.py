"""Batched evaluation of a trained policy under observation noise (the paper's Figure 10).

500 rollouts x 5 noise levels x 3 methods x 5 seeds is ~19M CartPole steps, so the rollouts of one
(policy, Phi) run side by side: gymnasium's numpy-vectorised CartPole and one batched policy
forward per step. Each environment runs exactly one episode.
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np

from suites.envs.cartpole import set_physics
from suites.envs.wrappers import uniform_noise


def make_vector_cartpole(n: int, physics: dict, max_episode_steps: int):
    envs = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=max_episode_steps)
    set_physics(envs.unwrapped, **physics)
    return envs


def noisy_returns(act_batch: Callable[[np.ndarray], np.ndarray], envs, phi: float,
                  seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(returns, lengths) of one episode per sub-environment with o = s + zeta, zeta ~ U[-phi, phi]^d.

    The policy sees only the noisy observation (the knowledge module included); the dynamics
    use the true state.
    """
    rng = np.random.default_rng(seed)
    n = envs.num_envs
    obs, _ = envs.reset(seed=seed)
    returns = np.zeros(n)
    lengths = np.zeros(n, dtype=np.int64)
    alive = np.ones(n, dtype=bool)
    while alive.any():
        noisy = obs + uniform_noise(rng, phi, obs.shape)
        actions = np.asarray(act_batch(noisy), dtype=np.int64)
        obs, reward, terminated, truncated, _ = envs.step(actions)
        returns += np.where(alive, reward, 0.0)
        lengths += alive
        alive &= ~(terminated | truncated)
    return returns, lengths
