"""Per-component costs: CartPole step, the hybrid policies' act, one PPO update, report generation."""

import shutil

import numpy as np
import pytest

from baselines.ppo import PPO, PPOConfig, Rollout
from rlbnk.policies import ConcatPolicy, SwitchPolicy
from suites.envs.cartpole import make_cartpole

N = 10_000


def test_cartpole_step(benchmark):
    env = make_cartpole()
    actions = np.random.default_rng(0).integers(0, 2, N).tolist()

    def run():
        env.reset(seed=0)
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    benchmark(run)
    benchmark.extra_info["steps_per_s"] = N / benchmark.stats.stats.median


@pytest.mark.parametrize("kind", ["ppo", "rlbnk_switch", "rlbnk_concat"])
def test_hybrid_policy_act(benchmark, module, cartpole_demos, kind):
    """One action of the training-time policy (sampled), per observation, as the rollout loop calls it."""
    guide = {"ppo": None, "rlbnk_switch": SwitchPolicy(module), "rlbnk_concat": ConcatPolicy(module)}[kind]
    agent = PPO(4, 2, PPOConfig(), seed=0, guide=guide)
    states = list(np.resize(cartpole_demos.obs, (N, 4)))

    def run():
        for obs in states:
            advice = agent.guide.advise(obs) if agent.guide is not None else None
            if advice is None:
                agent._sample(agent._input(obs))

    benchmark(run)
    benchmark.extra_info["us_per_act"] = benchmark.stats.stats.median / N * 1e6


def test_ppo_update(benchmark, cartpole_demos):
    """One full-batch PPO update (K = 4 epochs) on a 2000-step rollout."""
    agent = PPO(4, 2, PPOConfig(), seed=0)
    n = 2000
    buf = Rollout.empty()
    buf.inputs = list(np.resize(cartpole_demos.obs, (n, 4)))
    buf.actions = np.resize(cartpole_demos.actions, n).tolist()
    buf.rewards = [1.0] * n
    buf.terminated = [(i + 1) % 100 == 0 for i in range(n)]
    buf.truncated = [False] * n
    buf.learn = [True] * n
    buf.old_prob = [float("nan")] * n
    benchmark(agent.update, buf, None)


def test_report_generation(benchmark, tmp_path_factory):
    """The report of a smoke run of every suite, from its stored records."""
    from suites.definition.registry import load_suite
    from suites.analysis.report import make_report
    from suites.execution.runner import execute, plan

    run_dir = tmp_path_factory.mktemp("run") / "all"
    execute(plan(load_suite("all"), smoke=True), run_dir, log=lambda *_: None)

    def run():
        shutil.rmtree(run_dir / "report", ignore_errors=True)
        make_report(run_dir, log=lambda *_: None)

    benchmark.pedantic(run, rounds=3, iterations=1)
