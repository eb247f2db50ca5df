"""DQfD (Hester et al., AAAI 2018), sized for CartPole-like tasks, as the RLBNK paper's baseline.

Reads top to bottom: config, the loss pieces (pure functions), the learner (acting, ``learn``,
the update, persistence).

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

Speed. On this project's CPUs torch's tanh kernel (~3 ns per element, unvectorised) and the
optimiser's per-step overhead (~120 us) made one torch autograd update cost ~1 ms, i.e. under 1000
env steps/s with one update per step. The network is still ``baselines.mlp.mlp`` (a torch module,
so ``state_dict`` and evaluation code see an ordinary Q-network), but its parameters live in one
flat float32 buffer shared with numpy, and the update (forward, hand-written backward, Adam with
torch's formula) runs in numpy on that buffer: ~0.26 ms per update with sampling and priorities,
~2700-3000 env steps/s with one update per step. tests/test_dqfd.py checks the gradient against
torch autograd of the same loss and the Adam step against ``torch.optim.Adam``. Acting reads the
live weights, so the acting copy is always the current network. numpy's BLAS is held to one
thread (``set_blas_threads``), as torch is.

The replay (demonstrations included) is not part of ``state_dict``, as PPO's rollout is not.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Iterator

import gymnasium as gym
import numpy as np
import torch

from baselines.mlp import forward, mlp, set_torch_threads
from baselines.records import EpisodeRecord, true_reward
from baselines.replay import Batch, NStepAccumulator, PrioritizedReplay, demo_transitions


@dataclass
class DQfDConfig:
    # --- the DQfD paper's values
    n_step: int = 10  # Hester et al.: n = 10
    lambda_n: float = 1.0  # weight of the n-step TD loss (paper)
    lambda_e: float = 1.0  # weight of the large-margin loss (paper)
    lambda_l2: float = 1e-5  # L2 on the weight matrices, explicit loss term (paper)
    margin: float = 0.8  # l(a_E, a) for a != a_E (paper)
    alpha: float = 0.4  # prioritization exponent (paper)
    beta0: float = 0.6  # initial importance-sampling exponent, annealed linearly to 1 (paper)
    eps_a: float = 0.001  # priority bonus of agent transitions (paper)
    eps_d: float = 1.0  # priority bonus of demonstration transitions (paper)
    epsilon: float = 0.01  # exploration after pre-training (paper)
    # --- choices the paper leaves open at CartPole scale
    gamma: float = 0.99  # the paper's discount; CartPole-v1 episodes last up to 500 steps
    hidden: int = 64  # RLBNK: every network is 2x64 (Tanh)
    lr: float = 1e-3  # Adam step for a 2x64 MLP on CartPole (the paper's 6.25e-5 is for Atari convnets)
    adam_eps: float = 1e-8  # torch's default (the Atari 0.01/32 goes with the Atari lr)
    batch_size: int = 64  # a common size for low-dimensional tasks; Atari used 32
    buffer_size: int = 50_000  # agent part only (demos are extra): ~100+ CartPole episodes of agent data
    pretrain_steps: int = 2_000  # ~64 passes over 2000 demo pairs at batch 64: the greedy net imitates well by then
    target_update: int = 500  # updates between target copies: ~1-2 CartPole episodes late in training
    train_freq: int = 1  # env steps per gradient update (DQfD: one update per step)
    learning_starts: int = 0  # demos fill the replay, so updates can go on from the first step
    huber_delta: float = 1.0  # DQN's Huber loss on both TD terms
    max_grad_norm: float = 0.0  # global gradient-norm clip; 0 = off (DQfD does not clip, Huber bounds the TD gradient)
    epsilon_start: float = 0.01  # optional linear decay from epsilon_start to epsilon ...
    epsilon_decay_steps: int = 0  # ... over this many env steps; 0 = off: pre-training already gives a good greedy policy
    tree_block: int = 32  # leaves per block of the two-level sum structure (fastest measured for ~50k rows)

    def __post_init__(self) -> None:
        if self.n_step < 1 or self.batch_size < 1 or self.train_freq < 1 or self.target_update < 1:
            raise ValueError("n_step, batch_size, train_freq and target_update must be >= 1")
        if not (self.eps_a > 0 and self.eps_d > 0):
            raise ValueError("eps_a and eps_d must be positive (a zero priority is never replayed)")


# ----------------------------------------------------------------- loss pieces (numpy)
def margin_loss(q: np.ndarray, expert_action: np.ndarray, margin: float) -> np.ndarray:
    """J_E per row: max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E), l = margin for a != a_E, else 0."""
    q = np.asarray(q)
    rows = np.arange(len(q))
    aug = q + margin
    aug[rows, expert_action] -= margin
    return aug.max(axis=1) - q[rows, expert_action]


def double_q_target(q_online_next: np.ndarray, q_target_next: np.ndarray, reward: np.ndarray,
                    discount: np.ndarray) -> np.ndarray:
    """reward + discount * Q_target(s', argmax_a Q_online(s', a))."""
    a = np.argmax(q_online_next, axis=1)
    return reward + discount * q_target_next[np.arange(len(a)), a]


def huber(x: np.ndarray, delta: float) -> np.ndarray:
    ax = np.abs(x)
    return np.where(ax <= delta, 0.5 * x * x, delta * (ax - 0.5 * delta))


# ----------------------------------------------------------------- network storage
class FlatMLP:
    """The parameters of an :func:`mlp` module moved into one flat float32 buffer, viewed from numpy.

    ``theta`` (numpy) and the module's parameters share memory, so a numpy update is the module's
    update and ``module.load_state_dict`` writes into ``theta``.
    """

    def __init__(self, module: torch.nn.Sequential):
        params = list(module.parameters())  # W1, b1, W2, b2, W3, b3
        flat = torch.cat([p.detach().reshape(-1) for p in params]).contiguous()
        self.shapes, self.slices = [], []
        offset = 0
        for p in params:
            n = p.numel()
            p.data = flat[offset: offset + n].view_as(p)
            self.shapes.append(tuple(p.shape))
            self.slices.append(slice(offset, offset + n))
            offset += n
        self.module = module
        self._flat = flat  # keeps the storage alive
        self.theta = flat.numpy()
        self.size = offset
        # weight-matrix positions in theta (for L2)
        self.weight_mask = np.zeros(self.size, dtype=np.float32)
        for i in (0, 2, 4):
            self.weight_mask[self.slices[i]] = 1.0

    def views(self, vec: np.ndarray) -> list[np.ndarray]:
        """[W1 (h,d), b1, W2 (h,h), b2, W3 (A,h), b3] as views of ``vec``: the buffer's own (torch,
        (out, in)) layout, which the gradients are written in."""
        return [vec[s].reshape(shape) for s, shape in zip(self.slices, self.shapes)]

    def weights(self, vec: np.ndarray) -> list[np.ndarray]:
        """The same views as :func:`baselines.mlp.forward` takes them: every W as (in, out)."""
        return [v.T if v.ndim == 2 else v for v in self.views(vec)]


def set_blas_threads() -> None:
    """One BLAS thread for numpy, as ``set_torch_threads`` does for torch.

    OpenBLAS threads the update's (192 x 64) @ (64 x 64) products over both cores; with other trials
    on the machine its spinning threads cut throughput by up to 10x (measured: ~200 instead of ~2000
    env steps/s).
    """
    global _BLAS_LIMIT
    if _BLAS_LIMIT is None:
        from threadpoolctl import threadpool_limits

        _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")  # applied now, kept for the process


_BLAS_LIMIT = None


# ----------------------------------------------------------------- learner
class DQfD:
    """DQfD learner; ``learn`` yields an :class:`EpisodeRecord` per finished episode.

    ``demos``: any object with arrays obs, actions, rewards, next_obs, terminated, truncated
    (consecutive transitions of expert episodes, in order), or None for plain prioritized double DQN
    with n-step returns.
    """

    def __init__(self, obs_dim: int, n_actions: int, config: DQfDConfig | None = None, seed: int = 0,
                 demos=None):
        set_torch_threads()
        set_blas_threads()
        cfg = self.config = config or DQfDConfig()
        self.obs_dim, self.n_actions, self.seed = obs_dim, n_actions, seed
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.q_net = mlp(obs_dim, n_actions, cfg.hidden)
        self.flat = FlatMLP(self.q_net)
        self.theta = self.flat.theta
        self.params = self.flat.weights(self.theta)  # float32, shared with the torch module
        self.target_theta = self.theta.copy()
        self.target_params = self.flat.weights(self.target_theta)
        self.grad = np.zeros_like(self.theta)
        self.grads = self.flat.views(self.grad)
        self.adam_m = np.zeros_like(self.theta)
        self.adam_v = np.zeros_like(self.theta)
        self.adam_t = 0
        self.updates = 0
        self.pretrained = False
        demo_rows = demo_transitions(demos, cfg.n_step, cfg.gamma) if demos is not None else []
        if demos is not None and np.any(np.asarray(demos.actions) >= n_actions):
            raise ValueError("demonstration actions outside [0, n_actions)")
        self.replay = PrioritizedReplay(obs_dim, demo_rows, cfg.buffer_size, cfg.alpha, cfg.eps_a, cfg.eps_d,
                                        block=cfg.tree_block)
        self.beta = cfg.beta0
        self._margin = np.full((n_actions, n_actions), cfg.margin, dtype=np.float32)
        np.fill_diagonal(self._margin, 0.0)
        self.last_loss = math.nan
        self._epsilon = cfg.epsilon

    # ----------------------------------------------------------------- acting
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return forward(self.params, np.asarray(obs, dtype=np.float32))

    def act(self, obs: np.ndarray, deterministic: bool = True) -> int:
        """Greedy action (``deterministic``), else epsilon-greedy with the current epsilon."""
        if not deterministic and self.rng.random() < self._epsilon:
            return int(self.rng.integers(self.n_actions))
        return int(np.argmax(self.q_values(obs)))

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions for a batch (N, d); for vectorised evaluation."""
        return np.argmax(self.q_values(obs), axis=1)

    def _set_epsilon(self, env_steps: int) -> None:
        cfg = self.config
        if cfg.epsilon_decay_steps > 0 and env_steps < cfg.epsilon_decay_steps:
            frac = env_steps / cfg.epsilon_decay_steps
            self._epsilon = cfg.epsilon_start + frac * (cfg.epsilon - cfg.epsilon_start)
        else:
            self._epsilon = cfg.epsilon

    # ----------------------------------------------------------------- learning loop
    def pretrain(self, steps: int | None = None) -> None:
        """``steps`` (default ``pretrain_steps``) updates on the demonstrations only, before interaction."""
        steps = self.config.pretrain_steps if steps is None else steps
        if self.replay.agent_size:
            raise RuntimeError("pre-training must come before any interaction")
        if self.replay.n_demo and steps > 0:
            self.beta = self.config.beta0
            for _ in range(steps):
                self.train_step()
        self.pretrained = True

    def learn(self, env: gym.Env, episodes: int, seed: int | None = None) -> Iterator[EpisodeRecord]:
        """Pre-train (once), then train for ``episodes`` episodes; the first reset uses ``seed``."""
        cfg = self.config
        start = time.perf_counter()
        if not self.pretrained:
            self.pretrain()
        acc = NStepAccumulator(cfg.n_step, cfg.gamma)
        replay, rng = self.replay, self.rng
        env_steps = 0
        self._set_epsilon(0)
        obs, _ = env.reset(seed=self.seed if seed is None else seed)
        for episode in range(1, episodes + 1):
            if episode > 1:
                obs, _ = env.reset()
            self.beta = cfg.beta0 + (1.0 - cfg.beta0) * ((episode - 1) / (episodes - 1) if episodes > 1 else 1.0)
            length = 0
            ret_true = ret_agent = 0.0
            while True:
                if rng.random() < self._epsilon:
                    action = int(rng.integers(self.n_actions))
                else:
                    action = int(np.argmax(forward(self.params, np.asarray(obs, dtype=np.float32))))
                next_obs, reward, terminated, truncated, info = env.step(action)
                for t in acc.push(obs, action, reward, next_obs, terminated, truncated):
                    replay.add(t)
                length += 1
                env_steps += 1
                ret_agent += float(reward)
                ret_true += true_reward(reward, info)
                if env_steps % cfg.train_freq == 0 and replay.agent_added >= cfg.learning_starts and len(replay):
                    self.train_step()
                if cfg.epsilon_decay_steps:
                    self._set_epsilon(env_steps)
                obs = next_obs
                if terminated or truncated:
                    break
            yield EpisodeRecord(
                episode=episode,
                env_steps=env_steps,
                length=length,
                true_return=ret_true,
                agent_return=ret_agent,
                knowledge_share=0.0,
                wall_time=time.perf_counter() - start,
            )

    # ----------------------------------------------------------------- update
    def train_step(self) -> dict:
        """One prioritized update: sample, loss and gradient, Adam, new priorities, target copy."""
        cfg = self.config
        idx, weights = self.replay.sample(cfg.batch_size, self.beta, self.rng)
        batch = self.replay.batch(idx)
        loss, td_abs = self.loss_and_grad(batch, weights)
        if cfg.max_grad_norm > 0:
            norm = float(np.sqrt(np.dot(self.grad, self.grad)))
            if norm > cfg.max_grad_norm:
                self.grad *= cfg.max_grad_norm / (norm + 1e-6)
        self.adam_step()
        self.replay.update_priorities(idx, td_abs)
        self.updates += 1
        if self.updates % cfg.target_update == 0:
            self.sync_target()
        self.last_loss = loss
        return {"idx": idx, "weights": weights, "td_abs": td_abs, "loss": loss}

    def sync_target(self) -> None:
        self.target_theta[:] = self.theta

    def loss_and_grad(self, batch: Batch, weights: np.ndarray) -> tuple[float, np.ndarray]:
        """The DQfD loss of a batch; writes its gradient into ``self.grad``; returns (loss, |1-step TD|)."""
        cfg = self.config
        w1, b1, w2, b2, w3, b3 = self.params
        bsz = len(batch.action)
        rows = np.arange(bsz)
        a = batch.action
        # online net on (s, s', s_n) interleaved in one pass; target net on (s', s_n)
        x = batch.states
        h1 = np.tanh(x @ w1 + b1)
        h2 = np.tanh(h1 @ w2 + b2)
        q_all = (h2 @ w3 + b3).reshape(bsz, 3, -1)
        q = q_all[:, 0]
        nxt = x.reshape(bsz, 3, -1)[:, 1:].reshape(2 * bsz, -1)
        q_tgt = forward(self.target_params, nxt)
        # both double-Q targets at once: column 0 the 1-step, column 1 the n-step one
        y = double_q_target(q_all[:, 1:].reshape(2 * bsz, -1), q_tgt, batch.returns.reshape(-1),
                            batch.discounts.reshape(-1)).reshape(bsz, 2)
        q_sa = q[rows, a]
        td = q_sa[:, None] - y  # (B, 2)
        demo = batch.is_demo.astype(np.float32)
        aug = q + self._margin[a]
        a_max = np.argmax(aug, axis=1)
        j_e = aug[rows, a_max] - q_sa
        w = weights.astype(np.float32) / bsz
        delta = cfg.huber_delta
        lam = np.array([1.0, cfg.lambda_n], dtype=np.float32)
        ge = w * cfg.lambda_e * demo
        wmat = self.flat.weight_mask
        l2 = float(np.dot(self.theta * wmat, self.theta))
        loss = float(np.dot(w, huber(td, delta) @ lam) + np.dot(ge, j_e)) + cfg.lambda_l2 * l2
        # dL/dQ(s, .)
        dq = np.zeros_like(q)
        dq[rows, a] = w * (np.clip(td, -delta, delta) @ lam) - ge
        dq[rows, a_max] += ge  # one entry per row, so plain fancy-index += is exact
        # backward through the rows of s only
        h1s = h1.reshape(bsz, 3, -1)[:, 0]
        h2s = h2.reshape(bsz, 3, -1)[:, 0]
        gw1, gb1, gw2, gb2, gw3, gb3 = self.grads
        np.matmul(dq.T, h2s, out=gw3)
        np.sum(dq, axis=0, out=gb3)
        dz2 = (dq @ w3.T) * (1.0 - h2s * h2s)
        np.matmul(dz2.T, h1s, out=gw2)
        np.sum(dz2, axis=0, out=gb2)
        dz1 = (dz2 @ w2.T) * (1.0 - h1s * h1s)
        np.matmul(dz1.T, batch.obs, out=gw1)
        np.sum(dz1, axis=0, out=gb1)
        self.grad += (2.0 * cfg.lambda_l2) * wmat * self.theta
        return loss, np.abs(td[:, 0])

    def adam_step(self) -> None:
        """torch.optim.Adam's update (betas 0.9/0.999), in place on the shared parameters."""
        cfg = self.config
        b1, b2 = 0.9, 0.999
        self.adam_t += 1
        g = self.grad
        self.adam_m += (1.0 - b1) * (g - self.adam_m)
        self.adam_v *= b2
        self.adam_v += (1.0 - b2) * g * g
        bc1 = 1.0 - b1 ** self.adam_t
        bc2_sqrt = math.sqrt(1.0 - b2 ** self.adam_t)
        denom = np.sqrt(self.adam_v) / bc2_sqrt + cfg.adam_eps
        self.theta -= (cfg.lr / bc1) * self.adam_m / denom

    # ----------------------------------------------------------------- persistence
    def state_dict(self) -> dict:
        return {
            "q_net": {k: v.clone() for k, v in self.q_net.state_dict().items()},
            "target": self.target_theta.copy(),
            "adam_m": self.adam_m.copy(),
            "adam_v": self.adam_v.copy(),
            "adam_t": self.adam_t,
            "updates": self.updates,
            "pretrained": self.pretrained,
        }

    def load_state_dict(self, state: dict) -> None:
        self.q_net.load_state_dict(state["q_net"])  # copies into the shared buffer
        self.target_theta[:] = state["target"]
        self.adam_m[:] = state["adam_m"]
        self.adam_v[:] = state["adam_v"]
        self.adam_t = state["adam_t"]
        self.updates = state["updates"]
        self.pretrained = state["pretrained"]
