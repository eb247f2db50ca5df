"""The vector-environment seam every learner steps: S environments, one per seed, stepped together.

A learner trains S seeds at once (one environment each) and sees them through this small protocol:

- ``reset(seeds)``: seed and reset every environment; returns obs (S, d).
- ``step(actions, active)``: step the ``active`` environments with ``actions`` (S,); returns
  ``(obs, reward, terminated, truncated, true_reward)``, each with S rows. Nothing resets by itself:
  a finished episode's row holds its last observation until the learner calls ``reset_done``.
  Rows of inactive environments are left as they were (their reward 0, never done).
- ``reset_done(mask)``: reset (unseeded: each environment continues its own random stream) the
  environments where ``mask`` is True; returns the whole obs array.

Every returned array is the caller's own (a copy), so a learner may keep it.

Every environment owns its random streams, so what happens to one seed never depends on which
other seeds share its block. :class:`EnvList` adapts a list of ordinary gymnasium environments
(the PLE games, a single CartPole in a test); ``suites.envs.vector`` has the numpy CartPole.
"""

from __future__ import annotations

from typing import Sequence

import gymnasium as gym
import numpy as np


class EnvList:
    """Gymnasium environments stepped one after another (for games whose step is Python anyway)."""

    def __init__(self, envs: Sequence[gym.Env]):
        if not envs:
            raise ValueError("EnvList needs at least one environment")
        self.envs = list(envs)
        self.num_envs = len(self.envs)
        self.obs_dim = int(np.prod(self.envs[0].observation_space.shape))
        self.obs = np.zeros((self.num_envs, self.obs_dim), dtype=self.envs[0].observation_space.dtype)

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        for i, (env, seed) in enumerate(zip(self.envs, seeds)):
            self.obs[i] = env.reset(seed=int(seed))[0]
        return self.obs.copy()

    def reset_done(self, mask: np.ndarray) -> np.ndarray:
        for i in np.flatnonzero(mask):
            self.obs[i] = self.envs[i].reset()[0]
        return self.obs.copy()

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        n = self.num_envs
        reward, true = np.zeros(n), np.zeros(n)
        terminated, truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        for i in range(n) if active is None else np.flatnonzero(active):
            obs, r, term, trunc, info = self.envs[i].step(int(actions[i]))
            self.obs[i] = obs
            reward[i] = r
            true[i] = info.get("true_reward", r)
            terminated[i], truncated[i] = term, trunc
        return self.obs.copy(), reward, terminated, truncated, true

    def close(self) -> None:
        for env in self.envs:
            env.close()


def as_vector(env) -> "EnvList":
    """A single gymnasium environment as a vector of one; vector environments pass through."""
    return env if hasattr(env, "reset_done") else EnvList([env])
