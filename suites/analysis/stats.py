"""Statistics for comparing runs: aggregates, bootstrap CIs, tests, effect sizes, power.

A small functional API in the style of rliable: plain functions on numpy arrays, no state. The
unit of observation is one *seed* (one independent training run); a "sample" below is a 1-D array
of per-seed values of one metric for one (setting, method).

Conventions
-----------
- Shapes are given in each docstring; ``(n,)`` is one value per seed.
- Random resampling always uses ``np.random.default_rng(seed)``: the same inputs and seed give
  the same interval, bit for bit.
- Degenerate inputs (too few seeds, no variance) give a *defined* result, documented per function
  (usually ``nan`` for a p-value that does not exist), never an exception or a runtime warning.
  The claims layer (:mod:`suites.analysis.claims`) turns a ``nan`` p-value into the verdict "inconclusive".
- NaN in a sample means "missing" and is dropped, except in the censoring-aware functions
  (:func:`episodes_to_threshold_summary`, :func:`censored_mann_whitney`) where NaN means
  "never reached the threshold" (a censored run).
"""

from __future__ import annotations

import math
import warnings
from typing import Callable, Mapping, NamedTuple, Sequence

import numpy as np
from scipy import stats as _st

ALTERNATIVES = ("two-sided", "greater", "less")

__all__ = [
    "ALTERNATIVES", "mean", "iqm", "bootstrap_ci", "stratified_bootstrap_ci", "welch_t", "welch_df",
    "holm", "probability_of_improvement", "hedges_g",
    "ThresholdSummary", "episodes_to_threshold_summary", "censored", "censored_mann_whitney", "slope_test",
    "area_under_curve", "aligned_curves",
]


# ------------------------------------------------------------------------------------------ helpers
def _sample(x) -> np.ndarray:
    """A 1-D float array with NaNs dropped."""
    x = np.asarray(x, dtype=float).ravel()
    return x[~np.isnan(x)]


def _check_alternative(alternative: str) -> None:
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative must be one of {', '.join(ALTERNATIVES)}, got {alternative!r}")


def _p_from_sign(diff: float, alternative: str) -> float:
    """The p-value of a difference known without error (zero variance): 0 or 1, or 1 if no difference."""
    if diff == 0:
        return 1.0
    if alternative == "two-sided":
        return 0.0
    return 0.0 if (diff > 0) == (alternative == "greater") else 1.0


class _Quiet:
    """Context manager silencing runtime warnings (degenerate resamples are handled by the caller)."""

    def __enter__(self):
        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore")
        self._err = np.seterr(all="ignore")
        return self

    def __exit__(self, *exc):
        np.seterr(**self._err)
        return self._ctx.__exit__(*exc)


