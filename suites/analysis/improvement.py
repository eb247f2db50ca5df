"""The report's rliable-style panel: probability of improvement of each method over PPO, per setting.

P(X > Y) (:func:`suites.analysis.stats.probability_of_improvement`) is the chance that a random seed
of method X ends above a random seed of PPO, ties counted half; its 95% CI is a stratified bootstrap
over seeds (:func:`suites.analysis.stats.stratified_bootstrap_ci`, both methods' seeds resampled
independently, fixed random state), as in rliable's probability-of-improvement plot.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from suites.analysis import stats
from suites.analysis.figures import (BOOT_SEED, CONFIDENCE, N_BOOT, in_registry_order, label, method_style,
                                     save_figure)
from suites.definition.protocol import FINAL_EPISODES

BASELINE = "ppo"
METRICS = {"final_eval": "final greedy evaluation", "final": f"final return (last {FINAL_EPISODES} episodes)"}


def per_seed_values(sub: pd.DataFrame) -> tuple[str, dict[str, np.ndarray]]:
    """(metric, {method: per-seed values}) of one setting's rows of the report's per-seed table.

    ``final_eval`` where every row has it (so greedy evaluations are compared with greedy
    evaluations), else ``final``. A learner's learning-curve row (it has an ``episodes`` count) is
    its seed's value; an evaluation row of the same method (checkpoints) is not a second seed.
    """
    if "episodes" in sub:
        learners = sub.loc[sub["episodes"].notna(), "method"].unique()
        sub = sub[~sub["method"].isin(learners) | sub["episodes"].notna()]
    metric = "final_eval" if "final_eval" in sub and sub["final_eval"].notna().all() else "final"
    values = {m: g[metric].dropna().to_numpy(dtype=float) for m, g in sub.groupby("method", sort=False)}
    return metric, {m: v for m, v in values.items() if v.size}


def poi_table(table: pd.DataFrame, settings: list[str] | None = None, baseline: str = BASELINE) -> pd.DataFrame:
    """One row per (setting, method other than ``baseline``): metric, n, n_baseline, poi, low, high.

    ``table``: the report's per-seed metrics (columns setting, method, seed, final[, final_eval]).
    ``settings``: which settings, in order (default: the table's). A setting without the baseline
    has no rows.
    """
    rows = []
    for setting in settings if settings is not None else list(dict.fromkeys(table["setting"])):
        metric, values = per_seed_values(table[table["setting"] == setting])
        if baseline not in values:
            continue
        base = values[baseline]
        for method, x in values.items():
            if method == baseline:
                continue
            low, high = stats.stratified_bootstrap_ci(
                {setting: (x, base)}, statistic=lambda r, s=setting: stats._poi_matrix(*r[s]),
                n_boot=N_BOOT, confidence=CONFIDENCE, seed=BOOT_SEED)
            rows.append({"setting": setting, "method": method, "metric": metric, "n": x.size,
                         "n_baseline": base.size, "poi": stats.probability_of_improvement(x, base),
                         "low": low, "high": high})
    return pd.DataFrame(rows, columns=["setting", "method", "metric", "n", "n_baseline", "poi", "low", "high"])


def poi_figure(table: pd.DataFrame, out: Path, methods: dict, settings: list[str] | None = None,
               baseline: str = BASELINE, stem: str = "fig_poi") -> str | None:
    """Write ``stem``.png/.pdf: one panel per setting, P(X > baseline) with its CI and a line at 0.5.

    Every panel has the same rows (the methods of all panels, in registry order; a method a setting
    lacks leaves its row empty), so a method is read across settings along one line. Returns the
    PNG's name, or None when no setting has the baseline and another method.
    """
    poi = poi_table(table, settings, baseline)
    if poi.empty:
        return None
    rows = in_registry_order(dict.fromkeys(poi["method"]), methods)
    y = {m: len(rows) - 1 - i for i, m in enumerate(rows)}  # first method on top
    panels = list(poi.groupby("setting", sort=False))
    ncol = min(3, len(panels))
    nrow = -(-len(panels) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(max(3.3 * ncol + 2.2, 6.4), (0.9 + 0.3 * len(rows)) * nrow + 0.7),
                             dpi=110, squeeze=False, sharey=True, layout="constrained")
    base = label(methods, baseline)
    one_metric = poi["metric"].nunique() == 1
    one_n = poi[["n", "n_baseline"]].stack().nunique() == 1
    for ax, (setting, g) in zip(axes.flat, panels):
        for row in g.itertuples():
            color = method_style(row.method).color
            ax.plot([row.low, row.high], [y[row.method]] * 2, color=color, lw=6, alpha=0.55, solid_capstyle="butt")
            ax.plot(row.poi, y[row.method], "o", color=color, mec="white", ms=6)
            if not one_n:  # else the title says it once
                ax.annotate(f"n={row.n}", (1.0, y[row.method]), xytext=(4, 0), textcoords="offset points",
                            xycoords=("axes fraction", "data"), va="center", fontsize=7, color="0.35")
        ax.axvline(0.5, color="0.3", ls="--", lw=1)
        ax.set_xlim(-0.03, 1.03)
        ax.set_xlabel(f"P(X > {base})", fontsize=9)
        metric = "" if one_metric else f" ({METRICS[g['metric'].iloc[0]]})"
        ax.set_title(f"{setting}{metric}" + ("" if one_n else f", {base} n={g['n_baseline'].iloc[0]}"), fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    axes[0, 0].set_yticks(list(y.values()), [label(methods, m) for m in y])
    axes[0, 0].set_ylim(-0.6, len(rows) - 0.4)
    for i, ax in enumerate(axes.flat):
        ax.tick_params(axis="y", labelsize=8, labelleft=i % ncol == 0)  # the first column names the rows
    for ax in axes.flat[len(panels):]:
        ax.set_axis_off()
    what = f"on the {METRICS[poi['metric'].iloc[0]]}" if one_metric else "per seed"
    seeds = f", {poi['n'].iloc[0]} seeds each" if one_n else ""
    fig.suptitle(f"Probability of improvement P(X > {base}) {what}{seeds}\n"
                 f"bars: {CONFIDENCE:.0%} stratified bootstrap CI over seeds; dashed line: no tendency (0.5)",
                 fontsize=9)
    save_figure(fig, out, stem)
    return f"{stem}.png"
