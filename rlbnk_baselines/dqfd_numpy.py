"""DQfD's update in numpy: the readable reference of the learner's arithmetic, and its ``backend =
"numpy"`` (no compiler needed; about half the speed of ``rlbnk_baselines.dqfd_numba``).

Feature-major: activations (S, h, N), one column per state, the bias folded into each layer's matrix
(``dqfd.Layout``), the online and target nets run on the next states in one stacked pass. Every array
has a leading seed axis; products are stacked ``np.matmul`` calls (one BLAS call per seed's matrix,
the same shapes whatever the stack), everything else is elementwise or a reduction along a
contiguous last axis, so a seed gets the same bits whichever seeds share its block. Which bits a
product gives depends on its shape (OpenBLAS), so the products keep their shapes: the online and
target passes on [s' | s_n] are one 128-column product each, not two of 64.

tests/test_dqfd.py checks the gradient against torch autograd of the same loss and the Adam step
against ``torch.optim.Adam``, and ``rlbnk_baselines.dqfd_numba`` against this module.
"""

from __future__ import annotations

import math

import numpy as np

from rlbnk_baselines.adam import adam_step
from rlbnk_baselines.configs import DQfDConfig
from rlbnk_baselines.replay import Batch, PrioritizedReplay


# ----------------------------------------------------------------- loss pieces (any leading shape)
def margin_table(n_actions: int, margin: float, dtype=np.float32) -> np.ndarray:
    """l(a_E, a) as a matrix: row a_E holds ``margin`` everywhere but at a_E (exactly 0 there, so
    Q + l keeps Q(s, a_E) bit for bit)."""
    table = np.full((n_actions, n_actions), margin, dtype=dtype)
    np.fill_diagonal(table, 0.0)
    return table


def margin_loss(q: np.ndarray, expert_action: np.ndarray, margin: float) -> np.ndarray:
    """J_E per row: max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E), l = margin for a != a_E, else 0."""
    q = np.asarray(q)
    a = np.asarray(expert_action)
    aug = q + margin_table(q.shape[-1], margin, q.dtype)[a]
    return aug.max(axis=-1) - np.take_along_axis(q, a[..., None], -1)[..., 0]


def double_q_target(q_online_next: np.ndarray, q_target_next: np.ndarray, reward: np.ndarray,
                    discount: np.ndarray) -> np.ndarray:
    """reward + discount * Q_target(s', argmax_a Q_online(s', a))."""
    a = np.argmax(q_online_next, axis=-1)
    return reward + discount * np.take_along_axis(q_target_next, a[..., None], -1)[..., 0]


def tanh_grad(h: np.ndarray) -> np.ndarray:
    """1 - h**2 for h = tanh(z): d tanh / dz."""
    out = np.multiply(h, h)
    return np.subtract(1.0, out, out=out)


def huber(x: np.ndarray, delta: float) -> np.ndarray:
    ax = np.abs(x)
    return np.where(ax <= delta, 0.5 * x * x, delta * (ax - 0.5 * delta))


# ----------------------------------------------------------------- network storage


def with_ones(x: np.ndarray) -> np.ndarray:
    """Feature-major inputs (S, d, N) with a row of ones appended -> (S, d+1, N) (the bias input)."""
    out = np.empty((x.shape[0], x.shape[1] + 1, x.shape[2]), dtype=np.float32)
    out[:, :-1] = x
    out[:, -1] = 1.0
    return out


def stacked_forward(mats: list[np.ndarray], x: np.ndarray, keep: bool = False):
    """Network k on the columns of x[k]: feature-major (..., d+1, N) inputs with a last row of ones,
    matrices (..., out, in + 1) (the inputs broadcast against them: (2, S) stacks of online and target
    nets on (S, d+1, N) inputs) -> Q (..., A, N); ``keep`` also returns both hidden activations (..., h+1, N),
    ones row included, for the backward pass.

    Feature-major because OpenBLAS is fastest here on ``M @ X`` with both operands as stored (measured
    ~1.5x faster than ``X @ W.T`` for the 64 x 64 layer)."""
    m1, m2, m3 = mats
    hidden = m1.shape[-2]
    shape = m1.shape[:-2] + (hidden + 1, x.shape[-1])  # the matrices carry every leading axis
    h1 = np.empty(shape, dtype=np.float32)
    h2 = np.empty_like(h1)
    h1[..., hidden, :] = h2[..., hidden, :] = 1.0
    z1, z2 = h1[..., :hidden, :], h2[..., :hidden, :]  # each net's block is contiguous: one tanh loop per net
    np.matmul(m1, x, out=z1)
    np.tanh(z1, out=z1)
    np.matmul(m2, h1, out=z2)
    np.tanh(z2, out=z2)
    q = np.matmul(m3, h2)
    return (q, h1, h2) if keep else q


