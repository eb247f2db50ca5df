"""The verdicts of the paper's claims (:mod:`suites.definition.claims`) on our runs.

:func:`evaluate_claims` tests every claim on a per-seed table; :func:`verdict_markdown` renders the
result.

Input: ``per_seed``, a DataFrame with one row per (setting, method, seed) and columns
``setting, method, seed`` plus metric columns among ``jump_start, final, auc,
episodes_to_solved, eval_return``. NaN in ``episodes_to_solved`` means the run never reached the
threshold (censored); NaN in any other metric means "missing" and the row is left out.

Verdict rule
------------
A *test* compares the method's per-seed values ``a`` with the baseline's ``b`` in one setting,
one-sided in the claimed ``direction`` (H1: ``a > b`` for "greater", ``a < b`` for "less"):

- ``test = "welch"``: Welch's t-test; the interval is a 95% bootstrap CI of ``mean(a) - mean(b)``
  (the two arms resampled independently, :func:`suites.analysis.stats.stratified_bootstrap_ci`, fixed seed).
- ``test = "mannwhitney_censored"`` (``episodes_to_solved``): Mann-Whitney U with never-reached =
  ``+inf`` (worse than any run that reached); the interval is the bootstrap CI of the probability of
  improvement ``P(a better than b)``, whose "no effect" value is 0.5.

``p`` is the p-value in the claimed direction and ``p_opposite`` the p-value in the other direction.
All ``p`` of the tests evaluated together (every claim passed, every setting of a majority claim,
the baseline slope of a trend claim; tests that cannot be run are left out) form one Holm family,
and all ``p_opposite`` a second one (:func:`suites.analysis.stats.holm`). A test is

- **reproduced** when its Holm-adjusted ``p <= alpha``;
- **not reproduced** when its Holm-adjusted ``p_opposite <= alpha`` (significant evidence the other
  way) *or* its CI lies entirely on the wrong side of "no effect" (for "greater": high < 0, or
  high < 0.5 for the PoI interval; for "less": low > 0, or high < 0.5 for the PoI interval);
- **inconclusive** otherwise, including when a p-value does not exist (fewer than 2 seeds on a side,
  or all values tied: see :mod:`suites.analysis.stats`).

A *claim* gets the verdict of its test(s):

- ``kind = "compare"``: one setting, one test; its verdict.
- ``kind = "majority"`` (over ``n`` settings): one test per setting. **reproduced** when more than
  half (``k = n // 2 + 1`` or more) of the settings are reproduced; **not reproduced** when at least
  ``n / 2`` are not reproduced (a majority can no longer be reached); else inconclusive. The table
  shows the k-th smallest raw and Holm-adjusted p (the claim is reproduced iff that Holm p <=
  alpha), the mean over settings of the per-setting differences, Hedges' g and PoI, and the
  stratified bootstrap CI (resampling within each setting and arm) of that mean difference.
- ``kind = "trend"`` (over ordered settings): per-seed values are regressed on the setting's
  position 0, 1, 2, ... (:func:`suites.analysis.stats.slope_test`). The baseline's slope is tested one-sided
  in ``direction`` (this p enters the Holm family); the method's slope is tested in the same
  direction *without* correction (not correcting makes "the method's slope is not significant"
  harder to obtain, so the claim is not helped by the multiplicity of the others).
  **reproduced** when the baseline's slope is significant (Holm) and the method's is not
  (raw p >= alpha); **not reproduced** when the baseline's slope is significant the other way
  (Holm), or its bootstrap CI (seeds resampled within each setting) lies entirely on the wrong side
  of 0, or the method's slope is itself significant in ``direction`` (raw p < alpha); else
  inconclusive.
- **not run**: some setting of the claim has no runs of the method or of the baseline (or no
  non-missing value of the metric). Not an error; the claim's tests are left out of the Holm family.

Effect sizes are oriented as ``method - baseline`` (Hedges' g) and as the probability that the
method is better than the baseline in the claimed direction (PoI, 0.5 = no effect).

Seeds needed (inconclusive claims only): seeds per arm for 80% power in the claimed direction at
the Bonferroni level ``alpha / m`` (``m`` = size of the Holm family, a conservative stand-in for the
Holm threshold a test would face), treating the observed effect as the truth:
:func:`suites.analysis.stats.seeds_needed` for Welch, :func:`suites.analysis.stats.seeds_needed_poi` (Noether) for
the censored test, the k-th smallest per-setting number for a majority claim, and for a trend
``n_per_setting * ((z_{1-alpha/m} + z_0.8) * stderr / |slope|)^2`` for the baseline's slope. ``inf``
when the observed effect points the wrong way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as _st

from suites.analysis import stats
from suites.analysis.tables import markdown_table
from suites.definition.claims import CENSORED_METRICS, Claim, load_claims

VERDICTS = ("reproduced", "not reproduced", "inconclusive", "not run")
POWER = 0.8

COLUMNS = ["id", "kind", "text", "settings", "metric", "method", "baseline", "direction", "test", "alpha",
           "n_method", "n_baseline", "center", "mean_method", "mean_baseline", "difference", "hedges_g", "poi",
           "ci_of", "ci_low", "ci_high", "p", "p_holm", "p_opposite", "p_opposite_holm", "seeds_needed",
           "verdict", "detail"]


# --------------------------------------------------------------------------------------- evaluation
def _opposite(direction: str) -> str:
    return "less" if direction == "greater" else "greater"


@dataclass
class _Test:
    """One elementary test: method vs baseline in one setting, or a trend's baseline slope."""
    alpha: float
    p: float
    p_opp: float
    ci: tuple[float, float]
    wrong_side: bool
    seeds: object = None          # callable(alpha_for_seeds) -> float
    p_holm: float = math.nan
    p_opp_holm: float = math.nan

    @property
    def verdict(self) -> str:
        if not math.isnan(self.p_holm) and self.p_holm <= self.alpha:
            return "reproduced"
        if (not math.isnan(self.p_opp_holm) and self.p_opp_holm <= self.alpha) or self.wrong_side:
            return "not reproduced"
        return "inconclusive"


