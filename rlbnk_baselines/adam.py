"""torch.optim.Adam's step in numpy, for stacked seeds: the one Adam of the numpy learners (PPO, and
DQfD's numpy reference backend; the compiled DQfD update has the same arithmetic in numba).

Each row of the (S, size) arrays is one seed's flat parameter vector with its own moments and step
count; the caller gives each seed's bias corrections, so a seed's numbers never depend on the stack.
"""

from __future__ import annotations

import numpy as np


def adam_step(theta: np.ndarray, grad: np.ndarray, m: np.ndarray, v: np.ndarray, step: np.ndarray,
              bc2_sqrt: np.ndarray, eps: float, beta1: float, beta2: float,
              scratch: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """In place on theta, m and v (float32, (S, size)): m += (1 - b1) (g - m); v = b2 v + (1 - b2) g g;
    theta -= step m / (sqrt(v) / bc2_sqrt + eps), with ``step`` = lr / (1 - b1^t) and ``bc2_sqrt`` =
    sqrt(1 - b2^t) per seed, (S, 1) float32: torch's formula and order of operations. ``scratch``: two
    arrays of theta's shape to work in (made here when None)."""
    tmp, tmp2 = scratch if scratch is not None else (np.empty_like(theta), np.empty_like(theta))
    np.subtract(grad, m, out=tmp)
    tmp *= 1.0 - beta1
    m += tmp
    v *= beta2
    np.multiply(grad, 1.0 - beta2, out=tmp)
    tmp *= grad
    v += tmp
    np.sqrt(v, out=tmp)
    tmp /= bc2_sqrt
    tmp += np.float32(eps)
    np.multiply(m, step, out=tmp2)
    tmp2 /= tmp
    theta -= tmp2
