"""One trial = (setting, method, block of seeds): build the learner, run it, write each seed's records.

A block's seeds train together in one learner (seed-batched: one environment and one network per
seed, stepped and evaluated together), and each seed's records do not depend on which seeds share
its block. Each seed's records, policy and worker info go to the driver as soon as that seed has
finished (:mod:`suites.execution.channel`: a message the driver writes atomically at once; Ray
Tune's results would come late, so a crashed driver could lose them); the worker writes nothing
into the run folder, so a resumed run reruns only the seeds whose records the driver has.

Per setting: the agent learns in ``physics`` (with the sparse-reward wrapper when ``sparse_T`` is
set); demonstrations and PPO-finetune's pre-training come from ``source_physics``. Every learning
trial is evaluated greedily at the protocol's checkpoints (``suites.definition.protocol``), in the
same MDP, as evaluation rows with the training episode they follow (``after_episode``); a noise
setting then evaluates each seed's trained policy with ``noise_rollouts`` rollouts per Phi, as
evaluation rows whose setting is ``<name>_phi<Phi>``. The row kinds: ``suites.store.phases``.
"""

from __future__ import annotations

import math
import os
import platform
import tempfile
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING

from rlbnk_baselines.mlp import set_torch_threads
from rlbnk.knowledge import SeedKnowledge
from suites import learners
from suites.definition import protocol
from suites.definition.protocol import EVAL_EPISODES, FINAL_EPISODES
from suites.definition.plugins import is_plugin
from suites.definition.registry import Method, Setting, load_tasks, noise_setting_name
from suites.envs.vector import make_vector_env
from suites.execution import channel
from suites.execution.artifacts import key_of
from suites.execution.evaluation import greedy_episodes, make_vector_cartpole, noisy_returns
from suites.store import demos as demo_files
from suites.store import policies, runs
from suites.store.knowledge import load_knowledge
from suites.store.runs import artifact_path, trial_id

if TYPE_CHECKING:  # annotations only: pandas is imported where frames are made
    import pandas as pd

# Environment seeds. Training resets seed s's environment with s, the demonstrations were collected
# from seed 0 (suites.execution.artifacts.DEMO_SEED), and every evaluation has seeds of its own:
EVAL_SEED_OFFSET = 10_000  # fixed-policy evaluations never replay the demonstration episodes (seed 0)
NOISE_SEED_OFFSET = 20_000  # noise rollouts: 20_000 + 100 s + j (+ row < 500) for the j-th Phi
CHECKPOINT_SEED_OFFSET = 1_000_000  # above all the others while s < 9_000 (noise seeds < 20_000 + 100 s + 504)


def checkpoint_seeds(seed: int) -> list[int]:
    """The environment seeds of trial seed ``seed``'s greedy evaluations, one per episode: the same
    at every checkpoint (common random numbers: two checkpoints differ by the policy alone), no
    two trial seeds sharing one."""
    return [CHECKPOINT_SEED_OFFSET + EVAL_EPISODES * seed + k for k in range(EVAL_EPISODES)]


def block_id(setting: str, method: str, seeds: list[int]) -> str:
    """A block's name: its seeds as ranges (``cartpole__ppo__seeds0-4``, ``...__seeds3,7-9``)."""
    parts, run = [], [seeds[0]]
    for s in seeds[1:]:
        if s == run[-1] + 1:
            run.append(s)
        else:
            parts.append(run)
            run = [s]
    parts.append(run)
    text = ",".join(str(r[0]) if len(r) == 1 else f"{r[0]}-{r[-1]}" for r in parts)
    return f"{setting}__{method}__seeds{text}"


