"""Vector environments for seed-batched training (the protocol: ``baselines.vector_env``).

:class:`VectorCartPole` is gymnasium's CartPole-v1 step (equations, thresholds, Euler integration,
float64 state, float32 observations, reward 1 per step, ``TimeLimit`` truncation) written over
arrays, with one random generator per environment: ``reset(seeds)`` seeds each row the way
``gymnasium.Env.reset(seed=...)`` does, so a row's episode is the same whichever rows share the
array (gymnasium's own vector CartPole draws every row from one generator). It takes the same
physics setter as the single environment (``suites.envs.cartpole.set_physics``).

:class:`VectorSparseReward` is ``suites.envs.wrappers.SparseReward`` per row. The PLE games step in
Python anyway, so they run as a ``baselines.vector_env.EnvList`` (measured in benchmarks/).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from gymnasium.utils import seeding

from baselines.vector_env import EnvList
from suites.envs.cartpole import set_physics


class VectorCartPole:
    """``num_envs`` CartPole-v1 environments as numpy arrays (see the module docstring)."""

    x_threshold = 2.4
    theta_threshold_radians = 12 * 2 * math.pi / 360

    def __init__(self, num_envs: int, max_episode_steps: int = 500, **physics):
        if num_envs < 1 or max_episode_steps < 1:
            raise ValueError("num_envs and max_episode_steps must be >= 1")
        self.num_envs, self.obs_dim, self.max_episode_steps = num_envs, 4, max_episode_steps
        set_physics(self, **physics)  # suites.envs.cartpole.PHYSICS; gymnasium's defaults for the rest
        self.state = np.zeros((num_envs, 4))
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.rngs: list[np.random.Generator] = []
        self._all = np.ones(num_envs, dtype=bool)
        self._force = np.array([-self.force_mag, self.force_mag])  # action 0 pushes left, 1 right

    def _draw(self, i: int) -> None:
        self.state[i] = self.rngs[i].uniform(low=-0.05, high=0.05, size=(4,))
        self.steps[i] = 0

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        self.rngs = [seeding.np_random(int(seed))[0] for seed in seeds]
        for i in range(self.num_envs):
            self._draw(i)
        return self.state.astype(np.float32)

    def reset_done(self, mask: np.ndarray) -> np.ndarray:
        for i in np.flatnonzero(mask):
            self._draw(i)
        return self.state.astype(np.float32)

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        # gymnasium's expressions in gymnasium's order, so every row's float64 state is bit-identical
        x, x_dot, theta, theta_dot = self.state.T
        force = self._force[actions]
        costheta, sintheta = np.cos(theta), np.sin(theta)
        temp = (force + self.polemass_length * np.square(theta_dot) * sintheta) / self.total_mass
        thetaacc = (self.gravity * sintheta - costheta * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * np.square(costheta) / self.total_mass))
        xacc = temp - self.polemass_length * thetaacc * costheta / self.total_mass
        new = np.empty_like(self.state)
        np.add(x, self.tau * x_dot, out=new[:, 0])
        np.add(x_dot, self.tau * xacc, out=new[:, 1])
        np.add(theta, self.tau * theta_dot, out=new[:, 2])
        np.add(theta_dot, self.tau * thetaacc, out=new[:, 3])
        terminated = (np.abs(new[:, 0]) > self.x_threshold) | (np.abs(new[:, 2]) > self.theta_threshold_radians)
        if active is None or active.all():
            active = self._all
            self.state = new
        else:
            self.state[active] = new[active]
            terminated &= active
        self.steps += active
        truncated = active & (self.steps >= self.max_episode_steps)  # as TimeLimit: may come with terminated
        reward = active.astype(np.float64)
        return self.state.astype(np.float32), reward, terminated, truncated, reward.copy()

    def close(self) -> None:
        pass


class VectorSparseReward:
    """Each row sees the sum of its last ``T`` rewards at its steps T, 2T, ... (``SparseReward`` per row)."""

    def __init__(self, venv, T: int, flush: bool = False):
        if not isinstance(T, int) or isinstance(T, bool) or T < 1:
            raise ValueError(f"T must be a positive integer, got {T!r}")
        self.venv, self.T, self.flush = venv, T, flush
        self.num_envs, self.obs_dim = venv.num_envs, venv.obs_dim
        self._t = np.zeros(self.num_envs, dtype=np.int64)
        self._window = np.zeros(self.num_envs)

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        self._t[:] = 0
        self._window[:] = 0.0
        return self.venv.reset(seeds)

    def reset_done(self, mask: np.ndarray) -> np.ndarray:
        self._t[mask] = 0
        self._window[mask] = 0.0
        return self.venv.reset_done(mask)

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        obs, reward, terminated, truncated, true = self.venv.step(actions, active)
        if active is None:
            active = np.ones(self.num_envs, dtype=bool)
        self._t += active
        self._window += np.where(active, reward, 0.0)
        deliver = active & ((self._t % self.T == 0) | (self.flush & (terminated | truncated)))
        given = np.where(deliver, self._window, 0.0)
        self._window[deliver] = 0.0
        return obs, given, terminated, truncated, true

    def close(self) -> None:
        self.venv.close()


def make_vector_env(task, n: int, physics: dict | None = None, sparse_T: int | None = None,
                    sparse_flush: bool = False):
    """``n`` environments of a task (one per seed of a block), with the sparse-reward wrapper if asked."""
    physics = {**task.physics, **(physics or {})}
    if task.env == "cartpole":
        venv = VectorCartPole(n, **physics, max_episode_steps=task.max_episode_steps)
    else:
        from suites.envs import make_env

        venv = EnvList([make_env(task, physics) for _ in range(n)])
    return VectorSparseReward(venv, sparse_T, sparse_flush) if sparse_T else venv
