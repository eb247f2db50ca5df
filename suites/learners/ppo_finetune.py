"""PPO-finetune (section 5.3): PPO pre-trained in the source MDP, once per seed and cached across
runs, then trained on in the target MDP."""

from __future__ import annotations

import fcntl
import os
from contextlib import ExitStack, contextmanager
from functools import lru_cache
from pathlib import Path

import numpy as np

from suites.learners import Block, Learner, Run
from suites.learners.ppo import make_agent


@contextmanager
def _locked(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@lru_cache(maxsize=1)
def _code_hash() -> str:
    """The learner's and the environments' source: a cached pre-training is reused only by the code
    that made it. Once per process: every seed's file name needs it, and the source does not change."""
    import hashlib

    import rlbnk_baselines.configs
    import rlbnk_baselines.mlp
    import rlbnk_baselines.ppo
    import rlbnk_baselines.vector_env
    import suites.envs.vector

    digest = hashlib.sha256()
    for module in (rlbnk_baselines.ppo, rlbnk_baselines.configs, rlbnk_baselines.mlp, rlbnk_baselines.vector_env,
                   suites.envs.vector):
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()[:12]


def pretrained_name(spec: dict, task, seed: int, key) -> str:
    """Where seed ``seed``'s pre-training sits in the cache folder, ``pretrained/ppo-<key>.npz``: the
    key (``key``: the run's key of an artifact's inputs) hashes its inputs and the code."""
    method, setting = spec["method"], spec["setting"]
    inputs = (task.name, setting["source_physics"], spec["params"], method["pretrain_episodes"], seed, _code_hash())
    if setting.get("obs_norm", "none") != "none":  # absent when raw, so earlier caches stay valid
        inputs += (setting["obs_norm"],)
    return f"pretrained/ppo-{key('pretrain', *inputs)}.npz"


def pretrained_states(block: Block) -> list[dict]:
    """PPO trained in the source MDP, once per (inputs, seed, code), in the cache shared across runs;
    one state per seed of the block, the missing ones trained together (each given to ``block.made``,
    with its name in the cache, for a driver whose cache folder this worker cannot reach).

    Settings that share a source MDP (pole length and cart mass both start from the default
    CartPole) and later runs or resumed runs load them instead of training again. Each seed's file
    is locked while it is made (in seed order, so two blocks never wait on each other in a cycle).
    """
    from suites.envs.vector import make_vector_env

    spec, task, seeds = block.spec, block.task, block.seeds
    name = lambda seed: pretrained_name(spec, task, seed, block.cache_key)  # noqa: E731
    paths = {seed: Path(spec["cache_dir"]) / name(seed) for seed in seeds}
    with ExitStack() as stack:
        for seed in seeds:
            stack.enter_context(_locked(paths[seed].with_suffix(".lock")))
        missing = [seed for seed in seeds if not paths[seed].exists()]
        if missing:
            agent = make_agent(block, missing, guided=False)
            source = make_vector_env(task, len(missing), spec["setting"]["source_physics"])
            for _ in agent.learn(source, spec["method"]["pretrain_episodes"]):
                pass
            for seed, state in zip(missing, agent.state_dict()):
                tmp = paths[seed].with_suffix(f".tmp{os.getpid()}.npz")
                np.savez(tmp, **state)
                os.replace(tmp, paths[seed])
                block.made(name(seed), paths[seed].read_bytes())
        states = []
        for seed in seeds:
            with np.load(paths[seed]) as data:
                states.append({k: data[k][()] if data[k].ndim == 0 else data[k].copy() for k in data.files})
        return states


def records(block: Block) -> Run:
    agent = make_agent(block)
    agent.load_state_dict(pretrained_states(block))
    episodes = block.spec["episodes"]
    return Run("train", episodes, agent.learn(block.env, episodes), agent.policy)


LEARNER = Learner(records, config="rlbnk_baselines.configs:PPOConfig", hyperparams="ppo", trains=True,
                  pretrains=True, speed="ppo", smoke_params=True, cached=pretrained_name)
