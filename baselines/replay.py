"""Replay for DQfD: n-step transitions, and proportional prioritized replay with a protected demo region.

Layout. One float32 table holds every transition as a row
``[obs | next_obs | n_obs | action, reward, n_return, disc1, n_disc, is_demo]``, so a batch is one
fancy-index gather (and both TD targets come out of one vectorised expression). Rows ``[0, n_demo)`` hold the demonstrations, written once and never
overwritten; rows ``[n_demo, n_demo + agent_capacity)`` are a ring buffer for the agent's own data.

Discounts are stored instead of done flags: ``disc1`` is gamma (0 after a real terminal) and
``n_disc`` is gamma**k for a k-step window that bootstraps from ``n_obs`` (0 when the window ends at a
real terminal). A time-limit truncation, or data that simply stops, bootstraps from the state it
stopped in. The learner's TD targets are then ``reward + disc1 * Q(next_obs)`` and
``n_return + n_disc * Q(n_obs)``.

Sampling is proportional (Schaul et al. 2016): P(i) = p_i**alpha / sum_k p_k**alpha with
p_i = |delta_i| + eps_i, eps_i = eps_d for demonstrations and eps_a for agent data (Hester et al.
2018); new transitions get the largest priority seen so far. The sampler is a two-level block sum
(blocks of ``block`` leaves): an update costs one gather of the touched blocks, a batch draw one
cumsum over the block sums plus one over the chosen blocks, ~50 us together for 50k rows and
batch 64 (a vectorised binary sum-tree measured ~130 us here). Draws are stratified (one uniform
draw in each of ``batch`` equal slices of the total mass). Importance weights
w_i = (N P(i))**-beta are normalised by the largest weight in the batch.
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


class NStepAccumulator:
    """Turns a stream of steps into n-step transitions, one episode at a time.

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
    obs: np.ndarray  # (B, d)
    next_obs: np.ndarray
    n_obs: np.ndarray
    action: np.ndarray  # (B,) int64
    reward: np.ndarray  # (B,) float32
    disc1: np.ndarray
    n_return: np.ndarray
    n_disc: np.ndarray
    is_demo: np.ndarray  # (B,) bool
    states: np.ndarray  # (3B, d): obs, next_obs, n_obs of each row interleaved (one forward pass)
    returns: np.ndarray  # (B, 2): reward, n_return
    discounts: np.ndarray  # (B, 2): disc1, n_disc


def importance_weights(probs: np.ndarray, n: int, beta: float) -> np.ndarray:
    """(n P(i))**-beta for the sampled probabilities, divided by the batch's largest weight."""
    w = (n * np.asarray(probs, dtype=np.float64)) ** (-beta)
    return w / w.max()


