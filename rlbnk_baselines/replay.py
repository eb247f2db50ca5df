"""Replay for DQfD: n-step transitions, and proportional prioritized replay with a protected demo region,
for S seeds at once (one replay per seed, stacked along a leading seed axis).

Layout. One float32 table per seed holds every transition as a row
``[obs | next_obs | n_obs | action, reward, n_return, disc1, n_disc, is_demo]``; the tables of a block
are one (S, rows, width) array, so a batch of every seed is one fancy-index gather (and both TD
targets come out of one vectorised expression). Rows ``[0, n_demo)`` hold the demonstrations (the
same data for every seed), written once and never overwritten; rows ``[n_demo, n_demo +
agent_capacity)`` are a ring buffer for the seed's own data.

Discounts are stored instead of done flags: ``disc1`` is gamma (0 after a real terminal) and
``n_disc`` is gamma**k for a k-step window that bootstraps from ``n_obs`` (0 when the window ends at a
real terminal). A time-limit truncation, or data that simply stops, bootstraps from the state it
stopped in. The learner's TD targets are then ``reward + disc1 * Q(next_obs)`` and
``n_return + n_disc * Q(n_obs)``.

Sampling is proportional (Schaul et al. 2016): P(i) = p_i**alpha / sum_k p_k**alpha with
p_i = |delta_i| + eps_i, eps_i = eps_d for demonstrations and eps_a for agent data (Hester et al.
2018); new transitions get the largest priority the seed has seen so far. The sampler is a
two-level block sum per seed (blocks of ``block`` leaves, the block sums an (S, n_blocks) array): an
update re-sums the touched blocks, a batch draw takes one prefix sum over the block sums and one
inside each chosen block, both as products with a triangular matrix of ones (see ``cumulative``).
Draws are stratified (one uniform in each of ``batch`` equal slices of the total mass); the
uniforms come from the caller (each seed's own generator). Importance weights
w_i = (N P(i))**-beta are normalised by the largest weight in the seed's batch.

Every method takes ``sid``, the seeds (sorted indices into the stack) it works on, so a learner
whose seeds finish at different times goes on with the others. Each seed's numbers come from its
own rows only, by operations whose result for one seed does not depend on how many seeds there are
(stacked products with one BLAS call per seed, elementwise operations, reductions along a
contiguous last axis, a Python loop over the seeds where numpy has no stacked form or picks its
kernel from the whole call), so a seed's replay is bit for bit the same whichever seeds share its
block.
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np


class Transition(NamedTuple):
    obs: np.ndarray
    action: int
    reward: float
    next_obs: np.ndarray
    disc1: float  # gamma, or 0 after a real terminal
    n_return: float  # sum_{i<k} gamma**i r_{t+i} over the k-step window
    n_obs: np.ndarray  # the state the window bootstraps from (next_obs of its last step)
    n_disc: float  # gamma**k, or 0 when the window ends at a real terminal


def row_width(obs_dim: int) -> int:
    return 3 * obs_dim + 6


def columns(obs_dim: int) -> dict[str, int]:
    """Positions of the scalar fields in a table row (after obs, next_obs, n_obs)."""
    d = 3 * obs_dim
    return {"action": d, "reward": d + 1, "n_return": d + 2, "disc1": d + 3, "n_disc": d + 4, "is_demo": d + 5}


def transition_rows(transitions: list[Transition], obs_dim: int, demo: bool = False) -> np.ndarray:
    """Transitions as table rows, (len, width) float32."""
    d = obs_dim
    out = np.zeros((len(transitions), row_width(d)), dtype=np.float32)
    for r, t in zip(out, transitions):
        r[:d], r[d: 2 * d], r[2 * d: 3 * d] = t.obs, t.next_obs, t.n_obs
        r[3 * d:] = (t.action, t.reward, t.n_return, t.disc1, t.n_disc, 1.0 if demo else 0.0)
    return out


class NStepAccumulator:
    """Turns a stream of steps into n-step transitions, one episode at a time (one seed; the reference
    for :class:`NStepBuffer`, and what turns the demonstrations into transitions).

    A step's n-step return is known once the ``n`` following steps (itself included) or the end of
    its episode are known; ``push`` returns the transitions that became complete. At a real terminal
    the window stops without bootstrap; at a truncation it bootstraps from the truncated step's
    next state. ``flush`` ends data that stops without a done flag (treated as a truncation).
    """

    def __init__(self, n: int, gamma: float):
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        self.n = n
        self.gamma = float(gamma)
        self.pending: deque = deque()  # (obs, action, reward, next_obs, terminated)

    def push(self, obs, action, reward, next_obs, terminated: bool, truncated: bool) -> list[Transition]:
        self.pending.append((obs, int(action), float(reward), next_obs, bool(terminated)))
        if terminated or truncated:
            return self._drain(bootstrap=not terminated)
        if len(self.pending) == self.n:
            return [self._pop(bootstrap=True)]
        return []

    def flush(self) -> list[Transition]:
        return self._drain(bootstrap=True)

    def _drain(self, bootstrap: bool) -> list[Transition]:
        out = []
        while self.pending:
            out.append(self._pop(bootstrap))
        return out

    def _pop(self, bootstrap: bool) -> Transition:
        """Complete the oldest pending step; its window is everything pending."""
        gamma = self.gamma
        ret, g = 0.0, 1.0
        for step in self.pending:
            ret += g * step[2]
            g *= gamma
        n_obs = self.pending[-1][3]
        obs, action, reward, next_obs, terminated = self.pending.popleft()
        return Transition(obs, action, reward, next_obs, 0.0 if terminated else gamma, ret, n_obs,
                          g if bootstrap else 0.0)


class NStepBuffer:
    """:class:`NStepAccumulator` for S seeds at once, over arrays; emits finished windows as table rows.

    Each seed keeps a ring of its ``n`` pending steps, already as table rows (the n-step fields are
    filled in when the window closes). Instead of summing a window when it is complete, every pending
    step keeps its running return and discount and each new reward is added to all of them: the same
    additions in the same order as ``NStepAccumulator._pop``, so the same float64 bits.
    """

    def __init__(self, n_seeds: int, n: int, gamma: float, obs_dim: int):
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        self.n_seeds, self.n, self.gamma, self.obs_dim = n_seeds, n, float(gamma), obs_dim
        self.col = columns(obs_dim)
        self.pending = np.zeros((n_seeds, n, row_width(obs_dim)), dtype=np.float32)
        self.ret = np.zeros((n_seeds, n))  # running sum_i gamma**i r_{t+i} of each pending step
        self.disc = np.ones((n_seeds, n))  # gamma**(steps in its window so far)
        self.head = np.zeros(n_seeds, dtype=np.int64)  # ring slot of the oldest pending step
        self.count = np.zeros(n_seeds, dtype=np.int64)  # pending steps

    def push(self, sid, obs, action, reward, next_obs, terminated, truncated) -> tuple[np.ndarray, np.ndarray]:
        """One step of each seed in ``sid`` (arrays with one row per seed). Returns (seed of each
        finished transition, its table row): grouped by seed in ``sid`` order, oldest first."""
        n, d, c = self.n, self.obs_dim, self.col
        sid = np.asarray(sid)
        k = len(sid)
        sel = slice(None) if k == self.n_seeds else sid  # views while every seed pushes
        reward = np.asarray(reward, dtype=np.float64)
        terminated = np.asarray(terminated, dtype=bool)
        head, count = self.head[sel], self.count[sel] + 1
        slot = (head + count - 1) % n
        new = np.empty((k, self.pending.shape[2]), dtype=np.float32)
        new[:, :d] = obs
        new[:, d: 2 * d] = next_obs
        new[:, c["action"]] = action
        new[:, c["reward"]] = reward
        new[:, c["disc1"]] = np.where(terminated, 0.0, self.gamma)
        new[:, c["is_demo"]] = 0.0
        self.pending[sid, slot] = new
        # the new reward joins the window of every pending step; the new step's own window starts at
        # 0.0 + 1.0 * r (free slots hold garbage that the next write resets: a slot is rewritten every
        # n pushes, so nothing grows or goes subnormal)
        ret, disc = self.ret[sel], self.disc[sel]
        ret += disc * reward[:, None]
        disc *= self.gamma
        ar = np.arange(k)
        ret[ar, slot] = 0.0 + reward
        disc[ar, slot] = self.gamma
        if k != self.n_seeds:
            self.ret[sid], self.disc[sid] = ret, disc
        done = terminated | np.asarray(truncated, dtype=bool)
        if not done.any() and (count == n).all():  # the usual step: every seed completes its oldest
            out = self.pending[sid, head]
            out[:, 2 * d: 3 * d] = next_obs
            out[:, c["n_return"]] = ret[ar, head]
            out[:, c["n_disc"]] = disc[ar, head]
            self.head[sel], self.count[sel] = (head + 1) % n, count - 1
            return sid, out
        m = np.where(done, count, count == n)  # transitions each seed completes now
        j = np.repeat(ar, m)  # which of the pushing seeds
        age = np.arange(len(j)) - np.repeat(m.cumsum() - m, m)  # 0 = the oldest pending step
        ring = (head[j] + age) % n
        out = self.pending[sid[j], ring]
        out[:, 2 * d: 3 * d] = np.asarray(next_obs)[j]  # every window ends at the newest step
        out[:, c["n_return"]] = ret[j, ring]
        out[:, c["n_disc"]] = np.where(terminated[j], 0.0, disc[j, ring])
        self.head[sel], self.count[sel] = (head + m) % n, count - m
        return sid[j], out


def demo_transitions(demos, n: int, gamma: float) -> list[Transition]:
    """n-step transitions of a demonstration set (consecutive steps of episodes, in order)."""
    acc = NStepAccumulator(n, gamma)
    out: list[Transition] = []
    for i in range(len(demos.actions)):
        out += acc.push(demos.obs[i], demos.actions[i], demos.rewards[i], demos.next_obs[i],
                        demos.terminated[i], demos.truncated[i])
    out += acc.flush()
    return out


class Batch(NamedTuple):
    """Sampled rows of S' seeds: every field has a leading (S', B) (seed, row) shape."""
    obs: np.ndarray  # (S', B, d)
    next_obs: np.ndarray
    n_obs: np.ndarray
    action: np.ndarray  # (S', B) int64
    reward: np.ndarray  # (S', B) float32
    disc1: np.ndarray
    n_return: np.ndarray
    n_disc: np.ndarray
    is_demo: np.ndarray  # (S', B) bool
    # the learner's feature-major network inputs: one column per state, a last row of ones (the bias input)
    inputs: np.ndarray  # (S', d+1, B): the obs
    next_inputs: np.ndarray  # (S', d+1, 2B): the B next_obs, then the B n_obs
    returns: np.ndarray  # (S', 2B): reward then n_return, matching next_inputs
    discounts: np.ndarray  # (S', 2B): disc1 then n_disc


def importance_weights(probs: np.ndarray, n, beta) -> np.ndarray:
    """(n P(i))**-beta for the sampled probabilities, divided by the batch's largest weight: one batch
    (B,) with numbers n and beta, or S' batches (S', B) with arrays n and beta of one value per batch.

    One power per batch, with a Python float exponent as a single run computes it: numpy picks the
    kernel from the exponent (``reciprocal`` for an exponent of -1 that is one value for the whole
    call, SVML ``pow`` otherwise, which differs in the last bit), so one stacked call would give a
    seed at beta = 1 other bits alone than next to seeds at other betas."""
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim == 1:
        w = (n * p) ** (-float(beta))
        return w / w.max()
    if (beta == beta[0]).all():  # the usual case (seeds in step): one call, the same scalar exponent as each seed's
        w = (np.asarray(n)[:, None] * p) ** (-float(beta[0]))
    else:
        w = np.empty_like(p)
        for k in range(len(p)):
            w[k] = (n[k] * p[k]) ** (-float(beta[k]))
    w /= w.max(axis=1, keepdims=True)
    return w


class PrioritizedReplay:
    """``n_seeds`` replays, each: the demonstrations (protected, never evicted) followed by an agent
    ring buffer of ``agent_capacity``. Arrays have a leading seed axis."""

    def __init__(self, n_seeds: int, obs_dim: int, demos: list[Transition], agent_capacity: int, alpha: float,
                 eps_a: float, eps_d: float, block: int = 32):
        if agent_capacity < 1 and not demos:
            raise ValueError("an empty replay: no demonstrations and agent_capacity < 1")
        if block < 1 or block & (block - 1):
            raise ValueError(f"block must be a power of two, got {block}")
        self.n_seeds, self.obs_dim = n_seeds, obs_dim
        self.alpha = float(alpha)
        self.eps_a, self.eps_d = float(eps_a), float(eps_d)
        self.n_demo = len(demos)
        self.agent_capacity = int(agent_capacity)
        self.capacity = self.n_demo + self.agent_capacity
        self.width = row_width(obs_dim)
        self.col = columns(obs_dim)
        self.block = block
        self._shift = block.bit_length() - 1
        # n_blocks a multiple of block (superblocks of block blocks, for ``cumulative``); every per-row
        # array has n_rows = n_blocks * block columns, so one flat index serves them all
        self.n_blocks = -(-self.capacity // block ** 2) * block
        self.n_rows = self.n_blocks * block
        self.table = np.zeros((n_seeds, self.n_rows, self.width), dtype=np.float32)
        self.leaf = np.zeros((n_seeds, self.n_rows))  # p**alpha per row, 0 for empty rows
        self.block_sum = np.zeros((n_seeds, self.n_blocks))
        self.priority = np.zeros((n_seeds, self.n_rows))  # raw p = |delta| + eps (for inspection)
        self.max_priority = np.ones(n_seeds)
        self.agent_size = np.zeros(n_seeds, dtype=np.int64)  # agent rows filled
        self.agent_pos = np.zeros(n_seeds, dtype=np.int64)  # next agent row to write, relative to n_demo
        self.agent_added = np.zeros(n_seeds, dtype=np.int64)  # agent transitions ever added
        self._table_rows = self.table.reshape(-1, self.width)
        self._leaf_blocks = self.leaf.reshape(-1, block)
        self._all = np.arange(n_seeds)
        self._upper = np.triu(np.ones((block, block)))  # column j sums leaves 0..j
        self._arange: dict[int, np.ndarray] = {}
        if demos:
            self.table[:, : self.n_demo] = transition_rows(demos, obs_dim, demo=True)
            rows = np.broadcast_to(np.arange(self.n_demo), (n_seeds, self.n_demo))
            self._set(self._all, rows, np.ones((n_seeds, self.n_demo)))

    def size(self, sid=None) -> np.ndarray:
        """Rows filled, per seed (demonstrations included)."""
        return self.n_demo + (self.agent_size if sid is None else self.agent_size[sid])

    def _flat(self, sid, idx) -> np.ndarray:
        """(seed, row) -> index into the flattened per-row arrays."""
        return (np.asarray(sid) * self.n_rows)[:, None] + idx

    def add(self, seed: np.ndarray, rows: np.ndarray) -> None:
        """Store agent transitions (table rows) with the seed's largest priority so far; ``seed`` gives
        each row's seed, rows of one seed together and in time order."""
        if not len(seed):
            return
        if self.agent_capacity < 1:
            raise ValueError("this replay holds no agent data (agent_capacity = 0)")
        counts = np.bincount(seed, minlength=self.n_seeds)
        if counts.max() == 1:  # the usual step: one row per seed
            rank = 0
        else:
            rank = np.arange(len(seed)) - (counts.cumsum() - counts)[seed]  # 0, 1, ... within each seed
        row = self.n_demo + (self.agent_pos[seed] + rank) % self.agent_capacity
        flat = seed * self.n_rows + row
        self._table_rows[flat] = rows  # a wrapped ring writes one row twice: the later one stays
        self._set_flat(flat, seed * self.n_blocks + (row >> self._shift), self.max_priority[seed])
        self.agent_pos = (self.agent_pos + counts) % self.agent_capacity
        self.agent_size = np.minimum(self.agent_size + counts, self.agent_capacity)
        self.agent_added += counts

    def _set(self, sid, idx: np.ndarray, priority: np.ndarray) -> None:
        sid = np.asarray(sid)
        self._set_flat(self._flat(sid, idx), (sid * self.n_blocks)[:, None] + (idx >> self._shift), priority)

    def _set_flat(self, flat, blocks, priority) -> None:
        self.priority.reshape(-1)[flat] = priority
        self.leaf.reshape(-1)[flat] = priority ** self.alpha
        # whole blocks re-summed (a running += would drift); each sum runs over one contiguous block
        self.block_sum.reshape(-1)[blocks] = self._leaf_blocks[blocks].sum(axis=-1)

    def update_priorities(self, sid, idx: np.ndarray, td_abs: np.ndarray) -> None:
        """p = |delta| + eps, with eps_d on demonstration rows and eps_a on agent rows; (S', B) arrays."""
        idx = np.asarray(idx, dtype=np.int64)
        p = np.abs(np.asarray(td_abs, dtype=np.float64)) + np.where(idx < self.n_demo, self.eps_d, self.eps_a)
        self._set(sid, idx, p)
        self.max_priority[sid] = np.maximum(self.max_priority[sid], p.max(axis=-1))

    def cumulative(self, sid=None) -> np.ndarray:
        """Cumulative block sums (S', n_blocks) of the seeds ``sid``, by superblocks of ``block`` blocks:
        prefix sums inside each superblock as one product with upper-triangular ones (the sequential
        sums, each entry accumulating its terms in order), then each superblock's offset, the running
        sum of the superblock totals. ~1.7x faster than ``np.cumsum`` over 1600 blocks, and still
        non-decreasing: a superblock's last entry is exactly the next superblock's offset."""
        bs = self.block_sum if sid is None else self.block_sum[sid]
        n, blk = len(bs), self.block
        cum = np.matmul(bs.reshape(n, -1, blk), self._upper)
        ends = cum[:, :, -1].cumsum(axis=1)
        cum[:, 1:] += ends[:, :-1, None]
        return cum.reshape(n, -1)

    def total(self, sid=None) -> np.ndarray:
        """Sum of p**alpha per seed (the total ``sample`` draws against)."""
        return self.cumulative(sid)[:, -1]

    def probabilities(self, seed: int, idx: np.ndarray) -> np.ndarray:
        return self.leaf[seed, idx] / self.total()[seed]

    def sample(self, sid, u: np.ndarray, beta) -> tuple[np.ndarray, np.ndarray]:
        """Rows drawn proportionally to p**alpha (stratified) for the seeds ``sid``, from their uniforms
        ``u`` (S', B) in [0, 1), and their importance weights with exponent ``beta`` (S',)."""
        sid = np.asarray(sid)
        n_draw = u.shape[1]
        ar = self._arange.get(n_draw)
        if ar is None:
            ar = self._arange[n_draw] = np.arange(n_draw)
        cum = self.cumulative(None if len(sid) == self.n_seeds else sid)  # sid: sorted, no repeats
        total = cum[:, -1:]
        if not (total > 0).all():
            raise ValueError("cannot sample from an empty replay")
        x = (ar + u) * (total / n_draw)
        np.minimum(x, np.nextafter(total, 0.0), out=x)  # rounding must not pick a trailing empty block
        b = np.empty(x.shape, dtype=np.int64)
        for k in range(len(sid)):  # no batched searchsorted; one call per seed
            b[k] = np.searchsorted(cum[k], x[k], side="right")  # first block whose cumulative mass exceeds x
        blocks = (sid * self.n_blocks)[:, None] + b
        # prefix sums inside the chosen blocks as one (B, block) @ upper-triangular-ones product per
        # seed: ~4x faster than cumsum over rows this short, and the same sequential sums (each entry
        # accumulates the leaves in order; a 0 coefficient adds nothing)
        within = np.matmul(self._leaf_blocks[blocks], self._upper)
        before = cum.reshape(-1)[(np.arange(len(sid)) * self.n_blocks)[:, None] + b]  # mass up to the block ...
        rem = x - (before - self.block_sum.reshape(-1)[blocks])  # ... less its own: x's offset inside it
        np.minimum(rem, np.nextafter(within[..., -1], 0.0), out=rem)  # nor an empty row at a block's end
        idx = b * self.block + np.argmax(within > rem[..., None], axis=-1)  # the first prefix above rem
        size = self.size(sid)[:, None]
        np.minimum(idx, size - 1, out=idx)  # rows past the filled ones (p = 0) never, whatever the rounding
        probs = self.leaf.reshape(-1)[self._flat(sid, idx)] / total
        return idx, importance_weights(probs, size[:, 0], np.asarray(beta, dtype=np.float64))

    def rows(self, sid, idx: np.ndarray) -> np.ndarray:
        """The table rows (S', B, width) of the sampled indices."""
        return self._table_rows[self._flat(sid, idx)]

    def batch(self, sid, idx: np.ndarray) -> Batch:
        d, c = self.obs_dim, self.col
        rows = self.rows(sid, idx)
        n_seeds, n_draw = idx.shape
        r = c["reward"]
        inputs = np.empty((n_seeds, d + 1, n_draw), dtype=np.float32)
        inputs[:, :d] = rows[..., :d].swapaxes(1, 2)
        inputs[:, d] = 1.0
        next_inputs = np.empty((n_seeds, d + 1, 2 * n_draw), dtype=np.float32)
        next_inputs[:, :d].reshape(n_seeds, d, 2, n_draw)[...] = (
            rows[..., d: 3 * d].reshape(n_seeds, n_draw, 2, d).transpose(0, 3, 2, 1))
        next_inputs[:, d] = 1.0
        scalars = np.ascontiguousarray(rows[..., r: r + 4].swapaxes(1, 2))  # reward, n_return, disc1, n_disc
        return Batch(
            obs=rows[..., :d], next_obs=rows[..., d: 2 * d], n_obs=rows[..., 2 * d: 3 * d],
            action=rows[..., c["action"]].astype(np.int64), reward=rows[..., r],
            disc1=rows[..., c["disc1"]], n_return=rows[..., c["n_return"]], n_disc=rows[..., c["n_disc"]],
            is_demo=idx < self.n_demo, inputs=inputs, next_inputs=next_inputs,
            returns=scalars[:, :2].reshape(n_seeds, 2 * n_draw),
            discounts=scalars[:, 2:].reshape(n_seeds, 2 * n_draw),
        )

    def is_demo(self, idx: np.ndarray) -> np.ndarray:
        return np.asarray(idx) < self.n_demo

    def state_dict(self) -> dict:
        return {k: getattr(self, k).copy() for k in ("table", "leaf", "block_sum", "priority", "max_priority",
                                                      "agent_size", "agent_pos", "agent_added")}

    def load_state_dict(self, state: dict) -> None:
        for k, v in state.items():
            getattr(self, k)[...] = v
