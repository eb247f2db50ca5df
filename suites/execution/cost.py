"""How long a block of seeds should take: the dry-run's estimate and the progress line's ETA.

seconds = sum over the block's seeds of (episodes x mean episode length) / rate(learner, seeds per
block), plus a learner's greedy checkpoints (EVAL_EPISODES episodes of the same mean length each, at
the fixed policies' rate for EVAL_EPISODES rows), PPO-finetune's pre-training and the noise
rollouts, and BC's fit on the demonstrations. The numbers are measurements kept
in ``suites/config/costs.toml``: rates (env steps/s on one core for a block of S seeds) from
``pytest benchmarks``, episode lengths per (task, method) from the last full run. A method or task
the file does not know gets half the step limit and the PPO rate, and so does a learner plug-in
(the example, examples/my_method, stepped 1,318 env steps/s beside PPO's 999 for one seed in 200
CartPole episodes, on the 2-core machine under load).
"""

from __future__ import annotations

import tomllib
from functools import lru_cache

import numpy as np

from suites.definition.protocol import EVAL_EPISODES, checkpoints
from suites.definition.registry import CONFIG_DIR, load_tasks

COSTS_FILE = CONFIG_DIR / "costs.toml"
NOISE_STEPS_PER_S = 2_000_000  # batched noise rollouts: 500 CartPoles per forward (measured ~2-3M steps/s)


@lru_cache(maxsize=1)
def _table() -> dict:
    with open(COSTS_FILE, "rb") as fh:
        return tomllib.load(fh)


def rate(learner: str, seeds: int) -> float:
    """Measured env steps/s of one block on one core, interpolated in the number of seeds."""
    rates = _table()["rates"]
    row = rates.get(learner, rates["ppo"])
    sizes = sorted(int(k) for k in row)
    return float(np.interp(seeds, sizes, [row[str(k)] for k in sizes]))


def episode_length(task_name: str, method: str) -> float:
    lengths = _table()["lengths"].get(task_name, {})
    if method in lengths:
        return float(lengths[method])
    return load_tasks()[task_name].max_episode_steps / 2


def estimate_seconds(group) -> float:
    """Estimated seconds of one block (a list of planned trials of one setting and method)."""
    t = group[0]
    n = len(group)
    kind = t.method.learner if t.method.trains else "eval"
    kind = "ppo" if kind == "ppo_finetune" else kind
    episodes = t.episodes if t.method.trains else t.method.eval_episodes
    length = episode_length(t.setting.task, t.method.name)
    seconds = n * episodes * length / rate(kind, n)
    if t.method.trains:  # each seed's checkpoints run on their own EVAL_EPISODES-row environment
        seconds += n * len(checkpoints(episodes)) * EVAL_EPISODES * length / rate("eval", EVAL_EPISODES)
    fit = _table().get("fit", {}).get(t.method.learner)
    if fit and t.method.needs_demos:  # BC trains on the demonstrations before its evaluation episodes
        seconds += n * fit * (t.setting.demo_pairs or load_tasks()[t.setting.task].demo_pairs)
    if t.method.pretrain_episodes:
        seconds += n * t.method.pretrain_episodes * episode_length(t.setting.task, "ppo") / rate("ppo", n)
    if t.setting.noise:
        seconds += n * len(t.setting.noise) * t.setting.noise_rollouts * 300 / NOISE_STEPS_PER_S
    return seconds
