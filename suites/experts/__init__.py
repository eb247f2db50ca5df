"""Expert policies that produce the demonstrations.

- ``controller``: CartPole's "push right if 3*theta + theta_dot > 0" (scores 500/500).
- ``ppo``: a PPO policy trained by this suite's own PPO (``python -m suites expert train cartpole``),
  shipped as a small weights file beside this module, acting greedily. The authors used a trained
  PPO agent; it is the default because the controller's demonstrations give a knowledge module that
  is never confident enough (max p < 0.8) for RLBNK-switch to act.
- ``ppo100``, ``ppo250``: weaker checkpoints of the suite's PPO (greedy mean return about 100 and 250,
  ``python -m suites expert train cartpole --target 100 --name ppo100``), for the study of how the
  demonstrator's quality changes RLBNK's results.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np

from rlbnk_baselines.mlp import NumpyMLP
from suites.locations import EXPERTS_DIR

HERE = EXPERTS_DIR
Policy = Callable[[np.ndarray], int]


def cartpole_controller(obs: np.ndarray) -> int:
    return 1 if 3.0 * obs[2] + obs[3] > 0 else 0


def controllers(env: str) -> dict[str, str]:
    """An env's controllers, name -> "module:function", as its env kind declares them (suites/envs/<env>.py:
    CartPole's is :func:`cartpole_controller`, the PLE games' are in suites/experts/ple.py); {} for an
    unknown env."""
    from suites.envs.kind import UnknownEnvError, env_kind

    try:
        return dict(env_kind(env).controllers)
    except UnknownEnvError:
        return {}


def weights_path(task: str, kind: str) -> Path:
    return HERE / f"{task}-{kind}.npz"


class TrainedExpert:
    """A greedy numpy MLP policy loaded from ``<task>-<kind>.npz`` (weights + JSON metadata)."""

    def __init__(self, path: Path):
        with np.load(path, allow_pickle=False) as data:
            self.meta = json.loads(str(data["meta"]))
            self.net = NumpyMLP([data[f"w{i}"] for i in range(6)])

    def __call__(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.net(obs)))


def save_trained(path: Path, net: NumpyMLP, meta: dict) -> None:
    arrays = {f"w{i}": w for i, w in enumerate(net.weights)}
    np.savez(path, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)


def available(task: str) -> list[str]:
    kinds = list(controllers(task))
    kinds += sorted(p.stem.split("-", 1)[1] for p in HERE.glob(f"{task}-*.npz"))
    return kinds


def load_expert(task: str, kind: str) -> tuple[Policy, dict]:
    """The expert policy and a description of it (recorded in demonstration metadata)."""
    declared = controllers(task)
    if kind in declared:
        from suites.envs.kind import resolve

        return resolve(declared[kind]), {"kind": kind, "task": task}
    path = weights_path(task, kind)
    if not path.exists():
        raise ValueError(f"no expert {kind!r} for task {task!r}; available: {', '.join(available(task)) or 'none'}")
    expert = TrainedExpert(path)
    return expert, {"kind": kind, "task": task, **expert.meta}
