"""``python -m suites calibrate``: each learner timed on this machine, for the estimate.

PPO (plain and with each RLBNK guide), DQfD, a fixed policy's evaluation and a learner's greedy
checkpoint, at a few seeds per block S, each through the learner's own code on CartPole, the PLE
games' experts, and BC's fit per demonstration pair; about a minute in all. The same timings run at
once on every CPU this process may use (one torch thread each), because a run keeps every core busy
and a core beside busy ones is slower (memory traffic). The rates, medians over those copies, go to
``<cache>/rates.json`` with the CPU's identity (``provenance.identity_key``; :mod:`suites.execution.estimate.rates`
reads them only on a machine of the same identity).
"""

from __future__ import annotations

import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

PPO_SEEDS = (1, 5, 10)
DQFD_SEEDS = (1, 5, 10)
GUIDE_SEEDS = 5  # a guide's cost is per step: one S, the rest from PPO's batching gain
EVAL_SEEDS = (1, 10)
# steps per seed between updates, as in a run: at 500 the timing ran at half the in-run rate (4,238
# against 8,038 env steps/s at S = 5), an update's fixed cost spread over a quarter of the steps
PPO_UPDATE = 2_000
STEPS_PER_SEED = {"ppo": PPO_UPDATE + 1, "dqfd": 1_000}  # PPO: one update; DQfD updates every step
BUDGET_S = 2.5  # a timing stops here even short of its steps (a slow machine stays under a minute)
DEMO_PAIRS = 2_000
DQFD_PRETRAIN = 100  # pre-training updates before the timed steps (a real block's are in its clock)


def _steps_per_s(stream, seeds: int, steps_per_seed: int, budget: float = BUDGET_S) -> float:
    """Run a learner's (seed, record) stream until every seed has ``steps_per_seed`` env steps, or for
    ``budget`` seconds (a PPO timing still runs to its first update: it is part of the cost)."""
    latest = np.zeros(seeds, dtype=np.int64)
    start = time.perf_counter()
    for i, record in stream:
        latest[i] = record.env_steps
        if latest.min() >= steps_per_seed or (time.perf_counter() - start > budget and latest.min() > PPO_UPDATE):
            break
    return float(latest.sum() / (time.perf_counter() - start))


def _demos():
    from suites.definition.registry import load_tasks
    from suites.definition.roles import calibration
    from suites.envs.cartpole import make_cartpole
    from suites.execution.demos import collect
    from suites.experts import load_expert

    task = load_tasks()[calibration()["task"]]  # suites/config/roles.toml
    policy, _ = load_expert(task.env, calibration()["expert"])
    return collect(policy, make_cartpole(), DEMO_PAIRS, 0, {"task": task.name})


