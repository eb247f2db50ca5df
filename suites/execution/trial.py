"""One trial = (setting, method, seed): build the learner, run it, write its records atomically.

The trial writes its own records (Ray Tune's result files reach the storage folder late, so a
crashed driver could lose them); the runner only schedules trials and gathers these files.

Per setting: the agent learns in ``physics`` (with the sparse-reward wrapper when ``sparse_T`` is
set); demonstrations and PPO-finetune's pre-training come from ``source_physics``; a noise setting
then evaluates the trained policy with ``noise_rollouts`` rollouts per Phi, as evaluation rows
whose setting is ``<name>_phi<Phi>``.
"""

from __future__ import annotations

import fcntl
import math
import os
import platform
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd

from baselines.expert import evaluate
from baselines.mlp import set_torch_threads
from baselines.ppo import PPO, PPOConfig
from rlbnk.policies import ConcatPolicy, SwitchPolicy, knowledge_action
from suites.definition.protocol import FINAL_EPISODES
from suites.definition.registry import Method, Setting, config_class, load_tasks, noise_setting_name
from suites.envs import make_env
from suites.envs.wrappers import SparseReward, sparsify
from suites.execution.artifacts import key_of
from suites.experts import load_expert
from suites.store import demos as demo_files
from suites.store import runs
from suites.store.knowledge import load_knowledge
from suites.store.runs import trial_id

EVAL_SEED_OFFSET = 10_000  # fixed-policy evaluations never replay the demonstration episodes (seed 0)
NOISE_SEED_OFFSET = 20_000


def make_spec(run_dir: Path, suite: str, setting: Setting, method: Method, seed: int, episodes: int,
              params: dict, demos_path: Path | None, knowledge_path: Path | None,
              noise_rollouts: int | None = None, cache_dir: Path | None = None, calibrate: bool = False) -> dict:
    """Everything a worker needs, as plain data (it crosses process and machine boundaries)."""
    return {
        "trial_id": trial_id(setting.name, method.name, seed),
        "run_dir": str(run_dir),
        "suite": suite,
        "seed": seed,
        "setting": {"name": setting.name, "task": setting.task, "physics": setting.physics,
                    "source_physics": setting.source_physics, "sparse_T": setting.sparse_T,
                    "sparse_flush": setting.sparse_flush, "noise": list(setting.noise),
                    "noise_rollouts": noise_rollouts or setting.noise_rollouts},
        "method": {"name": method.name, "learner": method.learner, "guide": method.guide,
                   "threshold": method.threshold, "eval_episodes": method.eval_episodes,
                   "pretrain_episodes": method.pretrain_episodes},
        "episodes": episodes,
        "params": params,
        "demos_path": None if demos_path is None else str(demos_path),
        "knowledge_path": None if knowledge_path is None else str(knowledge_path),
        "cache_dir": str(cache_dir or Path(run_dir) / "artifacts"),
        "calibrate": calibrate,  # time suites.execution.calibration before and after (the gate's speed check)
    }


def _guide(spec: dict, knowledge):
    guide = spec["method"]["guide"]
    if guide == "switch":
        return SwitchPolicy(knowledge, spec["method"]["threshold"])
    if guide == "concat":
        return ConcatPolicy(knowledge)
    return None


def training_env(spec: dict, task):
    env = make_env(task, spec["setting"]["physics"])
    if spec["setting"]["sparse_T"]:
        env = SparseReward(env, spec["setting"]["sparse_T"], flush=spec["setting"]["sparse_flush"])
    return env


