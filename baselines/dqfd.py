"""DQfD (Hester et al., AAAI 2018), sized for CartPole-like tasks, as the RLBNK paper's baseline;
one learner trains a block of S independent seeds together.

Reads top to bottom: config, the loss pieces (pure functions), the stacked network storage, the
learner (acting, ``learn``, the update, persistence), one seed's greedy policy.

Loss, per sampled transition i with importance weight w_i (mean over the batch):
    J = w_i * [ H(Q(s,a) - y_1) + lambda_n * H(Q(s,a) - y_n) + lambda_e * demo_i * J_E ]
        + lambda_l2 * sum ||W||^2
- y_1 = r + disc1 * Q_target(s', argmax_a Q(s', a)): 1-step double-Q target (disc1 = 0 after a
  real terminal, gamma otherwise, so a time-limit truncation bootstraps from its next state).
- y_n = R_n + n_disc * Q_target(s_n, argmax_a Q(s_n, a)): the n-step (n = 10) double-Q target over
  the window that stops at the episode's end (see :mod:`baselines.replay`).
- J_E = max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E), l = margin (0.8) for a != a_E, 0 otherwise, on
  demonstration rows only. H is the Huber loss (delta 1), as in DQN/DQfD.
- L2: an explicit loss term lambda_l2 * (sum of squared entries of the three weight matrices,
  biases excluded), lambda_l2 = 1e-5, not optimiser weight decay.
- The importance weights scale all three per-sample terms (they correct the prioritized draw).
- New priorities are |y_1 - Q(s,a)| (the 1-step TD error, before the update) + eps_a or eps_d.

Pre-training (``pretrain``): ``pretrain_steps`` updates on the demonstrations alone (the agent part
of the replay is still empty), run at the start of the first ``learn`` unless called before; it is
part of the trial's wall time but not of its env steps. Afterwards one update every ``train_freq``
env steps, epsilon-greedy with epsilon = 0.01, the target network copied every ``target_update``
updates (pre-training updates included). beta goes linearly from beta0 (pre-training and the first
episode) to 1 at the last episode of ``learn``.

Seeds. ``DQfD(..., seeds=[s_0, ..., s_{S-1}])`` is S independent runs of that algorithm: seed i has
its own network (``torch.manual_seed(s_i)`` then :func:`baselines.mlp.mlp`, as a single run would
build it), target network, Adam moments and step count, ``np.random.default_rng(s_i)`` (the only
source of its draws, consumed in the same order every time: per env step one row of uniforms for
explore?, the random action and the batch's stratified replay draws, per pre-training update the
latter), prioritized replay (the demonstrations are shared data, their priorities are the seed's),
n-step windows, episode counter and beta. ``learn(venv, episodes)`` steps environment i for seed i
(``venv`` is a :mod:`baselines.vector_env` object); a seed that has run its episodes stops and the
others go on in a smaller stack. The work of the seeds is batched: every array has a leading seed
axis, products are stacked ``np.matmul`` calls (one BLAS call per seed's matrix, the same shapes
whatever the stack), everything else is elementwise or a reduction along a contiguous last axis,
and a Python loop over the seeds is left where numpy has no stacked form (``searchsorted``) or
picks its kernel from the whole call (``power``: see ``replay.importance_weights``). So a seed gets
the same bits whichever seeds share its block and however many are still running:
tests/test_dqfd.py checks seed 3's records, networks, Adam state and replay alone, in [0, 1, 2, 3]
and in [3, 7, 8, 9].

Speed. The update (forward, hand-written backward, Adam with torch's formula) runs in numpy on
float32 arrays: a torch autograd update costs ~1 ms here (torch's tanh kernel, the optimiser's
per-step overhead). tests/test_dqfd.py checks the gradient against torch autograd of the same loss
and the Adam step against ``torch.optim.Adam``. The networks are feature-major (activations
(S, h, N), one column per state) with the bias folded into each layer's matrix (see ``Layout``),
and the online and target nets run on the next states in one stacked pass. Measured on one core of
this project's 2-core machine (``taskset -c 0``, CartPole ``VectorCartPole``, best of 3-5 runs; the
single-seed version: ~2,900 env steps/s), env steps/s per core while every seed of the block runs:
S = 1: ~2,500, S = 5: ~5,500, S = 10: ~6,500, S = 20: ~7,600 (pre-training: ~3,700 / 7,000 / 7,800 /
8,300 seed-updates/s). The update bounds it, ~120 us per seed at S = 20: ~45 us of arithmetic
(~4 MFLOP of products at ~150 GFLOP/s, tanh on 41k activations at ~0.34 ns), ~20 us for the
prioritized draw (prefix sums, one ``searchsorted`` per seed), ~10 us Adam (13 passes over the
4,610 parameters), and priority updates, gathers and numpy's per-call overhead (~200 calls a step,
shared by the seeds). numpy's BLAS is held to one thread (``set_blas_threads``), as torch is.
``benchmarks/test_dqfd_reference.py`` times this update against the same update compiled by JAX.
Which bits a product gives depends on its shape (OpenBLAS), so the products keep their shapes: the
online and target passes on [s' | s_n] are one 128-column product each, not two of 64.

The replay (demonstrations included) is not part of ``state_dict``, as PPO's rollout is not.

``obs_scale`` (a :class:`baselines.obs_scale.ObsScale`, off by default) rescales every observation
before the Q-network sees it: acting, the replay (agent and demonstration transitions are stored
scaled) and the greedy policies, which take raw observations.
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Iterator, Sequence

import numpy as np
import torch

from baselines.configs import DQfDConfig  # noqa: F401 (re-exported: the learner's own config)
from baselines.mlp import mlp, set_torch_threads
from baselines.obs_scale import ObsScale
from baselines.records import EpisodeRecord
from baselines.replay import Batch, NStepBuffer, PrioritizedReplay, demo_transitions
from baselines.vector_env import as_vector


UNIFORM_CHUNK = 64  # rows of uniforms drawn per generator call (one call per seed per chunk)


# ----------------------------------------------------------------- loss pieces (numpy, any leading shape)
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
class Layout:
    """Where the parameters of an :func:`mlp` module sit in a flat float32 vector (``theta[i]`` of a
    stack): layer l as one (out, in + 1) row-major matrix [W_l | b_l], the bias as a last column.

    With a row of ones under every layer's input the bias is then part of the product (no separate
    broadcast add, ~4 us per 192 x 64 activation), and ``dz @ [h; 1]^T`` is the weight and bias
    gradient in one product. ``to_torch``/``from_torch`` convert a vector to and from torch's
    ``parameters_to_vector`` order (W1, b1, W2, b2, W3, b3), the order of ``state_dict``.
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: int):
        self.obs_dim, self.n_actions, self.hidden = obs_dim, n_actions, hidden
        self.shapes = [(hidden, obs_dim + 1), (hidden, hidden + 1), (n_actions, hidden + 1)]
        self.slices, offset, torch_order = [], 0, []
        for out, inp in self.shapes:
            self.slices.append(slice(offset, offset + out * inp))
            block = offset + np.arange(out * inp).reshape(out, inp)
            torch_order += [block[:, :-1].reshape(-1), block[:, -1]]  # W (out, in) row-major, then b
            offset += out * inp
        self.size = offset
        self._torch = np.concatenate(torch_order)  # ours[_torch] = torch's vector
        self.weight_mask = np.zeros(self.size, dtype=np.float32)  # weight entries, not biases (for L2)
        for mat in self.views(self.weight_mask[None]):
            mat[..., :-1] = 1.0

    def views(self, stack: np.ndarray) -> list[np.ndarray]:
        """[M1 (S, h, d+1), M2 (S, h, h+1), M3 (S, A, h+1)]: views of an (S, size) stack."""
        return [stack[:, s].reshape((len(stack),) + shape) for s, shape in zip(self.slices, self.shapes)]

    def to_torch(self, row: np.ndarray) -> np.ndarray:
        return np.asarray(row)[self._torch]

    def from_torch(self, vec: np.ndarray) -> np.ndarray:
        out = np.empty(self.size, dtype=np.float32)
        out[self._torch] = vec
        return out

    def row(self, module: torch.nn.Module) -> np.ndarray:
        return self.from_torch(torch.nn.utils.parameters_to_vector(module.parameters()).detach().numpy())

    def module(self, row: np.ndarray) -> torch.nn.Sequential:
        """A fresh :func:`mlp` holding a copy of the parameters ``row``."""
        net = mlp(self.obs_dim, self.n_actions, self.hidden)
        vec = torch.from_numpy(np.array(self.to_torch(row), dtype=np.float32))
        torch.nn.utils.vector_to_parameters(vec, net.parameters())
        return net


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