# ---------------------------------------------------------------------------------------- aggregates
def mean(x, axis: int | None = -1) -> np.ndarray | float:
    """Arithmetic mean. ``x``: ``(..., n)``; returns ``(...)`` (a float for 1-D input)."""
    out = np.mean(np.asarray(x, dtype=float), axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def iqm(x, axis: int | None = -1) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle 50% (``scipy.stats.trim_mean(x, 0.25)``).

    ``x``: ``(..., n)``; returns ``(...)`` (a float for 1-D input). Robust to a few outlier seeds.
    """
    x = np.asarray(x, dtype=float)
    if axis is None:
        x, axis = x.ravel(), 0
    out = _st.trim_mean(x, 0.25, axis=axis)
    return float(out) if np.ndim(out) == 0 else out


# ----------------------------------------------------------------------------------------- bootstrap
def _percentile_interval(boot: np.ndarray, confidence: float) -> tuple[float, float]:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    boot = np.asarray(boot, dtype=float)
    boot = boot[~np.isnan(boot)]
    if boot.size == 0:
        return math.nan, math.nan
    tail = 100 * (1 - confidence) / 2
    lo, hi = np.percentile(boot, [tail, 100 - tail])
    return float(lo), float(hi)


def _apply_vectorised(statistic: Callable, samples: np.ndarray) -> np.ndarray:
    """``statistic`` over the last axis of ``samples`` ``(n_boot, n)`` -> ``(n_boot,)``.

    Uses ``statistic(samples, axis=-1)`` when the statistic accepts it (numpy reductions,
    :func:`mean`, :func:`iqm`), else calls it on each row.
    """
    try:
        out = np.asarray(statistic(samples, axis=-1), dtype=float)
        if out.shape == samples.shape[:1]:
            return out
    except TypeError:
        pass
    return np.array([float(statistic(row)) for row in samples])


def bootstrap_ci(x, statistic: Callable = np.mean, n_boot: int = 2000, confidence: float = 0.95,
                 seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of ``statistic(x)``.

    ``x``: ``(n,)`` per-seed values (NaNs dropped). ``statistic`` maps ``(n,)`` to a float; if it
    also accepts ``axis=-1`` (``np.mean``, ``np.median``, :func:`iqm`) all resamples are computed in
    one call. Resampling indices come from ``np.random.default_rng(seed)``, so the interval is
    deterministic. Returns ``(low, high)``; ``(nan, nan)`` for an empty sample, ``(v, v)`` for one value.
    """
    x = _sample(x)
    if x.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    samples = x[rng.integers(0, x.size, size=(n_boot, x.size))]
    with _Quiet():
        boot = _apply_vectorised(statistic, samples)
    return _percentile_interval(boot, confidence)


def _pooled_mean(resampled: Mapping[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(v) for v in resampled.values()], axis=-1).mean(axis=-1)


def stratified_bootstrap_ci(groups: Mapping[str, np.ndarray | Sequence[np.ndarray]],
                            statistic: Callable | None = None, n_boot: int = 2000,
                            confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap CI, resampling seeds *within* each group (task/setting) independently.

    As in rliable's stratified bootstrap, each group keeps its size in every resample, so a setting
    with more seeds does not crowd out another one.

    ``groups``: ``{name: sample}`` where a sample is a 1-D array ``(n_g,)`` or a tuple of 1-D arrays
    (e.g. ``(method, baseline)``); every array is resampled independently (two-sample comparisons:
    the method's and the baseline's seeds are independent runs). NaNs are dropped.

    ``statistic(resampled)`` receives a dict with the same keys, in the same order, whose arrays have
    a leading bootstrap axis: ``(n_boot, n_g)`` (tuples stay tuples). It must return ``(n_boot,)``:
    reduce over the last axis, e.g. ``lambda r: np.mean([a.mean(-1) - b.mean(-1) for a, b in
    r.values()], axis=0)``. Default (1-D groups only): the mean of all values pooled.

    Draws are made group by group in sorted-name order from ``np.random.default_rng(seed)``, so the
    result does not depend on the dict's order. Returns ``(low, high)``; ``(nan, nan)`` when a
    group has an empty array.
    """
    if not groups:
        raise ValueError("stratified_bootstrap_ci needs at least one group")
    if statistic is None:
        statistic = _pooled_mean
    data = {k: (tuple(_sample(a) for a in v) if isinstance(v, (tuple, list)) else _sample(v))
            for k, v in groups.items()}
    arrays = [a for v in data.values() for a in (v if isinstance(v, tuple) else (v,))]
    if any(a.size == 0 for a in arrays):
        return math.nan, math.nan
    rng = np.random.default_rng(seed)

    def draw(a: np.ndarray) -> np.ndarray:
        return a[rng.integers(0, a.size, size=(n_boot, a.size))]

    drawn = {}
    for k in sorted(data):
        v = data[k]
        drawn[k] = tuple(draw(a) for a in v) if isinstance(v, tuple) else draw(v)
    resampled = {k: drawn[k] for k in data}  # the caller's order
    with _Quiet():
        boot = np.asarray(statistic(resampled), dtype=float).reshape(-1)
    if boot.shape != (n_boot,):
        raise ValueError(f"statistic must return shape ({n_boot},), got {boot.shape}")
    return _percentile_interval(boot, confidence)


# --------------------------------------------------------------------------------------------- tests
def welch_df(a, b) -> float:
    """Welch-Satterthwaite degrees of freedom of two samples ``(n_a,)``, ``(n_b,)``.

    ``(s_a^2/n_a + s_b^2/n_b)^2 / ((s_a^2/n_a)^2/(n_a-1) + (s_b^2/n_b)^2/(n_b-1))`` with ddof=1;
    nan when a side has fewer than 2 values or both variances are 0.
    """
    a, b = _sample(a), _sample(b)
    if a.size < 2 or b.size < 2:
        return math.nan
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    den = va**2 / (a.size - 1) + vb**2 / (b.size - 1)
    return float((va + vb) ** 2 / den) if den > 0 else math.nan


def welch_t(a, b, alternative: str = "two-sided") -> tuple[float, float]:
    """Welch's unequal-variance t-test of ``mean(a)`` against ``mean(b)``: returns ``(t, p)``.

    ``a``: ``(n_a,)``, ``b``: ``(n_b,)`` per-seed values (NaNs dropped).
    ``alternative``: "two-sided", "greater" (H1: mean(a) > mean(b)) or "less".
    Computed with ``scipy.stats.ttest_ind(equal_var=False)``.

    Degenerate cases (no exception, no warning):

    - fewer than 2 values on either side: ``(nan, nan)`` (no variance estimate; "inconclusive").
    - both sides have zero variance: the difference is known without error; ``t`` is ``+-inf``
      (or 0 for equal means) and ``p`` is 0 when the difference points the way of
      ``alternative``, 1 when it points the other way or is 0.
    """
    _check_alternative(alternative)
    a, b = _sample(a), _sample(b)
    if a.size < 2 or b.size < 2:
        return math.nan, math.nan
    if a.var() == 0 and b.var() == 0:
        diff = float(a.mean() - b.mean())
        t = 0.0 if diff == 0 else math.copysign(math.inf, diff)
        return t, _p_from_sign(diff, alternative)
    with _Quiet():
        res = _st.ttest_ind(a, b, equal_var=False, alternative=alternative)
    return float(res.statistic), float(res.pvalue)


def holm(pvalues, alpha: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Holm-Bonferroni step-down correction of a family of p-values.

    ``pvalues``: ``(m,)``. With the ``m'`` non-NaN p-values sorted ascending
    ``p_(1) <= ... <= p_(m')``, the adjusted values are
    ``p~_(i) = min(1, max_{j <= i} (m' - j + 1) p_(j))`` (monotone in i, capped at 1), and
    hypothesis (i) is rejected when ``p~_(i) <= alpha`` (equivalently the step-down rule
    ``p_(j) <= alpha / (m' - j + 1)`` for all j <= i). NaN p-values (tests that could not be run) are
    not counted in ``m'``, stay NaN and are never rejected.

    Returns ``(rejected, adjusted)``: a bool array ``(m,)`` and a float array ``(m,)``, in the input order.
    """
    p = np.asarray(pvalues, dtype=float).ravel()
    adjusted = np.full(p.shape, np.nan)
    rejected = np.zeros(p.shape, dtype=bool)
    ok = np.flatnonzero(~np.isnan(p))
    m = ok.size
    if m == 0:
        return rejected, adjusted
    order = ok[np.argsort(p[ok], kind="stable")]
    scaled = (m - np.arange(m)) * p[order]
    adj = np.minimum(np.maximum.accumulate(scaled), 1.0)
    adjusted[order] = adj
    rejected[order] = adj <= alpha
    return rejected, adjusted


def probability_of_improvement(a, b) -> float:
    """``P(X > Y) + 0.5 P(X = Y)`` for X drawn from ``a`` ``(n_a,)`` and Y from ``b`` ``(n_b,)``.

    The Vargha-Delaney A12 statistic on the two samples, equal to the Mann-Whitney
    ``U_a / (n_a n_b)``. 0.5 means no tendency either way; 1 means every run of ``a`` beats every run
    of ``b``. NaNs are dropped (pass ``+inf`` for censored values instead); nan for an empty side.
    """
    a, b = _sample(a), _sample(b)
    if a.size == 0 or b.size == 0:
        return math.nan
    return float(_poi_matrix(a[None, :], b[None, :])[0])


def _poi_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Vectorised PoI: ``a`` ``(B, n_a)``, ``b`` ``(B, n_b)`` -> ``(B,)``. Infinite values allowed."""
    x, y = a[:, :, None], b[:, None, :]
    return ((x > y).mean(axis=(1, 2)) + 0.5 * (x == y).mean(axis=(1, 2)))


def hedges_g(a, b) -> float:
    """Hedges' g of ``mean(a) - mean(b)``: Cohen's d with the small-sample correction.

    ``g = J (mean_a - mean_b) / s_p`` with the pooled SD
    ``s_p = sqrt(((n_a-1) s_a^2 + (n_b-1) s_b^2) / (n_a + n_b - 2))`` (ddof=1) and
    ``J = 1 - 3 / (4 (n_a + n_b) - 9)``. ``a``: ``(n_a,)``, ``b``: ``(n_b,)`` (NaNs dropped).
    nan when a side has fewer than 2 values; when ``s_p = 0``: 0 for equal means, else ``+-inf``.
    """
    a, b = _sample(a), _sample(b)
    na, nb = a.size, b.size
    if na < 2 or nb < 2:
        return math.nan
    diff = float(a.mean() - b.mean())
    sp = math.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
    if sp == 0:
        return 0.0 if diff == 0 else math.copysign(math.inf, diff)
    j = 1 - 3 / (4 * (na + nb) - 9)
    return j * diff / sp


# -------------------------------------------------------------------------------------- censoring
class ThresholdSummary(NamedTuple):
    n_total: int          # runs
    n_reached: int        # runs that reached the threshold (non-NaN)
    median_reached: float  # median episodes-to-threshold over the runs that reached it (nan if none)


def episodes_to_threshold_summary(values) -> ThresholdSummary:
    """Summary of per-seed episodes-to-threshold ``(n,)`` where NaN = never reached (censored).

    The median is over the runs that reached the threshold only, so read it with ``n_reached``:
    a method that rarely reaches the threshold can have a small median.
    """
    v = np.asarray(values, dtype=float).ravel()
    reached = v[~np.isnan(v)]
    med = float(np.median(reached)) if reached.size else math.nan
    return ThresholdSummary(int(v.size), int(reached.size), med)


def censored(values) -> np.ndarray:
    """Per-seed episodes-to-threshold with NaN (never reached) replaced by ``+inf``."""
    v = np.asarray(values, dtype=float).ravel().copy()
    v[np.isnan(v)] = np.inf
    return v


def censored_mann_whitney(a, b, alternative: str = "two-sided") -> tuple[float, float]:
    """Mann-Whitney U test on episodes-to-threshold with censoring: returns ``(U_a, p)``.

    ``a``: ``(n_a,)``, ``b``: ``(n_b,)``, NaN = never reached. NaNs are replaced by ``+inf``: a run
    that never reached the threshold ranks worse (later) than any run that did, and ties with the
    other censored runs. (This is exact for a common budget: a censored run would have needed more
    episodes than the budget, hence more than any observed value.) Then
    ``scipy.stats.mannwhitneyu(a, b, alternative=alternative)``; "less" means ``a`` tends to need
    *fewer* episodes (better). ``U_a / (n_a n_b)`` is :func:`probability_of_improvement` of ``a``
    over ``b`` on the ``+inf``-filled samples (probability ``a`` needs *more* episodes).

    Degenerate: an empty side gives ``(nan, nan)``; all values equal (e.g. nobody reached)
    gives ``(n_a n_b / 2, nan)``.
    """
    _check_alternative(alternative)
    a, b = censored(a), censored(b)
    if a.size == 0 or b.size == 0:
        return math.nan, math.nan
    both = np.concatenate([a, b])
    if np.all(both == both[0]):
        return a.size * b.size / 2, math.nan
    with _Quiet():
        res = _st.mannwhitneyu(a, b, alternative=alternative)
    return float(res.statistic), float(res.pvalue)


# ------------------------------------------------------------------------------------------- trend
def slope_test(x, y, alternative: str = "two-sided") -> tuple[float, float, float]:
    """Least-squares slope of ``y`` on ``x`` with a t-test of slope = 0: returns ``(slope, p, stderr)``.

    ``x``, ``y``: ``(n,)`` paired (e.g. a setting's order index and one seed's value, one point per
    (setting, seed)); pairs with a NaN are dropped. ``scipy.stats.linregress(x, y,
    alternative=alternative)``; "less" means H1: slope < 0.
    Degenerate: fewer than 3 points or constant ``x``: ``(nan, nan, nan)``; a perfect fit
    (zero residual): ``p`` is 0/1 as for :func:`welch_t` with zero variance.
    """
    _check_alternative(alternative)
    x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    if x.size < 3 or np.all(x == x[0]):
        return math.nan, math.nan, math.nan
    with _Quiet():
        res = _st.linregress(x, y, alternative=alternative)
    slope, se = float(res.slope), float(res.stderr)
    if se == 0 or math.isnan(se):
        return slope, _p_from_sign(slope, alternative), 0.0
    return slope, float(res.pvalue), se


# ------------------------------------------------------------------------------------------ curves
def area_under_curve(returns, axis: int = -1) -> np.ndarray | float:
    """Normalised area under a learning curve: the mean return over all episodes.

    ``returns``: ``(n_episodes,)`` (one run) or ``(n_runs, n_episodes)``; NaNs (episodes past the
    end of a shorter run after :func:`aligned_curves` with a grid) are ignored. Returns a float or
    ``(n_runs,)``.
    """
    r = np.asarray(returns, dtype=float)
    with _Quiet():
        out = np.nanmean(r, axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def aligned_curves(curves: Sequence, grid=None) -> np.ndarray:
    """Stack learning curves of different lengths on a common episode grid: ``(n_runs, n_points)``.

    ``curves``: a list of 1-D arrays of per-episode returns; value ``k`` (0-based) is episode
    ``k + 1``. With ``grid=None`` every curve is truncated to the shortest one
    (``n_points = min length``). With an explicit ``grid`` (1-based episode numbers, ``(n_points,)``)
    each curve is linearly interpolated onto it (``np.interp``); grid points outside a curve's
    episodes ``[1, len]`` are NaN rather than extrapolated.
    """
    arrays = [np.asarray(c, dtype=float).ravel() for c in curves]
    if not arrays:
        return np.empty((0, 0 if grid is None else len(grid)))
    if grid is None:
        n = min(a.size for a in arrays)
        return np.stack([a[:n] for a in arrays])
    g = np.asarray(grid, dtype=float).ravel()
    out = np.full((len(arrays), g.size), np.nan)
    for i, a in enumerate(arrays):
        if a.size == 0:
            continue
        ep = np.arange(1, a.size + 1, dtype=float)
        inside = (g >= 1) & (g <= a.size)
        out[i, inside] = np.interp(g[inside], ep, a)
    return out
