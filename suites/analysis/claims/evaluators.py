"""One evaluator per claim kind: the statistics of one elementary test on the per-seed table.

Input ``arms``: the per-seed table (one row per setting, method and seed; metric columns, NaN =
missing except ``episodes_to_solved`` where NaN = never reached) split by (setting, method),
:func:`split`. Each evaluator returns an
:class:`ElementResult` with its raw p-values (for / against, :mod:`.hypotheses`); correcting
them and deciding the verdict happen elsewhere (:mod:`.evaluate`, :mod:`.verdict`).

- ``compare``: Welch's t on ``method - baseline`` (``episodes_to_solved``: Mann-Whitney U with
  never-reached ranked worst; its two p-values are the two one-sided U tests).
- ``level``: one-sample t of the method's mean against the claim's ``value``.
- ``slope``: least-squares slope of the per-seed values on the setting's position 0, 1, 2, ...
- ``slope_difference``: the method's slope minus the baseline's (the interaction term of a
  regression with one slope per method), standard errors added in quadrature, Welch-Satterthwaite df.
- ``spread``: Brown-Forsythe: Welch's t on the absolute deviations from each arm's median
  ("smaller variance" = smaller mean deviation).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from suites.analysis import stats
from suites.analysis.claims.hypotheses import t_pvalues
from suites.analysis.claims.results import ElementResult
from suites.definition.claims import CENSORED_METRICS, Element


Arms = dict  # (setting, method) -> {column: that arm's values, one per seed}


def split(per_seed: pd.DataFrame) -> Arms:
    """The per-seed table as numpy columns per arm (looks and simulations slice it many times)."""
    numeric = [c for c in per_seed.columns if c not in ("setting", "method") and
               pd.api.types.is_numeric_dtype(per_seed[c])]
    return {key: {c: rows[c].to_numpy(dtype=float) for c in numeric}
            for key, rows in per_seed.groupby(["setting", "method"], sort=False)}


def below(arms: Arms, n: int) -> Arms:
    """Only the seeds below ``n`` (what a look at ``n`` seeds saw)."""
    out = {}
    for key, cols in arms.items():
        keep = cols["seed"] < n
        out[key] = {c: v[keep] for c, v in cols.items()}
    return out


def values(arms: Arms, setting: str, method: str, metric: str) -> np.ndarray:
    cols = arms.get((setting, method))
    if cols is None or metric not in cols or cols[metric].size == 0:
        return np.empty(0)
    v = cols[metric]
    return v if metric in CENSORED_METRICS else v[~np.isnan(v)]


def _sign(e: Element) -> float:
    return 1.0 if e.direction == "greater" else -1.0


def _welch_parts(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """(mean difference, standard error, Welch df) of ``a - b``."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    return float(a.mean() - b.mean()), se, stats.welch_df(a, b) if se > 0 else math.nan


def _boot_diff(resampled):
    return np.mean([a.mean(axis=-1) - b.mean(axis=-1) for a, b in resampled.values()], axis=0)


def _ci(groups: dict, statistic, n_boot: int, seed: int) -> tuple[float, float]:
    if n_boot <= 0 or any(min(np.size(x) for x in g) < 2 for g in groups.values()):
        return math.nan, math.nan  # a bootstrap of one seed is a point, not an interval
    return stats.stratified_bootstrap_ci(groups, statistic, n_boot, 0.95, seed)


def _finish(r: ElementResult, d: float, se: float, df: float) -> ElementResult:
    e = r.element
    r.estimate, r.se = d, se
    r.p_for, r.p_against = t_pvalues(e.hypothesis, d, se, df, e.margin)
    return r


