"""Artifacts that several trials share, built once per run in the driver and keyed by their inputs.

- demonstrations: ``artifacts/demos-<key>.npz`` from the task's expert in the setting's source physics;
- knowledge modules: ``artifacts/knowledge-<key>.json`` = NIW table + fitted module + a summary
  (concept combinations seen, coverage at the switch threshold).

Keys hash everything that determines the artifact, so two settings or methods that need the same
thing share one file, and a file is rebuilt only when an input changes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

from rlbnk.abstraction import Abstraction, niw_search
from rlbnk.knowledge import KnowledgeModule
from suites.definition.registry import Method, Task
from suites.envs import make_env
from suites.execution.demos import SHORT_EPISODE, SampledExpert, collect, collect_training
from suites.experts import load_expert
from suites.experts.noisy import NoisyExpert
from suites.store import demos as demo_files
from suites.store.knowledge import load_knowledge, save_knowledge

DEMO_SEED = 0  # one demonstration set per setting, shared by all seeds (as in the paper)
PER_SEED_DEMO_OFFSET = 2_000_000  # demos = "per_seed": seed s's demonstrations start at 2_000_000 + s, apart
# from every training and evaluation seed (suites.execution.trial)


def demo_seed(seed: int) -> int:
    """The environment seed of trial seed ``seed``'s own demonstrations (``demos = "per_seed"``)."""
    return PER_SEED_DEMO_OFFSET + seed


def key_of(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:12]


def demo_expectation(task: Task, physics: dict, expert: str, n_pairs: int, epsilon: float = 0.0,
                     protocol: str = "greedy") -> dict:
    expect = {"task": task.name, "physics": physics, "expert": expert, "n_pairs": n_pairs}
    if epsilon:  # absent when 0 (and the protocol when greedy), so the first demonstrations keep their key
        expect["expert_epsilon"] = epsilon
    if protocol != "greedy":
        expect["protocol"] = protocol
    return expect


def build_demos(task: Task, physics: dict, out_dir: Path, n_pairs: int | None = None, expert: str | None = None,
                epsilon: float = 0.0, seed: int = DEMO_SEED, protocol: str | None = None, log=print) -> Path:
    """``n_pairs`` (default: the task's) state-action pairs of ``expert`` (default: the task's), acting at
    random with probability ``epsilon``, from ``env.reset(seed)`` in ``physics``, collected as
    ``protocol`` says (default: the task's; :mod:`suites.execution.demos`)."""
    n_pairs, expert, protocol = n_pairs or task.demo_pairs, expert or task.expert, protocol or task.demo_protocol
    expect = demo_expectation(task, physics, expert, n_pairs, epsilon, protocol)
    path = out_dir / f"demos-{key_of('demos', expect, seed)}.npz"
    if path.exists():
        demo_files.load(path, expect=expect)  # a damaged cached file is an error, not a silent reuse
        return path
    demos = collect_demos(task, physics, n_pairs, expert, epsilon, seed, protocol, expect)
    demo_files.save(demos, path)
    ret = demos.meta["expert_return_mean"]  # None when no episode ended within the pairs
    what = "from the suite's PPO while it trains" if protocol == "training" else f"from the {expert} expert"
    log(f"demonstrations: {n_pairs} pairs {what}" + (f" ({protocol})" if protocol not in ("greedy", "training") else "")
        + (f" (epsilon {epsilon})" if epsilon else "")
        + (f" in {physics}" if physics else " in the task's own dynamics") + f", seed {seed} ("
        + (f"expert return {ret}" if ret is not None else "no episode ended within them") + f") -> {path.name}")
    return path


def collect_demos(task: Task, physics: dict, n_pairs: int, expert: str, epsilon: float, seed: int, protocol: str,
                  meta: dict):
    """The demonstrations themselves (:mod:`suites.execution.demos`), not saved."""
    env = make_env(task, physics)
    if protocol == "training":
        from suites.definition.registry import config_class, load_hyperparams

        ppo = config_class("ppo")(**load_hyperparams("ppo").get(task.name, {}))
        return collect_training(env, task.obs_dim, task.n_actions, ppo, n_pairs, task.demo_training_episodes, seed,
                                meta)
    policy, expert_meta = load_expert(task.env, expert)
    if protocol == "sampled":
        policy = SampledExpert(policy, seed)
    if epsilon:
        policy = NoisyExpert(policy, task.n_actions, epsilon, seed)
    if protocol == "short":
        env = gym.wrappers.TimeLimit(env, SHORT_EPISODE)
    return collect(policy, env, n_pairs, seed, {**meta, "expert_info": expert_meta})


def build_knowledge(task: Task, method: Method, demos_path: Path, out_dir: Path, log=print) -> Path:
    demos = demo_files.load(demos_path)
    key = key_of("knowledge", demos.meta["sha256"], method.estimator, method.thresholds, method.threshold)
    path = out_dir / f"knowledge-{key}.json"
    if path.exists():
        load_knowledge(path)  # a damaged cached module is an error, not a silent reuse
        return path
    table = niw_search(_features(task, demos.obs), task.physical_rank(demos.actions), task.niw_grid,
                       list(task.features), task.n_actions, dict(zip(task.features, task.feature_labels)))
    chosen = table.thresholds if method.thresholds == "niw" else task.paper_thresholds
    abstraction = _abstraction(task, [chosen[f] for f in task.features])
    module = KnowledgeModule.fit(abstraction, demos.obs, demos.actions, task.n_actions,
                                 estimator=method.estimator, action_names=task.action_names)
    seen = module.counts > 0
    summary = {
        "thresholds_source": method.thresholds,
        "thresholds": {f: chosen[f] for f in task.features},
        "estimator": method.estimator,
        "switch_threshold": method.threshold,
        "combinations_seen": int(seen.sum()),
        "combinations_total": int(module.abstraction.n_states),
        "coverage_on_demos": module.coverage(demos.obs, method.threshold),
        "max_p_seen": sorted(np.round(module.table[seen].max(axis=1), 3).tolist(), reverse=True),
        "demos_sha256": demos.meta["sha256"],
    }
    save_knowledge(path, module, table, summary)
    log(f"knowledge module ({method.estimator}, {method.thresholds} thresholds {summary['thresholds']}): "
        f"{summary['combinations_seen']}/{summary['combinations_total']} concept combinations seen, "
        f"max p > {method.threshold} on {summary['coverage_on_demos']:.0%} of demonstration states")
    log("NIW table:\n" + table.to_text())
    return path


def _abstraction(task: Task, thresholds: list[float]) -> Abstraction:
    return Abstraction(list(task.features), thresholds, task.projection, task.offset)


def _features(task: Task, obs: np.ndarray) -> np.ndarray:
    return _abstraction(task, [0.0] * len(task.features)).features(obs)