class Nets:
    """The network state of some seeds, stacked along the seed axis: parameters and target
    parameters (one (2, S, size) array, so that both nets run on the next states in one stacked
    product), Adam moments and step count, update count. ``take``/``put`` move seeds between a
    block's full stack and the working stack of the seeds still running."""

    ARRAYS = ("params", "adam_m", "adam_v", "adam_t", "updates")

    def __init__(self, layout: Layout, params: np.ndarray, adam_m: np.ndarray, adam_v: np.ndarray,
                 adam_t: np.ndarray, updates: np.ndarray):
        self.layout = layout
        # C order, so that the views below are views (params[:, rows] comes out in another order)
        self.params = np.ascontiguousarray(params)
        self.adam_m, self.adam_v, self.adam_t, self.updates = adam_m, adam_v, adam_t, updates
        self.theta, self.target = self.params  # views: (S, size) each
        self.n = n = len(self.theta)
        self.grad = np.zeros_like(self.theta)
        self.tmp = (np.empty_like(self.theta), np.empty_like(self.theta))  # scratch (gradient, Adam)
        # views made once: the arrays are only ever updated in place
        self.mats = layout.views(self.theta)
        self.target_mats = layout.views(self.target)
        both = layout.views(self.params.reshape(2 * n, -1))
        self.pair_mats = [m.reshape((2, n) + m.shape[1:]) for m in both]  # (2, S, out, in): online, target
        self.grads = layout.views(self.grad)

    def take(self, rows: np.ndarray) -> "Nets":
        return Nets(self.layout, self.params[:, rows], *(getattr(self, k)[rows] for k in self.ARRAYS[1:]))

    def put(self, rows: np.ndarray, other: "Nets") -> None:
        self.params[:, rows] = other.params
        for k in self.ARRAYS[1:]:
            getattr(self, k)[rows] = getattr(other, k)


