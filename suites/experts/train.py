"""Train a PPO expert with the suite's own PPO and save it beside this module.

``python -m suites expert train cartpole [--seed 0] [--target 500] [--name ppo]``: PPO (paper
settings) on the default CartPole-v1. The tasks it takes (``suites.cli``'s choices): a task, not a variant,
whose env kind declares ``ppo_expert`` (suites/envs/cartpole.py); the file is named by the task's env.

- ``--target 500`` (default, ``cartpole-ppo.npz``): every 20 episodes the greedy policy is evaluated on
  20 episodes, and training stops at the first evaluation where all 20 reach the time limit.
- ``--target T`` below 500 (``cartpole-<name>.npz``, e.g. ``ppo100``, ``ppo250``): weaker experts for
  the study of how demonstrator quality changes RLBNK's results. Every 5 episodes the greedy policy is
  evaluated on 20 episodes; the first checkpoint whose 20-episode mean and then whose 100-episode mean
  (other seeds) both lie within +-20 % of T is saved; otherwise training goes on.

The saved file records the seed, the training budget used and the greedy return over 100 evaluation
episodes (seed EVAL_SEED + 1), and for a target below 500 the target and the band. Everything follows
from the seed: the same command writes the same file, byte for byte.
"""

from __future__ import annotations

import math
import re

import numpy as np

from rlbnk_baselines.expert import evaluate
from rlbnk_baselines.ppo import PPO, PPOConfig
from suites.envs import make_env
from suites.experts import controllers, save_trained, weights_path

EVAL_SEED = 10_000  # evaluation episodes never share seeds with training
MAX_RETURN = 500.0  # CartPole-v1's time limit: the full-quality expert's target
BAND = 0.2  # a weaker expert's greedy mean return must lie within target * (1 +- BAND)
BAND_EVAL_EVERY = 5  # training episodes between greedy evaluations when aiming below the time limit
NAME = re.compile(r"[A-Za-z0-9_]+")


class ExpertTrainingError(RuntimeError):
    """Training ended without a checkpoint of the asked quality (try another seed)."""


def check_target(target: float) -> float:
    """The target greedy return as a float; it must lie in (0, 500]."""
    target = float(target)
    if not (math.isfinite(target) and 0.0 < target <= MAX_RETURN):
        raise ValueError(f"target {target:g} must lie in (0, {MAX_RETURN:g}]")
    return target


def check_name(name: str, target: float, env: str) -> str:
    """The expert's name (file ``<env>-<name>.npz``); ``ppo`` is kept for the full-quality expert, and
    the names of ``env``'s controllers are taken."""
    if not NAME.fullmatch(name):
        raise ValueError(f"expert name {name!r}: use letters, digits and underscores")
    if name in controllers(env):
        raise ValueError(f"expert name {name!r} is a controller's")
    if name == "ppo" and target < MAX_RETURN:
        raise ValueError(f"the name 'ppo' is the full-quality expert's (target {MAX_RETURN:g}); "
                         f"name a weaker one, e.g. --name ppo{target:g}")
    return name


def band_limits(target: float, band: float = BAND) -> tuple[float, float]:
    """The closed interval of greedy mean returns accepted for ``target``."""
    return target * (1.0 - band), target * (1.0 + band)


def in_band(mean: float, target: float, band: float = BAND) -> bool:
    """Whether a greedy mean return is close enough to the target to keep the checkpoint."""
    low, high = band_limits(target, band)
    return bool(low <= mean <= high)


def greedy_returns(agent: PPO, episodes: int, seed: int, task) -> np.ndarray:
    policy = agent.policy(0)
    return np.array([r.true_return for _, r in evaluate(policy.act_batch, make_env(task), episodes, [seed])])


