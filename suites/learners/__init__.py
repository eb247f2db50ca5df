"""Learners: what the trials of a method run. One module per built-in learner.

A method names its learner in ``methods.toml``: ``learner = "dqfd"`` is this package's module
``dqfd``, found by import as a plug-in is (``learner = "package.module:Factory"``,
:mod:`suites.definition.plugins`). A learner module defines ``LEARNER``, a :class:`Learner`: what
the registry checks a method against (its params' config class, whether it reads demonstrations,
takes a guide, pre-trains), what the planner needs (its speed kind, its caps in a smoke run) and
``records(block)``, which trains or evaluates one block of seeds. A new learner is a module here
and a ``methods.toml`` entry; nothing else names it.

The trial (:mod:`suites.execution.trial`) gives ``records`` a :class:`Block`: the block's spec,
task, knowledge module, environment and the run's services (its demonstrations, the cache), so a
learner module imports the algorithms (``rlbnk_baselines``, ``rlbnk``) and the environments, not
the run folder's code. Heavy imports (torch) stay inside ``records``: the registry imports every
learner module to check a suite file.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Iterator, NamedTuple

_NAME = re.compile(r"^[a-z_][a-z0-9_]*$")


class Run(NamedTuple):
    """What ``records`` returns: the rows' phase ("train": learning curves; "eval": a fixed policy's
    evaluation episodes), episodes per seed, the (seed index, EpisodeRecord) stream, and
    ``policy_of(i)``: seed i's policy as of the episode just yielded (None: nothing to checkpoint)."""

    phase: str
    episodes: int
    stream: Iterator
    policy_of: Callable[[int], Any] | None


@dataclass
class Block:
    """One block of seeds as the trial hands it to a learner."""

    spec: dict  # the trial spec (suites.execution.trial.make_spec): setting, method, params, seeds
    task: Any  # suites.definition.registry.Task
    knowledge: Any  # the block's knowledge module (rlbnk.knowledge), None if the method has none
    env: Any  # the setting's target MDP, one row per seed (its sparse-reward wrapper included)
    scale: Any  # the networks' input scaling (rlbnk_baselines.obs_scale.ObsScale), None: raw inputs
    eval_seeds: list[int]  # a fixed policy's evaluation seeds, one per seed of the block
    demos: Callable[[int], Any]  # seed -> its demonstrations (suites.store.demos.Demonstrations), as stored
    demo_sets: Callable[[], int]  # how many demonstration sets the block's seeds have
    made: Callable[[str, bytes], None]  # a file written into the cache folder, for a driver that cannot reach it
    cache_key: Callable[..., str]  # the run's key of a cached artifact's inputs

    @property
    def seeds(self) -> list[int]:
        return self.spec["seeds"]

    @property
    def params(self) -> dict:
        return self.spec["params"]


@dataclass(frozen=True)
class Learner:
    records: Callable[[Block], Run]
    config: str | None = None  # "module:Class": the dataclass its params are checked against; None: no params
    hyperparams: str | None = None  # suites/config/hyperparams/<this>.toml holds its per-task overrides
    trains: bool = False  # learning curves; otherwise a flat line of evaluation episodes
    needs_demos: bool = False
    needs_knowledge: bool = False
    takes_guide: bool = False  # an RLBNK guide (switch, concat) may steer it
    pretrains: bool = False  # takes, and needs, pretrain_episodes > 0
    per_seed_demos: bool = True  # seeds with their own demonstrations may share a block
    saves_policy: bool = True  # a trained or fitted policy file per seed (a fixed policy has none)
    speed: str = "eval"  # the estimate's rate kind (suites.execution.estimate.rates): "ppo", "dqfd" or "eval"
    smoke_params: bool = False  # a smoke run gives it the suite's smoke_params
    smoke_caps: dict = field(default_factory=dict)  # params capped in a smoke run (set-up outside the episodes)
    smoke_episodes: int | None = None  # a smoke run's episodes, below the suite's smoke budget
    cached: Callable[[dict, Any, int, Callable], str] | None = None  # (spec, task, seed, key) -> the
    # cache-folder file a seed's block reads, which a driver ships to workers that cannot reach it
    policy_arrays: Callable[[Any], tuple[dict, dict] | None] | None = None  # a trained policy -> (its
    # weight arrays, the shape facts that rebuild it), None if it is not this learner's (suites.store.policies)
    rebuild: Callable[[dict, dict, Callable, Any], Any] | None = None  # (meta, arrays, knowledge(), scale)
    # -> the greedy policy the file holds, computing what the trained one computed
    prepare: Callable[[list[dict], Callable], None] | None = None  # (its specs, log): once in the driver
    # before the local workers start (DQfD compiles its update there, so they load it)

    def config_class(self):
        if self.config is None:
            return None
        module, name = self.config.split(":")
        return getattr(importlib.import_module(module), name)


class UnknownLearner(KeyError):
    """No learner module of that name; the message lists those there are."""

    def __str__(self) -> str:
        return str(self.args[0])


@lru_cache(maxsize=None)
def get(name: str) -> Learner:
    """The learner module ``name`` of this package (its LEARNER)."""
    if not _NAME.match(name) or name not in names():
        raise UnknownLearner(f"{name!r} is not allowed; allowed: {', '.join(names())}")
    return importlib.import_module(f"{__name__}.{name}").LEARNER


@lru_cache(maxsize=1)
def names() -> tuple[str, ...]:
    """The built-in learners: this package's modules that define LEARNER, in name order."""
    found = []
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_") and isinstance(getattr(importlib.import_module(f"{__name__}.{info.name}"),
                                                                "LEARNER", None), Learner):
            found.append(info.name)
    return tuple(sorted(found))