def set_blas_threads() -> None:
    """One BLAS thread for numpy, as ``set_torch_threads`` does for torch.

    OpenBLAS threads the update's 64 x 65 by 65 x 128 products over the cores; with other trials on
    the machine its spinning threads cut throughput by up to 10x (measured for the single-seed
    version: ~200 instead of ~2000 env steps/s).
    """
    global _BLAS_LIMIT
    if _BLAS_LIMIT is None:
        from threadpoolctl import threadpool_limits

        _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")  # applied now, kept for the process


_BLAS_LIMIT = None


class _Uniforms:
    """Each seed's own stream of uniforms in rows of ``width``, drawn ``UNIFORM_CHUNK`` rows per
    generator call. The seeds asking are always the same or fewer (seeds only stop), all at the
    same row, so seed i's k-th row is the k-th ``width`` draws of its generator in any block."""

    def __init__(self, rngs: list[np.random.Generator], width: int):
        self.rngs, self.width = rngs, width
        self.buf = np.empty((len(rngs), UNIFORM_CHUNK, width))
        self.pos = UNIFORM_CHUNK

    def next(self, sid: np.ndarray) -> np.ndarray:
        if self.pos == UNIFORM_CHUNK:
            for i in range(len(self.rngs))[sid] if isinstance(sid, slice) else sid:
                self.buf[i] = self.rngs[i].random((UNIFORM_CHUNK, self.width))
            self.pos = 0
        self.pos += 1
        return self.buf[sid, self.pos - 1]  # a view when sid is slice(None): read before the next call


