"""The one per-episode record every learner yields (the suites add suite/setting/method/seed)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class EpisodeRecord:
    episode: int  # 1-based, counted per trial
    env_steps: int  # environment steps since the trial started, this episode included
    length: int  # steps in this episode
    true_return: float  # sum of the task's own reward (what the figures show)
    agent_return: float  # sum of the reward the learner saw (differs under sparse reward)
    knowledge_share: float  # share of this episode's steps decided by the knowledge module
    wall_time: float  # seconds since the trial started

    def as_dict(self) -> dict:
        return asdict(self)


def true_reward(reward: float, info: dict) -> float:
    """The task's own reward: reward-changing wrappers put it in ``info['true_reward']``."""
    return float(info.get("true_reward", reward))
