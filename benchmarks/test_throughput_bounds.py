"""Ceilings on env steps/s per core that no numpy implementation of these learners can pass on this
machine, measured next to the learners (``test_training_speed.py``).

Each ceiling times only the work an algorithm cannot skip, at the implementation's own shapes and
float32:
- PPO: the matrix products of one update (K epochs of forward and backward of the actor and the
  critic on the rollout's ``update_timestep`` steps), per seed, as ``rlbnk_baselines.ppo`` runs them; plus
  the least acting can cost, the actor's forward on one observation per seed and one step of the
  vector CartPole, for a block of S seeds.
- DQfD: the matrix products of one update of S seeds (online net on s, online and target nets on
  [s' | s_n], backward on s), as ``rlbnk_baselines.dqfd`` stacks them. DQfD makes one update per env step,
  so a block of S seeds can take at most S / (that time) env steps per second.

Everything else (sampling, the buffers, returns, softmax and tanh in the update, Adam, the
prioritized draw) comes on top, so the learners run below these numbers. Run
``taskset -c 0 python -m pytest benchmarks/test_throughput_bounds.py`` with the other core idle; the
figures are in ``extra_info`` (env steps/s ceilings and GFLOP/s), never asserted.
"""

from __future__ import annotations

import numpy as np

from rlbnk_baselines.dqfd import DQfDConfig
from rlbnk_baselines.ppo import PPO, PPOConfig, stacked_forward
from suites.envs.vector import VectorCartPole

S = 10  # the block size the goals name
OBS, ACTIONS = 4, 2  # CartPole
SECONDS: dict[str, float] = {}  # the product tests' medians, for the PPO ceiling


def products(shapes: list[tuple], rng) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Operand and output arrays for each (batch..., m, k, n) product, float32."""
    out = []
    for *batch, m, k, n in shapes:
        a = rng.standard_normal((*batch, m, k)).astype(np.float32)
        b = rng.standard_normal((*batch, k, n)).astype(np.float32)
        out.append((a, b, np.empty((*batch, m, n), dtype=np.float32)))
    return out


def flops(shapes: list[tuple]) -> int:
    return sum(2 * int(np.prod(batch)) * m * k * n for *batch, m, k, n in shapes)


def ppo_update_shapes(cfg: PPOConfig, in_dim: int = OBS) -> list[tuple]:
    """The products of one seed's update (rlbnk_baselines.ppo._update_stack: a stack of one seed)."""
    T, h = cfg.update_timestep, cfg.hidden
    per_net = lambda out: [  # noqa: E731  forward, then stacked_backward's products
        (1, T, in_dim, h), (1, T, h, h), (1, T, h, out),
        (1, h, T, out), (1, 1, T, out), *([(1, T, out, h)] if out > 1 else []),
        (1, h, T, h), (1, 1, T, h), (1, T, h, h), (1, in_dim, T, h), (1, 1, T, h)]
    return (per_net(ACTIONS) + per_net(1)) * cfg.k_epochs


def dqfd_update_shapes(cfg: DQfDConfig, seeds: int = S) -> list[tuple]:
    """The products of one update of ``seeds`` seeds (rlbnk_baselines.dqfd.loss_and_grad, feature-major)."""
    B, h, d = cfg.batch_size, cfg.hidden, OBS + 1  # + the row of ones that carries the bias
    forward = lambda lead, cols: [(*lead, h, d, cols), (*lead, h, h + 1, cols), (*lead, ACTIONS, h + 1, cols)]  # noqa: E731
    backward = [(seeds, ACTIONS, B, h + 1), (seeds, h, ACTIONS, B), (seeds, h, B, h + 1),
                (seeds, h, h, B), (seeds, h, B, d)]
    return forward((seeds,), B) + forward((2, seeds), 2 * B) + backward


def time_products(benchmark, name: str, shapes: list[tuple]) -> float:
    ops = products(shapes, np.random.default_rng(0))

    def run():
        for a, b, c in ops:
            np.matmul(a, b, out=c)

    benchmark.pedantic(run, rounds=30, iterations=5, warmup_rounds=2)
    seconds = benchmark.stats.stats.median
    SECONDS[name] = seconds
    benchmark.extra_info.update({"mflop": flops(shapes) / 1e6, "gflop_per_s": flops(shapes) / seconds / 1e9})
    return seconds


def test_ppo_update_products(benchmark):
    cfg = PPOConfig()
    seconds = time_products(benchmark, "ppo_update", ppo_update_shapes(cfg))
    benchmark.extra_info["env_steps_per_s_ceiling_update_only"] = cfg.update_timestep / seconds


def test_acting_floor(benchmark):
    """The actor's forward on one observation per seed plus one vector-CartPole step, S seeds."""
    cfg = PPOConfig()
    agent = PPO(OBS, ACTIONS, cfg, seeds=list(range(S)))
    p = agent.layout.views(agent.theta)  # the learner's own stacked actor weights
    env = VectorCartPole(S)
    obs = env.reset(list(range(S)))
    pushes = [np.zeros(S, dtype=np.int64), np.ones(S, dtype=np.int64)]  # left, right: the pole stays up a while
    k = 0

    def step():
        nonlocal obs, k
        stacked_forward(p, "a", obs[:, None, :])
        k += 1
        obs, _, term, trunc = env.step(pushes[k & 1])[:4]
        ended = term | trunc
        if ended.any():
            obs = env.reset_done(ended)

    benchmark.pedantic(step, rounds=200, iterations=50, warmup_rounds=5)
    acting = benchmark.stats.stats.median
    benchmark.extra_info.update({"seeds_per_block": S, "us_per_block_step": acting * 1e6})
    if "ppo_update" in SECONDS:  # the PPO ceiling: update products per env step + acting per seed-step
        per_step = SECONDS["ppo_update"] / cfg.update_timestep + acting / S
        benchmark.extra_info["ppo_env_steps_per_s_ceiling"] = 1 / per_step


def test_dqfd_update_products(benchmark):
    seconds = time_products(benchmark, "dqfd_update", dqfd_update_shapes(DQfDConfig()))
    benchmark.extra_info["env_steps_per_s_ceiling"] = S / seconds  # one update per env step
