"""Two runs of the same settings and methods compared seed population against seed population: did a
code change (or a machine, or a library version) change what the methods learn?

``python -m suites compare RUN_A RUN_B`` scores each (setting, method) learning curve per seed with
the protocol's metrics (final: last 50 episodes; AUC: mean return over all episodes; final_eval: the
greedy return at the last checkpoint, where both runs recorded checkpoints) and tests run A
against run B with Welch's t-test and the Mann-Whitney U test (two-sided, unpaired: the runs' seeds
are independent draws even when they share numbers). Both tests are reported, uncorrected, per row:
a small p-value says the two runs differ there; a large one is no proof that they are equal, so the
table also shows the difference of means and its 95% Welch interval.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from suites.analysis.metrics import per_seed_metrics
from suites.analysis.stats import welch_df, welch_t
from suites.analysis.tables import markdown_table
from suites.store.phases import checkpoint_rows, training_rows
from suites.store.runs import read_records

METRICS = ("final", "auc", "final_eval")


def _per_seed(run_dir: Path) -> pd.DataFrame:
    records = read_records(run_dir)
    frames = []
    for setting in sorted(records.loc[records["phase"] == "train", "setting"].unique()):
        per_seed = per_seed_metrics(training_rows(records, setting), np.inf, checkpoint_rows(records, setting))
        per_seed.insert(0, "setting", setting)
        frames.append(per_seed)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def compare_runs(run_a: Path, run_b: Path) -> pd.DataFrame:
    """One row per (setting, method, metric) the two runs share: means, difference, 95% CI, p-values."""
    a, b = _per_seed(Path(run_a)), _per_seed(Path(run_b))
    rows = []
    shared = sorted(set(map(tuple, a[["setting", "method"]].values)) & set(map(tuple, b[["setting", "method"]].values)))
    for setting, method in shared:
        xa = a[(a["setting"] == setting) & (a["method"] == method)]
        xb = b[(b["setting"] == setting) & (b["method"] == method)]
        for metric in METRICS:
            va, vb = xa[metric].dropna().to_numpy(float), xb[metric].dropna().to_numpy(float)
            if not (len(va) and len(vb)):  # e.g. final_eval of a run recorded before the checkpoints
                continue
            diff = float(va.mean() - vb.mean())
            _, p_t = welch_t(va, vb)  # NaN with < 2 seeds a side; exact when both sides are constant
            var = va.var(ddof=1) / len(va) + vb.var(ddof=1) / len(vb) if min(len(va), len(vb)) > 1 else np.nan
            half = float(sps.t.ppf(0.975, welch_df(va, vb)) * np.sqrt(var)) if var > 0 else (0.0 if var == 0 else np.nan)
            if np.isnan(var):
                p_u = np.nan
            elif var == 0:  # every seed of both runs the same value (e.g. the step limit)
                p_u = 1.0 if diff == 0 else 0.0
            else:
                p_u = float(sps.mannwhitneyu(va, vb, alternative="two-sided").pvalue)
            rows.append({"setting": setting, "method": method, "metric": metric, "seeds_a": len(va),
                         "seeds_b": len(vb), "mean_a": float(va.mean()), "mean_b": float(vb.mean()),
                         "diff": diff, "ci_low": diff - half, "ci_high": diff + half, "p_welch": float(p_t),
                         "p_mann_whitney": p_u})
    return pd.DataFrame(rows)


def compare_markdown(table: pd.DataFrame, name_a: str, name_b: str) -> str:
    header = ["setting", "method", "metric", f"A: {name_a}", f"B: {name_b}", "A - B (95% CI)", "Welch p", "Mann-Whitney p"]
    body = []
    for r in table.itertuples():
        body.append([r.setting, r.method, r.metric, f"{r.mean_a:.1f} (n={r.seeds_a})", f"{r.mean_b:.1f} (n={r.seeds_b})",
                     f"{r.diff:+.1f} [{r.ci_low:+.1f}, {r.ci_high:+.1f}]", f"{r.p_welch:.3f}", f"{r.p_mann_whitney:.3f}"])
    return markdown_table(header, body)
