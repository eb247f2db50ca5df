"""Vector environments for seed-batched training (the protocol: ``rlbnk_baselines.vector_env``).

:class:`VectorCartPole` is gymnasium's CartPole-v1 step (equations, thresholds, Euler integration,
float64 state, float32 observations, reward 1 per step, ``TimeLimit`` truncation) written over
arrays, with one random generator per environment: ``reset(seeds)`` seeds each row the way
``gymnasium.Env.reset(seed=...)`` does, so a row's episode is the same whichever rows share the
array (gymnasium's own vector CartPole draws every row from one generator). It takes the same
physics setter as the single environment (``suites.envs.cartpole.set_physics``).

:class:`VectorSparseReward` is ``suites.envs.wrappers.SparseReward`` per row. The PLE games step in
Python anyway, so they run as a ``rlbnk_baselines.vector_env.EnvList`` (measured in benchmarks/).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from gymnasium.utils import seeding

from rlbnk_baselines.vector_env import EnvList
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
        if self.num_envs <= ROW_STEP_MAX:
            return self._step_rows(actions, active)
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

    def _step_rows(self, actions: np.ndarray, active: np.ndarray | None):
        """``step`` for a few rows: the same expressions on each row's Python floats (IEEE double, as
        numpy's elementwise loops; cos and sin still numpy's, one call for all rows, as gymnasium's),
        instead of ~40 array calls whose fixed cost dominates at a block's handful of rows."""
        n = self.num_envs
        act = self._all if active is None else np.asarray(active, dtype=bool)
        cos, sin = np.cos(self.state[:, 2]).tolist(), np.sin(self.state[:, 2]).tolist()
        rows, moved = self.state.tolist(), act.tolist()
        forces = self._force[actions].tolist()
        pml, total, tau, g = self.polemass_length, self.total_mass, self.tau, self.gravity
        terminated = [False] * n
        for i in range(n):
            if not moved[i]:
                continue
            x, x_dot, theta, theta_dot = rows[i]
            costheta, sintheta = cos[i], sin[i]
            temp = (forces[i] + pml * (theta_dot * theta_dot) * sintheta) / total
            thetaacc = (g * sintheta - costheta * temp) / (
                self.length * (4.0 / 3.0 - self.masspole * (costheta * costheta) / total))
            xacc = temp - pml * thetaacc * costheta / total
            new = [x + tau * x_dot, x_dot + tau * xacc, theta + tau * theta_dot, theta_dot + tau * thetaacc]
            rows[i] = new
            terminated[i] = abs(new[0]) > self.x_threshold or abs(new[2]) > self.theta_threshold_radians
        self.state = np.array(rows)
        self.steps += act
        truncated = act & (self.steps >= self.max_episode_steps)  # as TimeLimit: may come with terminated
        reward = act.astype(np.float64)
        return self.state.astype(np.float32), reward, np.array(terminated), truncated, reward.copy()

    def close(self) -> None:
        pass


ROW_STEP_MAX = 16  # up to this many rows VectorCartPole steps row by row: faster at 1-16 rows, measured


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


def vector_cartpole(task, n: int, physics: dict) -> VectorCartPole:
    """CartPole's vectorised form (its env kind's ``vector``): ``n`` copies at the task's step limit."""
    return VectorCartPole(n, **physics, max_episode_steps=task.max_episode_steps)


def make_vector_env(task, n: int, physics: dict | None = None, sparse_T: int | None = None,
                    sparse_flush: bool = False):
    """``n`` environments of a task (one per seed of a block), with the sparse-reward wrapper if asked."""
    physics = {**task.physics, **(physics or {})}
    from suites.envs import env_kind, make_env
    from suites.envs.kind import resolve

    kind = env_kind(task.env)
    if kind.vector is not None:  # a numpy-vectorised form (CartPole's: vector_cartpole)
        venv = resolve(kind.vector)(task, n, physics)
    else:
        venv = EnvList([make_env(task, physics) for _ in range(n)])
    return VectorSparseReward(venv, sparse_T, sparse_flush) if sparse_T else venv