@contextmanager
def _locked(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _code_hash() -> str:
    """The learner's source: a cached pre-training is reused only by the code that made it."""
    import hashlib

    import baselines.mlp
    import baselines.ppo

    digest = hashlib.sha256()
    for module in (baselines.ppo, baselines.mlp):
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()[:12]


def pretrained_state(spec: dict, task) -> dict:
    """PPO trained in the source MDP, once per (inputs, seed, code), in the cache shared across runs.

    Settings that share a source MDP (pole length and cart mass both start from the default
    CartPole) and later runs or resumed runs load it instead of training again.
    """
    import torch

    method, setting = spec["method"], spec["setting"]
    key = key_of("pretrain", task.name, setting["source_physics"], spec["params"], method["pretrain_episodes"],
                 spec["seed"], _code_hash())
    path = Path(spec["cache_dir"]) / "pretrained" / f"ppo-{key}.pt"
    with _locked(path.with_suffix(".lock")):  # a second trial with the same key waits, then loads
        if not path.exists():
            agent = PPO(task.obs_dim, task.n_actions, PPOConfig(**spec["params"]), spec["seed"])
            for _ in agent.learn(make_env(task, setting["source_physics"]), method["pretrain_episodes"]):
                pass
            tmp = path.with_suffix(f".tmp{os.getpid()}")
            torch.save(agent.state_dict(), tmp)
            os.replace(tmp, path)
        return torch.load(path, weights_only=False)


def learner_records(spec: dict, task, knowledge):
    """(phase, iterator of EpisodeRecords, the trained or fixed policy's batched act or None)."""
    method, seed = spec["method"], spec["seed"]
    env = training_env(spec, task)
    learner = method["learner"]
    if learner in ("ppo", "ppo_finetune"):
        agent = PPO(task.obs_dim, task.n_actions, PPOConfig(**spec["params"]), seed, _guide(spec, knowledge))
        if learner == "ppo_finetune":
            agent.load_state_dict(pretrained_state(spec, task))
        return "train", agent.learn(env, spec["episodes"]), agent
    if learner == "dqfd":
        from baselines.dqfd import DQfD

        demos = demo_files.load(spec["demos_path"])
        if spec["setting"]["sparse_T"]:  # replayed demonstrations carry the reward the agent would see
            demos.rewards = sparsify(demos.rewards, demos.terminated | demos.truncated, spec["setting"]["sparse_T"],
                                     spec["setting"]["sparse_flush"]).astype(np.float32)
        agent = DQfD(task.obs_dim, task.n_actions, config_class("dqfd")(**spec["params"]), seed, demos)
        return "train", agent.learn(env, spec["episodes"]), agent
    eval_seed = EVAL_SEED_OFFSET + seed
    if learner == "bc":
        from baselines.bc import train_bc

        demos = demo_files.load(spec["demos_path"])
        policy = train_bc(demos, task.n_actions, config_class("bc")(**spec["params"]), seed)
        return "eval", evaluate(policy.act, env, method["eval_episodes"], eval_seed), policy
    if learner == "expert":
        policy, _ = load_expert(task.name, task.expert)
        return "eval", evaluate(policy, env, method["eval_episodes"], eval_seed), None
    if learner == "knowledge":
        return "eval", evaluate(lambda obs: knowledge_action(knowledge, obs), env, method["eval_episodes"],
                                eval_seed, knowledge_share=1.0), None
    raise ValueError(f"unknown learner {learner!r}")


def noise_rows(spec: dict, task, agent, start: float) -> list[dict]:
    """Evaluation rows of the trained policy at every noise level of the setting."""
    from suites.execution.evaluation import make_vector_cartpole, noisy_returns

    setting = spec["setting"]
    envs = make_vector_cartpole(setting["noise_rollouts"], setting["physics"], task.max_episode_steps)
    rows = []
    for j, phi in enumerate(setting["noise"]):
        returns, lengths = noisy_returns(agent.act_batch, envs, phi, NOISE_SEED_OFFSET + 100 * spec["seed"] + j)
        steps = lengths.cumsum()
        name = noise_setting_name(setting["name"], phi)
        wall = time.perf_counter() - start
        for i, (ret, length) in enumerate(zip(returns, lengths)):
            rows.append({"setting": name, "phase": "eval", "episode": i + 1, "env_steps": int(steps[i]),
                         "length": int(length), "true_return": float(ret), "agent_return": float(ret),
                         "knowledge_share": math.nan, "wall_time": wall})
    envs.close()
    return rows


def worker_info() -> dict:
    """Where this trial ran: on a cluster the nodes may differ in CPU and threads."""
    from suites.execution.provenance import compute_info, cpu_model

    return {"node": platform.node(), "pid": os.getpid(), "cpu_model": cpu_model(), **compute_info()}


def run_trial(spec: dict) -> dict:
    """Run one trial and write ``trials/<id>.parquet`` (+ ``<id>.json``: the worker it ran on);
    on failure write ``trials/<id>.error`` and raise."""
    set_torch_threads()
    run_dir = Path(spec["run_dir"])
    info = worker_info()
    if spec.get("calibrate"):
        from suites.execution.calibration import calibrate

        info["calibration_before"] = calibrate()
    start = time.perf_counter()
    try:
        task = load_tasks()[spec["setting"]["task"]]
        knowledge = load_knowledge(spec["knowledge_path"])[0] if spec["knowledge_path"] else None
        phase, records, agent = learner_records(spec, task, knowledge)
        rows = []
        for rec in records:
            if math.isnan(rec.true_return) or math.isnan(rec.agent_return):
                raise FloatingPointError(f"NaN return in episode {rec.episode}")
            rows.append({"setting": spec["setting"]["name"], "phase": phase, **rec.as_dict()})
        if spec["setting"]["noise"]:
            rows += noise_rows(spec, task, agent, start)
        frame = pd.DataFrame(rows)
        frame.insert(0, "seed", spec["seed"])
        frame.insert(0, "method", spec["method"]["name"])
        frame.insert(0, "suite", spec["suite"])
        if spec.get("calibrate"):
            info["calibration_after"] = calibrate()
        runs.write_trial(run_dir, spec["trial_id"], frame, info)
    except Exception:
        runs.write_trial_error(run_dir, spec["trial_id"], traceback.format_exc())
        raise
    own = frame[frame["setting"] == spec["setting"]["name"]]
    return {
        "episodes": len(own),
        "env_steps": int(own["env_steps"].iloc[-1]),
        "final_return": float(own.tail(FINAL_EPISODES)["true_return"].mean()),
        "wall_time": time.perf_counter() - start,
    }
