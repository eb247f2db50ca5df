"""Learner plug-ins: a user's own method, named in a methods file as ``learner = "package.module:Factory"``.

The protocol (README "Your own method"; ``examples/my_method`` is a complete one):

- **Construction.** The suite calls ``Factory(task=..., params=..., seed=...)`` with keyword
  arguments: ``task`` the :class:`suites.definition.registry.Task` (a frozen dataclass: ``obs_dim``,
  ``n_actions``, ``features``, ``max_episode_steps``, ...), ``params`` the method's ``params`` table
  as given (a dict; the plug-in checks it), ``seed`` the trial seed. Every random source of the
  learner must take its seed from it (the torch thread count is already 1). A factory that sets the
  class attribute ``needs_knowledge = True`` also gets ``knowledge=`` (an
  :class:`rlbnk.knowledge.KnowledgeModule`, built by the method's ``knowledge = {...}`` options);
  ``needs_demos = True`` gets ``demos=`` (:class:`suites.store.demos.Demonstrations`; under sparse
  reward their rewards are the sparse ones the agent would see, as DQfD's).
- **learn(env, episodes)** trains in ``env``, one gymnasium environment of the setting's MDP (its
  physics, the sparse-reward wrapper when the setting has one). Call ``env.reset()`` without a
  seed: the first reset is seeded with the trial seed, as the built-in learners' are, and later
  ones continue the environment's random stream. ``info.get("true_reward", reward)``
  (:func:`rlbnk_baselines.records.true_reward`) is the task's own reward under sparse reward. It yields
  one record per finished episode, exactly ``episodes`` of them: a
  :class:`rlbnk_baselines.records.EpisodeRecord`, or a dict of its fields (``knowledge_share`` may be left
  out: 0.0, the knowledge module decided no step; ``wall_time`` too: the suite's clock). The suite
  checks them: episodes 1..N in order, ``env_steps`` counting at least each episode's ``length``,
  finite returns, ``knowledge_share`` in [0, 1] or NaN.
- **act(obs)** returns the greedy action (an int in 0..n_actions-1) for one observation. The
  suite's greedy checkpoints (after every 50th and the last episode) and noise evaluations call it
  while ``learn`` waits at its ``yield``, so it must not change the learner or draw from its random
  streams. The evaluation after the last episode runs once ``learn`` has returned.
- **save(path)** / **load(path)** write and read the trained policy: one file, exactly at ``path``.
  The trial saves each seed's final policy with it (inside ``policies/<trial id>.npz``, see
  :mod:`suites.store.policies`); ``watch`` and ``evaluate`` rebuild it as
  ``Factory(task, params, seed, knowledge)`` (``demos=None``) and ``load`` the file.

A plug-in trains one seed per trial (no seed batching: block size 1). Its ``params`` are not checked
against a config dataclass, only that they form a table. The package must be importable where the
trials run: a package in the suite file's folder is (that folder is put on ``sys.path``, on the
driver and in the local workers), as is an installed one (``pip install -e``); on a cluster
(``--address``) its top-level package is shipped to the workers (:func:`package_path`).
"""

from __future__ import annotations

import importlib
import numbers
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

PROTOCOL_METHODS = ("learn", "act", "save", "load")
NEEDS = ("needs_knowledge", "needs_demos")
_NAME = r"[A-Za-z_]\w*"
_FORM = re.compile(rf"^{_NAME}(\.{_NAME})*:{_NAME}(\.{_NAME})*$")


class PluginError(Exception):
    """A plug-in that cannot be used; the message is one line (the caller adds file and field)."""


def is_plugin(learner: str) -> bool:
    """A learner naming a factory (``module:attr``) rather than a built-in learner."""
    return ":" in learner


def add_to_path(folder: str | None) -> None:
    """Make the packages in ``folder`` importable (appended: they never shadow installed packages)."""
    if folder and Path(folder).is_dir() and folder not in sys.path:
        sys.path.append(folder)


def load_factory(learner: str):
    """The callable ``learner`` names, imported; a :class:`PluginError` says why it cannot be used."""
    if not _FORM.match(learner):
        raise PluginError(f"{learner!r} is not of the form 'package.module:Factory'")
    module_name, _, attr = learner.partition(":")
    try:
        obj = importlib.import_module(module_name)
    except Exception as exc:  # a missing module, or the user's module failing while it is imported
        first = (str(exc).splitlines() or [""])[0]
        raise PluginError(f"cannot import {module_name!r} ({type(exc).__name__}: {first}); put the package in "
                          "the suite file's folder or install it (pip install -e)") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PluginError(f"module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise PluginError(f"{learner!r} is not callable (a class or function that builds the learner)")
    if isinstance(obj, type):
        missing = [m for m in PROTOCOL_METHODS if not callable(getattr(obj, m, None))]
        if missing:
            raise PluginError(f"{learner!r} has no method {', '.join(missing)}; a plug-in has "
                              + ", ".join(PROTOCOL_METHODS))
    return obj


def needs_of(learner: str, factory) -> dict[str, bool]:
    """What the factory asks for beside task, params and seed (its ``needs_*`` attributes)."""
    out = {}
    for key in NEEDS:
        value = getattr(factory, key, False)
        if not isinstance(value, bool):
            raise PluginError(f"{learner}.{key} must be True or False, got {value!r}")
        out[key] = value
    return out


def plugin_info(learner: str) -> dict[str, bool]:
    """Import the plug-in and read what it needs; recorded with the suite, so that the workers and
    the reports read it without importing the plug-in again."""
    return needs_of(learner, load_factory(learner))


def package_path(learner: str) -> Path:
    """The plug-in's top-level package folder (or module file): what a cluster's workers are sent."""
    top = importlib.import_module(learner.partition(":")[0].split(".")[0])
    if hasattr(top, "__path__"):
        return Path(list(top.__path__)[0])
    return Path(top.__file__)


class PluginPolicy:
    """A plug-in's ``act(obs)`` in the batched shape the evaluations call: ``act_batch(obs (N, d))`` and
    ``decide_batch`` (actions, and where the knowledge module chose them: nowhere the suite can see),
    and its ``save`` as the bytes of one file (what a policy file keeps)."""

    def __init__(self, learner, n_actions: int, name: str):
        self.learner, self.n_actions, self.name = learner, n_actions, name

    def act(self, obs: np.ndarray) -> int:
        action = self.learner.act(obs)
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, numbers.Integral) \
                or not 0 <= action < self.n_actions:
            raise PluginError(f"plug-in {self.name}: act() returned {action!r}; allowed: an int in "
                              f"0..{self.n_actions - 1}")
        return int(action)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.array([self.act(o) for o in np.asarray(obs)], dtype=np.int64)

    def decide_batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        actions = self.act_batch(obs)
        return actions, np.zeros(len(actions), dtype=bool)

    def saved_bytes(self) -> bytes:
        """What the plug-in's ``save(path)`` writes, read back."""
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "policy"
            self.learner.save(path)
            if not path.is_file():
                raise PluginError(f"plug-in {self.name}: save(path) wrote no file at the path it was given")
            return path.read_bytes()

    def load_bytes(self, data: bytes) -> None:
        """Give the plug-in's ``load(path)`` a file holding ``data`` (what ``saved_bytes`` read)."""
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "policy"
            path.write_bytes(data)
            self.learner.load(path)
