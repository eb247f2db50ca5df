"""Collecting demonstrations: an expert's transitions, into the file format of :mod:`suites.store.demos`."""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np

from suites.store.demos import ARRAYS, FORMAT_VERSION, Demonstrations


def collect(policy: Callable[[np.ndarray], int], env: gym.Env, n_pairs: int, seed: int, meta: dict) -> Demonstrations:
    """Run ``policy`` from ``env.reset(seed=seed)`` until ``n_pairs`` state-action pairs are collected."""
    if n_pairs <= 0:
        raise ValueError(f"n_pairs must be positive, got {n_pairs}")
    cols: dict[str, list] = {name: [] for name in ARRAYS}
    returns, ret = [], 0.0
    obs, _ = env.reset(seed=seed)
    while len(cols["actions"]) < n_pairs:
        action = int(policy(obs))
        next_obs, reward, terminated, truncated, _ = env.step(action)
        for name, value in zip(ARRAYS, (obs, action, reward, next_obs, terminated, truncated)):
            cols[name].append(value)
        ret += float(reward)
        if terminated or truncated:
            returns.append(ret)
            ret = 0.0
            next_obs, _ = env.reset()
        obs = next_obs
    if not (cols["terminated"][-1] or cols["truncated"][-1]):
        cols["truncated"][-1] = True  # the collection cut the last episode short
    demos = Demonstrations(
        obs=np.asarray(cols["obs"], dtype=np.float32),
        actions=np.asarray(cols["actions"], dtype=np.int64),
        rewards=np.asarray(cols["rewards"], dtype=np.float32),
        next_obs=np.asarray(cols["next_obs"], dtype=np.float32),
        terminated=np.asarray(cols["terminated"], dtype=bool),
        truncated=np.asarray(cols["truncated"], dtype=bool),
        meta={},
    )
    demos.meta = {
        **meta,
        "format_version": FORMAT_VERSION,
        "seed": seed,
        "n_pairs": n_pairs,
        "episodes_completed": len(returns),
        "expert_return_mean": float(np.mean(returns)) if returns else None,
        "sha256": demos.sha256,
    }
    return demos
