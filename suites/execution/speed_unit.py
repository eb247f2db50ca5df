"""A fixed workload that says how fast this core is right now, so speed is compared as a ratio.

The regression gate divides a trial's env steps/s by the rate of this workload, measured in the
same worker just before and just after the trial. A machine that is busy with another job (or
simply slower) slows both alike, so the ratio stays; a learner that became slower (a sleep in its
step loop, a regression) moves the ratio. The workload mixes what training does: raw CartPole
steps, one-observation numpy MLP forwards (acting) and a full-batch torch forward/backward (an
update), in fixed amounts.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

REPEATS = 3  # the median of three short runs: one burst of load does not decide it
CARTPOLE_STEPS, NUMPY_FORWARDS, TORCH_UPDATES, BATCH = 1500, 1500, 4, 2000


def _workload(env, w, net, opt, batch) -> None:
    import torch

    env.reset(seed=0)
    for i in range(CARTPOLE_STEPS):
        _, _, terminated, truncated, _ = env.step(i % 2)
        if terminated or truncated:
            env.reset()
    x = np.zeros(4)
    for _ in range(NUMPY_FORWARDS):
        x = np.tanh(np.tanh(x @ w[0]) @ w[1])[:4]
    for _ in range(TORCH_UPDATES):
        opt.zero_grad()
        loss = net(batch).pow(2).mean()
        loss.backward()
        opt.step()


def calibrate(repeats: int = REPEATS) -> float:
    """Workload repetitions per second on this core now (the median of ``repeats`` timed runs)."""
    import gymnasium as gym
    import torch

    env = gym.make("CartPole-v1").unwrapped
    rng = np.random.default_rng(0)
    w = [rng.normal(size=(4, 64)) / 2, rng.normal(size=(64, 64)) / 8]
    with torch.random.fork_rng(devices=[]):  # the trial's own torch RNG stream stays untouched
        torch.manual_seed(0)
        net = torch.nn.Sequential(torch.nn.Linear(4, 64), torch.nn.Tanh(), torch.nn.Linear(64, 64), torch.nn.Tanh(),
                                  torch.nn.Linear(64, 2))
        batch = torch.randn(BATCH, 4)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    _workload(env, w, net, opt, batch)  # warm-up: first calls allocate
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        _workload(env, w, net, opt, batch)
        rates.append(1.0 / (time.perf_counter() - start))
    env.close()
    return float(statistics.median(rates))
