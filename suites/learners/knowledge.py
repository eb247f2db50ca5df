"""The knowledge module alone: argmax K(s) at every step, no learning."""

from __future__ import annotations

from suites.learners import Block, Learner, Run


def records(block: Block) -> Run:
    from rlbnk.policies import knowledge_actions
    from rlbnk_baselines.expert import evaluate

    episodes = block.spec["method"]["eval_episodes"]
    return Run("eval", episodes, evaluate(lambda obs: knowledge_actions(block.knowledge, obs), block.env, episodes,
                                          block.eval_seeds, knowledge_share=1.0), None)


LEARNER = Learner(records, needs_knowledge=True, saves_policy=False)
