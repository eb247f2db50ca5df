"""One evaluator per claim kind: the statistics of one elementary test on the per-seed table.

Input ``arms``: the per-seed table (one row per setting, method and seed; metric columns, NaN =
missing except ``episodes_to_solved`` where NaN = never reached; ``return_cap``: the task's largest
return, NaN where there is none) split by (setting, method), :func:`split`. Each evaluator returns
an :class:`ElementResult` with its raw p-values (for / against, :mod:`.hypotheses`, computed by the
randomisation tests of :mod:`.resampling`); correcting them and deciding the verdict happen
elsewhere (:mod:`.evaluate`, :mod:`.verdict`).

- ``compare``: the mean difference ``method - baseline``, studentized permutation and bootstrap-t tests (both must reject)
  (``episodes_to_solved``: the probability of improvement, never-reached ranked worst, permutation
  test of P = 0.5).
- ``level``: the method's median against the claim's ``value``, exact sign test.
- ``slope``: least-squares slope of the per-seed values on the setting's position 0, 1, 2, ...
- ``slope_difference``: the method's slope minus the baseline's, labels permuted within settings.
- ``spread``: the ratio of standard deviations ``SD(method) / SD(baseline)`` (``margin``: the
  factor that matters), median-centred permutation test.

No test decides with fewer than :data:`MIN_SEEDS` seeds in an arm (in a setting, for slopes), or
from a statistic without variance (both arms constant): those are "inconclusive" with a note. When
every value of every arm a two-arm test reads sits at the task's largest return, from
:data:`MIN_SEEDS` seeds on, the test is "tied at the cap": the metric cannot tell the methods apart
there (an adaptive run asks such a test for more seeds until its last look, :mod:`.evaluate`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from suites.analysis import stats
from suites.analysis.claims import resampling as perm
from suites.analysis.claims.hypotheses import pvalues, thresholds
from suites.analysis.claims.results import ElementResult
from suites.definition.claims import CENSORED_METRICS, Element

MIN_SEEDS = 5
PLANNING_POI = 0.71  # Vargha and Delaney's "large" effect: rank claims have no margin to plan at
MEDIAN_SE = math.sqrt(math.pi / 2)  # se(median) = sqrt(pi / 2) sd / sqrt(n) for normal data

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


def cap(arms: Arms, setting: str, method: str) -> float:
    """The largest return the arm's task allows (NaN: none, or not known)."""
    cols = arms.get((setting, method))
    c = cols.get("return_cap") if cols is not None else None
    if c is None or c.size == 0 or np.isnan(c).all():
        return math.nan
    return float(np.nanmax(c))


def at_cap(arms: Arms, e: Element, samples: list[tuple[str, str, np.ndarray]]) -> bool:
    """Every value of every (setting, method, values) sample at its task's largest return."""
    if e.metric in CENSORED_METRICS or not samples:
        return False
    for s, m, v in samples:
        c = cap(arms, s, m)
        if math.isnan(c) or v.size == 0 or not np.all(np.abs(v - c) <= 1e-9 * max(1.0, abs(c))):
            return False
    return True


def margin_of(e: Element) -> float | None:
    """The margin in the units the test's statistic is oriented in (a spread's: the log of its factor)."""
    if e.kind == "spread" and e.margin is not None:
        return math.log(e.margin)
    return e.margin


def _sign(e: Element) -> float:
    return 1.0 if e.direction == "greater" else -1.0


def _boot_diff(resampled):
    return np.mean([a.mean(axis=-1) - b.mean(axis=-1) for a, b in resampled.values()], axis=0)


def _ci(groups: dict, statistic, n_boot: int, seed: int) -> tuple[float, float]:
    if n_boot <= 0 or any(min(np.size(x) for x in g) < 2 for g in groups.values()):
        return math.nan, math.nan  # a bootstrap of one seed is a point, not an interval
    return stats.stratified_bootstrap_ci(groups, statistic, n_boot, 0.95, seed)


