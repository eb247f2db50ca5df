"""How long a block of seeds should take: the dry-run's estimate, the block sizes and the progress line's ETA.

seconds = sum over the block's seeds of (episodes x mean episode length) / rate(kind, seeds per
block), plus a learner's greedy checkpoints (EVAL_EPISODES episodes of the same mean length each, at
the measured checkpoint rate), PPO-finetune's pre-training, the noise rollouts, and BC's fit on the
demonstrations. Rates and episode lengths are measured (:mod:`suites.execution.estimate.rates`: this
machine's calibration, else a published run, else the fallback table); a method or task no
measurement knows counts half the step limit, and a learner plug-in PPO's rate (the example,
examples/my_method, stepped 1,318 env steps/s beside PPO's 999 for one seed in 200 CartPole
episodes, on the 2-core machine under load).
"""

from __future__ import annotations

from suites.definition.protocol import EVAL_EPISODES, checkpoints
from suites.definition.registry import load_tasks
from suites.execution.estimate import rates as measured

NOISE_STEPS_PER_ROLLOUT = 300  # a noisy CartPole episode's steps, about (the noise suite's records)
NOISE_STEPS_PER_S = 2_000_000  # batched noise rollouts where no run measured them: 500 CartPoles per forward


def rate(kind: str, seeds: int, task: str | None = None, source: measured.Rates | None = None) -> float:
    """Env steps/s of one block of ``seeds`` seeds of this kind (:func:`rates.kind`) on one core."""
    return (source or measured.current()).rate(kind, seeds, task)


def episode_length(task_name: str, method: str, setting: str | None = None,
                   source: measured.Rates | None = None, tasks: dict | None = None,
                   episodes: int | None = None) -> float:
    """Mean steps of an episode of ``method`` in ``episodes`` episodes per seed (the nearest measured budget)."""
    length = (source or measured.current()).length(setting or task_name, task_name, method, episodes)
    return float(length) if length is not None else (tasks or load_tasks())[task_name].max_episode_steps / 2


def estimate_seconds(group, source: measured.Rates | None = None, tasks: dict | None = None) -> float:
    """Estimated seconds of one block (a list of planned trials of one setting and method); ``tasks``:
    ``load_tasks()`` where the caller has it (reading the tables costs more than the estimate)."""
    source = source or measured.current()
    t = group[0]
    n = len(group)
    kind = measured.kind(t.method)
    episodes = t.episodes if t.method.trains else t.method.eval_episodes
    length = episode_length(t.setting.task, t.method.name, t.setting.name, source, tasks, episodes)
    seconds = n * episodes * length / source.rate(kind, n, t.setting.task)
    if t.method.trains:  # each seed's checkpoints run on their own EVAL_EPISODES-row environment
        seconds += (n * len(checkpoints(episodes)) * EVAL_EPISODES * length
                    / source.rate("checkpoint", EVAL_EPISODES, t.setting.task))
    fit = source.fit.get(t.method.learner)
    if fit and t.method.needs_demos:  # BC trains on the demonstrations before its evaluation episodes
        seconds += n * fit * (t.setting.demo_pairs or (tasks or load_tasks())[t.setting.task].demo_pairs)
    if t.method.pretrain_episodes:
        seconds += (n * t.method.pretrain_episodes * episode_length(t.setting.task, "ppo", source=source, tasks=tasks,
                                                                     episodes=t.method.pretrain_episodes)
                    / source.rate("ppo", n, t.setting.task))
    if t.setting.noise:
        noise = source.points.get("noise")
        seconds += (n * len(t.setting.noise) * t.setting.noise_rollouts * NOISE_STEPS_PER_ROLLOUT
                    / (next(iter(noise.values())) if noise else NOISE_STEPS_PER_S))
    return seconds