def greedy(q: np.ndarray) -> np.ndarray:
    """argmax over the action axis of (..., A, N) Q values, the first action on ties (as np.argmax),
    by comparisons: ``np.argmax(q, axis=-2)`` over so short a middle axis costs ~10 us a call."""
    if q.shape[-2] == 2:
        return (q[..., 1, :] > q[..., 0, :]).astype(np.int64)
    best, idx = q[..., 0, :], np.zeros(q.shape[:-2] + q.shape[-1:], dtype=np.int64)
    for j in range(1, q.shape[-2]):
        better = q[..., j, :] > best
        idx[better] = j
        best = np.where(better, q[..., j, :], best)
    return idx


class _Positions:
    """Flat positions of the entries arr[s, a[s, j], j] (j < cols) of a C-contiguous (S, A, N) array,
    cheaper than ``take_along_axis``; the (seed, column) part is cached per shape."""

    def __init__(self):
        self._base: dict[tuple, np.ndarray] = {}

    def __call__(self, shape: tuple, a: np.ndarray) -> np.ndarray:
        n_seeds, n_act, n_col = shape
        key = (n_seeds, n_act, n_col, a.shape[1])
        base = self._base.get(key)
        if base is None:
            base = self._base[key] = np.arange(n_seeds)[:, None] * (n_act * n_col) + np.arange(a.shape[1])
        return base + a * n_col