def _bounds(e: Element) -> tuple:
    """The tests' boundaries in the units of ``difference`` (not oriented)."""
    return tuple(sorted(_sign(e) * c for c in thresholds(e.hypothesis, e.margin)))


def _withhold(r: ElementResult, why: str) -> ElementResult:
    """No verdict from this look: p-values that never reject, and the reason."""
    r.p_for = r.p_against = math.nan
    r.note = why
    return r


def _decide(r: ElementResult, pv, margin: float | None, n_min: int, constant: bool, tied: bool) -> ElementResult:
    """The p-values for and against, unless a guard withholds them."""
    if n_min < MIN_SEEDS:  # first: a tie is a verdict too, and no verdict comes from fewer seeds
        return _withhold(r, f"{n_min} seed(s) in an arm; a verdict needs {MIN_SEEDS}")
    if tied:
        r.tied = True
        return _withhold(r, "every seed of every arm at the task's largest return")
    if constant:
        return _withhold(r, "no variance in either arm: a verdict would rest on a zero standard error")
    r.p_for, r.p_against = pvalues(r.element.hypothesis, pv, margin)
    return r


def _oriented(e: Element, pv):
    """p-values of the oriented statistic from those of the raw one: "greater" keeps them, "less"
    tests the mirrored threshold with the sides swapped."""
    if e.direction == "greater":
        return pv
    return lambda c: pv(-c)[::-1]


