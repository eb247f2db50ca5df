"""Learning-curve metrics on plain arrays (one run's per-episode returns, in episode order)."""

from __future__ import annotations

import numpy as np


def jump_start(returns: np.ndarray, n: int = 20) -> float:
    """Mean return of the first ``n`` episodes."""
    returns = np.asarray(returns, dtype=float)
    return float(returns[:n].mean())


def final_performance(returns: np.ndarray, n: int = 50) -> float:
    """Mean return of the last ``n`` episodes."""
    returns = np.asarray(returns, dtype=float)
    return float(returns[-n:].mean())


def episodes_to_threshold(returns: np.ndarray, threshold: float, window: int = 20) -> float:
    """First episode (1-based) at which the mean of the last ``window`` episodes reaches ``threshold``.

    NaN when it never does (a censored run: it did not reach the threshold within its budget).
    Episodes before the first full window are not counted.
    """
    returns = np.asarray(returns, dtype=float)
    if len(returns) < window:
        return float("nan")
    trailing = np.convolve(returns, np.ones(window) / window, mode="valid")
    hits = np.flatnonzero(trailing >= threshold)
    return float(hits[0] + window) if len(hits) else float("nan")


def moving_average(returns: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes (shorter at the start), same length as the input."""
    returns = np.asarray(returns, dtype=float)
    csum = np.cumsum(np.insert(returns, 0, 0.0))
    idx = np.arange(1, len(returns) + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)