# ----------------------------------------------------------------- the backend
class NumpyBackend:
    """The update, acting and Q values of :class:`rlbnk_baselines.dqfd.DQfD` in numpy; ``nets`` is always a
    ``dqfd.Nets`` (a stack of seeds' parameters, moments and counts)."""

    def __init__(self, config: DQfDConfig, layout):  # layout: a dqfd.Layout (no import: dqfd imports this module)
        self.config, self.layout, self.n_actions = config, layout, layout.n_actions
        self._margin = margin_table(layout.n_actions, config.margin)
        self._l2 = (2.0 * config.lambda_l2) * layout.weight_mask  # d(L2)/d(theta) = this * theta
        self._bias_corr = np.zeros((0, 2), dtype=np.float32)
        self._positions = _Positions()

    def greedy(self, nets, x: np.ndarray) -> np.ndarray:
        """Greedy actions, row i of network inputs x (S', d) through seed row i of ``nets`` -> (S',)."""
        return greedy(stacked_forward(nets.mats, with_ones(x[:, :, None])))[:, 0]

    def q_values(self, row: np.ndarray, x: np.ndarray) -> np.ndarray:
        """One seed's network (its parameter row) on network inputs x (N, d) -> (N, A)."""
        return stacked_forward(self.layout.views(row[None]), with_ones(x.T[None]))[0].T

    def train_step(self, nets, replay: PrioritizedReplay, sid: np.ndarray, u: np.ndarray,
                   beta: np.ndarray, report: bool = False) -> dict:
        """One prioritized update of each seed in ``sid`` (rows of ``nets``, rows ``sid`` of ``replay``),
        from its uniforms ``u`` (S', B): sample, gradient, Adam, new priorities, target copy. Returns
        each seed's sampled rows, importance weights and |1-step TD| (``report`` is for the interface:
        they cost nothing to keep here)."""
        cfg = self.config
        idx, weights = replay.sample(sid, u, beta)
        batch = replay.batch(sid, idx)
        td_abs = self.loss_and_grad(nets, batch, weights)[1]
        if cfg.max_grad_norm > 0:
            norm = np.sqrt(np.square(nets.grad).sum(axis=1))  # per seed, along the contiguous last axis
            scale = np.where(norm > cfg.max_grad_norm, cfg.max_grad_norm / (norm + 1e-6), 1.0).astype(np.float32)
            nets.grad *= scale[:, None]
        self.adam_step(nets)
        replay.update_priorities(sid, idx, td_abs)
        nets.updates += 1
        sync = nets.updates % cfg.target_update == 0
        if sync.any():
            nets.target[sync] = nets.theta[sync]
        return {"idx": idx, "weights": weights, "td_abs": td_abs}

    def loss_and_grad(self, nets, batch: Batch, weights: np.ndarray,
                      with_loss: bool = False) -> tuple[np.ndarray | None, np.ndarray]:
        """The DQfD loss of each seed's batch; writes the gradients into ``nets.grad``; returns
        (per-seed loss if ``with_loss``, |1-step TD| (S', B)). Feature-major: Q values are (S', A, N)."""
        cfg = self.config
        n_seeds, bsz = batch.action.shape
        a = batch.action
        pos = self._positions
        # online net on s (kept for the backward pass) and on [s' | s_n], the target net on [s' | s_n]
        x = batch.inputs
        q, h1, h2 = stacked_forward(nets.mats, x, keep=True)
        q_next, q_tgt = stacked_forward(nets.pair_mats, batch.next_inputs)
        # both double-Q targets at once: the first B columns the 1-step ones, the last B the n-step ones
        y = batch.returns + batch.discounts * q_tgt.reshape(-1)[pos(q_tgt.shape, greedy(q_next))]
        q_sa = q.reshape(-1)[pos(q.shape, a)]
        td1, tdn = q_sa - y[:, :bsz], q_sa - y[:, bsz:]
        aug = q + self._margin[a].swapaxes(1, 2)  # l(a_E, a) is 0 at a_E: Q(s, a_E) stays exact
        a_max = greedy(aug)
        w = weights.astype(np.float32) / bsz
        delta = cfg.huber_delta
        ge = w * cfg.lambda_e * batch.is_demo
        loss = None
        if with_loss:  # reductions along the last axis only
            j_e = aug.max(axis=1) - q_sa
            per = huber(td1, delta) + cfg.lambda_n * huber(tdn, delta)
            l2 = (nets.theta * self.layout.weight_mask * nets.theta).sum(axis=1)
            loss = (w * per).sum(axis=1) + (ge * j_e).sum(axis=1) + cfg.lambda_l2 * l2
        # dL/dQ(s, .): one entry per column for the TD terms, one more for the margin's max, so plain
        # fancy-index writes are exact
        dq = np.zeros((n_seeds, self.n_actions, bsz), dtype=np.float32)
        flat = dq.reshape(-1)
        huber_grad = np.minimum(np.maximum(td1, -delta), delta)  # dH/dtd (np.clip's wrapper costs more)
        huber_grad += cfg.lambda_n * np.minimum(np.maximum(tdn, -delta), delta)
        flat[pos(dq.shape, a)] = w * huber_grad - ge
        flat[pos(dq.shape, a_max)] += ge
        # backward: [dW | db] = dz @ [h; 1]^T, one product per layer
        hid = h1.shape[1] - 1
        g1, g2, g3 = nets.grads
        _, m2, m3 = nets.mats
        np.matmul(dq, h2.swapaxes(1, 2), out=g3)
        dz2 = np.matmul(m3[:, :, :hid].swapaxes(1, 2), dq)
        dz2 *= tanh_grad(h2[:, :hid])
        np.matmul(dz2, np.ascontiguousarray(h1.swapaxes(1, 2)), out=g2)  # copy: ~2x faster product
        dz1 = np.matmul(m2[:, :, :hid].swapaxes(1, 2), dz2)
        dz1 *= tanh_grad(h1[:, :hid])
        np.matmul(dz1, x.swapaxes(1, 2), out=g1)
        tmp = nets.tmp[0]
        np.multiply(self._l2, nets.theta, out=tmp)
        nets.grad += tmp
        return loss, np.abs(td1)

    def _bias_corrections(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lr / (1 - b1**t), sqrt(1 - b2**t)) as float32, from a table filled with Python floats
        (what a single run's scalar arithmetic gives) and grown when t passes its end."""
        if t.max() >= len(self._bias_corr):  # (rare: the table doubles)
            cfg, size = self.config, max(2 * len(self._bias_corr), int(t.max()) + 1, 1024)
            self._bias_corr = np.array([(cfg.lr / (1.0 - 0.9 ** k) if k else 0.0, math.sqrt(1.0 - 0.999 ** k))
                                        for k in range(size)], dtype=np.float32)
        return self._bias_corr[t, 0][:, None], self._bias_corr[t, 1][:, None]

    def adam_step(self, nets) -> None:
        """torch.optim.Adam's update (betas 0.9/0.999) of every seed, in place, each with its own step
        count; the same operations as the single-seed expression, in place into two scratch arrays."""
        nets.adam_t += 1
        step, bc2_sqrt = self._bias_corrections(nets.adam_t)
        adam_step(nets.theta, nets.grad, nets.adam_m, nets.adam_v, step, bc2_sqrt, self.config.adam_eps, 0.9, 0.999,
                  nets.tmp)