def compare(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    s = e.settings[0]
    a, b = values(df, s, e.method, e.metric), values(df, s, e.baseline, e.metric)
    r = ElementResult(e, n_method=a.size, n_baseline=b.size)
    if min(a.size, b.size) < 2:
        r.missing = f"{min(a.size, b.size)} seed(s) on a side"
        return r
    if e.metric in CENSORED_METRICS:
        return _censored(r, a, b, n_boot, seed)
    diff, se, dfree = _welch_parts(a, b)
    sign = _sign(e)
    r.mean_method, r.mean_baseline, r.difference = float(a.mean()), float(b.mean()), diff
    r.poi = stats.probability_of_improvement(sign * a, sign * b)
    r.ci = _ci({s: (a, b)}, _boot_diff, n_boot, seed)
    return _finish(r, sign * diff, se, dfree)


def _censored(r: ElementResult, a: np.ndarray, b: np.ndarray, n_boot: int, seed: int) -> ElementResult:
    e = r.element
    opposite = "less" if e.direction == "greater" else "greater"
    ac, bc = stats.censored(a), stats.censored(b)
    sign = _sign(e)
    r.test, r.center = "mann-whitney", "median"
    r.p_for = stats.censored_mann_whitney(a, b, alternative=e.direction)[1]
    r.p_against = stats.censored_mann_whitney(a, b, alternative=opposite)[1]
    r.poi = stats.probability_of_improvement(sign * ac, sign * bc)
    r.estimate = r.poi - 0.5
    r.mean_method, r.mean_baseline = float(np.median(ac)), float(np.median(bc))
    both_inf = math.isinf(r.mean_method) and math.isinf(r.mean_baseline)
    r.difference = math.nan if both_inf else r.mean_method - r.mean_baseline
    if n_boot > 0:
        def poi(resampled):
            return np.mean([stats._poi_matrix(sign * x, sign * y) for x, y in resampled.values()], axis=0)
        r.ci = stats.stratified_bootstrap_ci({"s": (ac, bc)}, poi, n_boot, 0.95, seed)
    r.note = f"reached {int(np.isfinite(ac).sum())}/{ac.size} vs {int(np.isfinite(bc).sum())}/{bc.size}"
    return r


def level(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    a = values(df, e.settings[0], e.method, e.metric)
    r = ElementResult(e, n_method=a.size, test="one-sample t", mean_method=math.nan, mean_baseline=e.value)
    if a.size < 2:
        r.missing = f"{a.size} seed(s)"
        return r
    r.mean_method = float(a.mean())
    r.difference = r.mean_method - e.value
    if n_boot > 0:
        lo, hi = stats.bootstrap_ci(a, np.mean, n_boot, 0.95, seed)
        r.ci = (lo - e.value, hi - e.value)
    se = float(a.std(ddof=1) / math.sqrt(a.size))
    return _finish(r, _sign(e) * r.difference, se, a.size - 1)


def _xy(df: Arms, settings: tuple[str, ...], method: str, metric: str):
    vals = [values(df, s, method, metric) for s in settings]
    x = np.concatenate([np.full(v.size, float(i)) for i, v in enumerate(vals)])
    return x, np.concatenate(vals), vals


def _ols(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(slope, standard error, residual df); nan when the slope is not identified."""
    if x.size < 3 or np.all(x == x[0]):
        return math.nan, math.nan, math.nan
    xc = x - x.mean()
    slope = float((xc * (y - y.mean())).sum() / (xc**2).sum())
    resid = y - y.mean() - slope * xc
    dfree = x.size - 2
    se = math.sqrt(float((resid**2).sum()) / dfree / float((xc**2).sum()))
    return slope, se, float(dfree)


def _boot_slope(settings):
    def stat(resampled):
        ys = [resampled[s] for s in settings]
        x = np.concatenate([np.full(y.shape[-1], float(i)) for i, y in enumerate(ys)])
        y = np.concatenate(ys, axis=-1)
        xc = x - x.mean()
        return ((y - y.mean(axis=-1, keepdims=True)) * xc).sum(axis=-1) / (xc**2).sum()
    return stat


def slope(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    x, y, vals = _xy(df, e.settings, e.method, e.metric)
    r = ElementResult(e, n_method=y.size, test="ols slope", center="slope")
    if min(v.size for v in vals) < 1 or y.size < 3:
        r.missing = "too few seeds per setting"
        return r
    b, se, dfree = _ols(x, y)
    r.mean_method = r.difference = b
    if n_boot > 0 and min(v.size for v in vals) >= 2:
        r.ci = stats.stratified_bootstrap_ci(dict(zip(e.settings, vals)), _boot_slope(e.settings), n_boot, 0.95, seed)
    return _finish(r, _sign(e) * b, se, dfree)


def slope_difference(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    xm, ym, vm = _xy(df, e.settings, e.method, e.metric)
    xb, yb, vb = _xy(df, e.settings, e.baseline, e.metric)
    r = ElementResult(e, n_method=ym.size, n_baseline=yb.size, test="slope difference", center="slope difference")
    if min(min(v.size for v in vm), min(v.size for v in vb)) < 1 or min(ym.size, yb.size) < 3:
        r.missing = "too few seeds per setting"
        return r
    bm, sem, dfm = _ols(xm, ym)
    bb, seb, dfb = _ols(xb, yb)
    r.mean_method, r.mean_baseline, r.difference = bm, bb, bm - bb
    se = math.sqrt(sem**2 + seb**2)
    dfree = se**4 / (sem**4 / dfm + seb**4 / dfb) if se > 0 else math.nan
    if n_boot > 0 and min(v.size for v in vm + vb) >= 2:
        groups = {f"{s}|m": v for s, v in zip(e.settings, vm)} | {f"{s}|b": v for s, v in zip(e.settings, vb)}
        stat_m = _boot_slope([f"{s}|m" for s in e.settings])
        stat_b = _boot_slope([f"{s}|b" for s in e.settings])
        r.ci = stats.stratified_bootstrap_ci(groups, lambda res: stat_m(res) - stat_b(res), n_boot, 0.95, seed)
    return _finish(r, _sign(e) * r.difference, se, dfree)


def spread(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    s = e.settings[0]
    a, b = values(df, s, e.method, e.metric), values(df, s, e.baseline, e.metric)
    r = ElementResult(e, n_method=a.size, n_baseline=b.size, test="brown-forsythe", center="spread")
    if min(a.size, b.size) < 2:
        r.missing = f"{min(a.size, b.size)} seed(s) on a side"
        return r
    da, db = np.abs(a - np.median(a)), np.abs(b - np.median(b))
    diff, se, dfree = _welch_parts(da, db)
    r.mean_method, r.mean_baseline, r.difference = float(da.mean()), float(db.mean()), diff
    r.ci = _ci({s: (da, db)}, _boot_diff, n_boot, seed)
    return _finish(r, _sign(e) * diff, se, dfree)


EVALUATORS = {"compare": compare, "level": level, "slope": slope, "slope_difference": slope_difference,
              "spread": spread}


def evaluate_element(df: Arms, e: Element, n_boot: int = 2000, seed: int = 0) -> ElementResult:
    return EVALUATORS[e.kind](df, e, n_boot, seed)
