"""A learner plug-in in a trial (the protocol: :mod:`suites.definition.plugins`).

The trial gives the plug-in one gymnasium environment of the setting's MDP whose first reset is
seeded with the trial seed (:func:`plugin_env`), checks every record it yields
(:func:`checked_records`), and measures its ``act`` by the suite's own greedy checkpoints and noise
rollouts through :class:`suites.definition.plugins.PluginPolicy`, the batched shape those evaluations
call (which is also what the trial saves, through the plug-in's ``save``).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import fields
from typing import Iterable, Iterator

import gymnasium as gym
import numpy as np

from rlbnk_baselines.records import EpisodeRecord
from suites.definition import plugins
from suites.envs import make_env
from suites.envs.wrappers import SparseReward, sparsify
from suites.store import demos as demo_files
from suites.store.runs import artifact_path

RECORD_FIELDS = tuple(f.name for f in fields(EpisodeRecord))
OPTIONAL_FIELDS = ("knowledge_share", "wall_time")  # 0.0 and the suite's clock when a dict leaves them out


class PluginRecordError(RuntimeError):
    """A plug-in's records break the protocol; fails the trial with this one line."""


class FirstResetSeeded(gym.Wrapper):
    """The first ``reset()`` without a seed is seeded with the trial seed, as the built-in learners'
    first reset is; later resets continue the environment's own random stream. The action space is
    seeded too, so ``env.action_space.sample()`` follows the trial seed."""

    def __init__(self, env: gym.Env, seed: int):
        super().__init__(env)
        self._first_seed: int | None = seed
        self.action_space.seed(seed)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._first_seed is not None:
            seed = self._first_seed if seed is None else seed
            self._first_seed = None
        return self.env.reset(seed=seed, options=options)


def plugin_env(spec: dict, task, seed: int) -> gym.Env:
    """The setting's target MDP as one gymnasium environment: its physics, its sparse reward."""
    setting = spec["setting"]
    env = make_env(task, setting["physics"])
    if setting["sparse_T"]:
        env = SparseReward(env, setting["sparse_T"], setting["sparse_flush"])
    return FirstResetSeeded(env, seed)


def as_record(item, number: int, previous_steps: int, clock: float, learner: str) -> EpisodeRecord:
    """One yielded item as an EpisodeRecord, checked against the protocol (``number``: the episode it
    must be; ``previous_steps``: the env_steps of the one before)."""
    def fail(problem: str):
        raise PluginRecordError(f"plug-in {learner}: learn() yielded a bad record for episode {number}: {problem}")

    if isinstance(item, EpisodeRecord):
        values = item.as_dict()
    elif isinstance(item, dict):
        unknown = sorted(set(item) - set(RECORD_FIELDS))
        missing = [k for k in RECORD_FIELDS if k not in item and k not in OPTIONAL_FIELDS]
        if unknown or missing:
            fail(f"unknown field {unknown[0]!r}" if unknown else f"missing field {missing[0]!r}"
                 f" (fields: {', '.join(RECORD_FIELDS)})")
        values = {"knowledge_share": 0.0, "wall_time": clock, **item}
    else:
        fail(f"got {type(item).__name__}; allowed: rlbnk_baselines.records.EpisodeRecord or a dict of its fields")
    for key in ("episode", "env_steps", "length"):
        if isinstance(values[key], bool) or not isinstance(values[key], numbers.Integral):
            fail(f"{key} must be an integer, got {values[key]!r}")
        values[key] = int(values[key])
    for key in ("true_return", "agent_return", "knowledge_share", "wall_time"):
        if isinstance(values[key], bool) or not isinstance(values[key], numbers.Real):
            fail(f"{key} must be a number, got {values[key]!r}")
        values[key] = float(values[key])
    if values["episode"] != number:
        fail(f"episode is {values['episode']}; episodes are numbered 1, 2, ... in order")
    if values["length"] < 1:
        fail(f"length must be >= 1, got {values['length']}")
    if values["env_steps"] < previous_steps + values["length"]:
        fail(f"env_steps {values['env_steps']} must count every step so far: at least {previous_steps} "
             f"(the episodes before) + {values['length']} (this one's length)")
    for key in ("true_return", "agent_return"):
        if not math.isfinite(values[key]):
            fail(f"{key} must be finite, got {values[key]!r}")
    share = values["knowledge_share"]
    if not (math.isnan(share) or 0.0 <= share <= 1.0):
        fail(f"knowledge_share must be in [0, 1] or NaN, got {share!r}")
    if not (math.isfinite(values["wall_time"]) and values["wall_time"] >= 0):
        fail(f"wall_time must be a finite number of seconds >= 0, got {values['wall_time']!r}")
    return EpisodeRecord(**values)


_END = object()


def checked_records(items: Iterable, episodes: int, learner: str) -> Iterator[tuple[int, EpisodeRecord]]:
    """The plug-in's records as (seed index 0, EpisodeRecord), each checked; exactly ``episodes``.

    After the last one the plug-in's ``learn`` must end: it is run to its end before that record is
    passed on, so a plug-in that yields more never leaves a complete-looking record file, and the
    final evaluation measures the policy ``learn`` ended with."""
    start = time.perf_counter()
    items = iter(items)
    steps = 0
    for number in range(1, episodes + 1):
        item = next(items, _END)
        if item is _END:
            raise PluginRecordError(f"plug-in {learner}: learn() stopped after {number - 1} of {episodes} episodes")
        record = as_record(item, number, steps, time.perf_counter() - start, learner)
        steps = record.env_steps
        if number == episodes and next(items, _END) is not _END:
            raise PluginRecordError(f"plug-in {learner}: learn() yielded more than the {episodes} episodes asked for")
        yield 0, record


def plugin_demos(spec: dict):
    """The demonstrations, their rewards the ones the agent sees (sparse under sparse reward, as DQfD's)."""
    demos = demo_files.load(artifact_path(spec, spec["seeds"][0], "demos"))  # a plug-in's block: one seed
    setting = spec["setting"]
    if setting["sparse_T"]:
        demos.rewards = sparsify(demos.rewards, demos.terminated | demos.truncated, setting["sparse_T"],
                                 setting["sparse_flush"]).astype(np.float32)
    return demos


def plugin_records(spec: dict, task, knowledge):
    """``learner_records`` of a plug-in: ("train", episodes, checked records, policy_of)."""
    learner, seeds = spec["method"]["learner"], spec["seeds"]
    if len(seeds) != 1:
        raise ValueError(f"a plug-in trains one seed per trial, got the block {seeds}")
    plugins.add_to_path((spec.get("definitions") or {}).get("folder"))  # a package next to the suite file
    factory = plugins.load_factory(learner)
    needs = plugins.needs_of(learner, factory)
    kwargs = {"task": task, "params": dict(spec["params"]), "seed": seeds[0]}
    if needs["needs_knowledge"]:
        kwargs["knowledge"] = knowledge
    if needs["needs_demos"]:
        kwargs["demos"] = plugin_demos(spec)
    agent = factory(**kwargs)
    episodes = spec["episodes"]
    records = checked_records(agent.learn(plugin_env(spec, task, seeds[0]), episodes), episodes, learner)
    policy = plugins.PluginPolicy(agent, task.n_actions, learner)
    return "train", episodes, records, lambda i: policy
