"""Typed results: one :class:`ElementResult` per elementary test (an element), one :class:`ClaimResult` per claim."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from suites.definition.claims import Claim, Element

VERDICTS = ("reproduced", "not reproduced", "tied at the cap", "inconclusive", "not run")
DECIDED = ("reproduced", "not reproduced")  # the verdicts a test decides at a stated error rate


@dataclass
class ElementResult:
    """The statistics of one elementary test (an :class:`Element`) on the per-seed table.

    ``estimate`` is oriented (positive = the way the claim says); ``difference`` and its ``ci``
    are not (``method - baseline``, a slope, ...; ``center`` says which). ``p_for`` / ``p_against``
    are raw; ``p_for_adj`` / ``p_against_adj`` Holm-adjusted within the claim's family.
    """
    element: Element
    n_method: int = 0
    n_baseline: int = 0
    center: str = "mean"              # mean | median | slope | slope difference | sd ratio | poi
    mean_method: float = math.nan
    mean_baseline: float = math.nan
    difference: float = math.nan
    estimate: float = math.nan
    se: float = math.nan
    ci: tuple[float, float] = (math.nan, math.nan)
    poi: float = math.nan             # P(method better than baseline), 0.5 = no effect
    p_for: float = math.nan
    p_against: float = math.nan
    p_for_adj: float = math.nan
    p_against_adj: float = math.nan
    level: float = math.nan           # the level this test faced (alpha, or the look's spent alpha)
    verdict: str = "inconclusive"
    seeds_needed: float = math.nan    # per arm, for a fixed-seed run to reach `seeds_verdict` (nan: none below the cap)
    seeds_verdict: str = ""           # the verdict those seeds would reach with power 0.8
    missing: str = ""                 # why it could not run ("" when it ran)
    test: str = "permutation"         # permutation | sign test | permutation (slope | slope difference | SD ratio | PoI)
    bounds: tuple = ()                # the tests' boundaries, in the units of `difference`
    null_value: float = 0.0           # "no effect" in those units (0; 0.5 for a PoI; 1 for a ratio)
    sd_unit: float = math.nan         # the statistic's standard error times sqrt(seeds per arm)
    effect_unit: float = math.nan     # the effect "seeds needed" plans for: one margin beyond the boundary
    tied: bool = False                # every value of every arm at the task's largest return
    cap_floor: float = 0.0            # the larger of the cap floors under its p-values (resampling.cap_floor)
    cap_rate: float = 0.0             # that floor's rate of seeds below the cap, margin / cap (0: none binds)
    look: int | None = None           # the look (0-based round) at which it was decided
    note: str = ""


@dataclass
class ClaimResult:
    claim: Claim
    tests: list[ElementResult] = field(default_factory=list)
    verdict: str = "not run"
    detail: str = ""
    seeds_needed: float = math.nan
    seeds_verdict: str = ""
    # why an undecided claim is undecided: "family" (in its family its tests cannot decide below
    # `seeds_floor` seeds per arm), "within" (it could, and its estimate lies within a margin of the boundary),
    # "cap so far" (an adaptive look before the last, every seed at the cap), "cap floor" (the seeds
    # at the cap cannot rule out rare bad seeds that would matter), "no spread" (nothing to
    # plan at), "directions" (its tests point different ways); "" otherwise
    seeds_reason: str = ""
    seeds_floor: int | None = None
    look: int | None = None           # the round at which the verdict was reached (adaptive runs)
    seeds: int | None = None          # seeds per arm at that round
    cap_reached: bool = False

    @property
    def main(self) -> ElementResult | None:
        """The test shown in a one-row summary: for a claim that failed, its most significant test
        against it; otherwise the k-th most significant test for it (k = the tests the claim needs),
        the one that decides whether it holds."""
        if not self.tests:
            return None

        def p(value: float) -> float:
            return math.inf if math.isnan(value) else value

        if self.verdict == "not reproduced":
            return min((t for t in self.tests if t.verdict == "not reproduced"), key=lambda t: p(t.p_against_adj))
        ranked = sorted(self.tests, key=lambda t: p(t.p_for_adj))
        return ranked[min(self.claim.required, len(ranked)) - 1]
