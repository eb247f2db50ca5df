"""Kickstarted REINFORCE: REINFORCE with a learned baseline, taught at first by the RLBNK knowledge module.

A learner plug-in of the RLBNK suite in one file (the protocol: ``suites.definition.plugins``).
Per episode, one update (REINFORCE with a value baseline, Williams 1992; the teacher term is
kickstarting, Schmitt et al. 2018, with the knowledge module as the teacher):

    G_t    = r_t + gamma G_{t+1}               the return of the reward the agent sees; a time-limit
                                               truncation bootstraps from V(s_T)
    A_t    = G_t - V(s_t), normalised over the episode
    actor  = -mean A_t log pi(a_t | s_t) - ent_coef mean H(pi(. | s_t))
             + beta_k mean CE(K(s_t), pi(. | s_t))
    critic = mean (G_t - V(s_t))^2
    beta_k = beta0 * beta_decay^k               after k episodes: the teacher fades out

``K(s)`` is the knowledge module's P(action | concepts of s). Unlike RLBNK-switch the knowledge
module never acts, and unlike RLBNK-concat the policy never sees its output: it only pulls the
early policy towards the demonstrator's choices, a term that vanishes as the agent's own returns
take over.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from rlbnk_baselines.records import EpisodeRecord, true_reward


@dataclass(frozen=True)
class Config:
    gamma: float = 0.99
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    ent_coef: float = 0.0
    beta0: float = 1.0  # the teacher's weight in the first episode's update
    beta_decay: float = 0.99  # per episode: 0.37 after 100 episodes, 0.007 after 500
    hidden: int = 64
    max_grad_norm: float = 0.5

    def __post_init__(self):
        if not (0 < self.gamma <= 1 and self.actor_lr > 0 and self.critic_lr > 0 and self.hidden >= 1):
            raise ValueError(f"kickstart params out of range: {self}")
        if not (self.beta0 >= 0 and 0 <= self.beta_decay <= 1):
            raise ValueError(f"beta0 must be >= 0 and beta_decay in [0, 1], got {self.beta0}, {self.beta_decay}")


def mlp(inputs: int, outputs: int, hidden: int, out_gain: float, generator: torch.Generator) -> nn.Sequential:
    """2 x hidden Tanh, orthogonal initialisation (CleanRL's), drawn from the trial seed's generator."""
    layers = [nn.Linear(inputs, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, outputs)]
    for layer, gain in zip(layers[::2], (math.sqrt(2), math.sqrt(2), out_gain)):
        nn.init.orthogonal_(layer.weight, gain, generator=generator)
        nn.init.zeros_(layer.bias)
    return nn.Sequential(*layers)


class KickstartedReinforce:
    """The suite builds it with the task, the method's params, the trial seed and the knowledge module."""

    needs_knowledge = True  # the suite passes knowledge= (built from the demonstrations, NIW thresholds)

    def __init__(self, task, params: dict, seed: int, knowledge):
        self.config = cfg = Config(**params)
        self.knowledge = knowledge
        generator = torch.Generator().manual_seed(seed)
        self.actor = mlp(task.obs_dim, task.n_actions, cfg.hidden, 0.01, generator)
        self.critic = mlp(task.obs_dim, 1, cfg.hidden, 1.0, generator)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, eps=1e-5)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, eps=1e-5)
        self.rng = np.random.default_rng(seed)  # the actions sampled while training
        self.updates = 0

    # ------------------------------------------------------------------ the suite's protocol
    def act(self, obs) -> int:
        """The greedy action; reads the weights only (the suite evaluates while learn waits)."""
        with torch.no_grad():
            return int(torch.argmax(self.actor(torch.as_tensor(np.asarray(obs, dtype=np.float32)))))

    def learn(self, env, episodes: int):
        start, env_steps = time.perf_counter(), 0
        for episode in range(1, episodes + 1):
            obs, _ = env.reset()  # the suite seeds the first reset with the trial seed
            observations, actions, rewards, true_return = [], [], [], 0.0
            while True:
                action = self._sample(obs)
                next_obs, reward, terminated, truncated, info = env.step(action)
                observations.append(obs)
                actions.append(action)
                rewards.append(float(reward))
                true_return += true_reward(reward, info)  # the task's reward, also under sparse reward
                obs = next_obs
                if terminated or truncated:
                    break
            last_value = 0.0 if terminated else self._value(obs)  # a time limit is not a failure
            self._update(np.asarray(observations, dtype=np.float32), np.asarray(actions), np.asarray(rewards),
                         last_value)
            env_steps += len(rewards)
            yield EpisodeRecord(episode=episode, env_steps=env_steps, length=len(rewards), true_return=true_return,
                                agent_return=float(sum(rewards)), knowledge_share=0.0,  # K teaches, never acts
                                wall_time=time.perf_counter() - start)

    def save(self, path) -> None:
        state = {f"actor.{k}": v.numpy() for k, v in self.actor.state_dict().items()}
        state |= {f"critic.{k}": v.numpy() for k, v in self.critic.state_dict().items()}
        with open(path, "wb") as fh:  # exactly `path` (np.savez would append .npz to a name)
            np.savez(fh, **state)

    def load(self, path) -> None:
        with np.load(path) as data:
            for prefix, net in (("actor.", self.actor), ("critic.", self.critic)):
                net.load_state_dict({k[len(prefix):]: torch.from_numpy(data[k].copy())
                                     for k in data.files if k.startswith(prefix)})

    # ------------------------------------------------------------------ the algorithm
    def _sample(self, obs) -> int:
        with torch.no_grad():
            probs = torch.softmax(self.actor(torch.as_tensor(obs, dtype=torch.float32)), -1).numpy()
        probs = probs.astype(np.float64)
        return int(self.rng.choice(len(probs), p=probs / probs.sum()))

    def _value(self, obs) -> float:
        with torch.no_grad():
            return float(self.critic(torch.as_tensor(obs, dtype=torch.float32)))

    def _update(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, last_value: float) -> None:
        cfg = self.config
        returns, g = np.empty(len(rewards)), last_value
        for t in range(len(rewards) - 1, -1, -1):
            g = rewards[t] + cfg.gamma * g
            returns[t] = g
        obs_t, returns_t = torch.as_tensor(obs), torch.as_tensor(returns, dtype=torch.float32)
        values = self.critic(obs_t).squeeze(-1)
        advantages = returns_t - values.detach()
        if len(advantages) > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        log_probs = torch.log_softmax(self.actor(obs_t), dim=-1)
        policy_loss = -(advantages * log_probs[torch.arange(len(actions)), torch.as_tensor(actions)]).mean()
        entropy = -(log_probs.exp() * log_probs).sum(-1).mean()
        teacher = torch.as_tensor(self.knowledge.batch(obs), dtype=torch.float32)  # P(a | concepts of s)
        distill = -(teacher * log_probs).sum(-1).mean()
        beta = cfg.beta0 * cfg.beta_decay ** self.updates
        self._step(self.actor_opt, self.actor, policy_loss - cfg.ent_coef * entropy + beta * distill)
        self._step(self.critic_opt, self.critic, ((returns_t - values) ** 2).mean())
        self.updates += 1

    def _step(self, optimizer, net: nn.Module, loss: torch.Tensor) -> None:
        optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), self.config.max_grad_norm)
        optimizer.step()
