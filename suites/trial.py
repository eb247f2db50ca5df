"""One trial = (setting, method, seed): build the learner, run it, write its records atomically.

The trial writes its own records (Ray Tune's result files reach the storage folder late, so a
crashed driver could lose them); the runner only schedules trials and gathers these files.
"""

from __future__ import annotations

import math
import traceback
from pathlib import Path

import pandas as pd

from baselines.expert import evaluate
from baselines.mlp import set_torch_threads
from baselines.ppo import PPO, PPOConfig
from rlbnk.policies import ConcatPolicy, SwitchPolicy, knowledge_action
from suites import results
from suites.artifacts import load_knowledge
from suites.envs import make_env
from suites.experts import load_expert
from suites.registry import Method, Setting, load_tasks

EVAL_SEED_OFFSET = 10_000  # fixed-policy evaluations never replay the demonstration episodes (seed 0)


def trial_id(setting: str, method: str, seed: int) -> str:
    return f"{setting}__{method}__seed{seed}"


def make_spec(run_dir: Path, suite: str, setting: Setting, method: Method, seed: int, episodes: int,
              ppo_params: dict, knowledge_path: Path | None) -> dict:
    """Everything a worker needs, as plain data (it crosses process and machine boundaries)."""
    return {
        "trial_id": trial_id(setting.name, method.name, seed),
        "run_dir": str(run_dir),
        "suite": suite,
        "seed": seed,
        "setting": {"name": setting.name, "task": setting.task, "physics": setting.physics},
        "method": {"name": method.name, "learner": method.learner, "guide": method.guide,
                   "threshold": method.threshold, "eval_episodes": method.eval_episodes},
        "episodes": episodes,
        "ppo_params": ppo_params,
        "knowledge_path": None if knowledge_path is None else str(knowledge_path),
    }


def _guide(spec: dict, knowledge):
    guide = spec["method"]["guide"]
    if guide == "switch":
        return SwitchPolicy(knowledge, spec["method"]["threshold"])
    if guide == "concat":
        return ConcatPolicy(knowledge)
    return None


def episode_records(spec: dict):
    """The learner or evaluator of the spec, as (phase, iterator of EpisodeRecords)."""
    task = load_tasks()[spec["setting"]["task"]]
    env = make_env(task, spec["setting"]["physics"])
    method, seed = spec["method"], spec["seed"]
    knowledge = load_knowledge(spec["knowledge_path"])[0] if spec["knowledge_path"] else None
    if method["learner"] == "ppo":
        agent = PPO(task.obs_dim, task.n_actions, PPOConfig(**spec["ppo_params"]), seed, _guide(spec, knowledge))
        return "train", agent.learn(env, spec["episodes"])
    if method["learner"] == "expert":
        policy, _ = load_expert(task.name, task.expert)
        return "eval", evaluate(policy, env, method["eval_episodes"], EVAL_SEED_OFFSET + seed)
    if method["learner"] == "knowledge":
        return "eval", evaluate(lambda obs: knowledge_action(knowledge, obs), env, method["eval_episodes"],
                                EVAL_SEED_OFFSET + seed, knowledge_share=1.0)
    raise ValueError(f"unknown learner {method['learner']!r}")


def run_trial(spec: dict) -> dict:
    """Run one trial and write ``trials/<id>.parquet``; on failure write ``trials/<id>.error`` and raise."""
    set_torch_threads()
    run_dir = Path(spec["run_dir"])
    try:
        phase, records = episode_records(spec)
        rows = []
        for rec in records:
            if math.isnan(rec.true_return) or math.isnan(rec.agent_return):
                raise FloatingPointError(f"NaN return in episode {rec.episode}")
            rows.append(rec.as_dict())
        frame = pd.DataFrame(rows)
        frame.insert(0, "phase", phase)
        frame.insert(0, "seed", spec["seed"])
        frame.insert(0, "method", spec["method"]["name"])
        frame.insert(0, "setting", spec["setting"]["name"])
        frame.insert(0, "suite", spec["suite"])
        results.write_trial(run_dir, spec["trial_id"], frame)
    except Exception:
        results.write_trial_error(run_dir, spec["trial_id"], traceback.format_exc())
        raise
    last = frame.tail(50)
    return {
        "episodes": len(frame),
        "env_steps": int(frame["env_steps"].iloc[-1]),
        "final_return": float(last["true_return"].mean()),
        "wall_time": float(frame["wall_time"].iloc[-1]),
    }