def _values(df: pd.DataFrame, setting: str, method: str, metric: str) -> np.ndarray:
    rows = df[(df["setting"] == setting) & (df["method"] == method)]
    v = rows[metric].to_numpy(dtype=float)
    return v if metric in CENSORED_METRICS else v[~np.isnan(v)]


def _missing(df: pd.DataFrame, claim: Claim) -> str:
    if claim.metric not in df.columns:
        return f"metric column '{claim.metric}' absent"
    gaps = [f"{m} in {s}" for s in claim.settings for m in (claim.method, claim.baseline)
            if _values(df, s, m, claim.metric).size == 0]
    return ("no runs of " + ", ".join(gaps)) if gaps else ""


def _wrong_side(ci: tuple[float, float], direction: str, null: float) -> bool:
    lo, hi = ci
    if math.isnan(lo) or math.isnan(hi):
        return False
    if null == 0.5:                      # PoI interval, already oriented to the claimed direction
        return hi < 0.5
    return hi < null if direction == "greater" else lo > null


def _boot_diff(resampled):
    return np.mean([a.mean(axis=-1) - b.mean(axis=-1) for a, b in resampled.values()], axis=0)


def _boot_poi(sign):
    def stat(resampled):
        return np.mean([stats._poi_matrix(sign * a, sign * b) for a, b in resampled.values()], axis=0)
    return stat


