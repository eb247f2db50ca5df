"""Learning-curve metrics: on plain arrays (one run's per-episode returns, in episode order), and per
seed on a run's records. The windows are the suite's protocol (:mod:`suites.definition.protocol`)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from suites.definition.protocol import FINAL_EPISODES, JUMP_START_EPISODES, SOLVED_WINDOW


def jump_start(returns: np.ndarray, n: int = JUMP_START_EPISODES) -> float:
    """Mean return of the first ``n`` episodes."""
    returns = np.asarray(returns, dtype=float)
    return float(returns[:n].mean())


def final_performance(returns: np.ndarray, n: int = FINAL_EPISODES) -> float:
    """Mean return of the last ``n`` episodes."""
    returns = np.asarray(returns, dtype=float)
    return float(returns[-n:].mean())


def episodes_to_threshold(returns: np.ndarray, threshold: float, window: int = SOLVED_WINDOW) -> float:
    """First episode (1-based) at which the mean of the last ``window`` episodes reaches ``threshold``.

    NaN when it never does (a censored run: it did not reach the threshold within its budget).
    Episodes before the first full window are not counted.
    """
    returns = np.asarray(returns, dtype=float)
    if len(returns) < window:
        return float("nan")
    # window sums from a running sum, against threshold x window: exact for integer returns, and the
    # same bits on every CPU (np.convolve's dot goes through BLAS, whose kernels round a mean of
    # exactly the threshold either way: 25.0 or 24.999... for a Catcher window summing to 500)
    total = np.cumsum(np.insert(returns, 0, 0.0))
    hits = np.flatnonzero(total[window:] - total[:-window] >= threshold * window)
    return float(hits[0] + window) if len(hits) else float("nan")


def moving_average(returns: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes (shorter at the start), same length as the input."""
    returns = np.asarray(returns, dtype=float)
    csum = np.cumsum(np.insert(returns, 0, 0.0))
    idx = np.arange(1, len(returns) + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)


def per_seed_metrics(train: pd.DataFrame, solved: float, checkpoints: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per (method, seed) of learning curves: jump-start, final, AUC, episodes to solved, and
    ``final_eval``: the mean greedy return of the seed's checkpoint after its last training episode
    (``checkpoints``: the setting's checkpoint rows; NaN for a seed without that checkpoint, e.g. a
    run recorded before the checkpoints)."""
    greedy = pd.Series(dtype=float)
    if checkpoints is not None and len(checkpoints):
        greedy = checkpoints.groupby(["method", "seed", "after_episode"])["true_return"].mean()
    rows = []
    for (method, seed), run in train.groupby(["method", "seed"], sort=True):
        returns = run.sort_values("episode")["true_return"].to_numpy()
        wall = float(run["wall_time"].max())
        rows.append({
            "method": method,
            "seed": int(seed),
            "episodes": len(returns),
            "jump_start": jump_start(returns),
            "final": final_performance(returns),
            "auc": float(returns.mean()),
            "episodes_to_solved": episodes_to_threshold(returns, solved),
            "final_eval": float(greedy.get((method, seed, int(run["episode"].max())), np.nan)),
            "knowledge_share": float(np.average(run["knowledge_share"], weights=run["length"])),
            "env_steps": int(run["env_steps"].max()),
            "steps_per_s": float(run["env_steps"].max() / wall) if wall > 0 else float("nan"),
        })
    return pd.DataFrame(rows)


EVAL_COLUMNS = ["setting", "method", "seed", "eval_return", "jump_start", "final", "auc", "final_eval"]


def per_seed_evals(evals: pd.DataFrame) -> pd.DataFrame:
    """One row per (setting, method, seed) of fixed-policy or noise evaluations: their mean return.

    A flat line has no learning curve, so its jump-start, final, AUC and final greedy evaluation are
    all that mean, which lets claims compare learners with fixed policies (e.g. Imitation) on the
    same metric; ``final_eval`` is the like-for-like one (both greedy evaluation returns).
    """
    if evals.empty:
        return pd.DataFrame(columns=EVAL_COLUMNS)
    g = evals.groupby(["setting", "method", "seed"], sort=True)["true_return"].mean().rename("eval_return")
    out = g.reset_index()
    for col in ("jump_start", "final", "auc", "final_eval"):
        out[col] = out["eval_return"]
    return out[EVAL_COLUMNS]
