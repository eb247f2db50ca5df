"""PPO as the RLBNK paper used it: PPO-PyTorch (nikhilbarhate99, pre-April-2021 version), for a block
of seeds at once.

Reads top to bottom: config, the stacked networks, the returns, the update (forward, backward, Adam),
the learner (acting, ``learn``, persistence).

The algorithm, per seed:
- Separate actor and critic, 2x64 Tanh each; one Adam (lr 0.002, betas 0.9/0.999).
- An update every ``update_timestep`` = 2000 of that seed's environment steps, counted across
  episodes, so it can fire mid-episode; K = 4 full-batch epochs, clip 0.2, loss = -clipped surrogate
  + 0.5 * MSE(V, R) - 0.01 * entropy, no minibatches, no gradient clipping.
- Returns: Monte-Carlo rewards-to-go over the buffer, normalised ((R - mean) / (std + 1e-5));
  advantage = normalised return - V(s) (V detached). No GAE.

Seed blocks. One ``PPO`` object trains the seeds ``seeds`` together, one environment each (a vector
environment, ``rlbnk_baselines.vector_env``). Every seed is the single-environment algorithm above with its
own initial weights (``torch.manual_seed(seed)`` and PPO-PyTorch's ``nn.Linear`` initialisation), its
own sampling stream (``np.random.default_rng(seed)``), Adam state, return statistics and episode
budget; a seed that has run its episodes stops and the others go on. The seeds' networks are
stacked, so acting is one batched forward per step and an update is one batched forward/backward per
epoch. Each seed's numbers go through array operations of their own (a matrix product per seed of a
stack, element-wise kernels, row-wise reductions), so a seed's records do not depend on which seeds
share its block (tests/test_ppo.py checks it byte for byte). The update is written out in numpy (the
backward by hand, Adam with torch's formula; tests/test_ppo.py checks both against torch autograd and
``torch.optim.Adam``): torch's per-op overhead and unvectorised tanh made its update ~3x slower here.

Time limits. PPO-PyTorch treats a time-limit truncation (and the end of the buffer) as terminal.
That teaches the critic that reaching 500 steps in CartPole-v1 is a failure. By default
(``timeout="bootstrap"``) a truncated episode and the buffer's cut-off continue with the critic's
value of the next state, de-normalised with the return statistics of the batch the critic was last
fitted on. ``timeout="terminal"`` is the faithful behaviour.

A *guide* (see ``rlbnk.policies``) can change what the actor sees (``augment_batch``, RLBNK-concat)
and take decisions itself (``advise_batch``, RLBNK-switch). Steps the guide decided are not trained
on (the paper's Algorithm 2 lines 10-11), but their rewards still count in the returns of the refine
steps before them, because the returns are computed over the whole trajectory before the guide's
steps are masked out. ``store_knowledge_steps=True`` trains on guide steps too, with the guide's
confidence Q of its action as their old policy: ``knowledge_logprob="log"`` stores log Q (the ratio is
pi(a|s) / Q), ``"raw"`` stores Q itself in the log-probability slot, as the authors' script does (the
ratio is pi / e^Q <= 1 / e^0.8 = 0.45 where the guide acts, so the clipped loss moves pi toward the
guide's action only where the advantage is positive). See :func:`old_log_prob`.

``obs_scale`` (a :class:`rlbnk_baselines.obs_scale.ObsScale`, off by default) rescales what the actor and
the critic see; a guide still answers on the raw observation (RLBNK-concat's input is then
[scale(s), p(s)], RLBNK-switch advises on s), since its knowledge module was fitted on raw states.
"""

from __future__ import annotations

import time
from typing import Iterator, Protocol, Sequence

import numpy as np
import torch
from torch import nn

from rlbnk_baselines.adam import adam_step
from rlbnk_baselines.configs import PPOConfig  # noqa: F401 (re-exported: the learner's own config)
from rlbnk_baselines.mlp import NumpyMLP, keep_freed_memory, mlp, set_torch_threads
from rlbnk_baselines.obs_scale import ObsScale
from rlbnk_baselines.records import EpisodeRecord
from rlbnk_baselines.vector_env import as_vector