def make_spec(run_dir: Path, suite: str, setting: Setting, method: Method, seeds: list[int], episodes: int,
              params: dict, demos_path: Path | None, knowledge_path: Path | None,
              noise_rollouts: int | None = None, cache_dir: Path | None = None, calibrate: bool = False,
              seed_artifacts: dict | None = None) -> dict:
    """Everything a worker needs for one block of seeds, as plain data (it crosses process and
    machine boundaries). ``seed_artifacts``: {seed: (demos path, knowledge path)} when each seed has
    its own (``demos = "per_seed"``), instead of the block's shared ``demos_path`` and
    ``knowledge_path``; read either through ``runs.artifact_path``."""
    seeds = sorted(int(s) for s in seeds)
    own = {str(int(seed)): {"demos": None if d is None else str(d), "knowledge": None if k is None else str(k)}
           for seed, (d, k) in (seed_artifacts or {}).items()}
    if own and set(own) != {str(s) for s in seeds}:
        raise ValueError("seed_artifacts must name every seed of the block")
    return {
        "trial_id": block_id(setting.name, method.name, seeds),
        "members": {str(seed): trial_id(setting.name, method.name, seed) for seed in seeds},
        "run_dir": str(run_dir),
        "suite": suite,
        "seeds": seeds,
        "setting": {"name": setting.name, "task": setting.task, "physics": setting.physics,
                    "source_physics": setting.source_physics, "sparse_T": setting.sparse_T,
                    "sparse_flush": setting.sparse_flush, "noise": list(setting.noise),
                    "noise_rollouts": noise_rollouts or setting.noise_rollouts,
                    "expert": setting.expert, "expert_epsilon": setting.expert_epsilon,
                    "demo_protocol": setting.demo_protocol, "obs_norm": setting.obs_norm},
        "method": {"name": method.name, "learner": method.learner, "guide": method.guide,
                   "threshold": method.threshold, "eval_episodes": method.eval_episodes,
                   "pretrain_episodes": method.pretrain_episodes},
        "episodes": episodes,
        "params": params,
        "demos_path": None if demos_path is None else str(demos_path),
        "knowledge_path": None if knowledge_path is None else str(knowledge_path),
        **({"seed_artifacts": own} if own else {}),
        "cache_dir": str(cache_dir or Path(run_dir) / "artifacts"),
        "calibrate": calibrate,  # time suites.execution.speed_unit before and after (the gate's speed check)
    }


def obs_scale(spec: dict, task):
    """The networks' input scaling of the setting's ``obs_norm`` (None: raw observations)."""
    if spec["setting"].get("obs_norm", "none") == "none":
        return None
    from rlbnk_baselines.obs_scale import ObsScale

    return ObsScale(task.obs_low, task.obs_high)


def training_env(spec: dict, task, rows: int | None = None):
    """The setting's target MDP (its sparse-reward wrapper included): one environment per seed of the
    block, or ``rows`` of them."""
    setting = spec["setting"]
    return make_vector_env(task, rows or len(spec["seeds"]), setting["physics"], setting["sparse_T"],
                           setting["sparse_flush"])


def block_knowledge(spec: dict):
    """The block's knowledge module (None if its method has none); with one per seed a
    :class:`rlbnk.knowledge.SeedKnowledge` of them, in the block's seed order."""
    paths = [artifact_path(spec, seed, "knowledge") for seed in spec["seeds"]]
    if paths[0] is None:
        return None
    if not spec.get("seed_artifacts"):
        return load_knowledge(paths[0])[0]
    modules = [load_knowledge(path)[0] for path in paths]
    return modules[0] if len(modules) == 1 else SeedKnowledge(modules)


def learner_records(spec: dict, task, knowledge, made=lambda name, data: None):
    """(phase, episodes per seed, iterator of (seed index, EpisodeRecord), policy_of(i) or None) of the
    block's learner (:mod:`suites.learners`; a plug-in: :mod:`suites.execution.plugin`).

    ``policy_of(i)`` gives seed i's trained or fixed policy (``act_batch``; a learner's also
    ``decide_batch``) as of the episode just yielded, for the checkpoint and noise evaluations."""
    seeds, name = spec["seeds"], spec["method"]["learner"]
    if is_plugin(name):  # a user's learner (suites.definition.plugins): one seed, one gymnasium env
        from suites.execution.plugin import plugin_records

        return plugin_records(spec, task, knowledge)
    paths = {seed: artifact_path(spec, seed, "demos") for seed in seeds}
    block = learners.Block(spec, task, knowledge, training_env(spec, task), obs_scale(spec, task),
                           [EVAL_SEED_OFFSET + seed for seed in seeds], lambda seed: demo_files.load(paths[seed]),
                           lambda: len(set(paths.values())), made, key_of)
    return tuple(learners.get(name).records(block))


