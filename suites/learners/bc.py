"""Behaviour cloning on the demonstrations (the paper's "Imitation"): one fit per seed, evaluated as a
flat line."""

from __future__ import annotations

from suites.learners import Block, Learner, Run


def records(block: Block) -> Run:
    from rlbnk_baselines.bc import stacked_act, train_bc
    from rlbnk_baselines.configs import BCConfig
    from rlbnk_baselines.expert import evaluate

    policies = [train_bc(block.demos(seed), block.task.n_actions, BCConfig(**block.params), seed,
                         obs_scale=block.scale) for seed in block.seeds]
    episodes = block.spec["method"]["eval_episodes"]
    return Run("eval", episodes, evaluate(stacked_act(policies), block.env, episodes, block.eval_seeds),
               policies.__getitem__)


def policy_arrays(policy):
    """The classifier's six float64 arrays (rlbnk_baselines.mlp.NumpyMLP) and its fit's metrics."""
    from rlbnk_baselines.bc import BCPolicy

    if not isinstance(policy, BCPolicy):
        return None
    return ({f"w{k}": w for k, w in enumerate(policy.net.weights)},
            {"obs_dim": int(policy.net.weights[0].shape[0]), "n_actions": policy.n_actions,
             "obs_scale": policy.obs_scale,
             "bc": {"train_accuracy": policy.train_accuracy, "heldout_accuracy": policy.heldout_accuracy,
                    "epochs": policy.epochs, "best_epoch": policy.best_epoch}})


def rebuild(meta: dict, arrays: dict, knowledge, scale):
    import math

    import numpy as np

    from rlbnk_baselines.bc import BCPolicy
    from rlbnk_baselines.mlp import NumpyMLP

    facts = meta["bc"]
    return BCPolicy(net=NumpyMLP([arrays[f"w{k}"] for k in range(6)]), n_actions=meta["n_actions"],
                    train_accuracy=facts["train_accuracy"], heldout_accuracy=facts["heldout_accuracy"],
                    train_loss=math.nan, heldout_loss=math.nan, epochs=facts["epochs"],
                    best_epoch=facts["best_epoch"], heldout_index=np.zeros(0, dtype=np.int64), obs_scale=scale)


# a smoke run caps the fit (up to 300 epochs: 20-30 s a seed on 2000 pairs, before the learner's clock)
LEARNER = Learner(records, config="rlbnk_baselines.configs:BCConfig", hyperparams="bc", needs_demos=True,
                  smoke_caps={"max_epochs": 25},
                  policy_arrays=policy_arrays, rebuild=rebuild)