def time_learners(_job: int = 0) -> dict:
    """One copy of every timing: {"rates": {kind: {S: env steps/s}}, "fit": {"bc": s per pair and seed}}."""
    from rlbnk_baselines.bc import BCConfig, train_bc
    from rlbnk_baselines.dqfd import DQfD, DQfDConfig
    from rlbnk_baselines.expert import evaluate
    from rlbnk_baselines.ppo import PPO, PPOConfig
    from rlbnk_baselines.mlp import set_torch_threads
    from rlbnk.abstraction import Abstraction
    from rlbnk.knowledge import KnowledgeModule
    from rlbnk.policies import ConcatPolicy, SwitchPolicy
    from suites.definition.protocol import EVAL_EPISODES
    from suites.definition.registry import load_tasks
    from suites.definition.roles import calibration
    from suites.envs.vector import VectorCartPole, make_vector_env
    from suites.execution.evaluation import greedy_episodes
    from suites.experts import load_expert

    set_torch_threads()
    # one BLAS and OpenMP thread, as in a run's workers (Ray sets OMP_NUM_THREADS=1 there): copies timed
    # side by side with two BLAS threads each ran PPO at a third of its in-run rate on 2 CPUs
    from threadpoolctl import threadpool_limits

    limits = threadpool_limits(limits=1)  # noqa: F841 (held while the timings run)
    demos = _demos()
    module = KnowledgeModule.fit(Abstraction(["x", "x_dot", "theta", "theta_dot"], [0.15, 0.8, 0.06, 0.0]),
                                 demos.obs, demos.actions, 2)
    rates: dict[str, dict[int, float]] = {}
    for s in PPO_SEEDS:
        agent = PPO(4, 2, PPOConfig(update_timestep=PPO_UPDATE), seeds=list(range(s)))
        rates.setdefault("ppo", {})[s] = _steps_per_s(agent.learn(VectorCartPole(s), 10**6), s, STEPS_PER_SEED["ppo"])
    for name, guide in (("ppo_switch", SwitchPolicy(module)), ("ppo_concat", ConcatPolicy(module))):
        agent = PPO(4, 2, PPOConfig(update_timestep=PPO_UPDATE), seeds=list(range(GUIDE_SEEDS)), guide=guide)
        rates[name] = {GUIDE_SEEDS: _steps_per_s(agent.learn(VectorCartPole(GUIDE_SEEDS), 10**6), GUIDE_SEEDS,
                                                 STEPS_PER_SEED["ppo"])}
    for s in DQFD_SEEDS:
        agent = DQfD(4, 2, DQfDConfig(pretrain_steps=DQFD_PRETRAIN), seeds=list(range(s)), demos=demos)
        agent.pretrain()
        rates.setdefault("dqfd", {})[s] = _steps_per_s(agent.learn(VectorCartPole(s), 10**6), s, STEPS_PER_SEED["dqfd"])
    tasks = load_tasks()
    expert, _ = load_expert(tasks[calibration()["task"]].env, calibration()["expert"])
    for s in EVAL_SEEDS:
        act = lambda obs: np.array([int(expert(o)) for o in obs])  # noqa: E731 (row by row, as learners.expert.Rows)
        rates.setdefault("eval", {})[s] = _eval_rate(evaluate, act, VectorCartPole, s)
    # each game's own expert at max(EVAL_SEEDS) rows: controllers in Python, slower than CartPole's
    for name in calibration()["eval_tasks"]:
        task = tasks[name]
        expert, _ = load_expert(task.env, task.expert)
        act = lambda obs: np.array([int(expert(o)) for o in obs])  # noqa: E731
        rates[f"eval@{name}"] = {max(EVAL_SEEDS): _eval_rate(evaluate, act, lambda n: make_vector_env(task, n),
                                                             max(EVAL_SEEDS), episodes=1)}
    policy = PPO(4, 2, PPOConfig(), seeds=[0]).policy(0)
    venv, steps, start = VectorCartPole(EVAL_EPISODES), 0, time.perf_counter()
    while time.perf_counter() - start < 0.5:
        steps += int(greedy_episodes(policy.decide_batch, venv, list(range(EVAL_EPISODES)))["length"].sum())
    rates["checkpoint"] = {EVAL_EPISODES: steps / (time.perf_counter() - start)}
    start = time.perf_counter()
    train_bc(demos, 2, BCConfig(), 0)  # all of a run's pairs: early stopping makes the epochs depend on them
    return {"rates": rates, "fit": {"bc": (time.perf_counter() - start) / DEMO_PAIRS}}


def _eval_rate(evaluate, act, make_venv, seeds: int, episodes: int = 4) -> float:
    """Env steps/s of the fixed policies' loop: ``episodes`` whole episodes per row."""
    start, steps = time.perf_counter(), 0
    for n, (_, record) in enumerate(evaluate(act, make_venv(seeds), episodes, list(range(seeds))), 1):
        steps += record.length
        # stop between rounds of rows only: rows that end together come out one by one (FlappyBird's
        # 10 rows of 1,000 steps at once read as 362 env steps/s when cut after the first)
        if n % seeds == 0 and time.perf_counter() - start > BUDGET_S:
            break
    return steps / (time.perf_counter() - start)


def usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def calibrate(jobs: int | None = None, log=print) -> dict:
    """Every timing, on ``jobs`` processes at once (default: the usable CPUs); the median of each."""
    from suites.execution.provenance import cpu_identity, cpu_model, identity_key

    jobs = jobs or usable_cpus()
    log(f"calibrate: timing ppo, ppo with each guide, dqfd, evaluation, checkpoints and bc's fit on {jobs} "
        f"CPU(s) at once ...")
    began = time.perf_counter()
    if jobs == 1:
        copies = [time_learners()]
    else:
        with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
            copies = list(pool.map(time_learners, range(jobs)))
    rates = {name: {str(s): statistics.median(c["rates"][name][s] for c in copies) for s in row}
             for name, row in copies[0]["rates"].items()}
    fit = {name: statistics.median(c["fit"][name] for c in copies) for name in copies[0]["fit"]}
    return {"rates": rates, "fit": fit, "cpu_model": cpu_model(), "cpu": identity_key(cpu_identity()), "jobs": jobs,
            "seconds": round(time.perf_counter() - began, 1), "at": time.strftime("%Y-%m-%d %H:%M")}
