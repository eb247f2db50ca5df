"""Saved policies: ``policies/<trial id>.npz``, one per seed of a learning trial (and behaviour cloning),
written when the seed finishes, before its records (so a seed with records has its policy).

A file holds the seed's network weights and, as JSON in ``meta``, what rebuilds the greedy policy
from it: the method (name, learner, guide, switch threshold), the learner's params, the task, the
setting (its MDP), the observation scaling, the environment seeds of its final greedy checkpoint and
the knowledge module it used, referenced by file name in the run's ``artifacts/`` and sha256 (never
copied). The weights are each learner's format (``Learner.policy_arrays`` and ``rebuild`` in
:mod:`suites.learners`; ``kind`` names the learner: ``ppo`` for PPO, RLBNK-concat, RLBNK-switch and
PPO-finetune, ``dqfd``, ``bc``), or:

- ``plugin``: the file a learner plug-in's ``save(path)`` wrote, as bytes (``plugin_file``); rebuilt
  by constructing the plug-in (the run's own tasks and methods in effect) and giving it to ``load``.

:func:`load_policy` rebuilds the policy through the learner's own classes, so it computes what the
trained one computed, bit for bit (``tests/test_policies.py``). Saving only reads the weights.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from suites import learners
from suites.store.knowledge import load_knowledge
from suites.store.runs import RunDirError, artifact_path, atomic_write_bytes, definitions_of

POLICY_FORMAT = 1
FOLDER = "policies"


class PolicyFileError(RunDirError):
    """A policy file, or the artifact it references, that is missing or cannot be read (one line)."""


def policy_path(run_dir: Path, trial_id: str) -> Path:
    return Path(run_dir) / FOLDER / f"{trial_id}.npz"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _kind_and_arrays(policy) -> tuple[str | None, dict, dict]:
    """(kind, weight arrays, shape facts) of a trained policy object, read without changing it: the
    kind is the learner (:mod:`suites.learners`) whose format claims it; None for a policy no format knows."""
    for name in learners.names():
        claims = learners.get(name).policy_arrays
        if claims is not None and (got := claims(policy)) is not None:
            return name, *got
    if hasattr(policy, "saved_bytes"):  # a learner plug-in (suites.definition.plugins.PluginPolicy)
        data = np.frombuffer(policy.saved_bytes(), dtype=np.uint8)
        return "plugin", {"plugin_file": data}, {"n_actions": policy.n_actions, "obs_scale": None}
    return None, {}, {}  # a learner without a file format here


def save_policy(run_dir: Path, trial_id: str, spec: dict, seed: int, policy, eval_seeds: list[int],
                after_episode: int, env_steps: int) -> Path | None:
    """Write seed ``seed``'s policy of the block ``spec`` atomically; ``eval_seeds``: the environment
    seeds of its final greedy checkpoint; ``after_episode``/``env_steps``: the training it had (0 for
    behaviour cloning). A policy of a class this format does not know is not saved (returns None):
    the trial must not fail for want of a file format."""
    kind, arrays, facts = _kind_and_arrays(policy)
    if kind is None:
        return None
    knowledge = None
    if own := artifact_path(spec, seed, "knowledge"):
        path = Path(own)
        knowledge = {"file": path.name, "sha256": _sha256(path)}
    scale = facts.pop("obs_scale")
    meta = {
        "format": POLICY_FORMAT, "kind": kind, "trial_id": trial_id, "suite": spec["suite"], "seed": int(seed),
        "task": spec["setting"]["task"], "setting": spec["setting"], "method": spec["method"],
        "params": spec["params"], "obs_scale": None if scale is None else scale.to_dict(),
        "knowledge": knowledge, "eval_seeds": [int(s) for s in eval_seeds],
        "after_episode": int(after_episode), "env_steps": int(env_steps), **facts,
    }
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array(json.dumps(meta, sort_keys=True, default=_json_number)),
             **{k: np.asarray(v) for k, v in arrays.items()})
    out = policy_path(run_dir, trial_id)
    atomic_write_bytes(out, buffer.getvalue())
    return out


def _json_number(value):
    """numpy scalars in params or BC's metrics as plain numbers (NaN stays NaN: json writes it)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


