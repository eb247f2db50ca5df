"""Batched evaluation of a trained policy: greedy checkpoints and observation noise.

:func:`greedy_episodes`: the checkpoint evaluations of every learning trial (``suites.definition.protocol``),
one episode per row of a vector environment of the setting's own MDP, one batched act per step.

:func:`noisy_returns`: the paper's Figure 10. 500 rollouts x 5 noise levels x 3 methods x 5 seeds is
~19M CartPole steps, so the rollouts of one (policy, Phi) run side by side: gymnasium's
numpy-vectorised CartPole and one batched policy forward per step. Each environment runs exactly one
episode.
"""

from __future__ import annotations

from typing import Callable, Sequence

import gymnasium as gym
import numpy as np

from suites.envs.cartpole import set_physics
from suites.envs.wrappers import uniform_noise


def greedy_episodes(decide_batch: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], venv,
                    seeds: Sequence[int]) -> dict[str, np.ndarray]:
    """One episode per row of ``venv`` (the ``rlbnk_baselines.vector_env`` protocol), row i reset with
    ``seeds[i]``; ``decide_batch`` maps obs (N, d) to (actions, where the knowledge module chose them).

    Returns per row: ``length``, ``true_return``, ``agent_return`` (the reward the wrapped env gives,
    e.g. sparse) and ``knowledge_share`` (share of the episode's steps the knowledge module acted).
    Every row acts every step (finished rows are stepped as inactive), so a row's actions never
    depend on when the other rows finished.
    """
    n = venv.num_envs
    if len(seeds) != n:
        raise ValueError(f"{len(seeds)} seeds for {n} environments")
    obs = venv.reset(list(seeds))
    active = np.ones(n, dtype=bool)
    length, guided = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    ret_true, ret_agent = np.zeros(n), np.zeros(n)
    while active.any():
        actions, from_knowledge = decide_batch(obs)
        obs, reward, terminated, truncated, true = venv.step(np.asarray(actions, dtype=np.int64), active)
        length += active
        guided += np.asarray(from_knowledge, dtype=bool) & active
        ret_agent += reward  # inactive rows get 0 (the protocol)
        ret_true += true
        active &= ~(terminated | truncated)
    return {"length": length, "true_return": ret_true, "agent_return": ret_agent,
            "knowledge_share": guided / length}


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