def checkpoint_rows(spec: dict, seed: int, policy, venv, after: dict) -> list[dict]:
    """EVAL_EPISODES greedy episodes of a seed's policy in ``venv`` (EVAL_EPISODES rows of the
    setting's MDP, its wrapper included), right after its training row ``after``.

    Runs while the learner waits at the yield of that episode, on a separate environment, and only
    reads the policy's weights: the training that follows sees the same state and random streams.
    ``env_steps`` is the training's steps so far (the evaluation's own are ``length``); ``wall_time``
    is on the learner's clock, the training row's plus the evaluation's seconds, so the gate can
    take a checkpoint's duration out of a block's learning time."""
    began = time.perf_counter()
    result = greedy_episodes(policy.decide_batch, venv, checkpoint_seeds(seed))
    wall = after["wall_time"] + time.perf_counter() - began
    return [{"setting": spec["setting"]["name"], "phase": "eval", "after_episode": after["episode"], "episode": k + 1,
             "env_steps": after["env_steps"], "length": int(result["length"][k]),
             "true_return": float(result["true_return"][k]), "agent_return": float(result["agent_return"][k]),
             "knowledge_share": float(result["knowledge_share"][k]), "wall_time": wall}
            for k in range(EVAL_EPISODES)]


def noise_rows(spec: dict, seed: int, task, policy, after_episode: int, start: float) -> list[dict]:
    """Evaluation rows of one seed's trained policy at every noise level of the setting, after its
    training episode ``after_episode`` (the last; 0 for a fixed policy)."""
    setting = spec["setting"]
    envs = make_vector_cartpole(setting["noise_rollouts"], setting["physics"], task.max_episode_steps)
    rows = []
    for j, phi in enumerate(setting["noise"]):
        returns, lengths = noisy_returns(policy.act_batch, envs, phi, NOISE_SEED_OFFSET + 100 * seed + j)
        steps = lengths.cumsum()
        name = noise_setting_name(setting["name"], phi)
        wall = time.perf_counter() - start
        for i, (ret, length) in enumerate(zip(returns, lengths)):
            rows.append({"setting": name, "phase": "eval", "after_episode": after_episode, "episode": i + 1,
                         "env_steps": int(steps[i]), "length": int(length), "true_return": float(ret),
                         "agent_return": float(ret), "knowledge_share": math.nan, "wall_time": wall,
                         "noise_phi": float(phi)})
    envs.close()
    return rows


def worker_info() -> dict:
    """Where this trial ran: on a cluster the nodes may differ in CPU and threads."""
    from suites.execution.provenance import compute_info, cpu_identity, cpu_model, identity_key

    return {"node": platform.node(), "pid": os.getpid(), "cpu_model": cpu_model(),
            "cpu": identity_key(cpu_identity()), **compute_info()}


def _seed_frame(spec: dict, seed: int, rows: list[dict], env: str) -> pd.DataFrame:
    """One seed's rows with the run's keys and the setting columns (``runs.SETTING_COLUMNS``; a
    noise row keeps its own Phi)."""
    import pandas as pd  # here: the runner imports this module for block names, the CLI starts without pandas

    own = runs.setting_columns(spec["setting"], env)
    frame = pd.DataFrame([{**own, **row} for row in rows])
    frame.insert(0, "seed", seed)
    frame.insert(0, "method", spec["method"]["name"])
    frame.insert(0, "suite", spec["suite"])
    return frame


def run_trial(spec: dict, outbox=None, shipped: dict[str, bytes] | None = None, shared_cache: bool = True) -> dict:
    """Run one block and send, for each seed as it finishes, its records, policy and worker info to
    ``outbox`` (:mod:`suites.execution.channel`; default: straight into ``spec["run_dir"]``, which then
    holds ``trials/<seed's id>.parquet`` + ``.json`` and ``policies/<id>.npz``); on failure send the
    traceback for every unfinished seed and raise. ``shipped``: the artifacts as bytes (from the object
    store), read from copies in a scratch folder instead of the spec's paths; ``shared_cache``: the
    spec's cache folder is this worker's to use (it runs on the driver's node)."""
    began = time.perf_counter()  # the block's set-up (the artifacts' copies, the learner's making) starts here
    set_torch_threads()
    outbox = outbox or channel.RunFolder(spec["run_dir"], spec["cache_dir"])
    with tempfile.TemporaryDirectory(prefix="suites-trial-") as scratch:
        scratch = Path(scratch)
        if shipped is not None:
            spec = channel.localized(spec, shipped, scratch, shared_cache)
        return _run_block(spec, outbox, scratch, began)


def _policy_bytes(scratch: Path, trial: str, spec: dict, seed: int, policy, after_episode: int,
                  env_steps: int) -> bytes | None:
    """The seed's policy file as bytes, made in the scratch folder (None: a policy without a format)."""
    path = policies.save_policy(scratch, trial, spec, seed, policy, checkpoint_seeds(seed), after_episode, env_steps)
    if path is None or not Path(path).exists():
        return None
    data = Path(path).read_bytes()
    Path(path).unlink()
    return data