def _compare(a: np.ndarray, b: np.ndarray, claim: Claim, n_boot: int, confidence: float, seed: int) -> dict:
    """Statistics and the elementary test of one setting."""
    d, opp = claim.direction, _opposite(claim.direction)
    sign = 1.0 if d == "greater" else -1.0
    enough = min(a.size, b.size) >= 2  # a bootstrap of one seed is a point, not evidence
    if claim.test == "mannwhitney_censored":
        ac, bc = stats.censored(a), stats.censored(b)
        p = stats.censored_mann_whitney(a, b, alternative=d)[1]
        p_opp = stats.censored_mann_whitney(a, b, alternative=opp)[1]
        poi = stats.probability_of_improvement(sign * ac, sign * bc)
        ci = stats.stratified_bootstrap_ci({"s": (ac, bc)}, _boot_poi(sign), n_boot, confidence, seed)
        ma, mb = float(np.median(ac)), float(np.median(bc))
        diff = ma - mb if not (math.isinf(ma) and math.isinf(mb)) else math.nan
        reached = f"reached {int(np.isfinite(ac).sum())}/{ac.size} vs {int(np.isfinite(bc).sum())}/{bc.size}"
        test = _Test(claim.alpha, p, p_opp, ci, enough and _wrong_side(ci, d, 0.5),
                     lambda al, poi=poi: stats.seeds_needed_poi(poi, al, POWER, "greater"))
        return dict(n_method=a.size, n_baseline=b.size, center="median", mean_method=ma, mean_baseline=mb,
                    difference=diff, hedges_g=math.nan, poi=poi, ci_of="P(improvement)", _elem=test,
                    extra=reached)
    p = stats.welch_t(a, b, alternative=d)[1]
    p_opp = stats.welch_t(a, b, alternative=opp)[1]
    ci = stats.stratified_bootstrap_ci({"s": (a, b)}, _boot_diff, n_boot, confidence, seed)
    test = _Test(claim.alpha, p, p_opp, ci, enough and _wrong_side(ci, d, 0.0),
                 lambda al: stats.seeds_needed(a, b, al, POWER, d))
    return dict(n_method=a.size, n_baseline=b.size, center="mean", mean_method=float(a.mean()),
                mean_baseline=float(b.mean()), difference=float(a.mean() - b.mean()),
                hedges_g=stats.hedges_g(a, b), poi=stats.probability_of_improvement(sign * a, sign * b),
                ci_of="mean difference", _elem=test, extra="")


def _trend(df: pd.DataFrame, claim: Claim, n_boot: int, confidence: float, seed: int) -> dict:
    d, opp = claim.direction, _opposite(claim.direction)

    def xy(method):
        vals = [_values(df, s, method, claim.metric) for s in claim.settings]
        x = np.concatenate([np.full(v.size, float(i)) for i, v in enumerate(vals)])
        return x, np.concatenate(vals), vals

    xb, yb, vals_b = xy(claim.baseline)
    xm, ym, _ = xy(claim.method)
    slope_b, p_b, se_b = stats.slope_test(xb, yb, d)
    p_b_opp = stats.slope_test(xb, yb, opp)[1]
    slope_m, p_m, _ = stats.slope_test(xm, ym, d)

    def boot_slope(resampled):
        y = np.concatenate([resampled[s] for s in claim.settings], axis=-1)
        xc = xb - xb.mean()
        return ((y - y.mean(axis=-1, keepdims=True)) * xc).sum(axis=-1) / (xc**2).sum()

    ci = stats.stratified_bootstrap_ci(dict(zip(claim.settings, vals_b)), boot_slope, n_boot, confidence, seed)

    def seeds(al):
        if math.isnan(slope_b) or math.isnan(se_b):
            return math.nan
        if slope_b == 0 or (slope_b > 0) != (d == "greater"):
            return math.inf
        z = _st.norm.ppf(1 - al) + _st.norm.ppf(POWER)
        n_per = yb.size / len(claim.settings)
        return float(max(2, math.ceil(n_per * (z * se_b / abs(slope_b)) ** 2)))

    enough = min(v.size for v in vals_b) >= 2  # one seed per setting: the bootstrap CI is degenerate
    test = _Test(claim.alpha, p_b, p_b_opp, ci, enough and _wrong_side(ci, d, 0.0), seeds)
    method_moves = not math.isnan(p_m) and p_m < claim.alpha
    extra = (f"slope {claim.baseline} {_fmt(slope_b, sign=True)} (raw p={_fmt_p(p_b)}), "
             f"{claim.method} {_fmt(slope_m, sign=True)} (raw p={_fmt_p(p_m)}) per setting step")
    return dict(n_method=ym.size, n_baseline=yb.size, center="slope", mean_method=slope_m, mean_baseline=slope_b,
                difference=slope_m - slope_b, hedges_g=math.nan, poi=math.nan, ci_of=f"{claim.baseline} slope",
                _elem=test, extra=extra, method_moves=method_moves, method_p_nan=math.isnan(p_m))


