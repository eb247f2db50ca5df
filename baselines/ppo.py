"""PPO as the RLBNK paper used it: PPO-PyTorch (nikhilbarhate99, pre-April-2021 version).

Reads top to bottom: config, networks, acting, the rollout loop (``learn``), the update.

- Separate actor and critic, 2x64 Tanh each; one Adam (lr 0.002, betas 0.9/0.999).
- An update every ``update_timestep`` = 2000 environment steps, counted across episodes, so it can
  fire mid-episode; K = 4 full-batch epochs, clip 0.2, loss = -clipped surrogate
  + 0.5 * MSE(V, R) - 0.01 * entropy, no minibatches, no gradient clipping.
- Returns: Monte-Carlo rewards-to-go over the buffer, normalised ((R - mean) / (std + 1e-5));
  advantage = normalised return - V(s) (V detached). No GAE.

Time limits. PPO-PyTorch treats a time-limit truncation (and the end of the buffer) as terminal.
That teaches the critic that reaching 500 steps in CartPole-v1 is a failure. By default
(``timeout="bootstrap"``) a truncated episode and the buffer's cut-off continue with the critic's
value of the next state, de-normalised with the return statistics of the batch the critic was last
fitted on. ``timeout="terminal"`` is the faithful behaviour.

A *guide* (see ``rlbnk.policies``) can change what the actor sees (``augment``, RLBNK-concat) and
take decisions itself (``advise``, RLBNK-switch). Steps the guide decided are not trained on (the
paper's Algorithm 2 lines 10-11), but their rewards still count in the returns of the refine steps
before them, because the returns are computed over the whole trajectory before the guide's steps are
masked out. ``store_knowledge_steps=True`` is the authors' script instead: guide steps are trained on
too, with the guide's confidence as their old probability.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Iterator, Protocol

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from baselines.mlp import NumpyMLP, mlp, set_torch_threads, softmax
from baselines.records import EpisodeRecord, true_reward

TIMEOUT_MODES = ("bootstrap", "terminal")


@dataclass
class PPOConfig:
    lr: float = 0.002
    beta1: float = 0.9
    beta2: float = 0.999
    gamma: float = 0.99
    k_epochs: int = 4
    eps_clip: float = 0.2
    update_timestep: int = 2000
    hidden: int = 64
    value_coef: float = 0.5
    entropy_coef: float = 0.01
    timeout: str = "bootstrap"
    store_knowledge_steps: bool = False

    def __post_init__(self) -> None:
        if self.timeout not in TIMEOUT_MODES:
            raise ValueError(f"timeout must be one of {TIMEOUT_MODES}, got {self.timeout!r}")
        checks = {"lr": self.lr > 0, "gamma": 0 < self.gamma <= 1, "eps_clip": 0 < self.eps_clip < 1,
                  "k_epochs": self.k_epochs >= 1, "update_timestep": self.update_timestep >= 1,
                  "hidden": self.hidden >= 1, "beta1": 0 <= self.beta1 < 1, "beta2": 0 <= self.beta2 < 1}
        bad = [name for name, ok in checks.items() if not ok]  # NaN fails every comparison too
        if bad:
            raise ValueError(f"{bad[0]} = {getattr(self, bad[0])!r} is out of range")


class Guide(Protocol):
    extra_dim: int

    def augment(self, obs: np.ndarray) -> np.ndarray: ...

    def advise(self, obs: np.ndarray) -> tuple[int, float] | None: ...


class ActorCritic(nn.Module):
    def __init__(self, in_dim: int, n_actions: int, hidden: int):
        super().__init__()
        self.actor = mlp(in_dim, n_actions, hidden)  # logits; softmax applied where needed
        self.critic = mlp(in_dim, 1, hidden)


@dataclass
class Rollout:
    """All steps since the last update. ``learn`` marks the steps the update trains on."""

    inputs: list
    actions: list
    rewards: list
    terminated: list
    truncated: list
    learn: list
    old_prob: list  # NaN: the actor's own probability (computed at update); else the guide's
    boot_inputs: dict  # step index -> actor input of the next state, where the episode was truncated

    @classmethod
    def empty(cls) -> "Rollout":
        return cls([], [], [], [], [], [], [], {})

    def __len__(self) -> int:
        return len(self.actions)


class PPO:
    """PPO learner; ``learn`` yields an :class:`EpisodeRecord` per finished episode."""

    def __init__(self, obs_dim: int, n_actions: int, config: PPOConfig | None = None, seed: int = 0,
                 guide: Guide | None = None):
        set_torch_threads()
        self.config = config or PPOConfig()
        self.n_actions = n_actions
        self.guide = guide
        self.in_dim = obs_dim + (guide.extra_dim if guide is not None else 0)
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.net = ActorCritic(self.in_dim, n_actions, self.config.hidden)
        self.optimizer = torch.optim.Adam(
            self.net.parameters(), lr=self.config.lr, betas=(self.config.beta1, self.config.beta2)
        )
        self.return_mean, self.return_std = 0.0, 1.0  # statistics the critic's targets were normalised with
        self.updates = 0
        self._sync_actor()

    # ----------------------------------------------------------------- acting
    def _sync_actor(self) -> None:
        self._actor = NumpyMLP.from_module(self.net.actor)

    def _input(self, obs: np.ndarray) -> np.ndarray:
        return self.guide.augment(obs) if self.guide is not None else obs

    def _sample(self, x: np.ndarray) -> int:
        p = softmax(self._actor(x))
        u = self.rng.random()
        acc = 0.0
        for a in range(self.n_actions - 1):
            acc += p[a]
            if u < acc:
                return a
        return self.n_actions - 1

    def act(self, obs: np.ndarray, deterministic: bool = True) -> int:
        """The hybrid policy's action: the guide's advice if any, else the actor's (argmax or sample)."""
        if self.guide is not None:
            advice = self.guide.advise(obs)
            if advice is not None:
                return advice[0]
        x = self._input(obs)
        return int(np.argmax(self._actor(x))) if deterministic else self._sample(x)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions for a batch (N, d); for vectorised evaluation."""
        x = self.guide.augment_batch(obs) if self.guide is not None else obs
        actions = np.argmax(self._actor(x), axis=1)
        if self.guide is not None and hasattr(self.guide, "advise_batch"):
            k_actions, k_mask = self.guide.advise_batch(obs)
            actions = np.where(k_mask, k_actions, actions)
        return actions

    # ----------------------------------------------------------------- learning loop
    def learn(self, env: gym.Env, episodes: int, seed: int | None = None) -> Iterator[EpisodeRecord]:
        """Train for ``episodes`` episodes; the first reset uses ``seed`` (default: the learner's)."""
        cfg = self.config
        start = time.perf_counter()
        buf = Rollout.empty()
        env_steps = 0
        obs, _ = env.reset(seed=self.seed if seed is None else seed)
        for episode in range(1, episodes + 1):
            if episode > 1:
                obs, _ = env.reset()
            length = knowledge_steps = 0
            ret_true = ret_agent = 0.0
            while True:
                x = self._input(obs)
                advice = self.guide.advise(obs) if self.guide is not None else None
                if advice is None:
                    action, learn, old_prob = self._sample(x), True, math.nan
                else:
                    action, learn, old_prob = advice[0], cfg.store_knowledge_steps, advice[1]
                    knowledge_steps += 1
                next_obs, reward, terminated, truncated, info = env.step(action)
                buf.inputs.append(x)
                buf.actions.append(action)
                buf.rewards.append(float(reward))
                buf.terminated.append(bool(terminated))
                buf.truncated.append(bool(truncated))
                buf.learn.append(learn)
                buf.old_prob.append(old_prob)
                if truncated and not terminated:
                    buf.boot_inputs[len(buf) - 1] = self._input(next_obs)
                length += 1
                env_steps += 1
                ret_agent += float(reward)
                ret_true += true_reward(reward, info)
                done = terminated or truncated
                if len(buf) == cfg.update_timestep:
                    self.update(buf, None if done else self._input(next_obs))
                    buf = Rollout.empty()
                obs = next_obs
                if done:
                    break
            yield EpisodeRecord(
                episode=episode,
                env_steps=env_steps,
                length=length,
                true_return=ret_true,
                agent_return=ret_agent,
                knowledge_share=knowledge_steps / length,
                wall_time=time.perf_counter() - start,
            )

    # ----------------------------------------------------------------- update
    def _values(self, inputs: list) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(inputs), dtype=torch.float32)
            v = self.net.critic(x).squeeze(-1).numpy().astype(np.float64)
        return v * self.return_std + self.return_mean  # back to the reward scale

    def returns(self, buf: Rollout, last_input: np.ndarray | None) -> np.ndarray:
        """Monte-Carlo rewards-to-go over the whole rollout (all steps, guide steps included)."""
        bootstrap = self.config.timeout == "bootstrap"
        boot = {}
        if bootstrap:
            keys = list(buf.boot_inputs)
            inputs = [buf.boot_inputs[k] for k in keys]
            if last_input is not None:
                keys.append(len(buf) - 1)
                inputs.append(last_input)
            if inputs:
                boot = dict(zip(keys, self._values(inputs)))
        out = np.empty(len(buf))
        running = 0.0
        gamma = self.config.gamma
        for t in range(len(buf) - 1, -1, -1):
            if buf.terminated[t] or buf.truncated[t] or t == len(buf) - 1:
                running = boot.get(t, 0.0)  # 0 at a real terminal (and everywhere in "terminal" mode)
            running = buf.rewards[t] + gamma * running
            out[t] = running
        return out

    def update(self, buf: Rollout, last_input: np.ndarray | None) -> None:
        """One PPO update on the rollout's learnable steps; ``last_input`` = next state if mid-episode."""
        cfg = self.config
        learn = np.asarray(buf.learn, dtype=bool)
        if not learn.any():
            return
        returns = self.returns(buf, last_input)[learn]
        mean = float(returns.mean())
        std = float(returns.std(ddof=1)) if len(returns) > 1 else 0.0  # torch.std is unbiased, as in PPO-PyTorch
        target = torch.as_tensor((returns - mean) / (std + 1e-5), dtype=torch.float32)
        x = torch.as_tensor(np.asarray(buf.inputs)[learn], dtype=torch.float32)
        actions = torch.as_tensor(np.asarray(buf.actions)[learn], dtype=torch.int64)
        guide_prob = torch.as_tensor(np.asarray(buf.old_prob)[learn], dtype=torch.float32)
        with torch.no_grad():
            old_logp = torch.log_softmax(self.net.actor(x), dim=-1).gather(1, actions[:, None]).squeeze(1)
            old_logp = torch.where(torch.isnan(guide_prob), old_logp, torch.log(guide_prob))
        for _ in range(cfg.k_epochs):
            logits = self.net.actor(x)
            logp_all = torch.log_softmax(logits, dim=-1)
            logp = logp_all.gather(1, actions[:, None]).squeeze(1)
            entropy = -(logp_all.exp() * logp_all).sum(-1)
            values = self.net.critic(x).squeeze(-1)
            ratio = torch.exp(logp - old_logp)
            advantage = target - values.detach()
            surrogate = torch.min(ratio * advantage, torch.clamp(ratio, 1 - cfg.eps_clip, 1 + cfg.eps_clip) * advantage)
            value_loss = nn.functional.mse_loss(values, target)
            loss = (-surrogate + cfg.value_coef * value_loss - cfg.entropy_coef * entropy).mean()
            if not torch.isfinite(loss):
                raise FloatingPointError(f"PPO loss is {loss.item()} at update {self.updates + 1}")
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
        self.return_mean, self.return_std = mean, std + 1e-5
        self.updates += 1
        self.last_batch_size = int(learn.sum())
        self._sync_actor()

    # ----------------------------------------------------------------- persistence
    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "return_mean": self.return_mean,
            "return_std": self.return_std,
        }

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.return_mean, self.return_std = state["return_mean"], state["return_std"]
        self._sync_actor()
