"""The p-values of one elementary test: for the claim and against it, from the hypothesis it states.

Every t-based test is reduced to an *oriented* estimate ``d`` (positive = the way the claim says:
``method - baseline`` for "greater", ``baseline - method`` for "less"), its standard error and
degrees of freedom. Then, with margin ``m`` (the smallest difference that matters, in the
metric's units):

==================  =====================================  ==========================================
hypothesis          for the claim (H1)                      against the claim (H1)
==================  =====================================  ==========================================
superiority         d > 0                                   d < m  (no improvement that matters;
                                                            d < 0 when the claim has no margin)
noninferiority      d > -m                                  d < -m (worse by more than the margin)
equivalence (TOST)  -m < d < m  (max of two one-sided p)   |d| > m (Bonferroni over the two sides)
==================  =====================================  ==========================================

So "not reproduced" is a corrected test too, at the same level as "reproduced", never a CI
that merely misses (the claim's verdict: :mod:`suites.analysis.claims.verdict`).
"""

from __future__ import annotations

import math
from statistics import NormalDist

from scipy import special as _special


def p_greater(d: float, se: float, df: float, c: float) -> float:
    """One-sided p of H1: d > c, from a t statistic; a zero standard error (every seed equal) knows
    d exactly: 0 when d > c, else 1."""
    if math.isnan(d) or math.isnan(se):
        return math.nan
    if se == 0:
        return 0.0 if d > c else 1.0
    if math.isnan(df):
        return math.nan
    return float(_special.stdtr(df, -(d - c) / se))  # the t survival function, without scipy.stats' overhead


def p_less(d: float, se: float, df: float, c: float) -> float:
    """One-sided p of H1: d < c."""
    return p_greater(-d, se, df, -c)


def t_pvalues(hypothesis: str, d: float, se: float, df: float, margin: float | None) -> tuple[float, float]:
    """(p for the claim, p against it) of an oriented estimate; see the module table."""
    if hypothesis == "superiority":
        return p_greater(d, se, df, 0.0), p_less(d, se, df, margin if margin is not None else 0.0)
    if hypothesis == "noninferiority":
        return p_greater(d, se, df, -margin), p_less(d, se, df, -margin)
    if hypothesis == "equivalence":
        lo, hi = p_greater(d, se, df, -margin), p_less(d, se, df, margin)
        above, below = p_greater(d, se, df, margin), p_less(d, se, df, -margin)
        return max(lo, hi), min(1.0, 2 * min(above, below))
    raise ValueError(f"unknown hypothesis {hypothesis!r}")


def distances(hypothesis: str, d: float, margin: float | None) -> tuple[float, float]:
    """How far the estimate is beyond the boundary of the test for the claim and of the test against
    it (> 0: that test would reject with enough seeds if the estimate were the truth)."""
    m = margin if margin is not None else 0.0
    if hypothesis == "superiority":
        return d, m - d
    if hypothesis == "noninferiority":
        return d + m, -m - d
    return m - abs(d), abs(d) - m


def seeds_needed(hypothesis: str, d: float, se: float, n: float, margin: float | None, level: float,
                 power: float = 0.8) -> float:
    """Seeds per arm for ``power`` at one-sided ``level`` if the observed estimate were the truth, for
    whichever verdict it points to: the standard error shrinks as 1/sqrt(n), so
    n' = n ((z_level + z_power) se / distance)^2. inf when the estimate sits on a boundary."""
    if math.isnan(d) or math.isnan(se) or n < 2:
        return math.nan
    distance = max(distances(hypothesis, d, margin))
    if distance <= 0:
        return math.inf
    if se == 0:
        return float(n)
    z = NormalDist().inv_cdf(1 - level) + NormalDist().inv_cdf(power)
    return float(max(2, math.ceil(n * (z * se / distance) ** 2)))