@dataclass
class SavedPolicy:
    """A rebuilt greedy policy and what its file says about it."""

    meta: dict
    policy: object  # rlbnk_baselines.ppo.GreedyPolicy, rlbnk_baselines.dqfd.GreedyPolicy, rlbnk_baselines.bc.BCPolicy or a PluginPolicy
    path: Path

    @property
    def setting(self) -> str:
        return self.meta["setting"]["name"]

    @property
    def method(self) -> str:
        return self.meta["method"]["name"]

    @property
    def seed(self) -> int:
        return self.meta["seed"]

    @property
    def guide(self) -> str:
        return self.meta["method"]["guide"]

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.act_batch(np.asarray(obs))

    def decide_batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(greedy actions, where the knowledge module decided them) for obs (N, d)."""
        if hasattr(self.policy, "decide_batch"):
            return self.policy.decide_batch(np.asarray(obs))
        actions = self.act_batch(obs)
        return actions, np.zeros(len(actions), dtype=bool)


def read_meta(path: Path) -> dict:
    """The JSON ``meta`` of a policy file alone (listing a run's policies loads no network)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"][()]))
    except FileNotFoundError:
        raise PolicyFileError(f"{path}: file not found") from None
    except Exception as exc:  # zipfile, numpy and json raise several types for a damaged file
        raise PolicyFileError(f"{path}: not a readable policy file ({type(exc).__name__}: {exc})") from None
    if meta.get("format") != POLICY_FORMAT:
        raise PolicyFileError(f"{path}: policy format {meta.get('format')!r}, this suite reads {POLICY_FORMAT}")
    return meta


def _knowledge(meta: dict, run_dir: Path, path: Path):
    ref = meta["knowledge"]
    if ref is None:
        return None
    artifact = run_dir / "artifacts" / ref["file"]
    if not artifact.exists():
        raise PolicyFileError(f"{path}: its knowledge module {artifact} is missing")
    if _sha256(artifact) != ref["sha256"]:
        raise PolicyFileError(f"{path}: its knowledge module {artifact} has changed since training (sha256 differs)")
    return load_knowledge(artifact)[0]


def load_policy(path: Path, run_dir: Path | None = None) -> SavedPolicy:
    """Rebuild the greedy policy of a policy file; its knowledge module is read from ``run_dir``'s
    artifacts (default: the run folder the file is in) and must have the sha256 it was trained with."""
    path = Path(path)
    run_dir = Path(run_dir) if run_dir is not None else path.parent.parent
    meta = read_meta(path)
    from rlbnk_baselines.obs_scale import ObsScale

    scale = ObsScale.from_dict(meta["obs_scale"]) if meta["obs_scale"] else None
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
    kind = meta["kind"]
    if kind == "plugin":
        policy = _plugin_policy(meta, arrays["plugin_file"].tobytes(), run_dir, path)
    elif kind in learners.names() and learners.get(kind).rebuild is not None:
        policy = learners.get(kind).rebuild(meta, arrays, lambda: _knowledge(meta, run_dir, path), scale)
    else:
        raise PolicyFileError(f"{path}: unknown policy kind {kind!r}")
    return SavedPolicy(meta, policy, path)


def _plugin_policy(meta: dict, data: bytes, run_dir: Path, path: Path):
    """A plug-in's saved policy: the plug-in built as the trial built it (no demonstrations), then its
    ``load`` given the file; the run's own tasks and methods (a suite file's) are in effect."""
    from suites.definition import plugins
    from suites.definition.registry import extended, load_tasks

    learner = meta["method"]["learner"]
    with extended(definitions_of(run_dir)):
        try:
            factory = plugins.load_factory(learner)
            needs = plugins.needs_of(learner, factory)
        except plugins.PluginError as exc:
            raise PolicyFileError(f"{path}: {exc}") from None
        kwargs = {"task": load_tasks()[meta["task"]], "params": dict(meta["params"]), "seed": meta["seed"]}
    if needs["needs_knowledge"]:
        kwargs["knowledge"] = _knowledge(meta, run_dir, path)
    if needs["needs_demos"]:
        kwargs["demos"] = None  # a trained policy is its file; the demonstrations stay in the run
    policy = plugins.PluginPolicy(factory(**kwargs), meta["n_actions"], learner)
    policy.load_bytes(data)
    return policy


def saved_policies(run_dir: Path) -> list[Path]:
    """The run's policy files, in name order."""
    return sorted((Path(run_dir) / FOLDER).glob("*.npz"))