UNIFORM_CHUNK = 1024  # sampling uniforms drawn per seed at a time (the same stream as one by one)


class Guide(Protocol):
    extra_dim: int

    def augment_batch(self, obs: np.ndarray) -> np.ndarray: ...

    def extra_batch(self, obs: np.ndarray) -> np.ndarray: ...  # what augment_batch appends (obs_scale)

    def advise_batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None: ...

    # optional: seed i's guide for a batch of its own observations (one knowledge module per seed)
    def for_seed(self, i: int) -> "Guide": ...


# ----------------------------------------------------------------- stacked networks
class ActorCritic(nn.Module):
    """PPO-PyTorch's two networks; built once per seed for its initial weights (and for tests)."""

    def __init__(self, in_dim: int, n_actions: int, hidden: int):
        super().__init__()
        self.actor = mlp(in_dim, n_actions, hidden)  # logits; softmax applied where needed
        self.critic = mlp(in_dim, 1, hidden)


class Layout:
    """Where each weight of the actor and the critic lives in a seed's flat float32 parameter row.

    Names: a1, a2, a3 (actor layers), c1, c2, c3 (critic); ``w`` (in, out) and ``b`` (out,) each.
    """

    def __init__(self, in_dim: int, n_actions: int, hidden: int):
        shapes = {}
        for net, out in (("a", n_actions), ("c", 1)):
            for layer, (i, o) in enumerate(((in_dim, hidden), (hidden, hidden), (hidden, out)), start=1):
                shapes[f"{net}{layer}w"], shapes[f"{net}{layer}b"] = (i, o), (o,)
        self.shapes, self.slices, offset = shapes, {}, 0
        for name, shape in shapes.items():
            size = int(np.prod(shape))
            self.slices[name] = slice(offset, offset + size)
            offset += size
        self.size = offset

    def views(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """{name: (n, *shape) view of theta (n, size)}."""
        return {k: theta[:, s].reshape(len(theta), *self.shapes[k]) for k, s in self.slices.items()}

    def row(self, net: ActorCritic) -> np.ndarray:
        """A torch ActorCritic's weights as one parameter row (W transposed to (in, out))."""
        row = np.empty(self.size, dtype=np.float32)
        for prefix, module in (("a", net.actor), ("c", net.critic)):
            linears = [m for m in module if isinstance(m, nn.Linear)]
            for layer, lin in enumerate(linears, start=1):
                row[self.slices[f"{prefix}{layer}w"]] = lin.weight.detach().numpy().T.reshape(-1)
                row[self.slices[f"{prefix}{layer}b"]] = lin.bias.detach().numpy()
        return row


def stacked_forward(p: dict, prefix: str, x: np.ndarray, keep: bool = False):
    """The 2x64 Tanh network ``prefix`` of each seed on its own rows: x (n, T, in) -> (n, T, out).

    One matrix product per seed (numpy matmul over the stack), so no seed's numbers depend on
    another's; the bias and tanh work in place on the product (no second 0.5 MB temporary per
    layer). ``keep`` also returns the hidden activations (for the backward)."""
    h1 = x @ p[prefix + "1w"]
    h1 += p[prefix + "1b"][:, None]
    np.tanh(h1, out=h1)
    h2 = h1 @ p[prefix + "2w"]
    h2 += p[prefix + "2b"][:, None]
    np.tanh(h2, out=h2)
    out = h2 @ p[prefix + "3w"]
    out += p[prefix + "3b"][:, None]
    return (out, h1, h2) if keep else out


def _tanh_grad(dz: np.ndarray, h: np.ndarray) -> None:
    """dz *= 1 - h^2, in place."""
    sq = h * h
    np.subtract(1.0, sq, out=sq)
    dz *= sq


def stacked_backward(p: dict, g: dict, prefix: str, x: np.ndarray, h1: np.ndarray, h2: np.ndarray,
                     d_out: np.ndarray, ones: np.ndarray) -> None:
    """Gradients of ``stacked_forward`` into the views ``g`` from dL/d_out (n, T, out).

    Bias gradients are sums over the rows, taken as a product with a row of ones so that, like the
    weight gradients, they are one matrix product per seed. A one-column output (the critic) goes
    back as a broadcast product: numpy's matmul has no fast path for an inner dimension of 1."""
    w3 = p[prefix + "3w"]
    g[prefix + "3w"][...] = h2.transpose(0, 2, 1) @ d_out
    g[prefix + "3b"][...] = (ones @ d_out)[:, 0]
    if d_out.shape[-1] == 1:
        dz2 = d_out * w3.transpose(0, 2, 1)
    else:
        dz2 = d_out @ w3.transpose(0, 2, 1)
    _tanh_grad(dz2, h2)
    g[prefix + "2w"][...] = h1.transpose(0, 2, 1) @ dz2
    g[prefix + "2b"][...] = (ones @ dz2)[:, 0]
    dz1 = dz2 @ p[prefix + "2w"].transpose(0, 2, 1)
    _tanh_grad(dz1, h1)
    g[prefix + "1w"][...] = x.transpose(0, 2, 1) @ dz1
    g[prefix + "1b"][...] = (ones @ dz1)[:, 0]


def old_log_prob(logp: np.ndarray, guide_prob: np.ndarray, mode: str = "log") -> np.ndarray:
    """The old policy's log-probability of each stored action: the actor's own (``logp``) where it
    acted, and where the guide acted (``guide_prob`` not NaN: its confidence Q) log Q, or with
    ``mode="raw"`` Q itself, as the authors' script stores it."""
    guided = ~np.isnan(guide_prob)
    q = np.where(guided, guide_prob, 1.0)
    return np.where(guided, q if mode == "raw" else np.log(q), logp).astype(np.float32)


def log_softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=-1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))