def compare(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    s = e.settings[0]
    a, b = values(df, s, e.method, e.metric), values(df, s, e.baseline, e.metric)
    r = ElementResult(e, n_method=a.size, n_baseline=b.size, test="permutation + bootstrap-t")
    if min(a.size, b.size) < 2:
        r.missing = f"{min(a.size, b.size)} seed(s) on a side"
        return r
    if e.metric in CENSORED_METRICS:
        return _censored(r, a, b, n_boot, seed)
    sign = _sign(e)
    r.mean_method, r.mean_baseline = float(a.mean()), float(b.mean())
    r.difference = r.mean_method - r.mean_baseline
    r.estimate = sign * r.difference
    r.poi = stats.probability_of_improvement(sign * a, sign * b)
    r.ci = _ci({s: (a, b)}, _boot_diff, n_boot, seed)
    r.bounds = _bounds(e)
    r.sd_unit = math.sqrt(a.var(ddof=1) + b.var(ddof=1))
    top = cap(df, s, e.method)
    top = None if math.isnan(top) else top
    pv = _oriented(e, lambda c: perm.mean_difference(a, b, c, top, seed=seed))
    floors = [(max(perm.cap_floor(a, b, sign * c, top)), abs(c) / top) for c in thresholds(e.hypothesis, e.margin)
              if top]
    floor, rate = max(floors, default=(0.0, 0.0))
    r.cap_floor, r.cap_rate = floor, (rate if floor > 0 else 0.0)  # a rate only where a floor binds
    tied = at_cap(df, e, [(s, e.method, a), (s, e.baseline, b)])
    return _decide(r, pv, e.margin, min(a.size, b.size), a.var() == 0 and b.var() == 0, tied)


def _censored(r: ElementResult, a: np.ndarray, b: np.ndarray, n_boot: int, seed: int) -> ElementResult:
    e = r.element
    ac, bc = stats.censored(a), stats.censored(b)
    sign = _sign(e)
    r.test, r.center, r.null_value = "permutation (PoI)", "poi", 0.5
    r.poi = stats.probability_of_improvement(sign * ac, sign * bc)
    r.estimate, r.difference, r.bounds = r.poi - 0.5, r.poi, (0.5,)
    r.mean_method, r.mean_baseline = float(np.median(ac)), float(np.median(bc))
    if n_boot > 0:
        def poi(resampled):
            return np.mean([stats._poi_matrix(sign * x, sign * y) for x, y in resampled.values()], axis=0)
        r.ci = stats.stratified_bootstrap_ci({"s": (ac, bc)}, poi, n_boot, 0.95, seed)
    r.sd_unit = 1 / math.sqrt(6)  # se(PoI) ~ 1 / sqrt(6 n) per arm (Noether)
    r.effect_unit = PLANNING_POI - 0.5
    both = np.concatenate([ac, bc])
    r = _decide(r, lambda c: perm.poi(sign * ac, sign * bc, seed=seed), None, min(a.size, b.size),
                bool(np.all(both == both[0])), False)
    reached = f"reached {int(np.isfinite(ac).sum())}/{ac.size} vs {int(np.isfinite(bc).sum())}/{bc.size}"
    r.note = reached + (f"; {r.note}" if r.note else "")
    return r


def level(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    a = values(df, e.settings[0], e.method, e.metric)
    r = ElementResult(e, n_method=a.size, test="sign test", center="median", mean_method=math.nan,
                      mean_baseline=e.value)
    if a.size < 2:
        r.missing = f"{a.size} seed(s)"
        return r
    sign = _sign(e)
    r.mean_method = float(np.median(a))
    r.difference = r.mean_method - e.value
    r.estimate = sign * r.difference
    if n_boot > 0:
        lo, hi = stats.bootstrap_ci(a, np.median, n_boot, 0.95, seed)
        r.ci = (lo - e.value, hi - e.value)
    r.bounds = _bounds(e)
    r.sd_unit = MEDIAN_SE * float(a.std(ddof=1))
    pv = _oriented(e, lambda c: perm.sign_test(a - e.value, c))
    return _decide(r, pv, e.margin, a.size, False, False)  # a median needs no variance


def _xy(df: Arms, settings: tuple[str, ...], method: str, metric: str):
    vals = [values(df, s, method, metric) for s in settings]
    x = np.concatenate([np.full(v.size, float(i)) for i, v in enumerate(vals)])
    return x, np.concatenate(vals), vals


def _ols(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(slope, residual standard deviation); nan when the slope is not identified."""
    if x.size < 3 or np.all(x == x[0]):
        return math.nan, math.nan
    xc = x - x.mean()
    slope = float((xc * (y - y.mean())).sum() / (xc**2).sum())
    resid = y - y.mean() - slope * xc
    return slope, math.sqrt(float((resid**2).sum()) / (x.size - 2))


def _boot_slope(settings):
    def stat(resampled):
        ys = [resampled[s] for s in settings]
        x = np.concatenate([np.full(y.shape[-1], float(i)) for i, y in enumerate(ys)])
        y = np.concatenate(ys, axis=-1)
        xc = x - x.mean()
        return ((y - y.mean(axis=-1, keepdims=True)) * xc).sum(axis=-1) / (xc**2).sum()
    return stat


def _per_seed_sxx(k: int) -> float:
    """Sum of squared deviations of the positions 0..k-1: one seed per setting's share of the
    slope's information (se = sd / sqrt(n sxx) with n seeds per setting)."""
    pos = np.arange(k, dtype=float)
    return float(((pos - pos.mean()) ** 2).sum())


def slope(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    x, y, vals = _xy(df, e.settings, e.method, e.metric)
    r = ElementResult(e, n_method=min(v.size for v in vals), test="permutation (slope)", center="slope")
    if min(v.size for v in vals) < 1 or y.size < 3:
        r.missing = "too few seeds per setting"
        return r
    b, sd = _ols(x, y)
    r.mean_method = r.difference = b
    r.estimate = _sign(e) * b
    if n_boot > 0 and min(v.size for v in vals) >= 2:
        r.ci = stats.stratified_bootstrap_ci(dict(zip(e.settings, vals)), _boot_slope(e.settings), n_boot, 0.95, seed)
    r.bounds = _bounds(e)
    r.sd_unit = sd / math.sqrt(_per_seed_sxx(len(e.settings)))
    pv = _oriented(e, lambda c: perm.slope(x, y, c, seed=seed))
    tied = at_cap(df, e, [(s, e.method, v) for s, v in zip(e.settings, vals)])
    return _decide(r, pv, e.margin, min(v.size for v in vals), sd == 0, tied)


def slope_difference(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    xm, ym, vm = _xy(df, e.settings, e.method, e.metric)
    xb, yb, vb = _xy(df, e.settings, e.baseline, e.metric)
    n_min = min(min(v.size for v in vm), min(v.size for v in vb))
    r = ElementResult(e, n_method=min(v.size for v in vm), n_baseline=min(v.size for v in vb),
                      test="permutation (slope difference)", center="slope difference")
    if n_min < 1 or min(ym.size, yb.size) < 3:
        r.missing = "too few seeds per setting"
        return r
    (bm, sdm), (bb, sdb) = _ols(xm, ym), _ols(xb, yb)
    r.mean_method, r.mean_baseline, r.difference = bm, bb, bm - bb
    r.estimate = _sign(e) * r.difference
    if n_boot > 0 and min(v.size for v in vm + vb) >= 2:
        groups = {f"{s}|m": v for s, v in zip(e.settings, vm)} | {f"{s}|b": v for s, v in zip(e.settings, vb)}
        stat_m = _boot_slope([f"{s}|m" for s in e.settings])
        stat_b = _boot_slope([f"{s}|b" for s in e.settings])
        r.ci = stats.stratified_bootstrap_ci(groups, lambda res: stat_m(res) - stat_b(res), n_boot, 0.95, seed)
    r.bounds = _bounds(e)
    r.sd_unit = math.sqrt(sdm**2 + sdb**2) / math.sqrt(_per_seed_sxx(len(e.settings)))
    pv = _oriented(e, lambda c: perm.slope_difference(xm, ym, xb, yb, c, seed=seed))
    tied = at_cap(df, e, [(s, e.method, v) for s, v in zip(e.settings, vm)] +
                  [(s, e.baseline, v) for s, v in zip(e.settings, vb)])
    return _decide(r, pv, e.margin, n_min, sdm == 0 and sdb == 0, tied)


def _boot_sd_ratio(resampled):
    return np.mean([a.std(axis=-1, ddof=1) / b.std(axis=-1, ddof=1) for a, b in resampled.values()], axis=0)


def spread(df: Arms, e: Element, n_boot: int, seed: int) -> ElementResult:
    s = e.settings[0]
    a, b = values(df, s, e.method, e.metric), values(df, s, e.baseline, e.metric)
    r = ElementResult(e, n_method=a.size, n_baseline=b.size, test="permutation (SD ratio)", center="sd ratio",
                      null_value=1.0)
    if min(a.size, b.size) < 2:
        r.missing = f"{min(a.size, b.size)} seed(s) on a side"
        return r
    sa, sb = float(a.std(ddof=1)), float(b.std(ddof=1))
    r.mean_method, r.mean_baseline = sa, sb
    r.difference = sa / sb if sb > 0 else math.nan
    sign = _sign(e)
    r.estimate = sign * (math.log(sa) - math.log(sb)) if sa > 0 and sb > 0 else math.nan
    r.ci = _ci({s: (a, b)}, _boot_sd_ratio, n_boot, seed)
    log_margin = math.log(e.margin) if e.margin is not None else None
    r.bounds = tuple(sorted(math.exp(sign * c) for c in thresholds(e.hypothesis, log_margin)))
    r.sd_unit, r.effect_unit = 1.0, log_margin if log_margin else math.nan  # se(log SD ratio) ~ 1 / sqrt(n)
    pv = _oriented(e, lambda c: perm.sd_ratio(a, b, math.exp(c), seed=seed))
    tied = at_cap(df, e, [(s, e.method, a), (s, e.baseline, b)])
    return _decide(r, pv, log_margin, min(a.size, b.size), sa == 0 and sb == 0, tied)


EVALUATORS = {"compare": compare, "level": level, "slope": slope, "slope_difference": slope_difference,
              "spread": spread}


def evaluate_element(df: Arms, e: Element, n_boot: int = 2000, seed: int = 0) -> ElementResult:
    r = EVALUATORS[e.kind](df, e, n_boot, seed)
    if math.isnan(r.effect_unit) and e.margin is not None and e.kind != "spread":
        r.effect_unit = e.margin
    return r