def _run_block(spec: dict, outbox, scratch: Path, began: float) -> dict:
    seeds = spec["seeds"]
    ids = [spec["members"][str(seed)] for seed in seeds]
    info = worker_info()
    info["block"] = spec["trial_id"]
    if spec.get("calibrate"):
        from suites.execution.speed_unit import calibrate

        timed = time.perf_counter()
        info["calibration_before"] = calibrate()
        began += time.perf_counter() - timed  # the gate's timing of the machine is not the block's set-up
    start, cpu_start = time.perf_counter(), time.process_time()
    written: dict[int, pd.DataFrame] = {}
    saved: dict[int, bytes | None] = {}
    sent: set[str] = set()

    def send_seed(i: int) -> None:
        # this process's CPU seconds beside the clock's since the block began: below the clock, the
        # block shared its CPU (another process, a busy host), and its clock is no rate of this CPU
        clocks = {"cpu_s": round(time.process_time() - cpu_start, 3), "run_s": round(time.perf_counter() - start, 3)}
        outbox.send(channel.seed_message(ids[i], runs.records_bytes(written[i]), {**info, **clocks}, saved[i]))
        sent.add(ids[i])

    try:
        task = load_tasks(definitions=spec.get("definitions"))[spec["setting"]["task"]]  # a suite file's own tasks too
        knowledge = block_knowledge(spec)
        made = lambda name, data: outbox.send(channel.cache_message(name, data))  # noqa: E731
        phase, episodes, records, policy_of = learner_records(spec, task, knowledge, made)
        # before the learner's clock starts (EpisodeRecord.wall_time): BC's fit, PPO-finetune's
        # pre-training, loading; the estimate's block is this plus that clock (suites.execution.estimate.rates)
        info["set_up_s"] = round(time.perf_counter() - began, 3)
        learns = phase == "train"
        evaluated = set(protocol.checkpoints(episodes)) if learns else set()
        checkpoint_env = training_env(spec, task, EVAL_EPISODES) if learns else None
        rows: list[list[dict]] = [[] for _ in seeds]
        for i, rec in records:
            if math.isnan(rec.true_return) or math.isnan(rec.agent_return):
                raise FloatingPointError(f"NaN return in episode {rec.episode} of seed {seeds[i]}")
            row = {"setting": spec["setting"]["name"], "phase": phase, "after_episode": 0, **rec.as_dict()}
            rows[i].append(row)
            if rec.episode in evaluated:  # the learner waits here, with seed i's weights as of this episode
                rows[i] += checkpoint_rows(spec, seeds[i], policy_of(i), checkpoint_env, row)
            if rec.episode == episodes:  # this seed is done: its policy is final, its records complete
                if spec["setting"]["noise"]:
                    rows[i] += noise_rows(spec, seeds[i], task, policy_of(i), episodes if learns else 0, start)
                saved[i] = None if policy_of is None else _policy_bytes(
                    scratch, ids[i], spec, seeds[i], policy_of(i), episodes if learns else 0,
                    rec.env_steps if learns else 0)
                written[i] = _seed_frame(spec, seeds[i], rows[i], task.env)
                if not spec.get("calibrate"):  # a timed block sends at the end, after its second calibration
                    send_seed(i)
        if len(written) != len(seeds):
            raise RuntimeError(f"the learner stopped with seeds {[s for i, s in enumerate(seeds) if i not in written]} unfinished")
        if spec.get("calibrate"):
            info["calibration_after"] = calibrate()
            for i in written:
                send_seed(i)
    except Exception:
        text = traceback.format_exc()
        for tid in ids:
            if tid not in sent:
                outbox.send(channel.error_message(tid, text))
        raise
    # the progress line's numbers: training rows (a fixed policy: its evaluations), no checkpoint or noise rows
    import pandas as pd

    own = pd.concat([f[(f["setting"] == spec["setting"]["name"]) & (f["after_episode"] == 0)]
                     for f in written.values()])
    return {
        "seeds": len(seeds),
        "episodes": len(own),
        "env_steps": int(own.groupby("seed")["env_steps"].max().sum()),
        "final_return": float(own.groupby("seed").tail(FINAL_EPISODES)["true_return"].mean()),
        "wall_time": time.perf_counter() - start,
    }
