"""The 2x64 Tanh networks the paper uses everywhere, in torch (to train) and numpy (to act fast).

Acting one observation at a time through torch costs ~26 us per forward pass on one thread; the
same network in numpy costs ~5 us. Learners therefore train the torch module and act with a numpy
copy of its weights, refreshed after every update.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from torch import nn

# torch is imported where it is used: acting (experts, policies, the dry-run, the command line's
# one-line errors) needs only numpy, and importing torch costs seconds per process


def mlp(in_dim: int, out_dim: int, hidden: int = 64) -> nn.Sequential:
    """Linear-Tanh-Linear-Tanh-Linear; the output layer is left linear (logits or a value)."""
    from torch import nn

    return nn.Sequential(
        nn.Linear(in_dim, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, out_dim)
    )


def forward(weights: list[np.ndarray], x: np.ndarray) -> np.ndarray:
    """The :func:`mlp` network in numpy. ``weights`` = [W1, b1, W2, b2, W3, b3], every W of shape
    (in, out) (torch's ``Linear.weight`` transposed); ``x`` is (d,) or (N, d)."""
    w1, b1, w2, b2, w3, b3 = weights
    h = np.tanh(x @ w1 + b1)
    h = np.tanh(h @ w2 + b2)
    return h @ w3 + b3


class NumpyMLP:
    """A float64 numpy copy of a :func:`mlp` module for acting: ``__call__`` maps (d,) or (N, d)
    inputs to outputs through :func:`forward`."""

    def __init__(self, weights: list[np.ndarray]):
        # weights = [W1, b1, W2, b2, W3, b3] with W of shape (in, out)
        self.weights = [np.asarray(w, dtype=np.float64) for w in weights]

    @classmethod
    def from_module(cls, module: nn.Sequential) -> "NumpyMLP":
        from torch import nn

        linears = [m for m in module if isinstance(m, nn.Linear)]
        weights = []
        for layer in linears:
            weights.append(layer.weight.detach().numpy().T.copy())
            weights.append(layer.bias.detach().numpy().copy())
        return cls(weights)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return forward(self.weights, x)


def softmax(logits: np.ndarray) -> np.ndarray:
    z = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


def keep_freed_memory() -> None:
    """Let glibc reuse freed memory instead of unmapping it (a trial's worker process, once).

    The PPO update's temporaries are ~0.5 MB each; glibc serves such blocks with a fresh mmap and
    unmaps them when freed, so every temporary page-faults again on first touch. That cost more
    than the arithmetic (measured: one update 15.9 ms, 10.6 ms with this). The process keeps its
    peak heap instead, a few hundred MB at most for a trial.
    """
    global _HEAP_KEPT
    if _HEAP_KEPT:
        return
    _HEAP_KEPT = True
    import ctypes
    import platform

    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD: blocks below 1 GiB come from the heap
        libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD: keep up to 1 GiB of freed heap


_HEAP_KEPT = False


def set_torch_threads() -> None:
    """One torch thread per trial: trials run side by side on the cores, not inside one."""
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
