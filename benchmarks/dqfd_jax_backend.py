"""A JAX backend for :class:`rlbnk_baselines.dqfd.DQfD`: the compiler the suite did not choose, kept here so
that the choice can be measured again in a real block (``test_dqfd_reference.py``).

It plugs into the learner's backend seam (``DQfD.backend``; ``install`` swaps it in for the duration
of a benchmark). The update is ``jit(vmap(...))`` over the block's seeds on the learner's flat
parameter rows (``dqfd.Layout``), with the loss of ``rlbnk_baselines/dqfd.py`` written for JAX's autograd,
Adam with torch's formula and the target copy inside the compiled call; acting is a jitted greedy
forward. The replay draw, the batch and the priorities stay the numpy ones. After every update the
new parameters are copied into the learner's arrays, so that its policies, checkpoints and
evaluation read what was learned. Float32, one XLA thread (``ONE_THREAD`` before jax is imported).
Not part of the suite, never imported by it: needs the ``jax`` extra.
"""

from __future__ import annotations

import contextlib
import os
import sys

import numpy as np

ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def import_jax():
    if "jax" not in sys.modules:  # XLA reads its flags once, when its backend starts
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {ONE_THREAD}".strip()
    import jax

    return jax


def dqfd_loss(jax, cfg, n_actions: int, q_values, l2):
    """One seed's DQfD loss in JAX (the loss of ``rlbnk_baselines/dqfd.py``): (params, target params, batch) ->
    (loss, |1-step TD|), for a network ``q_values(params, x (N, d)) -> (N, A)`` and its L2 term ``l2(params)``."""
    jnp, lax = jax.numpy, jax.lax

    def huber(x):
        ax = jnp.abs(x)
        return jnp.where(ax <= cfg.huber_delta, 0.5 * x * x, cfg.huber_delta * (ax - 0.5 * cfg.huber_delta))

    def loss(params, target, b):
        bsz = b["obs"].shape[0]
        q = q_values(params, b["obs"])
        nxt = jnp.concatenate([b["next_obs"], b["n_obs"]])  # both targets in one pass per net
        best = jnp.argmax(q_values(params, nxt), axis=1)
        boot = jnp.take_along_axis(q_values(target, nxt), best[:, None], axis=1)[:, 0]
        y = lax.stop_gradient(b["returns"] + b["discounts"] * boot)
        q_sa = jnp.take_along_axis(q, b["action"][:, None], axis=1)[:, 0]
        td1, tdn = q_sa - y[:bsz], q_sa - y[bsz:]
        margin = cfg.margin * (1.0 - jax.nn.one_hot(b["action"], n_actions, dtype=q.dtype))
        j_e = jnp.max(q + margin, axis=1) - q_sa
        per = huber(td1) + cfg.lambda_n * huber(tdn) + cfg.lambda_e * b["is_demo"] * j_e
        return jnp.mean(b["weights"] * per) + cfg.lambda_l2 * l2(params), jnp.abs(td1)

    return loss


class JaxBackend:
    """The interface of ``rlbnk_baselines.dqfd_numpy.NumpyBackend``: greedy, q_values, train_step."""

    def __init__(self, config, layout):
        jax = self.jax = import_jax()
        jnp = jax.numpy
        self.config, self.layout = config, layout
        d, h, n_act = layout.obs_dim, layout.hidden, layout.n_actions
        (s1, s2, s3), shapes = layout.slices, layout.shapes
        cfg = config
        mask = jnp.asarray(layout.weight_mask)

        def q_values(row, x):  # x (N, d) -> (N, A)
            m1, m2, m3 = (row[s].reshape(shape) for s, shape in zip((s1, s2, s3), shapes))
            z = jnp.tanh(x @ m1[:, :d].T + m1[:, d])
            z = jnp.tanh(z @ m2[:, :h].T + m2[:, h])
            return z @ m3[:, :h].T + m3[:, h]

        loss = dqfd_loss(jax, cfg, n_act, q_values, lambda theta: jnp.sum(mask * theta * theta))
        grad = jax.grad(loss, has_aux=True)

        def update(state, b):
            g, td_abs = grad(state["theta"], state["target"], b)
            t = state["t"] + 1
            m = state["m"] + (1 - 0.9) * (g - state["m"])
            v = 0.999 * state["v"] + (1 - 0.999) * g * g
            step = cfg.lr / (1 - 0.9 ** t)
            theta = state["theta"] - step * m / (jnp.sqrt(v) / jnp.sqrt(1 - 0.999 ** t) + cfg.adam_eps)
            updates = state["updates"] + 1
            target = jnp.where(updates % cfg.target_update == 0, theta, state["target"])
            return {"theta": theta, "target": target, "m": m, "v": v, "t": t, "updates": updates}, td_abs

        self._update = jax.jit(jax.vmap(update), donate_argnums=0)
        self._greedy = jax.jit(jax.vmap(lambda row, x: jnp.argmax(q_values(row, x[None])[0])))
        self._q = jax.jit(q_values)
        self.state, self._for = None, None  # the stack's state, (S, ...) arrays, made from the learner's

    def _state_of(self, nets) -> dict:
        jnp = self.jax.numpy
        return {"theta": jnp.asarray(nets.theta), "target": jnp.asarray(nets.target), "m": jnp.asarray(nets.adam_m),
                "v": jnp.asarray(nets.adam_v), "t": jnp.asarray(nets.adam_t.astype(np.int32)),
                "updates": jnp.asarray(nets.updates.astype(np.int32))}

    def greedy(self, nets, x: np.ndarray) -> np.ndarray:
        return np.asarray(self._greedy(nets.theta, np.asarray(x, dtype=np.float32)))

    def q_values(self, row: np.ndarray, x: np.ndarray) -> np.ndarray:
        return np.asarray(self._q(row, np.asarray(x, dtype=np.float32)))

    def train_step(self, nets, replay, sid, u, beta, report: bool = False) -> dict:
        idx, weights = replay.sample(sid, u, beta)
        b = replay.batch(sid, idx)
        batch = {"obs": b.obs, "next_obs": b.next_obs, "n_obs": b.n_obs, "action": b.action,
                 "returns": b.returns, "discounts": b.discounts, "is_demo": b.is_demo.astype(np.float32),
                 "weights": weights.astype(np.float32)}
        if self._for is not nets:  # a new stack (a smaller one once seeds have stopped: recompiles once)
            self.state, self._for = self._state_of(nets), nets
        self.state, td_abs = self._update(self.state, batch)
        td_abs = np.asarray(td_abs)
        replay.update_priorities(sid, idx, td_abs)
        for name, key in (("theta", "theta"), ("target", "target"), ("adam_m", "m"), ("adam_v", "v"),
                          ("adam_t", "t"), ("updates", "updates")):
            getattr(nets, name)[...] = np.asarray(self.state[key])
        return {"idx": idx, "weights": weights, "td_abs": td_abs}


@contextlib.contextmanager
def install():
    """While open, every DQfD learner built gets a :class:`JaxBackend` (whatever its config says)."""
    import rlbnk_baselines.dqfd as dqfd

    make = dqfd.make_backend
    dqfd.make_backend = lambda config, layout: JaxBackend(config, layout)
    try:
        yield
    finally:
        dqfd.make_backend = make
