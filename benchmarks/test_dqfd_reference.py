"""The compiled-update reference for DQfD: how fast the arithmetic of one DQfD update can go on one
core, side by side with the learner (issue 27).

The reference is the update of ``rlbnk_baselines.dqfd`` written in JAX, ``jit`` of ``vmap`` over S seeds, in
float32, with the shapes of ``DQfDConfig``: batch 64, a 2x64 tanh network, the 1-step and n-step
double-Q Huber TD terms (online argmax, target value, the online and target nets on the next and
n-step states), the large-margin loss on demonstration rows, L2 on the weight matrices, importance
weights, Adam (torch's formula) and the target copy. It has no environment, no acting and no replay
draw: its batches are made once and cycled, already in JAX's memory. One update per env step, so
its env steps/s is S / seconds per update.

Each test at S = 1, 5, 10 first runs the learner's own benchmark (``test_training_speed.dqfd_rates``:
pre-training, then 3,000 env steps per seed in ``VectorCartPole``) and then times the reference in
the same process, and puts both rates and their ratio in ``extra_info``; ``test_dqfd_block_in_run``
runs a real 5-seed CartPole block through ``suites.execution.trial.run_trial`` (150 episodes, the
issue's measure; ``RLBNK_BLOCK_EPISODES`` for fewer) against the reference at S = 5 timed right
after it.

    taskset -c 0 python -m pytest benchmarks/test_dqfd_reference.py -n 0

Needs the ``jax`` extra (``pip install -e ".[jax]"``); skipped without it. XLA is held to one thread
(set before jax is imported); ``cpu_per_wall`` in ``extra_info`` (process CPU seconds / wall seconds
while timing) shows it: about 1 on one thread. No timing assertions.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time

import numpy as np
import pytest

from rlbnk_baselines.dqfd import DQfDConfig
from dqfd_jax_backend import ONE_THREAD, dqfd_loss
from test_training_speed import dqfd_rates  # pytest puts benchmarks/ on sys.path: the same module

SEEDS = [1, 5, 10]
UPDATES = 200  # per timed round
BATCHES = 16  # distinct batches, cycled
REFERENCE: dict[int, float] = {}  # env steps/s of the reference by S, this session

@pytest.fixture(scope="module")
def jax():
    if "jax" not in sys.modules:  # XLA reads its flags once, when its backend starts
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {ONE_THREAD}".strip()
    return pytest.importorskip("jax")


def reference_loss(jax, cfg: DQfDConfig, n_actions: int):
    """One seed's DQfD loss: (params, target params, batch) -> (loss, |1-step TD|), params a dict of
    W (in, out) and b per layer."""
    jnp = jax.numpy

    def q_values(p, x):
        h = jnp.tanh(x @ p["w1"] + p["b1"])
        h = jnp.tanh(h @ p["w2"] + p["b2"])
        return h @ p["w3"] + p["b3"]

    return dqfd_loss(jax, cfg, n_actions, q_values, lambda p: sum(jnp.sum(p[k] * p[k]) for k in ("w1", "w2", "w3")))


def reference_update(jax, cfg: DQfDConfig, n_actions: int):
    """jit(vmap(update)) over seeds: (state, batch) -> (state, |1-step TD|); state and batch are dicts
    of arrays with a leading seed axis. The state is donated: updated in place."""
    jnp = jax.numpy
    b1, b2 = 0.9, 0.999
    grad = jax.grad(reference_loss(jax, cfg, n_actions), has_aux=True)

    def update(state, b):
        grads, td_abs = grad(state["params"], state["target"], b)
        t = state["t"] + 1
        m = jax.tree.map(lambda m, g: m + (1 - b1) * (g - m), state["m"], grads)
        v = jax.tree.map(lambda v, g: b2 * v + (1 - b2) * g * g, state["v"], grads)
        step = cfg.lr / (1 - b1 ** t)
        bc2 = jnp.sqrt(1 - b2 ** t)
        params = jax.tree.map(lambda p, m, v: p - step * m / (jnp.sqrt(v) / bc2 + cfg.adam_eps),
                              state["params"], m, v)
        updates = state["updates"] + 1
        sync = updates % cfg.target_update == 0
        target = jax.tree.map(lambda p, q: jnp.where(sync, p, q), params, state["target"])
        return {"params": params, "target": target, "m": m, "v": v, "t": t, "updates": updates}, td_abs

    return jax.jit(jax.vmap(update), donate_argnums=0)


def reference_inputs(jax, cfg: DQfDConfig, seeds: int, obs_dim: int = 4, n_actions: int = 2):
    """The initial state of ``seeds`` networks (torch's Linear init) and ``BATCHES`` batches of
    CartPole-scaled random transitions, each a dict of (S, ...) float32 arrays."""
    jnp = jax.numpy
    rng = np.random.default_rng(0)
    h, bsz = cfg.hidden, cfg.batch_size

    def layer(fan_in, fan_out):
        bound = 1 / np.sqrt(fan_in)
        return (rng.uniform(-bound, bound, (seeds, fan_in, fan_out)).astype(np.float32),
                rng.uniform(-bound, bound, (seeds, fan_out)).astype(np.float32))

    params = {}
    for k, (fi, fo) in enumerate([(obs_dim, h), (h, h), (h, n_actions)], 1):
        params[f"w{k}"], params[f"b{k}"] = layer(fi, fo)
    zeros = {k: np.zeros_like(v) for k, v in params.items()}
    state = {"params": params, "target": {k: v.copy() for k, v in params.items()}, "m": zeros,
             "v": {k: v.copy() for k, v in zeros.items()}, "t": np.zeros(seeds, np.int32),
             "updates": np.zeros(seeds, np.int32)}
    state = jax.tree.map(jnp.asarray, state)
    scale = np.array([2.4, 3.0, 0.21, 3.0], dtype=np.float32)[:obs_dim]

    def batch():
        obs = lambda: (rng.uniform(-1, 1, (seeds, bsz, obs_dim)) * scale).astype(np.float32)
        demo = rng.random((seeds, bsz)) < 0.3
        disc1 = np.where(rng.random((seeds, bsz)) < 0.02, 0.0, cfg.gamma)
        n_disc = np.where(rng.random((seeds, bsz)) < 0.05, 0.0, cfg.gamma ** cfg.n_step)
        returns = np.concatenate([np.ones((seeds, bsz)), np.full((seeds, bsz), 9.56)], axis=1)
        b = {"obs": obs(), "next_obs": obs(), "n_obs": obs(), "action": rng.integers(0, n_actions, (seeds, bsz)),
             "returns": returns.astype(np.float32),
             "discounts": np.concatenate([disc1, n_disc], axis=1).astype(np.float32),
             "is_demo": demo.astype(np.float32), "weights": rng.uniform(0.3, 1.0, (seeds, bsz)).astype(np.float32)}
        return jax.tree.map(jnp.asarray, b)

    return state, [batch() for _ in range(BATCHES)]


def reference_round(jax, seeds: int):
    """A compiled reference at S = ``seeds`` and a function that runs UPDATES updates of it."""
    cfg = DQfDConfig()
    update = reference_update(jax, cfg, 2)
    state, batches = reference_inputs(jax, cfg, seeds)
    box = {"state": state}

    def run():
        s = box["state"]
        for k in range(UPDATES):
            s, td = update(s, batches[k % BATCHES])
        td.block_until_ready()
        box["state"] = s

    return run


def time_reference(benchmark, jax, seeds: int) -> float:
    """env steps/s of the reference at S = ``seeds`` (median round); records cpu_per_wall."""
    run = reference_round(jax, seeds)
    cpu, wall = time.process_time(), time.perf_counter()
    benchmark.pedantic(run, rounds=7, iterations=1, warmup_rounds=1)
    cpu_per_wall = (time.process_time() - cpu) / (time.perf_counter() - wall)
    us_per_update = benchmark.stats.stats.median / UPDATES * 1e6
    rate = seeds / (us_per_update * 1e-6)
    REFERENCE[seeds] = rate
    benchmark.extra_info.update({"seeds_per_block": seeds, "reference_us_per_update": us_per_update,
                                 "reference_env_steps_per_s": rate, "cpu_per_wall": cpu_per_wall,
                                 "jax": jax.__version__})
    return rate


def time_reference_once(jax, seeds: int) -> float:
    """The reference's env steps/s without the benchmark fixture: median of 7 rounds after a warm-up."""
    run = reference_round(jax, seeds)
    run()  # compiles
    rounds = []
    for _ in range(7):
        t0 = time.perf_counter()
        run()
        rounds.append(time.perf_counter() - t0)
    return seeds * UPDATES / float(np.median(rounds))


def test_reference_is_the_learners_update(jax, cartpole_demos):
    """The reference computes what the learner computes: on one prioritized batch of the learner's
    replay, the same |1-step TD| and the same gradient (float32 tolerance), so the two rates compare
    the same update."""
    from rlbnk_baselines.dqfd import DQfD

    cfg = DQfDConfig()
    agent = DQfD(4, 2, cfg, seeds=[0, 1], demos=cartpole_demos)
    sid = np.arange(2)
    idx, weights = agent.replay.sample(sid, np.random.default_rng(0).random((2, cfg.batch_size)), np.full(2, 0.6))
    b = agent.replay.batch(sid, idx)
    td_abs = agent.loss_and_grad(agent.nets, b, weights)[1]
    params = {}
    for k, mat in enumerate(agent.nets.mats, 1):  # [W | b] (S, out, in + 1) -> W^T (S, in, out), b (S, out)
        params[f"w{k}"], params[f"b{k}"] = np.ascontiguousarray(mat[:, :, :-1].swapaxes(1, 2)), mat[:, :, -1].copy()
    batch = {"obs": b.obs, "next_obs": b.next_obs, "n_obs": b.n_obs, "action": b.action, "returns": b.returns,
             "discounts": b.discounts, "is_demo": b.is_demo.astype(np.float32), "weights": weights.astype(np.float32)}
    grad = jax.vmap(jax.grad(reference_loss(jax, cfg, 2), has_aux=True))
    grads, ref_td = grad(params, params, batch)  # target = online, as right after a copy
    np.testing.assert_allclose(np.asarray(ref_td), td_abs, rtol=1e-4, atol=1e-5)
    for k, g in enumerate(agent.nets.grads, 1):
        np.testing.assert_allclose(np.asarray(grads[f"w{k}"]), g[:, :, :-1].swapaxes(1, 2), rtol=1e-3, atol=1e-6)
        np.testing.assert_allclose(np.asarray(grads[f"b{k}"]), g[:, :, -1], rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("seeds", SEEDS)
def test_dqfd_learner_vs_reference(benchmark, jax, seeds, cartpole_demos):
    """The learner's benchmark with each backend (the compiled default, the numpy reference), then the
    reference, at the same S; the ratios learner / reference."""
    rate = {b: sorted(dqfd_rates(seeds, cartpole_demos, b)[0] for _ in range(3))[1] for b in ("numba", "numpy")}
    ref = time_reference(benchmark, jax, seeds)
    benchmark.extra_info.update({"learner_env_steps_per_s": rate["numba"], "learner_to_reference": rate["numba"] / ref,
                                 "numpy_learner_env_steps_per_s": rate["numpy"],
                                 "numpy_learner_to_reference": rate["numpy"] / ref})


@pytest.mark.parametrize("backend", ["numba", "numpy", "jax"])
def test_dqfd_block_in_run(benchmark, jax, tmp_path, backend):
    """A real 5-seed CartPole DQfD block through ``run_trial`` (records, checkpoints, policies written)
    with each backend of the update (``jax``: :mod:`dqfd_jax_backend` in the learner's seam): its env
    steps / block seconds, and the ratio to the reference at S = 5 timed right after it."""
    import textwrap

    from dqfd_jax_backend import install
    from suites.definition.registry import load_suite
    from suites.execution.plan import artifact_key, plan
    from suites.execution.runner import prepare_artifacts
    from suites.execution.trial import make_spec, run_trial

    seeds, episodes = 5, int(os.environ.get("RLBNK_BLOCK_EPISODES", "150"))
    suite_file = tmp_path / "dqfd_cartpole.toml"
    suite_file.write_text(textwrap.dedent(f"""
        description = "DQfD on CartPole alone"
        seeds = {seeds}
        methods = ["dqfd"]
        [[settings]]
        name = "cartpole"
        task = "cartpole"
        episodes = {episodes}
    """))
    the_plan = plan(load_suite("dqfd_cartpole", suite_file))
    artifacts = prepare_artifacts(the_plan, tmp_path / "run", log=lambda *_: None)
    t = the_plan.trials[0]
    params = dict(t.params, backend="numpy" if backend == "jax" else backend)
    spec = make_spec(tmp_path / "run", "dqfd_cartpole", t.setting, t.method, list(range(seeds)), t.episodes,
                     params, *artifacts[artifact_key(t)])
    summary = {}
    with install() if backend == "jax" else contextlib.nullcontext():
        benchmark.pedantic(lambda: summary.update(run_trial(spec)), rounds=1, iterations=1)
    rate = summary["env_steps"] / benchmark.stats.stats.median
    reference = time_reference_once(jax, seeds)  # right after the block: this machine's speed drifts
    benchmark.extra_info.update({"backend": backend, "seeds_per_block": seeds, "episodes": episodes,
                                 "env_steps": summary["env_steps"], "in_run_env_steps_per_s": rate,
                                 "reference_env_steps_per_s": reference, "in_run_to_reference": rate / reference})
    if seeds in REFERENCE:  # the reference of test_dqfd_learner_vs_reference, earlier in this session
        benchmark.extra_info["in_run_to_session_reference"] = rate / REFERENCE[seeds]
