"""Setting wrappers: sparse reward (paper 5.2.2) and observation noise (paper 5.4, eq. 25)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class SparseReward(gym.Wrapper):
    """The agent sees the sum of the last ``T`` rewards only at steps T, 2T, 3T, ... of an episode.

    Every other step gives 0. The partial window left when the episode ends between two
    deliveries is dropped (the paper's "rewards are only provided at T, 2T, 3T, ..."), unless
    ``flush=True``, which delivers it on the last step. Each reward is delivered exactly once: the
    window restarts after every delivery. ``info["true_reward"]`` carries the task's own reward
    so records can keep the true return.
    """

    def __init__(self, env: gym.Env, T: int, flush: bool = False):
        super().__init__(env)
        if not isinstance(T, int) or T < 1:
            raise ValueError(f"T must be a positive integer, got {T!r}")
        self.T, self.flush = T, flush
        self._t, self._window = 0, 0.0

    def reset(self, **kwargs):
        self._t, self._window = 0, 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += 1
        self._window += float(reward)
        info = {**info, "true_reward": float(reward)}
        if self._t % self.T == 0 or (self.flush and (terminated or truncated)):
            given, self._window = self._window, 0.0
        else:
            given = 0.0
        return obs, given, terminated, truncated, info


def sparsify(rewards: np.ndarray, episode_end: np.ndarray, T: int, flush: bool = False) -> np.ndarray:
    """What :class:`SparseReward` would have given for a stored reward sequence.

    ``episode_end[i]`` is True where an episode ends (terminated or truncated); used to give
    replayed demonstrations the reward an agent sees in the same setting.
    """
    out = np.zeros(len(rewards), dtype=np.float64)
    t, window = 0, 0.0
    for i, (r, end) in enumerate(zip(rewards, episode_end)):
        t += 1
        window += float(r)
        if t % T == 0 or (flush and end):
            out[i], window = window, 0.0
        if end:
            t, window = 0, 0.0
    return out


def uniform_noise(rng: np.random.Generator, phi: float, shape) -> np.ndarray:
    """zeta ~ Uniform{||zeta||_inf <= phi}: each component independent in [-phi, phi]."""
    return rng.uniform(-phi, phi, size=shape)


class NoisyObservation(gym.ObservationWrapper):
    """o_t = s_t + zeta (eq. 25); the noise generator is seeded, never the global one."""

    def __init__(self, env: gym.Env, phi: float, seed: int):
        super().__init__(env)
        if not phi >= 0:
            raise ValueError(f"phi must be >= 0, got {phi!r}")
        self.phi = phi
        self.rng = np.random.default_rng(seed)

    def observation(self, observation):
        return (observation + uniform_noise(self.rng, self.phi, np.shape(observation))).astype(observation.dtype)