# ----------------------------------------------------------------- learner
class DQfD:
    """DQfD learner for a block of seeds; ``learn`` yields (seed index, :class:`EpisodeRecord`) per
    finished episode.

    ``demos``: any object with arrays obs, actions, rewards, next_obs, terminated, truncated
    (consecutive transitions of expert episodes, in order), or None for plain prioritized double DQN
    with n-step returns. ``obs_scale``: an optional fixed input scaling (raw observations in, as everywhere).
    """

    def __init__(self, obs_dim: int, n_actions: int, config: DQfDConfig | None = None,
                 seeds: Sequence[int] = (0,), demos=None, obs_scale: ObsScale | None = None):
        set_torch_threads()
        set_blas_threads()
        cfg = self.config = config or DQfDConfig()
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise ValueError("DQfD needs at least one seed")
        if obs_scale is not None and obs_scale.dim != obs_dim:
            raise ValueError(f"obs_scale has dimension {obs_scale.dim}, the observations {obs_dim}")
        self.obs_dim, self.n_actions, self.obs_scale = obs_dim, n_actions, obs_scale
        n = self.n_seeds = len(self.seeds)
        self.layout = Layout(obs_dim, n_actions, cfg.hidden)
        theta = np.zeros((n, self.layout.size), dtype=np.float32)
        for i, seed in enumerate(self.seeds):
            torch.manual_seed(seed)  # seed i's initial network is the one a single run of it builds
            theta[i] = self.layout.row(mlp(obs_dim, n_actions, cfg.hidden))
        self.nets = Nets(self.layout, np.stack([theta, theta]), np.zeros_like(theta), np.zeros_like(theta),
                         np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64))
        self.rngs = [np.random.default_rng(seed) for seed in self.seeds]
        self.pretrained = np.zeros(n, dtype=bool)
        if demos is not None and np.any(np.asarray(demos.actions) >= n_actions):
            raise ValueError("demonstration actions outside [0, n_actions)")
        if demos is not None and obs_scale is not None:  # the replay holds what the network sees
            demos = SimpleNamespace(obs=obs_scale(demos.obs), next_obs=obs_scale(demos.next_obs),
                                    actions=demos.actions, rewards=demos.rewards, terminated=demos.terminated,
                                    truncated=demos.truncated)
        demo_rows = demo_transitions(demos, cfg.n_step, cfg.gamma) if demos is not None else []
        self.replay = PrioritizedReplay(n, obs_dim, demo_rows, cfg.buffer_size, cfg.alpha, cfg.eps_a, cfg.eps_d,
                                        block=cfg.tree_block)
        self._margin = margin_table(n_actions, cfg.margin)
        self._l2 = (2.0 * cfg.lambda_l2) * self.layout.weight_mask  # d(L2)/d(theta) = this * theta
        self._bias_corr = np.zeros((0, 2), dtype=np.float32)
        self._positions = _Positions()

    # ----------------------------------------------------------------- acting
    def inputs(self, obs: np.ndarray) -> np.ndarray:
        """The network's float32 inputs for raw observations (any leading shape): ``obs_scale``'d, if set."""
        return np.asarray(obs, dtype=np.float32) if self.obs_scale is None else self.obs_scale(obs)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions, row i of raw obs (S, d) through seed i's network -> (S,)."""
        return self._greedy(self.nets, self.inputs(obs))

    def _greedy(self, nets: Nets, obs: np.ndarray) -> np.ndarray:
        return greedy(stacked_forward(nets.mats, with_ones(obs[:, :, None])))[:, 0]

    def policy(self, i: int) -> "GreedyPolicy":
        """Seed i's greedy policy (reads the live weights)."""
        if not 0 <= i < self.n_seeds:
            raise IndexError(f"seed index {i} outside [0, {self.n_seeds})")
        return GreedyPolicy(self, i)

    def epsilon(self, env_steps: int) -> float:
        """Exploration rate after ``env_steps`` steps of ``learn``."""
        cfg = self.config
        if cfg.epsilon_decay_steps > 0 and env_steps < cfg.epsilon_decay_steps:
            frac = env_steps / cfg.epsilon_decay_steps
            return cfg.epsilon_start + frac * (cfg.epsilon - cfg.epsilon_start)
        return cfg.epsilon

    def _beta(self, episode: np.ndarray, episodes: int) -> np.ndarray:
        """beta by each seed's own episode index: beta0 at its first episode, 1 at its last."""
        b0 = self.config.beta0
        return b0 + (1.0 - b0) * ((episode - 1) / (episodes - 1) if episodes > 1 else np.ones(len(episode)))

    # ----------------------------------------------------------------- learning loop
    def pretrain(self, steps: int | None = None) -> None:
        """``steps`` (default ``pretrain_steps``) updates on the demonstrations only, before
        interaction, for every seed not pre-trained yet (batched)."""
        steps = self.config.pretrain_steps if steps is None else steps
        sid = np.flatnonzero(~self.pretrained)
        if not len(sid):
            return
        if self.replay.agent_size[sid].any():
            raise RuntimeError("pre-training must come before any interaction")
        if self.replay.n_demo and steps > 0:
            nets = self.nets if len(sid) == self.n_seeds else self.nets.take(sid)
            uniforms = _Uniforms(self.rngs, self.config.batch_size)
            beta = np.full(len(sid), self.config.beta0)
            for _ in range(steps):
                self.train_step(nets, sid, uniforms.next(sid), beta)
            if nets is not self.nets:
                self.nets.put(sid, nets)
        self.pretrained[sid] = True

    def learn(self, venv, episodes: int) -> Iterator[tuple[int, EpisodeRecord]]:
        """Pre-train (once), then train every seed for ``episodes`` episodes in ``venv`` (environment i
        for seed i; first reset ``venv.reset(seeds)``; a gymnasium env when there is one seed).
        Yields (seed index, record) as episodes end, seeds in index order within a step."""
        cfg = self.config
        venv = as_vector(venv)
        n, n_act, bsz = self.n_seeds, self.n_actions, cfg.batch_size
        if venv.num_envs != n:
            raise ValueError(f"{venv.num_envs} environments for {n} seeds")
        start = time.perf_counter()
        self.pretrain()
        if episodes < 1:
            return
        replay = self.replay
        acc = NStepBuffer(n, cfg.n_step, cfg.gamma, self.obs_dim)
        uniforms = _Uniforms(self.rngs, 2 + bsz)  # per step: explore?, random action, the replay draw
        episode = np.ones(n, dtype=np.int64)
        env_steps = np.zeros(n, dtype=np.int64)
        length = np.zeros(n, dtype=np.int64)
        ret_true, ret_agent = np.zeros(n), np.zeros(n)
        beta = self._beta(episode, episodes)
        active = np.ones(n, dtype=bool)
        actions = np.zeros(n, dtype=np.int64)
        sid = np.arange(n)  # the running seeds; `nets` holds their rows (the full stack while all run)
        nets = self.nets
        obs = self.inputs(venv.reset(self.seeds))  # from here on obs and next_obs are network inputs
        t = 0  # env steps so far: the same for every running seed (they all started together)
        sel = slice(None)  # `sid` as an index: views instead of copies while every seed runs
        ready = False  # every running seed may update (stays so: its replay only grows)
        while True:
            u = uniforms.next(sel)
            o = obs[sel]
            act = self._greedy(nets, o)
            explore = u[:, 0] < self.epsilon(t)
            if explore.any():
                act = np.where(explore, np.minimum((u[:, 1] * n_act).astype(np.int64), n_act - 1), act)
            actions[sel] = act
            next_obs, reward, terminated, truncated, true = venv.step(actions, active)
            next_obs = self.inputs(next_obs)
            term, trunc = np.asarray(terminated[sel], dtype=bool), np.asarray(truncated[sel], dtype=bool)
            replay.add(*acc.push(sid, o, act, reward[sel], next_obs[sel], term, trunc))
            t += 1
            length[sel] += 1
            env_steps[sel] += 1
            ret_agent[sel] += reward[sel]
            ret_true[sel] += true[sel]
            if t % cfg.train_freq == 0:
                if not ready:
                    train = (replay.agent_added[sid] >= cfg.learning_starts) & (replay.size(sid) > 0)
                    ready = bool(train.all())
                if ready:
                    self.train_step(nets, sid, u[:, 2:], beta[sel])
                elif train.any():  # some seeds wait for learning_starts: update the others alone
                    rows = np.flatnonzero(train)
                    part = nets.take(rows)
                    self.train_step(part, sid[rows], u[rows, 2:], beta[sid[rows]])
                    nets.put(rows, part)
            obs = next_obs
            ended = term | trunc
            if not ended.any():
                continue
            done = np.zeros(n, dtype=bool)
            done[sel] = ended
            if nets is not self.nets:
                self.nets.put(sid, nets)  # whoever reads a yielded record sees the current networks
            wall = time.perf_counter() - start
            for i in np.flatnonzero(done):
                yield int(i), EpisodeRecord(episode=int(episode[i]), env_steps=int(env_steps[i]),
                                            length=int(length[i]), true_return=float(ret_true[i]),
                                            agent_return=float(ret_agent[i]), knowledge_share=0.0,
                                            wall_time=wall)
            episode[done] += 1
            length[done] = 0
            ret_true[done] = ret_agent[done] = 0.0
            beta[done] = self._beta(episode[done], episodes)
            finished = done & (episode > episodes)
            if finished.any():
                active &= ~finished
                sid = sel = np.flatnonzero(active)
                if not len(sid):
                    return
                nets = self.nets.take(sid)  # the still running seeds go on in a smaller stack
            if (done & active).any():
                obs = self.inputs(venv.reset_done(done & active))

    # ----------------------------------------------------------------- update
    def train_step(self, nets: Nets, sid: np.ndarray, u: np.ndarray, beta: np.ndarray) -> dict:
        """One prioritized update of each seed in ``sid`` (rows of ``nets``), from its uniforms
        ``u`` (S', B): sample, gradient, Adam, new priorities, target copy."""
        cfg = self.config
        idx, weights = self.replay.sample(sid, u, beta)
        batch = self.replay.batch(sid, idx)
        td_abs = self.loss_and_grad(nets, batch, weights)[1]
        if cfg.max_grad_norm > 0:
            norm = np.sqrt(np.square(nets.grad).sum(axis=1))  # per seed, along the contiguous last axis
            scale = np.where(norm > cfg.max_grad_norm, cfg.max_grad_norm / (norm + 1e-6), 1.0).astype(np.float32)
            nets.grad *= scale[:, None]
        self.adam_step(nets)
        self.replay.update_priorities(sid, idx, td_abs)
        nets.updates += 1
        sync = nets.updates % cfg.target_update == 0
        if sync.any():
            nets.target[sync] = nets.theta[sync]
        return {"idx": idx, "weights": weights, "td_abs": td_abs}

    def loss_and_grad(self, nets: Nets, batch: Batch, weights: np.ndarray,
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

    def adam_step(self, nets: Nets) -> None:
        """torch.optim.Adam's update (betas 0.9/0.999) of every seed, in place, each with its own step
        count; the same operations as the single-seed expression, in place into two scratch arrays."""
        cfg = self.config
        b1, b2 = 0.9, 0.999
        nets.adam_t += 1
        g, m, v = nets.grad, nets.adam_m, nets.adam_v
        tmp, tmp2 = nets.tmp
        np.subtract(g, m, out=tmp)
        tmp *= 1.0 - b1
        m += tmp  # m += (1 - b1) * (g - m)
        v *= b2
        np.multiply(g, 1.0 - b2, out=tmp)
        tmp *= g
        v += tmp  # v = b2 * v + (1 - b2) * g * g
        step, bc2_sqrt = self._bias_corrections(nets.adam_t)
        np.sqrt(v, out=tmp)
        tmp /= bc2_sqrt
        tmp += cfg.adam_eps  # sqrt(v) / sqrt(1 - b2**t) + eps
        np.multiply(m, step, out=tmp2)
        tmp2 /= tmp
        nets.theta -= tmp2  # theta -= lr / (1 - b1**t) * m / denom

    # ----------------------------------------------------------------- persistence
    def state_dict(self) -> list[dict]:
        """One dict per seed: its Q-network (a torch state dict), target, Adam state, counters."""
        out = []
        for i in range(self.n_seeds):
            nets = self.nets
            out.append({
                "q_net": self.layout.module(nets.theta[i]).state_dict(),
                # flat vectors in torch's parameters_to_vector order, as the single-seed version saved them
                "target": self.layout.to_torch(nets.target[i]),
                "adam_m": self.layout.to_torch(nets.adam_m[i]),
                "adam_v": self.layout.to_torch(nets.adam_v[i]),
                "adam_t": int(nets.adam_t[i]),
                "updates": int(nets.updates[i]),
                "pretrained": bool(self.pretrained[i]),
            })
        return out

    def load_state_dict(self, states: Sequence[dict]) -> None:
        if len(states) != self.n_seeds:
            raise ValueError(f"{len(states)} states for {self.n_seeds} seeds")
        for i, state in enumerate(states):
            net = mlp(self.obs_dim, self.n_actions, self.config.hidden)
            net.load_state_dict(state["q_net"])  # checks the shapes
            self.nets.theta[i] = self.layout.row(net)
            self.nets.target[i] = self.layout.from_torch(state["target"])
            self.nets.adam_m[i] = self.layout.from_torch(state["adam_m"])
            self.nets.adam_v[i] = self.layout.from_torch(state["adam_v"])
            self.nets.adam_t[i] = state["adam_t"]
            self.nets.updates[i] = state["updates"]
            self.pretrained[i] = state["pretrained"]


class GreedyPolicy:
    """One seed of a :class:`DQfD` block as a greedy policy: ``act(obs)``, ``act_batch(obs (N, d))`` and
    ``decide_batch``, on the seed's live weights."""

    def __init__(self, agent: DQfD, i: int):
        self.agent, self.i = agent, i

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations (N, d) -> (N, A), or (d,) -> (A,)."""
        x = self.agent.inputs(obs)
        nets = self.agent.nets
        mats = nets.layout.views(nets.theta[self.i: self.i + 1])  # a stack of one
        q = stacked_forward(mats, with_ones(np.atleast_2d(x).T[None]))[0].T
        return q if x.ndim == 2 else q[0]

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.argmax(self.q_values(np.atleast_2d(obs)), axis=1)

    def decide_batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(greedy actions, where a guide decided): the PPO policies' interface; DQfD has no guide."""
        actions = self.act_batch(obs)
        return actions, np.zeros(len(actions), dtype=bool)

    def act(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.q_values(obs)))

    __call__ = act

    def module(self) -> torch.nn.Sequential:
        """The seed's Q-network as a torch :func:`mlp` (a copy)."""
        return self.agent.layout.module(self.agent.nets.theta[self.i])