def evaluate_claims(per_seed: pd.DataFrame, claims: list[Claim] | None = None, *, n_boot: int = 2000,
                    confidence: float = 0.95, seed: int = 0) -> pd.DataFrame:
    """Verdicts of ``claims`` (default: the shipped registry) on ``per_seed``; one row per claim.

    ``per_seed``: one row per (setting, method, seed), columns ``setting, method, seed`` and metric
    columns (see the module docstring). The Holm families are the claims passed here: to correct
    within one figure only, pass that figure's claims. Every bootstrap uses ``seed``, so the table is
    deterministic. Columns: :data:`COLUMNS` (``center`` says whether ``mean_method`` /
    ``mean_baseline`` / ``difference`` are means, medians (censored metric, never reached = inf) or
    regression slopes; ``ci_of`` what the CI is of).
    """
    if claims is None:
        claims = load_claims()
    missing_cols = [c for c in ("setting", "method", "seed") if c not in per_seed.columns]
    if missing_cols:
        raise ValueError(f"per_seed lacks column(s) {', '.join(missing_cols)}")
    dup = per_seed.duplicated(["setting", "method", "seed"])
    if dup.any():
        r = per_seed[dup].iloc[0]
        raise ValueError(f"per_seed has more than one row for setting={r['setting']!r}, method={r['method']!r}, "
                         f"seed={r['seed']!r}")

    records, tests = [], []
    for claim in claims:
        rec = dict(id=claim.id, kind=claim.kind, text=claim.text, settings=", ".join(claim.settings),
                   metric=claim.metric, method=claim.method, baseline=claim.baseline, direction=claim.direction,
                   test=claim.test, alpha=claim.alpha)
        gap = _missing(per_seed, claim)
        if gap:
            rec.update(verdict="not run", detail=gap, _tests=[])
        elif claim.kind == "trend":
            r = _trend(per_seed, claim, n_boot, confidence, seed)
            rec.update(r, _tests=[r["_elem"]])
        else:
            per = {s: _compare(_values(per_seed, s, claim.method, claim.metric),
                               _values(per_seed, s, claim.baseline, claim.metric), claim, n_boot, confidence, seed)
                   for s in claim.settings}
            if claim.kind == "compare":
                rec.update(per[claim.setting], _tests=[per[claim.setting]["_elem"]])
            else:
                rec.update(_majority(per_seed, claim, per, n_boot, confidence, seed))
        tests.extend(rec["_tests"])
        records.append(rec)

    # Holm over the family of all tests run together, in the claimed and in the opposite direction
    _, adj = stats.holm([t.p for t in tests])
    _, adj_opp = stats.holm([t.p_opp for t in tests])
    for t, a, b in zip(tests, adj, adj_opp):
        t.p_holm, t.p_opp_holm = float(a), float(b)
    m = int(np.sum(~np.isnan([t.p for t in tests])))

    def alpha_seeds(al: float) -> float:
        return al / max(m, 1)

    rows = []
    for claim, rec in zip(claims, records):
        ts = rec.pop("_tests")
        if rec.get("verdict") == "not run":
            rows.append(rec)
            continue
        if claim.kind == "majority":
            _combine_majority(rec, ts, claim, alpha_seeds(claim.alpha))
        else:
            t = ts[0]
            verdict = t.verdict
            if claim.kind == "trend":
                if rec.pop("method_moves"):
                    verdict = "not reproduced"
                elif verdict == "reproduced" and rec["method_p_nan"]:
                    verdict = "inconclusive"
                rec.pop("method_p_nan")
            rec.update(p=t.p, p_holm=t.p_holm, p_opposite=t.p_opp, p_opposite_holm=t.p_opp_holm,
                       ci_low=t.ci[0], ci_high=t.ci[1], verdict=verdict,
                       seeds_needed=t.seeds(alpha_seeds(claim.alpha)) if verdict == "inconclusive" else math.nan)
            rec["detail"] = rec.pop("extra")
        rec.pop("_elem", None)
        rows.append(rec)
    return pd.DataFrame(rows).reindex(columns=COLUMNS)


def _majority(df, claim: Claim, per: dict, n_boot: int, confidence: float, seed: int) -> dict:
    """Claim-level statistics of a majority claim (verdict combined after Holm)."""
    sign = 1.0 if claim.direction == "greater" else -1.0
    vals = {s: (_values(df, s, claim.method, claim.metric), _values(df, s, claim.baseline, claim.metric))
            for s in claim.settings}
    if claim.test == "mannwhitney_censored":
        groups = {s: (stats.censored(a), stats.censored(b)) for s, (a, b) in vals.items()}
        ci = stats.stratified_bootstrap_ci(groups, _boot_poi(sign), n_boot, confidence, seed)
        ci_of, center = "mean P(improvement)", "median"
    else:
        ci = stats.stratified_bootstrap_ci(vals, _boot_diff, n_boot, confidence, seed)
        ci_of, center = "mean difference over settings", "mean"
    r = list(per.values())

    def avg(key: str) -> float:
        return float(np.mean([x[key] for x in r]))

    return dict(n_method=sum(x["n_method"] for x in r), n_baseline=sum(x["n_baseline"] for x in r),
                center=center, mean_method=avg("mean_method"), mean_baseline=avg("mean_baseline"),
                difference=avg("difference"), hedges_g=avg("hedges_g"), poi=avg("poi"), ci_of=ci_of,
                ci_low=ci[0], ci_high=ci[1], _tests=[x["_elem"] for x in r], _settings=list(per))


