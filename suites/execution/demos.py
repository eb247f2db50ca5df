"""Collecting demonstrations: an expert's transitions, into the file format of :mod:`suites.store.demos`.

The paper says only that the pairs "are collected by an expert policy". How is a setting's
``demo_protocol`` (``suites.definition.registry.DEMO_PROTOCOLS``; docs/choices.md measures what each
gives):

- ``greedy``: the expert acts greedily from one reset until the pairs are in (a perfect CartPole
  expert: 4 episodes of 500 steps);
- ``sampled``: the expert samples its action from its policy (a trained expert's softmax), as a PPO
  agent acts while it collects; a controller's policy is deterministic, so it acts as under greedy;
- ``short``: greedy, in episodes cut at ``SHORT_EPISODE`` steps, so many episodes from the task's
  random starts;
- ``training``: the last pairs of the suite's PPO while it trains on the task for the task's
  ``demo_training_episodes`` (its own sampled actions; the authors' demonstrations came from a folder
  named ``PPO_demo_traj``).
"""

from __future__ import annotations

from collections import deque
from typing import Callable

import gymnasium as gym
import numpy as np

from suites.store.demos import ARRAYS, FORMAT_VERSION, Demonstrations

SHORT_EPISODE = 50  # "short": the expert's episodes end here (a truncation)
TRAINING_SEED_OFFSET = 3_000_000  # "training": the PPO run's seed, apart from every trial's and demonstration's


class SampledExpert:
    """An expert that samples its action from its policy: a trained one's softmax (draws from ``seed``);
    a controller, whose policy is deterministic, acts as it always does."""

    def __init__(self, expert, seed: int):
        self.expert, self.net = expert, getattr(expert, "net", None)
        self.rng = np.random.default_rng([seed, 11])  # 11: this stream only

    def __call__(self, obs: np.ndarray) -> int:
        if self.net is None:
            return int(self.expert(obs))
        z = self.net(obs)
        p = np.exp(z - z.max())
        return int(self.rng.choice(len(p), p=p / p.sum()))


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


class _Recorder(gym.Wrapper):
    """Keeps the last ``keep`` transitions an agent makes in the environment."""

    def __init__(self, env: gym.Env, keep: int):
        super().__init__(env)
        self.kept, self.obs = deque(maxlen=keep), None

    def reset(self, **kwargs):
        self.obs, info = self.env.reset(**kwargs)
        return self.obs, info

    def step(self, action):
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        self.kept.append((self.obs, int(action), reward, next_obs, terminated, truncated))
        self.obs = next_obs
        return next_obs, reward, terminated, truncated, info


def collect_training(env: gym.Env, n_obs: int, n_actions: int, ppo_config, n_pairs: int, episodes: int, seed: int,
                     meta: dict) -> Demonstrations:
    """The last ``n_pairs`` transitions of the suite's PPO training ``episodes`` episodes in ``env`` (seed
    ``TRAINING_SEED_OFFSET + seed``): consecutive steps, the first episode possibly begun before them."""
    from rlbnk_baselines.ppo import PPO

    recorder = _Recorder(env, n_pairs)
    agent = PPO(n_obs, n_actions, ppo_config, seeds=[TRAINING_SEED_OFFSET + seed])
    returns = [r.true_return for _, r in agent.learn(recorder, episodes)]
    kept = list(recorder.kept)
    if len(kept) < n_pairs:
        raise ValueError(f"the PPO run made {len(kept)} steps in {episodes} episodes, fewer than the {n_pairs} pairs")
    obs, actions, rewards, next_obs, terminated, truncated = (np.asarray(c) for c in zip(*kept))
    demos = Demonstrations(obs=obs.astype(np.float32), actions=actions.astype(np.int64),
                           rewards=rewards.astype(np.float32), next_obs=next_obs.astype(np.float32),
                           terminated=terminated.astype(bool), truncated=truncated.astype(bool), meta={})
    ended = int((demos.terminated | demos.truncated).sum())
    demos.meta = {**meta, "format_version": FORMAT_VERSION, "seed": seed, "n_pairs": n_pairs,
                  "episodes_completed": ended, "training_episodes": episodes,
                  "expert_return_mean": float(np.mean(returns[-ended:])) if ended else None,
                  "sha256": demos.sha256}
    return demos

