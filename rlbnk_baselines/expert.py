"""Evaluation of fixed policies (the expert, behaviour cloning, the knowledge module alone): flat lines
in the figures. One environment per seed of a block, stepped together."""

from __future__ import annotations

import time
from typing import Callable, Iterator, Sequence

import numpy as np

from rlbnk_baselines.records import EpisodeRecord
from rlbnk_baselines.vector_env import as_vector


def evaluate(act_rows: Callable[[np.ndarray], np.ndarray], venv, episodes: int, seeds: Sequence[int],
             knowledge_share: float = 0.0) -> Iterator[tuple[int, EpisodeRecord]]:
    """Run ``episodes`` episodes in each environment of ``venv``, environment i's first reset seeded
    with ``seeds[i]``; ``act_rows`` maps observations (S, d) to actions (S,), row by row. Yields
    (row, EpisodeRecord) as episodes end; a row that has run its episodes stops."""
    venv = as_vector(venv)
    n = venv.num_envs
    if len(seeds) != n:
        raise ValueError(f"{len(seeds)} seeds for {n} environments")
    start = time.perf_counter()
    active = np.ones(n, dtype=bool)
    episode, env_steps, length = (np.zeros(n, dtype=np.int64) for _ in range(3))
    ret_true, ret_agent = np.zeros(n), np.zeros(n)
    obs = venv.reset(list(seeds))
    while active.any():
        obs, reward, terminated, truncated, true = venv.step(np.asarray(act_rows(obs), dtype=np.int64), active)
        length += active
        env_steps += active
        ret_agent += reward
        ret_true += true
        done = (terminated | truncated) & active
        if done.any():
            wall = time.perf_counter() - start
            for i in np.flatnonzero(done):
                episode[i] += 1
                yield int(i), EpisodeRecord(int(episode[i]), int(env_steps[i]), int(length[i]), float(ret_true[i]),
                                            float(ret_agent[i]), knowledge_share, wall)
            length[done] = 0
            ret_true[done] = ret_agent[done] = 0.0
            active &= ~(done & (episode >= episodes))
            obs = venv.reset_done(done & active)
