"""DQfD's update and acting, compiled by numba: the default backend of :class:`rlbnk_baselines.dqfd.DQfD`.

The same algorithm as the numpy path of ``rlbnk_baselines/dqfd.py`` and ``rlbnk_baselines/replay.py`` (which stays
the readable reference: the tests check this module against it, and both against torch autograd and
``torch.optim.Adam``), in one compiled call per env step: for each seed, the prioritized stratified
draw from its replay, the gather of the batch, the forward passes, the hand-written backward, the
optional gradient clip, Adam, the new priorities and the target copy. numpy pays ~1 us per call and
~200 calls per step; here the step is one call, and its cost is the arithmetic.

- Products go to BLAS (``np.dot`` into preallocated outputs: numba calls SciPy's OpenBLAS ``sgemm``),
  everything else is loops over contiguous rows that LLVM vectorizes. The seeds are an outer loop:
  a seed's numbers come from its own rows by the same code whatever the block, so a seed gets the
  same bits in any block (tests/test_dqfd.py).
- ``tanh`` is the rational approximation XLA and Eigen use for float32 (odd degree-13 numerator over
  even degree-6 denominator, inputs clamped to +-7.905): within ~2.4e-7 of the exact value, and it
  vectorizes (a libm ``tanhf`` per element costs ~10x more). The backward uses 1 - tanh**2 of the
  same values.
- ``fastmath`` is held to ``contract`` (fused multiply-add), ``reassoc`` (vectorized sums) and
  ``nsz``: no approximate division or square root, and NaN and infinity keep their meaning.
- ``cache=True``: each function compiles once per machine (a few seconds) into numba's cache, next
  to this file or, where that is not writable, in the user's cache folder.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

JIT = dict(cache=True, nogil=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz"})

_F = np.float32
# float32 tanh: Eigen's / XLA's rational approximation (the coefficients of their generic_fast_tanh_float)
_CLAMP = _F(7.90531110763549805)
_A1, _A3, _A5, _A7 = _F(4.89352455891786e-03), _F(6.37261928875436e-04), _F(1.48572235717979e-05), _F(5.12229709037114e-08)
_A9, _A11, _A13 = _F(-8.60467152213735e-11), _F(2.00018790482477e-13), _F(-2.76076847742355e-16)
_B0, _B2, _B4, _B6 = _F(4.89352518554385e-03), _F(2.26843463243900e-03), _F(1.18534705686654e-04), _F(1.19825839466702e-06)


class Hyper(NamedTuple):
    """The scalars of an update (a numba-typed tuple; from :func:`hyper`)."""
    huber_delta: float
    lambda_n: float
    lambda_e: float
    lambda_l2: float
    margin: float
    max_grad_norm: float
    lr: float
    adam_eps: float
    alpha: float
    eps_a: float
    eps_d: float
    target_update: int


def hyper(cfg) -> Hyper:
    """:class:`Hyper` of a :class:`rlbnk_baselines.configs.DQfDConfig`."""
    return Hyper(float(cfg.huber_delta), float(cfg.lambda_n), float(cfg.lambda_e), float(cfg.lambda_l2),
                 float(cfg.margin), float(cfg.max_grad_norm), float(cfg.lr), float(cfg.adam_eps), float(cfg.alpha),
                 float(cfg.eps_a), float(cfg.eps_d), int(cfg.target_update))


# ----------------------------------------------------------------- network
@njit(inline="always", **JIT)
def tanh(x):
    x = _CLAMP if x > _CLAMP else x
    x = -_CLAMP if x < -_CLAMP else x
    x2 = x * x
    p = x2 * _A13 + _A11
    p = x2 * p + _A9
    p = x2 * p + _A7
    p = x2 * p + _A5
    p = x2 * p + _A3
    p = x2 * p + _A1
    p = x * p
    q = x2 * _B6 + _B4
    q = x2 * q + _B2
    q = x2 * q + _B0
    return p / q


@njit(**JIT)
def tanh_inplace(a):
    """tanh of every entry of a C-contiguous 2-D float32 array."""
    flat = a.reshape(a.size)
    for i in range(flat.size):
        flat[i] = tanh(flat[i])


@njit(**JIT)
def _mats(row, d, h, n_act):
    """[M1 (h, d+1), M2 (h, h+1), M3 (A, h+1)]: views of one flat parameter row (``dqfd.Layout``)."""
    e1 = h * (d + 1)
    e2 = e1 + h * (h + 1)
    return (row[:e1].reshape(h, d + 1), row[e1:e2].reshape(h, h + 1), row[e2:e2 + n_act * (h + 1)].reshape(n_act, h + 1))


@njit(**JIT)
def forward(row, x, h1, h2, q, d, h, n_act):
    """One network (a flat parameter row) on the columns of x (d+1, N), a last row of ones: fills h1 and
    h2 (h+1, N; their last rows must hold ones) and q (A, N)."""
    m1, m2, m3 = _mats(row, d, h, n_act)
    z1, z2 = h1[:h], h2[:h]
    np.dot(m1, x, z1)
    tanh_inplace(z1)
    np.dot(m2, h1, z2)
    tanh_inplace(z2)
    np.dot(m3, h2, q)


@njit(**JIT)
def _argmax_column(q, c):
    """argmax over the action axis of column c, the first action on ties (as np.argmax)."""
    best, k = q[0, c], 0
    for a in range(1, q.shape[0]):
        if q[a, c] > best:
            best, k = q[a, c], a
    return k


@njit(**JIT)
def act(theta, obs, d, h, n_act):
    """Greedy actions: row i of obs (S', d) through network row i of theta (S', P) -> (S',)."""
    n = obs.shape[0]
    out = np.empty(n, dtype=np.int64)
    x = np.ones((d + 1, 1), dtype=np.float32)
    h1 = np.ones((h + 1, 1), dtype=np.float32)
    h2 = np.ones((h + 1, 1), dtype=np.float32)
    q = np.empty((n_act, 1), dtype=np.float32)
    for i in range(n):
        for j in range(d):
            x[j, 0] = obs[i, j]
        forward(theta[i], x, h1, h2, q, d, h, n_act)
        out[i] = _argmax_column(q, 0)
    return out


# ----------------------------------------------------------------- loss and gradient of one seed
class Work(NamedTuple):
    """Scratch arrays of one seed's update, made once per learner (:func:`work`)."""
    x: np.ndarray  # (d+1, B): the states, a last row of ones
    nxt: np.ndarray  # (d+1, 2B): the next states, then the n-step states
    returns: np.ndarray  # (2B,) float32: reward, then the n-step return
    discounts: np.ndarray  # (2B,) float32: disc1, then n_disc
    action: np.ndarray  # (B,) int64
    is_demo: np.ndarray  # (B,) float32
    h1: np.ndarray  # (h+1, B), a last row of ones
    h1t: np.ndarray  # (B, h+1): h1 transposed (a product with a transposed operand is ~1.6x slower)
    h2: np.ndarray
    q: np.ndarray  # (A, B)
    g1: np.ndarray  # (h+1, 2B), a last row of ones
    g2: np.ndarray
    qn: np.ndarray  # (A, 2B): the online net on nxt
    qt: np.ndarray  # (A, 2B): the target net on nxt
    dq: np.ndarray  # (A, B)
    dz2: np.ndarray  # (h+1, B)
    dz1: np.ndarray  # (h+1, B)
    cum: np.ndarray  # (n_blocks,) float64: cumulative block sums
    idx: np.ndarray  # (B,) int64
    weights: np.ndarray  # (B,) float64
    td_abs: np.ndarray  # (B,) float32


def work(d: int, h: int, n_act: int, batch: int, n_blocks: int = 1, block: int = 1) -> Work:
    f = np.float32
    return Work(x=np.ones((d + 1, batch), f), nxt=np.ones((d + 1, 2 * batch), f), returns=np.zeros(2 * batch, f),
                discounts=np.zeros(2 * batch, f), action=np.zeros(batch, np.int64), is_demo=np.zeros(batch, f),
                h1=np.ones((h + 1, batch), f), h1t=np.ones((batch, h + 1), f), h2=np.ones((h + 1, batch), f), q=np.zeros((n_act, batch), f),
                g1=np.ones((h + 1, 2 * batch), f), g2=np.ones((h + 1, 2 * batch), f),
                qn=np.zeros((n_act, 2 * batch), f), qt=np.zeros((n_act, 2 * batch), f),
                dq=np.zeros((n_act, batch), f), dz2=np.zeros((h + 1, batch), f), dz1=np.zeros((h + 1, batch), f),
                cum=np.zeros(n_blocks), idx=np.zeros(batch, np.int64),
                weights=np.zeros(batch), td_abs=np.zeros(batch, f))


@njit(**JIT)
def loss_and_grad(theta, target, grad, weights, w, hp, d, h, n_act, with_loss):
    """The DQfD loss of one seed's batch (in ``w``: x, nxt, returns, discounts, action, is_demo) with
    importance weights (B,); writes the gradient into ``grad`` (P,) and |1-step TD| into ``w.td_abs``;
    returns the loss if ``with_loss`` (else 0)."""
    bsz = w.action.shape[0]
    x, h1, h2, q = w.x, w.h1, w.h2, w.q
    forward(theta, x, h1, h2, q, d, h, n_act)
    forward(theta, w.nxt, w.g1, w.g2, w.qn, d, h, n_act)
    forward(target, w.nxt, w.g1, w.g2, w.qt, d, h, n_act)
    delta, lam_n = _F(hp.huber_delta), _F(hp.lambda_n)
    dq = w.dq
    dq[:] = 0.0
    loss = 0.0
    for j in range(bsz):
        a = w.action[j]
        y1 = w.returns[j] + w.discounts[j] * w.qt[_argmax_column(w.qn, j), j]
        c = bsz + j
        yn = w.returns[c] + w.discounts[c] * w.qt[_argmax_column(w.qn, c), c]
        q_sa = q[a, j]
        td1, tdn = q_sa - y1, q_sa - yn
        # the margin's max: l(a_E, a) = margin off a_E, exactly 0 at a_E, the first action on ties
        a_max = 0
        best = q[0, j] + (_F(0.0) if a == 0 else _F(hp.margin))
        for b in range(1, n_act):
            v = q[b, j] + (_F(0.0) if b == a else _F(hp.margin))
            if v > best:
                a_max, best = b, v
        wj = _F(weights[j]) / _F(bsz)
        ge = wj * _F(hp.lambda_e) * w.is_demo[j]
        g = min(max(td1, -delta), delta) + lam_n * min(max(tdn, -delta), delta)
        dq[a, j] = wj * g - ge
        dq[a_max, j] += ge
        w.td_abs[j] = abs(td1)
        if with_loss:
            loss += wj * (_huber(td1, delta) + lam_n * _huber(tdn, delta)) + ge * (best - q_sa)
    # backward: [dW | db] = dz @ [h; 1]^T per layer
    m1, m2, m3 = _mats(theta, d, h, n_act)
    gm1, gm2, gm3 = _mats(grad, d, h, n_act)
    np.dot(dq, h2.T, gm3)
    dz2 = w.dz2
    np.dot(m3.T, dq, dz2)  # its last row (the bias input's) is not used
    _times_tanh_grad(dz2, h2, h)
    h1t = w.h1t
    for r in range(h):
        for c in range(bsz):
            h1t[c, r] = h1[r, c]
    np.dot(dz2[:h], h1t, gm2)
    dz1 = w.dz1
    np.dot(m2.T, dz2[:h], dz1)
    _times_tanh_grad(dz1, h1, h)
    np.dot(dz1[:h], x.T, gm1)
    l2 = _F(2.0 * hp.lambda_l2)
    sq = 0.0
    for m, gm in ((m1, gm1), (m2, gm2), (m3, gm3)):  # biases (each matrix's last column) excluded
        for r in range(m.shape[0]):
            for c in range(m.shape[1] - 1):
                gm[r, c] += l2 * m[r, c]
                if with_loss:
                    sq += float(m[r, c]) * float(m[r, c])
    return loss + hp.lambda_l2 * sq


@njit(inline="always", **JIT)
def _huber(x, delta):
    ax = abs(x)
    return 0.5 * x * x if ax <= delta else delta * (ax - 0.5 * delta)


@njit(**JIT)
def _times_tanh_grad(dz, hid, h):
    """dz[:h] *= 1 - hid[:h]**2 (d tanh / dz at the kept activations)."""
    for r in range(h):
        for c in range(dz.shape[1]):
            v = hid[r, c]
            dz[r, c] *= _F(1.0) - v * v


@njit(**JIT)
def clip(grad, max_norm):
    """Scales one seed's gradient to global norm ``max_norm`` where it is larger (0: off)."""
    if max_norm > 0:
        sq = 0.0
        for i in range(grad.size):
            sq += float(grad[i]) * float(grad[i])
        norm = np.sqrt(sq)
        if norm > max_norm:
            s = _F(max_norm / (norm + 1e-6))
            for i in range(grad.size):
                grad[i] *= s


@njit(**JIT)
def adam_seed(theta, grad, m, v, t, hp):
    """torch.optim.Adam's step (betas 0.9 / 0.999) of one seed at step count ``t`` (already
    incremented), in float32 as torch computes it."""
    step = _F(hp.lr / (1.0 - 0.9 ** t))  # Python-float bias corrections, as torch's scalar arithmetic
    bc2 = _F(np.sqrt(1.0 - 0.999 ** t))
    b1, b2, one_b2, eps = _F(1.0 - 0.9), _F(0.999), _F(1.0 - 0.999), _F(hp.adam_eps)
    for i in range(theta.size):
        g = grad[i]
        m[i] += (g - m[i]) * b1
        v[i] = v[i] * b2 + one_b2 * g * g
        theta[i] -= step * m[i] / (np.sqrt(v[i]) / bc2 + eps)


@njit(**JIT)
def adam(theta, grad, m, v, t, hp):
    """:func:`adam_seed` of every row (seed) of (S', P) arrays; their counts ``t`` (S',) are incremented."""
    for k in range(theta.shape[0]):
        t[k] += 1
        adam_seed(theta[k], grad[k], m[k], v[k], t[k], hp)


# ----------------------------------------------------------------- prioritized replay of one seed
@njit(**JIT)
def cumulative(block_sum, block, cum):
    """Cumulative block sums into ``cum``: prefix sums inside superblocks of ``block`` blocks, then each
    superblock's offset (the order of ``PrioritizedReplay.cumulative``, so a superblock's last entry
    is exactly the next one's offset)."""
    offset = 0.0
    for s in range(0, block_sum.size, block):
        run = 0.0
        for j in range(s, s + block):
            run += block_sum[j]
            cum[j] = run
        if s:
            for j in range(s, s + block):
                cum[j] += offset
        offset += run


@njit(**JIT)
def sample(leaf, block_sum, size, block, u, beta, w):
    """Stratified proportional draw of one seed (leaf (rows,), block_sum (n_blocks,), ``size`` filled
    rows) from its uniforms u (B,): rows into ``w.idx``, importance weights (N P(i))**-beta over
    their largest into ``w.weights``; as ``PrioritizedReplay.sample``."""
    cum = w.cum
    cumulative(block_sum, block, cum)
    n_draw = u.shape[0]
    total = cum[cum.size - 1]
    if not total > 0:
        raise ValueError("cannot sample from an empty replay")
    top = np.nextafter(total, 0.0)
    # first every draw's block (binary searches in the cached cumulative sums) and one load per cache
    # line of its leaves, independent of each other: the misses overlap instead of queuing
    touch = 0.0
    for j in range(n_draw):
        x = min((j + u[j]) * (total / n_draw), top)  # rounding must not pick a trailing empty block
        w.weights[j] = x
        b = np.searchsorted(cum, x, side="right")
        w.idx[j] = b
        for i in range(0, block, 8):
            touch += leaf[b * block + i]
    wmax = touch * 0.0
    for j in range(n_draw):
        x, b = w.weights[j], w.idx[j]
        # the first row of block b whose prefix sum exceeds x's offset inside the block; an offset at or
        # past the block's mass (rounding) takes the row where the prefix reaches its total, as the
        # numpy path's clamp to just below it does
        base = b * block
        rem = x - (cum[b] - block_sum[b])
        run, k, at_total = 0.0, -1, 0
        for i in range(block):
            nxt = run + leaf[base + i]
            if nxt > run:
                at_total = i
            run = nxt
            if run > rem:
                k = i
                break
        if k < 0:
            k = at_total
        i = min(base + k, size - 1)  # rows past the filled ones (p = 0) never, whatever the rounding
        w.idx[j] = i
        p = size * (leaf[i] / total)
        w.weights[j] = p ** -beta
        wmax = max(wmax, w.weights[j])
    for j in range(n_draw):
        w.weights[j] /= wmax


@njit(**JIT)
def gather(table, idx, d, w):
    """The sampled table rows (``replay.columns`` layout) into the feature-major batch of ``w``."""
    bsz = idx.shape[0]
    act_col, rew = 3 * d, 3 * d + 1
    touch = _F(0.0)  # first one load per row, independent of each other: the rows' cache misses overlap
    for j in range(bsz):
        touch += table[idx[j], 0] + table[idx[j], rew + 4]
    w.td_abs[0] = touch  # (kept, so the loads are not dropped; overwritten by the loss)
    for j in range(bsz):
        row = table[idx[j]]
        for f in range(d):
            w.x[f, j] = row[f]
            w.nxt[f, j] = row[d + f]
            w.nxt[f, bsz + j] = row[2 * d + f]
        w.action[j] = np.int64(row[act_col])
        w.returns[j] = row[rew]  # reward, n_return, disc1, n_disc
        w.returns[bsz + j] = row[rew + 1]
        w.discounts[j] = row[rew + 2]
        w.discounts[bsz + j] = row[rew + 3]
        w.is_demo[j] = row[rew + 4]


@njit(**JIT)
def set_priorities(priority, leaf, block_sum, max_priority, seed, idx, td_abs, n_demo, block, hp):
    """p = |delta| + eps_d (demonstration rows) or eps_a; leaves p**alpha; the touched blocks re-summed
    (in order, from their leaves); the seed's largest priority."""
    top = max_priority[seed]
    for j in range(idx.shape[0]):
        i = idx[j]
        p = float(td_abs[j]) + (hp.eps_d if i < n_demo else hp.eps_a)
        priority[i] = p
        leaf[i] = p ** hp.alpha
        top = max(top, p)
    max_priority[seed] = top
    for j in range(idx.shape[0]):
        b = idx[j] // block
        run = 0.0
        for i in range(b * block, (b + 1) * block):
            run += leaf[i]
        block_sum[b] = run


# ----------------------------------------------------------------- the fused step
@njit(**JIT)
def train(theta, target, grad, adam_m, adam_v, adam_t, updates, sid, table, leaf, block_sum, priority,
          max_priority, size, n_demo, block, u, beta, hp, d, h, n_act, w):
    """One prioritized update of each seed: row k of the nets' arrays is replay row ``sid[k]``; u (S', B)
    its uniforms, beta (S',). As ``DQfD.train_step`` on the numpy path."""
    for k in range(sid.shape[0]):
        r = sid[k]
        sample(leaf[r], block_sum[r], size[r], block, u[k], beta[k], w)
        gather(table[r], w.idx, d, w)
        loss_and_grad(theta[k], target[k], grad[k], w.weights, w, hp, d, h, n_act, False)
        clip(grad[k], hp.max_grad_norm)
        adam_t[k] += 1
        adam_seed(theta[k], grad[k], adam_m[k], adam_v[k], adam_t[k], hp)
        set_priorities(priority[r], leaf[r], block_sum[r], max_priority, r, w.idx, w.td_abs, n_demo, block, hp)
        updates[k] += 1
        if updates[k] % hp.target_update == 0:
            target[k, :] = theta[k]


@njit(**JIT)
def train_and_report(theta, target, grad, adam_m, adam_v, adam_t, updates, sid, table, leaf, block_sum, priority,
                     max_priority, size, n_demo, block, u, beta, hp, d, h, n_act, w, idx, weights, td_abs):
    """:func:`train`, also keeping each seed's rows, importance weights and |1-step TD| (S', B)."""
    for k in range(sid.shape[0]):
        train(theta[k:k + 1], target[k:k + 1], grad[k:k + 1], adam_m[k:k + 1], adam_v[k:k + 1], adam_t[k:k + 1],
              updates[k:k + 1], sid[k:k + 1], table, leaf, block_sum, priority, max_priority, size, n_demo, block,
              u[k:k + 1], beta[k:k + 1], hp, d, h, n_act, w)
        idx[k] = w.idx
        weights[k] = w.weights
        td_abs[k] = w.td_abs


@njit(**JIT)
def q_values(row, obs, d, h, n_act):
    """One network (a flat parameter row) on the states obs (N, d) -> Q (N, A)."""
    n = obs.shape[0]
    x = np.ones((d + 1, n), dtype=np.float32)
    for i in range(n):
        for j in range(d):
            x[j, i] = obs[i, j]
    h1 = np.ones((h + 1, n), dtype=np.float32)
    h2 = np.ones((h + 1, n), dtype=np.float32)
    q = np.empty((n_act, n), dtype=np.float32)
    forward(row, x, h1, h2, q, d, h, n_act)
    return q.T.copy()


# ----------------------------------------------------------------- the backend
class NumbaBackend:
    """The update, acting and Q values of :class:`rlbnk_baselines.dqfd.DQfD` through the kernels above; the
    same interface as :class:`rlbnk_baselines.dqfd_numpy.NumpyBackend`."""

    def __init__(self, config, layout):
        self.config, self.layout = config, layout
        self.hp = hyper(config)
        self._dims = (layout.obs_dim, layout.hidden, layout.n_actions)
        self._work: dict[tuple, Work] = {}

    def _work_for(self, batch: int, n_blocks: int = 1, block: int = 1) -> Work:
        key = (batch, n_blocks, block)
        if key not in self._work:
            self._work[key] = work(*self._dims, batch, n_blocks, block)
        return self._work[key]

    def greedy(self, nets, x: np.ndarray) -> np.ndarray:
        """Greedy actions, row i of network inputs x (S', d) through seed row i of ``nets`` -> (S',)."""
        return act(nets.theta, np.asarray(x, dtype=np.float32), *self._dims)

    def q_values(self, row: np.ndarray, x: np.ndarray) -> np.ndarray:
        """One seed's network (its parameter row) on network inputs x (N, d) -> (N, A)."""
        return q_values(row, np.asarray(x, dtype=np.float32), *self._dims)

    def train_step(self, nets, replay, sid, u: np.ndarray, beta: np.ndarray, report: bool = False) -> dict | None:
        """One prioritized update of each seed in ``sid`` (rows of ``nets``, rows ``sid`` of ``replay``),
        from its uniforms ``u`` (S', B); with ``report``, returns each seed's rows, weights and |TD|."""
        sid = np.asarray(sid, dtype=np.int64)
        bsz = u.shape[1]
        w = self._work_for(bsz, replay.n_blocks, replay.block)
        args = (nets.theta, nets.target, nets.grad, nets.adam_m, nets.adam_v, nets.adam_t, nets.updates, sid,
                replay.table, replay.leaf, replay.block_sum, replay.priority, replay.max_priority, replay.size(),
                replay.n_demo, replay.block, np.ascontiguousarray(u), np.asarray(beta, dtype=np.float64), self.hp,
                *self._dims, w)  # u contiguous: one compiled signature (learn passes a strided view)
        if not report:
            train(*args)
            return None
        out = {"idx": np.empty((len(sid), bsz), np.int64), "weights": np.empty((len(sid), bsz)),
               "td_abs": np.empty((len(sid), bsz), np.float32)}
        train_and_report(*args, out["idx"], out["weights"], out["td_abs"])
        return out

    def loss_and_grad(self, nets, batch, weights: np.ndarray, with_loss: bool = False):
        """The loss of each seed's :class:`rlbnk_baselines.replay.Batch` (gradients into ``nets.grad``):
        (per-seed loss if ``with_loss``, |1-step TD| (S', B))."""
        n_seeds, bsz = batch.action.shape
        w = self._work_for(bsz)
        loss, td = np.zeros(n_seeds), np.empty((n_seeds, bsz), np.float32)
        for k in range(n_seeds):
            w.x[:], w.nxt[:] = batch.inputs[k], batch.next_inputs[k]
            w.returns[:], w.discounts[:] = batch.returns[k], batch.discounts[k]
            w.action[:], w.is_demo[:] = batch.action[k], batch.is_demo[k]
            loss[k] = loss_and_grad(nets.theta[k], nets.target[k], nets.grad[k], np.asarray(weights[k], np.float64),
                                    w, self.hp, *self._dims, with_loss)
            td[k] = w.td_abs
        return (loss if with_loss else None), td

    def adam_step(self, nets) -> None:
        """torch.optim.Adam's step of every seed of ``nets``, each with its own step count."""
        adam(nets.theta, nets.grad, nets.adam_m, nets.adam_v, nets.adam_t, self.hp)


def warm_up() -> None:
    """Compile every kernel with the argument types the learner passes, or load them from numba's
    cache (about a second). A run calls it once in its driver before its workers start, so that they
    load the kernels instead of each compiling them at the same time (about 20 s of CPU each)."""
    from types import SimpleNamespace

    from rlbnk_baselines.configs import DQfDConfig
    from rlbnk_baselines.replay import PrioritizedReplay, row_width

    cfg, d, h, n_act, bsz = DQfDConfig(), 2, 4, 2, 4  # the sizes do not enter the types
    backend = NumbaBackend(cfg, SimpleNamespace(obs_dim=d, hidden=h, n_actions=n_act))
    size = h * (d + 1) + h * (h + 1) + n_act * (h + 1)
    f = np.float32
    nets = SimpleNamespace(theta=np.full((1, size), 0.1, f), target=np.full((1, size), 0.1, f),
                           grad=np.zeros((1, size), f), adam_m=np.zeros((1, size), f), adam_v=np.zeros((1, size), f),
                           adam_t=np.zeros(1, np.int64), updates=np.zeros(1, np.int64))
    replay = PrioritizedReplay(1, d, [], agent_capacity=8, alpha=cfg.alpha, eps_a=cfg.eps_a, eps_d=cfg.eps_d, block=4)
    replay.add(np.zeros(4, np.int64), np.ones((4, row_width(d)), f))
    backend.train_step(nets, replay, np.arange(1), np.full((1, bsz), 0.5), np.full(1, 0.6))
    backend.greedy(nets, np.zeros((1, d), f))
    backend.q_values(nets.theta[0], np.zeros((3, d), f))