class PrioritizedReplay:
    """Demonstrations (protected, never evicted) followed by an agent ring buffer of ``agent_capacity``."""

    def __init__(self, obs_dim: int, demos: list[Transition], agent_capacity: int, alpha: float,
                 eps_a: float, eps_d: float, block: int = 32):
        if agent_capacity < 1 and not demos:
            raise ValueError("an empty replay: no demonstrations and agent_capacity < 1")
        if block < 1 or block & (block - 1):
            raise ValueError(f"block must be a power of two, got {block}")
        self.obs_dim = d = obs_dim
        self.alpha = float(alpha)
        self.eps_a, self.eps_d = float(eps_a), float(eps_d)
        self.n_demo = len(demos)
        self.agent_capacity = int(agent_capacity)
        self.capacity = self.n_demo + self.agent_capacity
        self.width = 3 * d + 6
        self.col = {"action": 3 * d, "reward": 3 * d + 1, "n_return": 3 * d + 2, "disc1": 3 * d + 3,
                        "n_disc": 3 * d + 4, "is_demo": 3 * d + 5}
        self.table = np.zeros((self.capacity, self.width), dtype=np.float32)
        self.block = block
        self._shift = block.bit_length() - 1
        n_blocks = -(-self.capacity // block)
        self._leaf = np.zeros(n_blocks * block)  # p**alpha per row, 0 for empty rows
        self._leaf2d = self._leaf.reshape(n_blocks, block)
        self._block_sum = np.zeros(n_blocks)
        self.priority = np.zeros(self.capacity)  # raw p = |delta| + eps (for inspection)
        self.eps = np.full(self.capacity, self.eps_a)
        self.eps[: self.n_demo] = self.eps_d
        self.max_priority = 1.0
        self.agent_size = 0  # agent rows filled
        self.agent_pos = 0  # next agent row to write, relative to n_demo
        self.agent_added = 0  # agent transitions ever added
        for i, t in enumerate(demos):
            self._write(i, t, demo=True)
        if demos:
            self._set(np.arange(self.n_demo), np.full(self.n_demo, self.max_priority))
        self._arange = {}

    def __len__(self) -> int:
        return self.n_demo + self.agent_size

    def _write(self, row: int, t: Transition, demo: bool) -> None:
        d = self.obs_dim
        r = self.table[row]
        r[:d] = t.obs
        r[d: 2 * d] = t.next_obs
        r[2 * d: 3 * d] = t.n_obs
        r[3 * d:] = (t.action, t.reward, t.n_return, t.disc1, t.n_disc, 1.0 if demo else 0.0)

    def add(self, t: Transition) -> int:
        """Store an agent transition with the largest priority so far; returns its row."""
        if self.agent_capacity < 1:
            raise ValueError("this replay holds no agent data (agent_capacity = 0)")
        row = self.n_demo + self.agent_pos
        self._write(row, t, demo=False)
        self._set(np.array([row]), np.array([self.max_priority]))
        self.agent_pos = (self.agent_pos + 1) % self.agent_capacity
        self.agent_size = min(self.agent_size + 1, self.agent_capacity)
        self.agent_added += 1
        return row

    def _set(self, idx: np.ndarray, priority: np.ndarray) -> None:
        self.priority[idx] = priority
        self._leaf[idx] = priority ** self.alpha
        blocks = idx >> self._shift
        self._block_sum[blocks] = self._leaf2d[blocks].sum(axis=1)

    def update_priorities(self, idx: np.ndarray, td_abs: np.ndarray) -> None:
        """p = |delta| + eps, with eps_d on demonstration rows and eps_a on agent rows."""
        idx = np.asarray(idx, dtype=np.int64)
        p = np.abs(np.asarray(td_abs, dtype=np.float64)) + self.eps[idx]
        self._set(idx, p)
        self.max_priority = max(self.max_priority, float(p.max()))

    @property
    def total(self) -> float:
        return float(self._block_sum.sum())

    def probabilities(self, idx: np.ndarray) -> np.ndarray:
        return self._leaf[idx] / self._block_sum.sum()

    def sample(self, batch: int, beta: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Row indices drawn proportionally to p**alpha (stratified), and their importance weights."""
        ar = self._arange.get(batch)
        if ar is None:
            ar = self._arange[batch] = np.arange(batch)
        cum = np.cumsum(self._block_sum)
        total = cum[-1]
        if not total > 0:
            raise ValueError("cannot sample from an empty replay")
        u = (ar + rng.random(batch)) * (total / batch)
        np.minimum(u, np.nextafter(total, 0.0), out=u)  # rounding must not pick a trailing empty block
        b = np.searchsorted(cum, u, side="right")  # first block whose cumulative mass exceeds u
        rows = self._leaf2d[b]
        within = rows.cumsum(axis=1)
        rem = u - (cum[b] - self._block_sum[b])
        np.minimum(rem, np.nextafter(within[:, -1], 0.0), out=rem)  # nor an empty row at a block's end
        j = (within <= rem[:, None]).sum(axis=1)
        idx = b * self.block + j
        probs = self._leaf[idx] / total
        return idx, importance_weights(probs, len(self), beta)

    def batch(self, idx: np.ndarray) -> Batch:
        d, c = self.obs_dim, self.col
        rows = self.table[idx]
        r = c["reward"]
        return Batch(
            obs=rows[:, :d], next_obs=rows[:, d: 2 * d], n_obs=rows[:, 2 * d: 3 * d],
            action=rows[:, c["action"]].astype(np.int64), reward=rows[:, r],
            disc1=rows[:, c["disc1"]], n_return=rows[:, c["n_return"]], n_disc=rows[:, c["n_disc"]],
            is_demo=rows[:, c["is_demo"]] > 0.5, states=rows[:, : 3 * d].reshape(3 * len(idx), d),
            returns=rows[:, r: r + 2], discounts=rows[:, r + 2: r + 4],
        )

    def is_demo(self, idx: np.ndarray) -> np.ndarray:
        return np.asarray(idx) < self.n_demo

    def state_dict(self) -> dict:
        return {k: getattr(self, k).copy() if isinstance(getattr(self, k), np.ndarray) else getattr(self, k)
                for k in ("table", "_leaf", "_block_sum", "priority", "max_priority", "agent_size",
                          "agent_pos", "agent_added")}

    def load_state_dict(self, state: dict) -> None:
        for k, v in state.items():
            cur = getattr(self, k)
            if isinstance(cur, np.ndarray):
                cur[...] = v
            else:
                setattr(self, k, v)
