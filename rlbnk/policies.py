"""The two hybrid policies of section 4.2, as guides that plug into a policy-gradient learner.

A guide answers two questions per step, for a batch of observations (N, d), one row per seed (the
seam the PPO learner in ``rlbnk_baselines.ppo`` calls):

- ``augment_batch(obs)``: the refine module's input. RLBNK-concat (eq. 18) feeds [s, p]; RLBNK-switch
  feeds s. ``extra_batch(obs)`` is the part after s alone (p, or (N, 0)): a learner that rescales s
  (``rlbnk_baselines.obs_scale``) builds [scale(s), extra_batch(s)], the knowledge module still seeing raw s.
- ``advise_batch(obs)``: the actions that override the refine module, their confidence and where they
  do, or None. RLBNK-switch (eq. 19) lets the knowledge module act with argmax(p) when max(p) > threshold.

Rows never mix: row i's answer depends on row i only. With one knowledge module per seed
(``rlbnk.knowledge.SeedKnowledge``) a training batch has one row per seed, and ``for_seed(i)`` is the
guide of seed i alone, for its greedy evaluations.

The knowledge module is fixed: neither guide has trainable parameters.
"""

from __future__ import annotations

import numpy as np

from rlbnk.knowledge import KnowledgeModule


class ConcatPolicy:
    """RLBNK-concat: the refine module sees the observation and the decision confidence p."""

    def __init__(self, knowledge: KnowledgeModule):
        self.knowledge = knowledge
        self.extra_dim = knowledge.n_actions

    def extra_batch(self, obs: np.ndarray) -> np.ndarray:
        """p (N, |A|) for raw observations (N, d): the columns ``augment_batch`` appends."""
        return self.knowledge.batch(obs)

    def augment_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self.extra_batch(obs)], axis=1)

    def advise_batch(self, obs: np.ndarray) -> None:
        return None

    def for_seed(self, i: int) -> "ConcatPolicy":
        """The guide of seed i alone (its own knowledge module when each seed has one)."""
        k = self.knowledge.for_seed(i)
        return self if k is self.knowledge else ConcatPolicy(k)


class SwitchPolicy:
    """RLBNK-switch: the knowledge module acts where it is confident, the refine module elsewhere."""

    def __init__(self, knowledge: KnowledgeModule, threshold: float = 0.8):
        if not threshold >= 0.0:
            # A threshold >= 1 is allowed: it disables the knowledge module (an ablation).
            raise ValueError(f"switch threshold must be >= 0, got {threshold}")
        self.knowledge = knowledge
        self.threshold = threshold
        self.extra_dim = 0

    def extra_batch(self, obs: np.ndarray) -> np.ndarray:
        """Nothing: the refine module sees s alone, (N, 0)."""
        return np.zeros((len(obs), 0), dtype=np.float32)

    def augment_batch(self, obs: np.ndarray) -> np.ndarray:
        return obs

    def advise_batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(argmax p, max p, max p > threshold) per row: K acts where the last is True (strictly
        greater, as eq. 19)."""
        p = self.knowledge.batch(obs)
        confidence = p.max(axis=1)
        return p.argmax(axis=1), confidence, confidence > self.threshold

    def for_seed(self, i: int) -> "SwitchPolicy":
        """The guide of seed i alone (its own knowledge module when each seed has one)."""
        k = self.knowledge.for_seed(i)
        return self if k is self.knowledge else SwitchPolicy(k, self.threshold)


def make_guide(guide: str, knowledge: KnowledgeModule | None, threshold: float):
    """The guide a method names (``none``, ``switch`` with its Lambda, ``concat``): one place for the
    trial that trains with it and the loader that rebuilds a saved policy."""
    if guide == "switch":
        return SwitchPolicy(knowledge, threshold)
    if guide == "concat":
        return ConcatPolicy(knowledge)
    return None


def knowledge_actions(knowledge: KnowledgeModule, obs: np.ndarray) -> np.ndarray:
    """The knowledge module alone: argmax p per row of obs (N, d) (the 'knowledge only' line of the figures)."""
    return knowledge.batch(obs).argmax(axis=1)
