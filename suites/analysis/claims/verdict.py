"""The one place where verdicts are decided: of an elementary test, and of a claim from its tests.

A test is **reproduced** when its Holm-adjusted p *for* the claim is at most the level it faces,
**not reproduced** when its Holm-adjusted p *against* the claim is (both families at the same
level: the verdicts are symmetric), else **inconclusive**. The level is the claim's alpha, or in an
adaptive run the alpha spent at that look (:mod:`.spending`). Should both hold (a superiority
smaller than the margin, measured very precisely), the claim's own sentence wins: reproduced.

A test whose arms all sit at the task's largest return on every seed is **tied at the cap**: it
makes no test (its p-values never reject) and says why. The metric cannot separate the methods
there, so neither verdict would be evidence.

A claim over ``n`` tests holds when at least ``k = at_least`` of them are reproduced (default all
``n``) and fails as soon as more than ``n - k`` are not reproduced (``k`` can no longer be reached);
it is tied at the cap when its ties alone leave fewer than ``k`` tests that could still be
reproduced; a test that could not run makes the claim "not run".
"""

from __future__ import annotations

import math


def test_verdict(p_for_adj: float, p_against_adj: float, level: float, tied: bool = False) -> str:
    if tied:
        return "tied at the cap"
    if not math.isnan(p_for_adj) and p_for_adj <= level:
        return "reproduced"
    if not math.isnan(p_against_adj) and p_against_adj <= level:
        return "not reproduced"
    return "inconclusive"


def claim_verdict(verdicts: list[str], required: int) -> str:
    if "not run" in verdicts:
        return "not run"
    n = len(verdicts)
    if verdicts.count("reproduced") >= required:
        return "reproduced"
    if verdicts.count("not reproduced") > n - required:
        return "not reproduced"
    if verdicts.count("reproduced") + verdicts.count("inconclusive") < required:
        return "tied at the cap"
    return "inconclusive"


test_verdict.__test__ = False  # a pytest run that imports it must not collect it as a test