def _combine_majority(rec: dict, ts: list, claim: Claim, alpha_seeds: float) -> None:
    n = len(ts)
    k = n // 2 + 1
    verdicts = [t.verdict for t in ts]
    n_rep, n_not = verdicts.count("reproduced"), verdicts.count("not reproduced")
    if n_rep >= k:
        verdict = "reproduced"
    elif n_not >= n / 2:
        verdict = "not reproduced"
    else:
        verdict = "inconclusive"

    def kth(values):
        v = np.sort(np.asarray(values, dtype=float))   # NaNs sort last
        return float(v[k - 1])

    seeds = kth([t.seeds(alpha_seeds) for t in ts]) if verdict == "inconclusive" else math.nan
    parts = [f"{s}: {t.verdict} (p_holm={_fmt_p(t.p_holm)})" for s, t in zip(rec.pop("_settings"), ts)]
    rec.update(p=kth([t.p for t in ts]), p_holm=kth([t.p_holm for t in ts]),
               p_opposite=kth([t.p_opp for t in ts]), p_opposite_holm=kth([t.p_opp_holm for t in ts]),
               verdict=verdict, seeds_needed=seeds,
               detail=f"{n_rep}/{n} settings reproduced, {n_not} not reproduced (need {k}); " + "; ".join(parts))


# ------------------------------------------------------------------------------------------ markdown
def _fmt(x, sign: bool = False, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return ("+inf" if sign else "inf") if x > 0 else "-inf"
    return f"{x:+.{digits}g}" if sign else f"{x:.{digits}g}"


def _fmt_p(p) -> str:
    if p is None or math.isnan(p):
        return "n/a"
    return "<0.001" if p < 0.001 else f"{p:.3g}"


def _effect(row) -> str:
    if row["verdict"] == "not run":
        return "n/a"
    if row["center"] == "slope":
        return (f"slope {row['baseline']} {_fmt(row['mean_baseline'], True)}, "
                f"{row['method']} {_fmt(row['mean_method'], True)} per step")
    label = "Δmedian" if row["center"] == "median" else ("mean Δ" if row["kind"] == "majority" else "Δ")
    parts = [f"{label} = {_fmt(row['difference'], True)}"]
    if not math.isnan(row["hedges_g"]):
        parts.append(f"g = {_fmt(row['hedges_g'], True, 3)}")
    parts.append(f"PoI = {_fmt(row['poi'], digits=3)}")
    return parts[0] + " (" + ", ".join(parts[1:]) + ")"


def _ci(row) -> str:
    if row["verdict"] == "not run" or math.isnan(row["ci_low"]):
        return "n/a"
    prefix = "" if "difference" in row["ci_of"] else f"{row['ci_of']} "
    return f"{prefix}[{_fmt(row['ci_low'])}, {_fmt(row['ci_high'])}]"


def verdict_markdown(table: pd.DataFrame) -> str:
    """The verdict table as GitHub markdown: claim id, claim text, verdict, effect, CI, p (Holm), seeds needed.

    ``table``: the output of :func:`evaluate_claims`. "Seeds needed" is filled for inconclusive claims.
    """
    header = ["claim id", "claim", "verdict", "effect", "95% CI", "p (Holm)", "seeds needed"]
    rows = []
    for _, row in table.iterrows():
        seeds = _fmt(row["seeds_needed"], digits=6) if row["verdict"] == "inconclusive" else ""
        rows.append([row["id"], row["text"], f"**{row['verdict']}**", _effect(row), _ci(row),
                     _fmt_p(row["p_holm"]) if row["verdict"] != "not run" else "n/a", seeds])
    return markdown_table(header, rows) + "\n"