def train_expert(task, seed: int = 0, target: float = MAX_RETURN, name: str = "ppo", max_episodes: int = 3000,
                 log=print, band: float = BAND) -> dict:
    """Train PPO with ``seeds=[seed]`` on ``task`` (a registry Task; CartPole's: CartPole-v1's default
    physics) and save the expert as ``<env>-<name>.npz``; its metadata."""
    target = check_target(target)
    check_name(name, target, task.env)
    if target >= MAX_RETURN:
        return _train_to_time_limit(task, seed, name, max_episodes, log)
    return _train_to_band(task, seed, target, band, name, max_episodes, log)


def _train_to_time_limit(task, seed: int, name: str, max_episodes: int, log) -> dict:
    """The full-quality expert (the shipped ``cartpole-ppo.npz``): stop when 20 greedy episodes reach 500."""
    agent = PPO(task.obs_dim, task.n_actions, PPOConfig(), seeds=[seed])
    target = MAX_RETURN
    for _, record in agent.learn(make_env(task), max_episodes):
        if record.episode % 20 == 0:
            check = greedy_returns(agent, 20, EVAL_SEED, task)
            log(f"episode {record.episode}: greedy return {check.mean():.1f} (min {check.min():.0f})")
            if check.min() >= target:
                break
    final = greedy_returns(agent, 100, EVAL_SEED + 1, task)
    path, meta = _save(task, agent, name, seed, record, final, {})
    log(f"saved {path.name}: greedy return {final.mean():.1f} +- {final.std():.1f} over 100 episodes")
    return meta


def _save(task, agent: PPO, name: str, seed: int, record, final: np.ndarray, extra: dict):
    """Write ``<env>-<name>.npz``: the actor, and what made it (``extra``: the band's fields)."""
    meta = {"trained_by": "rlbnk_baselines.ppo (paper settings)", "seed": seed, **extra,
            "train_episodes": record.episode, "train_env_steps": record.env_steps, "eval_episodes": 100,
            "eval_return_mean": float(final.mean()), "eval_return_min": float(final.min())}
    path = weights_path(task.env, name)
    save_trained(path, agent.policy(0).actor, meta)
    return path, meta


def _train_to_band(task, seed: int, target: float, band: float, name: str, max_episodes: int, log) -> dict:
    """A weaker expert: the first checkpoint whose greedy mean return over 20 episodes (EVAL_SEED) and
    then over 100 episodes (EVAL_SEED + 1) both lie in the band around the target."""
    agent = PPO(task.obs_dim, task.n_actions, PPOConfig(), seeds=[seed])
    low, high = band_limits(target, band)
    rejected: list[list[float]] = []  # [episode, 100-episode mean] of checkpoints whose 100 episodes left the band
    for _, record in agent.learn(make_env(task), max_episodes):
        if record.episode % BAND_EVAL_EVERY:
            continue
        check = greedy_returns(agent, 20, EVAL_SEED, task)
        log(f"episode {record.episode}: greedy return {check.mean():.1f} (min {check.min():.0f})")
        if not in_band(check.mean(), target, band):
            continue
        final = greedy_returns(agent, 100, EVAL_SEED + 1, task)
        if not in_band(final.mean(), target, band):
            log(f"episode {record.episode}: 100-episode greedy return {final.mean():.1f} outside "
                f"[{low:g}, {high:g}]; training on")
            rejected.append([record.episode, float(final.mean())])
            continue
        path, meta = _save(task, agent, name, seed, record, final, {
            "target": target, "band": band, "band_low": low, "band_high": high, "eval_every": BAND_EVAL_EVERY,
            "selection_episodes": 20, "selection_return_mean": float(check.mean()), "rejected": rejected,
            "eval_return_std": float(final.std())})
        log(f"saved {path.name} (episode {record.episode}): greedy return {final.mean():.1f} +- "
            f"{final.std():.1f} over 100 episodes (band [{low:g}, {high:g}])")
        return meta
    raise ExpertTrainingError(
        f"PPO seed {seed}: no greedy checkpoint within {max_episodes} episodes had a mean return in "
        f"[{low:g}, {high:g}] (target {target:g} +- {band:.0%}) over 20 and then 100 episodes; try another --seed")
