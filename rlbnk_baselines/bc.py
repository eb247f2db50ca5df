"""Behaviour cloning (the RLBNK paper's "Imitation" curve): supervised learning of the expert's actions.

A 2x64 Tanh network (``rlbnk_baselines.mlp.mlp``) trained with cross entropy on the demonstration
(obs, action) pairs, minibatch Adam, on a shuffled split: ``val_fraction`` of the pairs are held out
and training stops when the held-out loss has not improved for ``patience`` epochs; the weights of
the best held-out epoch are kept. The policy acts greedily through a numpy copy of the network.
BC never sees a reward, so the suites evaluate it as a flat line. With ``obs_scale`` (a
:class:`rlbnk_baselines.obs_scale.ObsScale`, off by default) it trains on scaled observations and the
policy scales the raw observations it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from rlbnk_baselines.configs import BCConfig  # noqa: F401 (re-exported: the learner's own config)
from rlbnk_baselines.mlp import NumpyMLP, mlp, set_torch_threads
from rlbnk_baselines.obs_scale import ObsScale


@dataclass
class BCPolicy:
    """The cloned policy: greedy over the network's logits, in numpy."""

    net: NumpyMLP
    n_actions: int
    train_accuracy: float  # on the training split, with the kept (best) weights
    heldout_accuracy: float  # on the held-out split (nan when val_fraction = 0)
    train_loss: float
    heldout_loss: float
    epochs: int  # epochs run
    best_epoch: int  # the epoch whose weights were kept (1-based)
    heldout_index: np.ndarray  # rows of the demonstrations held out (never trained on)
    history: list = field(default_factory=list)  # (epoch, train loss, held-out loss) per epoch
    obs_scale: ObsScale | None = None  # what training scaled the observations with; applied to raw obs here

    def _inputs(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs if self.obs_scale is None else self.obs_scale(obs), dtype=np.float64)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> int:
        return int(np.argmax(self.net(self._inputs(obs))))

    def __call__(self, obs: np.ndarray) -> int:
        return self.act(obs)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.argmax(self.net(self._inputs(obs)), axis=1)


def stacked_act(policies: list[BCPolicy]):
    """``act_rows(obs)``: row i of obs (S, d) through ``policies[i]``, greedy, as one stacked product per
    layer instead of S calls (a block's seeds evaluated together). Each row is a (1, d) product with
    its own policy's weights, the same bits as ``policies[i].act(obs[i])`` (tests/test_bc.py)."""
    if not policies:
        raise ValueError("no policies to stack")
    first = policies[0]
    scale = None if first.obs_scale is None else first.obs_scale.to_dict()
    if any((None if p.obs_scale is None else p.obs_scale.to_dict()) != scale for p in policies):
        raise ValueError("the stacked policies must share one obs_scale (one setting)")
    layers = [np.stack([p.net.weights[k] for p in policies]) for k in range(len(first.net.weights))]

    def act_rows(obs: np.ndarray) -> np.ndarray:
        h = first._inputs(obs)[:, None, :]  # (S, 1, d)
        w1, b1, w2, b2, w3, b3 = layers
        h = np.tanh(np.matmul(h, w1) + b1[:, None, :])
        h = np.tanh(np.matmul(h, w2) + b2[:, None, :])
        return np.argmax((np.matmul(h, w3) + b3[:, None, :])[:, 0], axis=1)

    return act_rows


def _evaluate(net: nn.Module, x: torch.Tensor, y: torch.Tensor) -> tuple[float, float]:
    if len(y) == 0:
        return math.nan, math.nan
    with torch.no_grad():
        logits = net(x)
        loss = float(nn.functional.cross_entropy(logits, y))
        acc = float((logits.argmax(1) == y).float().mean())
    return loss, acc


def train_bc(demos, n_actions: int, config: BCConfig | None = None, seed: int = 0,
             obs_scale: ObsScale | None = None) -> BCPolicy:
    """Train on ``demos`` (any object with ``obs`` (N, d) and ``actions`` (N,) arrays), their
    observations scaled by ``obs_scale`` if given."""
    set_torch_threads()
    cfg = config or BCConfig()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs = np.asarray(demos.obs, dtype=np.float32)
    actions = np.asarray(demos.actions, dtype=np.int64)
    if obs.ndim != 2 or len(obs) != len(actions) or len(obs) == 0:
        raise ValueError(f"need obs (N, d) and actions (N,), got {obs.shape} and {actions.shape}")
    if actions.min() < 0 or actions.max() >= n_actions:
        raise ValueError(f"actions outside [0, {n_actions})")
    if obs_scale is not None:
        if obs_scale.dim != obs.shape[1]:
            raise ValueError(f"obs_scale has dimension {obs_scale.dim}, the observations {obs.shape[1]}")
        obs = obs_scale(obs)
    perm = rng.permutation(len(obs))
    n_val = int(round(cfg.val_fraction * len(obs)))
    if cfg.val_fraction > 0 and len(obs) >= 2:
        n_val = min(max(n_val, 1), len(obs) - 1)
    else:
        n_val = 0
    val_idx, tr_idx = perm[:n_val], perm[n_val:]
    x_tr, y_tr = torch.from_numpy(obs[tr_idx]), torch.from_numpy(actions[tr_idx])
    x_val, y_val = torch.from_numpy(obs[val_idx]), torch.from_numpy(actions[val_idx])

    net = mlp(obs.shape[1], n_actions, cfg.hidden)
    # foreach: the multi-tensor step, the same bits as the per-tensor default on CPU (measured on a
    # 181-epoch fit) and ~25% less time for a fit of these small tensors
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, foreach=True)
    best_loss, best_epoch, best_state = math.inf, 0, None
    history = []
    since_best = 0
    epoch = 0
    for epoch in range(1, cfg.max_epochs + 1):
        order = torch.from_numpy(rng.permutation(len(tr_idx)))
        total = 0.0
        for start in range(0, len(order), cfg.batch_size):
            b = order[start: start + cfg.batch_size]
            loss = nn.functional.cross_entropy(net(x_tr[b]), y_tr[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        val_loss, _ = _evaluate(net, x_val, y_val)
        history.append((epoch, total / len(order), val_loss))
        if n_val == 0:
            continue
        if val_loss < best_loss - cfg.min_delta:
            best_loss, best_epoch, since_best = val_loss, epoch, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            since_best += 1
            if since_best >= cfg.patience:
                break
    if best_state is not None:
        net.load_state_dict(best_state)
    else:
        best_epoch = epoch
    train_loss, train_acc = _evaluate(net, x_tr, y_tr)
    val_loss, val_acc = _evaluate(net, x_val, y_val)
    return BCPolicy(
        net=NumpyMLP.from_module(net), n_actions=n_actions, train_accuracy=train_acc, heldout_accuracy=val_acc,
        train_loss=train_loss, heldout_loss=val_loss, epochs=epoch, best_epoch=best_epoch,
        heldout_index=np.sort(val_idx), history=history, obs_scale=obs_scale,
    )
