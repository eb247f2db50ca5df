"""DQfD (Hester et al. 2018): the demonstrations in a prioritized replay beside the agent's own
steps, one update per env step (rlbnk_baselines.dqfd)."""

from __future__ import annotations

import numpy as np

from suites.learners import Block, Learner, Run


def records(block: Block) -> Run:
    from rlbnk_baselines.configs import DQfDConfig
    from rlbnk_baselines.dqfd import DQfD
    from suites.envs.wrappers import sparsify

    if block.demo_sets() != 1:
        raise ValueError("a DQfD block replays one demonstration set: seeds with their own run one per block")
    demos = block.demos(block.seeds[0])
    setting = block.spec["setting"]
    if setting["sparse_T"]:  # replayed demonstrations carry the reward the agent would see
        demos.rewards = sparsify(demos.rewards, demos.terminated | demos.truncated, setting["sparse_T"],
                                 setting["sparse_flush"]).astype(np.float32)
    agent = DQfD(block.task.obs_dim, block.task.n_actions, DQfDConfig(**block.params), block.seeds, demos,
                 obs_scale=block.scale)
    episodes = block.spec["episodes"]
    return Run("train", episodes, agent.learn(block.env, episodes), agent.policy)


def compile_update(specs: list[dict], log=print) -> None:
    """Compile the update once (numba; or load it from its cache) when a block runs it, before the
    local workers start: they then load it instead of each compiling it at once. (A cluster's nodes
    compile their own: the package reaches them at another path.)"""
    if not any(s["params"].get("backend", "numba") == "numba" for s in specs):
        return
    import time

    from rlbnk_baselines.dqfd_numba import warm_up

    began = time.perf_counter()
    warm_up()
    if time.perf_counter() - began > 5:
        log(f"compiled DQfD's update in {time.perf_counter() - began:.0f} s (numba's cache keeps it for later runs)")


def policy_arrays(policy):
    """The Q-network, as one float32 vector in torch's ``parameters_to_vector`` order."""
    from rlbnk_baselines.dqfd import GreedyPolicy

    if not isinstance(policy, GreedyPolicy):
        return None
    agent = policy.agent
    return ({"q_net": agent.layout.to_torch(agent.nets.theta[policy.i])},
            {"obs_dim": agent.obs_dim, "n_actions": agent.n_actions, "obs_scale": agent.obs_scale})


def rebuild(meta: dict, arrays: dict, knowledge, scale):
    from rlbnk_baselines.configs import DQfDConfig
    from rlbnk_baselines.dqfd import DQfD

    agent = DQfD(meta["obs_dim"], meta["n_actions"], DQfDConfig(**meta["params"]), [meta["seed"]], None,
                 obs_scale=scale)
    layout = agent.layout
    zeros = np.zeros(layout.size, dtype=np.float32)
    # load_state_dict wants a whole state: the Q-network, and an untouched target and Adam state
    agent.load_state_dict([{"q_net": layout.module(layout.from_torch(arrays["q_net"])).state_dict(),
                            "target": arrays["q_net"], "adam_m": zeros, "adam_v": zeros, "adam_t": 0,
                            "updates": 0, "pretrained": True}])
    return agent.policy(0)


# a smoke run caps the pre-training (2000 updates by default) and the episodes: at one update per
# env step its 12 episodes were the smoke's longest blocks (Catcher: 12,000 updates)
LEARNER = Learner(records, config="rlbnk_baselines.configs:DQfDConfig", hyperparams="dqfd", trains=True,
                  needs_demos=True, per_seed_demos=False, speed="dqfd", smoke_caps={"pretrain_steps": 200},
                  smoke_episodes=4, prepare=compile_update,
                  policy_arrays=policy_arrays, rebuild=rebuild)
