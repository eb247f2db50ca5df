"""Per-component costs: CartPole steps (single and vector), PLE block steps, the hybrid policies' act,
one PPO update, report generation."""

import shutil

import numpy as np
import pytest

from rlbnk_baselines.ppo import PPO, PPOConfig, Rollout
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


def time_block_steps(benchmark, env, seeds: int, steps: int) -> None:
    """Step a vector env ``steps`` times with random actions (resets included); µs per block step."""
    env.reset(list(range(seeds)))
    actions = np.random.default_rng(0).integers(0, 2, (steps, seeds))

    def run():
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if (term | trunc).any():
                env.reset_done(term | trunc)

    benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info["us_per_block_step"] = benchmark.stats.stats.median / steps * 1e6


@pytest.mark.parametrize("seeds", [1, 10])
def test_vector_cartpole_step(benchmark, seeds):
    """One step of a block's CartPoles (suites.envs.vector), resets included."""
    from suites.envs.vector import VectorCartPole

    time_block_steps(benchmark, VectorCartPole(seeds), seeds, N)


@pytest.mark.parametrize("game", ["catcher", "flappybird"])
def test_ple_block_step(benchmark, game):
    """One step of 10 PLE games as a list (rlbnk_baselines.vector_env.EnvList): compare with the acting
    cost per block step to see whether the list is the bottleneck."""
    from suites.definition.registry import load_tasks
    from suites.envs.vector import make_vector_env

    time_block_steps(benchmark, make_vector_env(load_tasks()[game], 10), 10, N // 10)


@pytest.mark.parametrize("kind", ["ppo", "rlbnk_switch", "rlbnk_concat"])
def test_hybrid_policy_act(benchmark, module, cartpole_demos, kind):
    """The training-time policy of a block of 10 seeds on one step: sampled actions, the guide's advice."""
    guide = {"ppo": None, "rlbnk_switch": SwitchPolicy(module), "rlbnk_concat": ConcatPolicy(module)}[kind]
    agent = PPO(4, 2, PPOConfig(), seeds=list(range(10)), guide=guide)
    states = np.resize(cartpole_demos.obs, (N // 10, 10, 4))

    def run():
        for obs in states:
            agent.sample(agent.inputs(obs))
            if agent.guide is not None:
                agent.guide.advise_batch(obs)

    benchmark(run)
    benchmark.extra_info["us_per_block_step"] = benchmark.stats.stats.median / (N // 10) * 1e6


def test_ppo_update(benchmark, cartpole_demos):
    """One full-batch PPO update (K = 4 epochs) of one seed on a 2000-step rollout."""
    agent = PPO(4, 2, PPOConfig(), seeds=[0])
    n = 2000
    buf = Rollout(1, n, 4)
    buf.n = n
    buf.inputs[0] = np.resize(cartpole_demos.obs, (n, 4))
    buf.actions[0] = np.resize(cartpole_demos.actions, n)
    buf.rewards[:] = 1.0
    buf.ends[0] = buf.terminated[0] = (np.arange(n) + 1) % 100 == 0
    buf.learn[:] = True
    benchmark(agent.update, buf, np.array([0]), np.zeros((1, 4), dtype=np.float32), np.array([True]))


def test_report_generation(benchmark, tmp_path_factory):
    """The report of a smoke run of every suite, from its stored records."""
    from suites.definition.registry import load_suite
    from suites.analysis.report import make_report
    from suites.execution.plan import plan
    from suites.execution.runner import execute

    run_dir = tmp_path_factory.mktemp("run") / "all"
    execute(plan(load_suite("all"), smoke=True), run_dir, log=lambda *_: None)

    def run():
        shutil.rmtree(run_dir / "report", ignore_errors=True)
        make_report(run_dir, log=lambda *_: None)

    benchmark.pedantic(run, rounds=3, iterations=1)