# ----------------------------------------------------------------- returns
def discounted_returns(rewards: np.ndarray, ends: np.ndarray, boot: np.ndarray, gamma: float) -> np.ndarray:
    """Rewards-to-go of one seed's rollout: ``ends[t]`` marks where a trajectory stops (terminal,
    truncation or the buffer's last step) and ``boot[t]`` the value it continues with there (0 at a
    real terminal and everywhere in "terminal" mode)."""
    out = [0.0] * len(rewards)
    running = 0.0
    r, e, b = rewards.tolist(), ends.tolist(), boot.tolist()
    for t in range(len(r) - 1, -1, -1):
        if e[t]:
            running = b[t]
        running = r[t] + gamma * running
        out[t] = running
    return np.array(out)


class Rollout:
    """Every seed's steps since its last update: arrays (S, update_timestep, ...) filled to ``n``.

    All active seeds step together, so they fill the same rows; a seed that stops leaves its rows
    behind, unused."""

    def __init__(self, n_seeds: int, length: int, in_dim: int):
        self.inputs = np.zeros((n_seeds, length, in_dim), dtype=np.float32)
        self.actions = np.zeros((n_seeds, length), dtype=np.int64)
        self.rewards = np.zeros((n_seeds, length))
        self.ends = np.zeros((n_seeds, length), dtype=bool)  # terminated or truncated
        self.terminated = np.zeros((n_seeds, length), dtype=bool)
        self.learn = np.zeros((n_seeds, length), dtype=bool)
        self.old_prob = np.full((n_seeds, length), np.nan)  # NaN: the actor's own; else the guide's
        self.boot_inputs = np.zeros((n_seeds, length, in_dim), dtype=np.float32)  # next input at truncations
        self.n = 0


