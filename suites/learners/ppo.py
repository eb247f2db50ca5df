"""PPO (PPO-PyTorch's settings, seed-batched), alone or steered by an RLBNK guide: the paper's
baseline, RLBNK-switch and RLBNK-concat."""

from __future__ import annotations

from suites.learners import Block, Learner, Run


def make_agent(block: Block, seeds: list[int] | None = None, guided: bool = True):
    from rlbnk.policies import make_guide
    from rlbnk_baselines.ppo import PPO, PPOConfig

    method, task = block.spec["method"], block.task
    guide = make_guide(method["guide"], block.knowledge, method["threshold"]) if guided else None
    return PPO(task.obs_dim, task.n_actions, PPOConfig(**block.params), seeds or block.seeds, guide,
               obs_scale=block.scale)


def records(block: Block) -> Run:
    agent = make_agent(block)
    episodes = block.spec["episodes"]
    return Run("train", episodes, agent.learn(block.env, episodes), agent.policy)


STATE = ("theta", "adam_m", "adam_v", "adam_t", "return_mean", "return_std", "updates")  # a seed's whole state


def policy_arrays(policy):
    """A seed's whole PPO state (parameters, Adam moments, return statistics): training could go on
    from it. PPO, RLBNK-concat, RLBNK-switch and PPO-finetune alike."""
    from rlbnk_baselines.ppo import GreedyPolicy

    if not isinstance(policy, GreedyPolicy):
        return None
    agent = policy.agent
    extra = agent.guide.extra_dim if agent.guide is not None else 0
    return agent.state_dict()[policy.i], {"obs_dim": agent.in_dim - extra, "n_actions": agent.n_actions,
                                          "obs_scale": agent.obs_scale}


def rebuild(meta: dict, arrays: dict, knowledge, scale):
    from rlbnk.policies import make_guide
    from rlbnk_baselines.ppo import PPO, PPOConfig

    agent = PPO(meta["obs_dim"], meta["n_actions"], PPOConfig(**meta["params"]), [meta["seed"]],
                make_guide(meta["method"]["guide"], knowledge(), meta["method"]["threshold"]), obs_scale=scale)
    agent.load_state_dict([{k: arrays[k][()] if arrays[k].ndim == 0 else arrays[k] for k in STATE}])
    return agent.policy(0)


LEARNER = Learner(records, config="rlbnk_baselines.configs:PPOConfig", hyperparams="ppo", trains=True,
                  takes_guide=True, speed="ppo", smoke_params=True,
                  policy_arrays=policy_arrays, rebuild=rebuild)
