"""The p-values of one elementary test, for the claim and against it, from the hypothesis it states.

Every test is reduced to an *oriented* statistic ``d`` (positive = the way the claim says:
``method - baseline`` for "greater", ``baseline - method`` for "less") and a function
``pv(c) -> (p of d > c, p of d < c)`` (:mod:`.resampling`). With margin ``m`` (the smallest
difference that matters, in the metric's units; 0 when a claim has none):

==================  =====================================  ==========================================
hypothesis          for the claim (H1)                      against the claim (H1)
==================  =====================================  ==========================================
superiority         d > m  (better by what matters)        d < m  (no improvement that matters)
noninferiority      d > -m                                  d < -m (worse by more than the margin)
equivalence (TOST)  -m < d < m  (max of two one-sided p)   |d| > m (Bonferroni over the two sides)
==================  =====================================  ==========================================

One threshold serves both verdicts, so they split the effect axis: a true effect above it can only
be (rightly) reproduced and one below it only (rightly) not reproduced; neither can come first by
chance in the grey zone a second threshold would leave. "Not reproduced" is a corrected test too,
at the same level as "reproduced", never a CI that merely misses.
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Callable

PValues = Callable[[float], tuple[float, float]]

SEEDS_CAP = 1000  # past this many seeds per arm, "needs N seeds" is no plan a user can follow


def thresholds(hypothesis: str, margin: float | None) -> tuple[float, ...]:
    """The boundaries of the verdict's tests, in oriented units."""
    m = margin if margin is not None else 0.0
    if hypothesis == "superiority":
        return (m,)
    if hypothesis == "noninferiority":
        return (-m,)
    if hypothesis == "equivalence":
        return (-m, m)
    raise ValueError(f"unknown hypothesis {hypothesis!r}")


def pvalues(hypothesis: str, pv: PValues, margin: float | None) -> tuple[float, float]:
    """(p for the claim, p against it); see the module table."""
    if hypothesis in ("superiority", "noninferiority"):
        (c,) = thresholds(hypothesis, margin)
        return pv(c)
    if hypothesis == "equivalence":
        lo, hi = thresholds(hypothesis, margin)
        above_lo, below_lo = pv(lo)
        above_hi, below_hi = pv(hi)
        return max(above_lo, below_hi), min(1.0, 2 * min(above_hi, below_lo))
    raise ValueError(f"unknown hypothesis {hypothesis!r}")


def pointed_verdict(hypothesis: str, d: float, margin: float | None) -> str:
    """The verdict the oriented estimate points to: the side of the threshold it lies on."""
    b = thresholds(hypothesis, margin)
    if hypothesis == "equivalence":
        return "reproduced" if b[0] < d < b[1] else "not reproduced"
    return "reproduced" if d > b[0] else "not reproduced"


def seeds_for_power(distance: float, sd_unit: float, level: float, power: float = 0.8) -> int | None:
    """Seeds per arm for ``power`` at one-sided ``level`` when the statistic's standard error is
    ``sd_unit / sqrt(n)`` and the truth is ``distance`` beyond the boundary (normal approximation):
    ``n = ((z_{1-level} + z_power) sd_unit / distance)^2``, at least 5. None when it is above
    :data:`SEEDS_CAP` or cannot be computed (no spread measured, no distance)."""
    if not (distance > 0 and sd_unit > 0) or math.isnan(distance) or math.isnan(sd_unit):
        return None
    z = NormalDist().inv_cdf(1 - level) + NormalDist().inv_cdf(power)
    n = math.ceil((z * sd_unit / distance) ** 2)
    return max(5, n) if n <= SEEDS_CAP else None