# ----------------------------------------------------------------- learner
class PPO:
    """PPO for a block of seeds; ``learn`` yields (seed index, :class:`EpisodeRecord`) per finished episode."""

    def __init__(self, obs_dim: int, n_actions: int, config: PPOConfig | None = None,
                 seeds: Sequence[int] = (0,), guide: Guide | None = None, obs_scale: ObsScale | None = None):
        set_torch_threads()
        keep_freed_memory()
        self.config = cfg = config or PPOConfig()
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise ValueError("PPO needs at least one seed")
        if obs_scale is not None and obs_scale.dim != obs_dim:
            raise ValueError(f"obs_scale has dimension {obs_scale.dim}, the observations {obs_dim}")
        self.n_actions, self.guide, self.obs_scale = n_actions, guide, obs_scale
        self.in_dim = obs_dim + (guide.extra_dim if guide is not None else 0)
        self.layout = Layout(self.in_dim, n_actions, cfg.hidden)
        rows = []
        for seed in self.seeds:
            torch.manual_seed(seed)
            rows.append(self.layout.row(ActorCritic(self.in_dim, n_actions, cfg.hidden)))
        n = len(self.seeds)
        self.theta = np.stack(rows)  # (S, P) float32: one row of parameters per seed
        self._params = self.layout.views(self.theta)  # updated in place, so the views stay current
        self.adam_m, self.adam_v = np.zeros_like(self.theta), np.zeros_like(self.theta)
        self.adam_t = np.zeros(n, dtype=np.int64)
        self.return_mean, self.return_std = np.zeros(n), np.ones(n)  # what each critic's targets were normalised with
        self.updates = np.zeros(n, dtype=np.int64)
        self.last_batch_size = np.zeros(n, dtype=np.int64)
        self.rngs = [np.random.default_rng(seed) for seed in self.seeds]
        self._uniforms = np.zeros((n, UNIFORM_CHUNK))
        self._next_uniform = UNIFORM_CHUNK

    @property
    def n_seeds(self) -> int:
        return len(self.seeds)

    # ----------------------------------------------------------------- acting
    def inputs(self, obs: np.ndarray) -> np.ndarray:
        """The networks' inputs for raw observations (S, d) (or (N, d)): the guide's augmentation, if
        any, of the observations scaled by ``obs_scale``, if any (the guide's part from the raw ones)."""
        return self.inputs_with(self.guide, obs)

    def inputs_with(self, guide: Guide | None, obs: np.ndarray) -> np.ndarray:
        """:meth:`inputs` through ``guide`` (a seed's own, for a batch of that seed's observations)."""
        if self.obs_scale is None:
            x = guide.augment_batch(obs) if guide is not None else obs
            return np.asarray(x, dtype=np.float32)
        x = self.obs_scale(obs)
        if guide is not None:
            x = np.concatenate([x, guide.extra_batch(obs)], axis=1)
        return np.asarray(x, dtype=np.float32)

    def logits(self, x: np.ndarray) -> np.ndarray:
        """Row i of x (S, in) through seed i's actor -> (S, A)."""
        return stacked_forward(self._params, "a", x[:, None, :])[:, 0]

    def _uniform(self) -> np.ndarray:
        if self._next_uniform == UNIFORM_CHUNK:
            for i, rng in enumerate(self.rngs):
                self._uniforms[i] = rng.random(UNIFORM_CHUNK)
            self._next_uniform = 0
        u = self._uniforms[:, self._next_uniform]
        self._next_uniform += 1
        return u

    def sample(self, x: np.ndarray) -> np.ndarray:
        """One action per seed from its actor's softmax (inverse CDF with the seed's own uniform)."""
        logits = self.logits(x).astype(np.float64)
        logits -= logits.max(axis=1, keepdims=True)
        cdf = np.exp(logits, out=logits).cumsum(axis=1)
        u = self._uniform() * cdf[:, -1]
        return (cdf[:, :-1] <= u[:, None]).sum(axis=1)

    def policy(self, i: int) -> "GreedyPolicy":
        """Seed i's greedy hybrid policy, for evaluation on any number of observations."""
        return GreedyPolicy(self, i)

    # ----------------------------------------------------------------- learning loop
    def learn(self, venv, episodes: int) -> Iterator[tuple[int, EpisodeRecord]]:
        """Train every seed for ``episodes`` episodes in ``venv`` (one environment per seed; its first
        reset is seeded with the seed). A plain gymnasium environment works when there is one seed."""
        cfg = self.config
        venv = as_vector(venv)
        n = self.n_seeds
        if venv.num_envs != n:
            raise ValueError(f"{venv.num_envs} environments for {n} seeds")
        start = time.perf_counter()
        buf = Rollout(n, cfg.update_timestep, self.in_dim)
        rows = np.arange(n)
        active = np.ones(n, dtype=bool)
        episode = np.zeros(n, dtype=np.int64)
        env_steps, length, k_steps = (np.zeros(n, dtype=np.int64) for _ in range(3))
        ret_true, ret_agent = np.zeros(n), np.zeros(n)
        all_learn, no_prob = np.ones(n, dtype=bool), np.full(n, np.nan)
        obs = venv.reset(self.seeds)
        while True:
            x = self.inputs(obs)
            actions = self.sample(x)
            learn, old_prob = all_learn, no_prob
            advice = self.guide.advise_batch(obs) if self.guide is not None else None
            if advice is not None:
                k_actions, k_conf, k_mask = advice
                actions = np.where(k_mask, k_actions, actions)
                learn = ~k_mask | cfg.store_knowledge_steps
                old_prob = np.where(k_mask, k_conf, np.nan)
                k_steps += k_mask & active
            next_obs, reward, terminated, truncated, true = venv.step(actions, active)
            done = (terminated | truncated) & active
            t = buf.n
            buf.inputs[:, t], buf.actions[:, t], buf.rewards[:, t] = x, actions, reward
            buf.ends[:, t], buf.terminated[:, t] = done, terminated
            buf.learn[:, t], buf.old_prob[:, t] = learn, old_prob
            cut = truncated & ~terminated & active
            if cut.any():
                buf.boot_inputs[cut, t] = self.inputs(next_obs)[cut]
            buf.n += 1
            length += active
            env_steps += active
            ret_agent += reward
            ret_true += true
            if buf.n == cfg.update_timestep:
                self.update(buf, np.flatnonzero(active), self.inputs(next_obs), done)
                buf.n = 0
            obs = next_obs
            if done.any():
                wall = time.perf_counter() - start
                for i in rows[done]:
                    episode[i] += 1
                    yield int(i), EpisodeRecord(episode=int(episode[i]), env_steps=int(env_steps[i]),
                                                length=int(length[i]), true_return=float(ret_true[i]),
                                                agent_return=float(ret_agent[i]),
                                                knowledge_share=float(k_steps[i] / length[i]), wall_time=wall)
                length[done] = k_steps[done] = 0
                ret_true[done] = ret_agent[done] = 0.0
                active &= ~(done & (episode >= episodes))
                if not active.any():
                    return
                obs = venv.reset_done(done & active)

    # ----------------------------------------------------------------- update
    def values(self, i: int, inputs: np.ndarray) -> np.ndarray:
        """Seed i's critic on inputs (k, in), on the reward scale (float64)."""
        p = self.layout.views(self.theta[i: i + 1])
        v = stacked_forward(p, "c", np.asarray(inputs, dtype=np.float32)[None])[0, :, 0].astype(np.float64)
        return v * self.return_std[i] + self.return_mean[i]

    def returns(self, i: int, buf: Rollout, last_input: np.ndarray | None) -> np.ndarray:
        """Seed i's rewards-to-go over its whole rollout (guide steps included); ``last_input``: the
        next state's input when the rollout stops mid-episode."""
        ends = buf.ends[i, : buf.n].copy()
        ends[-1] = True
        boot = np.zeros(buf.n)
        if self.config.timeout == "bootstrap":
            where = np.flatnonzero(buf.ends[i, : buf.n] & ~buf.terminated[i, : buf.n])
            inputs = [buf.boot_inputs[i, where]]
            if last_input is not None:
                where = np.append(where, buf.n - 1)
                inputs.append(np.asarray(last_input, dtype=np.float32)[None])
            if len(where):
                boot[where] = self.values(i, np.concatenate(inputs))
        return discounted_returns(buf.rewards[i, : buf.n], ends, boot, self.config.gamma)

    def update(self, buf: Rollout, idx: np.ndarray, last_inputs: np.ndarray, done: np.ndarray) -> None:
        """One PPO update for each seed in ``idx`` on its rollout's learnable steps.

        ``last_inputs[i]`` is seed i's next input (used where ``done[i]`` is False: the rollout stops
        mid-episode). The code takes a stack of seeds, but runs them one at a time: with 2000 x 64
        activations per seed the update is bound by memory traffic, and one seed's arrays stay in
        the CPU's cache (measured: 14 ms per seed alone, 17 ms in a stack of 10)."""
        for i in idx:
            if buf.learn[i, : buf.n].any():  # a rollout the guide decided entirely has nothing to train on
                self._update_stack(buf, np.array([i]), last_inputs, done)

    def _update_stack(self, buf: Rollout, idx: np.ndarray, last_inputs: np.ndarray, done: np.ndarray) -> None:
        cfg = self.config
        T = buf.n
        mask = buf.learn[idx, :T]
        count = mask.sum(axis=1)
        target = np.zeros((len(idx), T), dtype=np.float32)
        means, stds = np.zeros(len(idx)), np.zeros(len(idx))
        for j, i in enumerate(idx):
            r = self.returns(i, buf, None if done[i] else last_inputs[i])[mask[j]]
            means[j] = r.mean()
            stds[j] = r.std(ddof=1) if len(r) > 1 else 0.0  # torch.std is unbiased, as in PPO-PyTorch
            target[j, mask[j]] = (r - means[j]) / (stds[j] + 1e-5)
        weight = (mask / count[:, None]).astype(np.float32)  # each seed's mean over its learnable steps
        x = buf.inputs[idx, :T]
        actions = buf.actions[idx, :T]
        onehot = np.eye(self.n_actions, dtype=np.float32)[actions]
        guide_prob = buf.old_prob[idx, :T]
        ones = np.ones((1, 1, T), dtype=np.float32)
        theta = self.theta[idx]
        p = self.layout.views(theta)
        grad = np.zeros_like(theta)
        g = self.layout.views(grad)
        m, v = self.adam_m[idx], self.adam_v[idx]
        old_logp = None
        for epoch in range(cfg.k_epochs):
            logits, a1, a2 = stacked_forward(p, "a", x, keep=True)
            value, c1, c2 = stacked_forward(p, "c", x, keep=True)
            value = value[..., 0]
            logp_all = log_softmax(logits)
            logp = (logp_all * onehot).sum(axis=-1)
            if old_logp is None:  # the first epoch's actor is the one that acted
                old_logp = old_log_prob(logp, guide_prob, cfg.knowledge_logprob)
            prob = np.exp(logp_all)
            entropy = -(prob * logp_all).sum(axis=-1)
            ratio = np.exp(logp - old_logp)
            advantage = target - value
            unclipped = ratio * advantage
            clipped = np.clip(ratio, 1 - cfg.eps_clip, 1 + cfg.eps_clip) * advantage
            surrogate = np.minimum(unclipped, clipped)
            err = value - target
            loss = (weight * (-surrogate + cfg.value_coef * err * err - cfg.entropy_coef * entropy)).sum(axis=1)
            if not np.isfinite(loss).all():
                j = int(np.flatnonzero(~np.isfinite(loss))[0])
                raise FloatingPointError(f"PPO loss is {loss[j]} at update {self.updates[idx[j]] + 1} "
                                         f"of seed {self.seeds[idx[j]]}")
            # dL/dlogits: the surrogate's gradient flows where the unclipped term is the minimum (torch.min
            # splits ties, and inside the clip range both halves carry it); the entropy's is -p (log p + H)
            d_logp = -weight * np.where(unclipped <= clipped, advantage, 0.0) * ratio
            d_logits = (d_logp[..., None] * (onehot - prob)
                        + (cfg.entropy_coef * weight)[..., None] * prob * (logp_all + entropy[..., None]))
            d_value = (2.0 * cfg.value_coef) * weight * err
            stacked_backward(p, g, "a", x, a1, a2, d_logits.astype(np.float32), ones)
            stacked_backward(p, g, "c", x, c1, c2, d_value[..., None].astype(np.float32), ones)
            self._adam(idx, theta, grad, m, v)
        self.theta[idx], self.adam_m[idx], self.adam_v[idx] = theta, m, v
        self.return_mean[idx], self.return_std[idx] = means, stds + 1e-5
        self.updates[idx] += 1
        self.last_batch_size[idx] = count

    def _adam(self, idx: np.ndarray, theta: np.ndarray, grad: np.ndarray, m: np.ndarray, v: np.ndarray) -> None:
        """torch.optim.Adam's step, per seed (its own step count), in place on theta, m, v."""
        cfg = self.config
        self.adam_t[idx] += 1
        t = self.adam_t[idx].astype(np.float64)
        step = (cfg.lr / (1.0 - cfg.beta1 ** t)).astype(np.float32)[:, None]
        bc2_sqrt = np.sqrt(1.0 - cfg.beta2 ** t).astype(np.float32)[:, None]
        adam_step(theta, grad, m, v, step, bc2_sqrt, cfg.adam_eps, cfg.beta1, cfg.beta2)

    # ----------------------------------------------------------------- persistence
    def state_dict(self) -> list[dict]:
        """One dict of numpy arrays and numbers per seed."""
        return [{"theta": self.theta[i].copy(), "adam_m": self.adam_m[i].copy(), "adam_v": self.adam_v[i].copy(),
                 "adam_t": int(self.adam_t[i]), "return_mean": float(self.return_mean[i]),
                 "return_std": float(self.return_std[i]), "updates": int(self.updates[i])}
                for i in range(self.n_seeds)]

    def load_state_dict(self, states: Sequence[dict]) -> None:
        if len(states) != self.n_seeds:
            raise ValueError(f"{len(states)} states for {self.n_seeds} seeds")
        for i, state in enumerate(states):
            if np.shape(state["theta"]) != (self.layout.size,):
                raise ValueError(f"state {i}: {np.shape(state['theta'])} parameters, "
                                 f"this network has {self.layout.size}")
            self.theta[i], self.adam_m[i], self.adam_v[i] = state["theta"], state["adam_m"], state["adam_v"]
            self.adam_t[i], self.updates[i] = state["adam_t"], state["updates"]
            self.return_mean[i], self.return_std[i] = state["return_mean"], state["return_std"]


