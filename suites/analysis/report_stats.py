"""The report's statistics tables for one setting, from its per-seed metrics.

- ``metric_table``: per method and metric, mean, IQM and a 95% bootstrap CI of the mean over seeds
  (fixed random state); episodes-to-threshold as reached k/n and the median of the runs that reached
  it (never-reached runs are censored, not dropped silently).
- ``pairwise_table``: every method against a reference method (PPO, the paper's baseline): two-sided
  Welch t-tests on jump-start, final and AUC, and a censoring-aware Mann-Whitney test on
  episodes-to-threshold, Holm-corrected over all the setting's tests, with the probability of
  improvement (Vargha-Delaney A12) and Hedges' g.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from suites.analysis import stats
from suites.analysis.tables import markdown_table

METRICS = (("jump_start", "jump-start"), ("final", "final"), ("auc", "AUC (mean return)"))
THRESHOLD = ("episodes_to_solved", "episodes to solved")
N_BOOT, SEED = 2000, 0


def _fmt(x: float, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def metric_table(per_seed: pd.DataFrame, labels: dict[str, str]) -> str:
    header = ["method", *(f"{name}: mean [95% CI], IQM" for _, name in METRICS), THRESHOLD[1]]
    rows = []
    for method, g in per_seed.groupby("method", sort=False):
        cells = []
        for col, _ in METRICS:
            v = g[col].to_numpy(float)
            low, high = stats.bootstrap_ci(v, np.mean, N_BOOT, 0.95, SEED) if len(v) > 1 else (math.nan, math.nan)
            cells.append(f"{_fmt(v.mean())} [{_fmt(low)}, {_fmt(high)}], {_fmt(float(stats.iqm(v)))}")
        summary = stats.episodes_to_threshold_summary(g[THRESHOLD[0]].to_numpy(float))
        cells.append(f"reached {summary.n_reached}/{len(g)}, median {_fmt(summary.median_reached, 0)}")
        rows.append([labels.get(method, method), *cells])
    return markdown_table(header, rows)


def pairwise_table(per_seed: pd.DataFrame, labels: dict[str, str], reference: str = "ppo") -> str:
    if reference not in set(per_seed["method"]):
        return ""
    ref = per_seed[per_seed["method"] == reference]
    rows = []
    for method, g in per_seed.groupby("method", sort=False):
        if method == reference:
            continue
        for col, name in METRICS:
            a, b = g[col].to_numpy(float), ref[col].to_numpy(float)
            rows.append((method, name, a.mean() - b.mean(), stats.welch_t(a, b)[1],
                         stats.probability_of_improvement(a, b), stats.hedges_g(a, b)))
        a, b = g[THRESHOLD[0]].to_numpy(float), ref[THRESHOLD[0]].to_numpy(float)
        # fewer episodes is better: PoI of the negated, censored values
        rows.append((method, THRESHOLD[1], math.nan, stats.censored_mann_whitney(a, b)[1],
                     stats.probability_of_improvement(-stats.censored(a), -stats.censored(b)), math.nan))
    if not rows:
        return ""
    pvals = np.array([r[3] for r in rows], dtype=float)
    _, adjusted = stats.holm(pvals)
    header = [f"method vs {labels.get(reference, reference)}", "metric", "difference", "p (Welch / censored MW)",
              "p (Holm)", "P(improvement)", "Hedges' g"]
    body = []
    for (method, name, diff, p, poi, g), p_holm in zip(rows, adjusted):
        body.append([labels.get(method, method), name, _fmt(diff), _fmt(p, 3), _fmt(p_holm, 3), _fmt(poi, 2),
                     _fmt(g, 2)])
    return markdown_table(header, body)