class GreedyPolicy:
    """One seed of a :class:`PPO` block as a greedy policy: ``act(obs)``, ``act_batch(obs (N, d))`` and
    ``decide_batch`` (the actions and where the guide chose them), on raw observations (the agent's
    ``obs_scale`` applies)."""

    def __init__(self, agent: PPO, i: int):
        self.agent, self.i = agent, i
        self._params = agent.layout.views(agent.theta[i: i + 1])  # views of the live row: updates show
        # for batches of this seed's own states (a guide without for_seed serves every seed alike)
        self.guide = agent.guide.for_seed(i) if hasattr(agent.guide, "for_seed") else agent.guide

    @property
    def actor(self) -> NumpyMLP:
        """The seed's actor as a float64 numpy network (what an expert file stores)."""
        return NumpyMLP([self._params[f"a{layer}{kind}"][0] for layer in (1, 2, 3) for kind in ("w", "b")])

    def decide_batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(greedy actions, where the guide's advice overrode the actor) for obs (N, d): evaluations
        report how often the knowledge module acted."""
        agent = self.agent
        obs = np.asarray(obs)
        actions = np.argmax(stacked_forward(self._params, "a", agent.inputs_with(self.guide, obs)[None])[0], axis=1)
        advice = self.guide.advise_batch(obs) if self.guide is not None else None
        if advice is None:
            return actions, np.zeros(len(actions), dtype=bool)
        return np.where(advice[2], advice[0], actions), np.asarray(advice[2], dtype=bool)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.decide_batch(obs)[0]

    def act(self, obs: np.ndarray) -> int:
        return int(self.act_batch(np.asarray(obs)[None])[0])

    __call__ = act
