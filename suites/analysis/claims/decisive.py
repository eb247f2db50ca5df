"""The smallest seed count at which a test, a family or a run's first look can decide at all.

A randomisation test has a smallest p-value: 1 / C(2n, n) for a permutation test of two arms of n
seeds when every relabelling is enumerated, 1 / (1 + 20,000) when they are drawn (and for the
bootstrap-t), 0.5^n for the sign test. Holm's first step in a family of m tests is at level / m,
so no test of the family can be rejected while every test's smallest p-value is above it: the
family *cannot decide* below that many seeds, whatever the data. An undecided claim below it says
so; at or above it, an undecided claim's estimate lies too near its boundary for the seeds run.
"""

from __future__ import annotations

import math

from suites.analysis.claims import resampling as perm
from suites.analysis.claims.evaluators import MIN_SEEDS
from suites.analysis.claims.spending import increments, looks
from suites.definition.claims import CENSORED_METRICS, Claim, Element

LIMIT = 1000  # seeds per arm: past this, no plan


def _permutation_floor(n: int) -> float:
    """The smallest p of a two-arm relabelling test with n seeds per arm."""
    combos = math.comb(2 * n, n)
    return 1.0 / combos if combos <= perm.EXACT_LIMIT else 1.0 / (1 + perm.N_FINE)


def smallest_p(e: Element, n: int) -> float:
    """The smallest p-value the element's test can give with ``n`` seeds per arm (per setting)."""
    if e.kind == "level":
        return 0.5 ** n
    if e.kind in ("slope", "slope_difference"):
        return 1.0 / (1 + perm.N_FINE)  # drawn permutations over the settings
    floor = _permutation_floor(n)
    if e.kind == "compare" and e.metric not in CENSORED_METRICS:
        return max(floor, 1.0 / (1 + perm.N_FINE))  # both tests must reject: the larger floor
    return floor  # a PoI or an SD ratio: relabellings alone


def decisive_seeds(e: Element, level: float) -> int | None:
    """The fewest seeds per arm (at least the guard's) at which the test can reach ``level``; None
    past :data:`LIMIT`."""
    for n in range(MIN_SEEDS, LIMIT + 1):
        if smallest_p(e, n) <= level:
            return n
    return None


def family_floor(elements: list[Element], level: float) -> int | None:
    """The fewest seeds per arm at which a family of these tests (their number is m) can decide
    anything at ``level``: the most decisive test reaching Holm's first step, level / m."""
    m = len({e.key for e in elements})
    sizes = [decisive_seeds(e, level / m) for e in elements]
    known = [s for s in sizes if s is not None]
    return min(known) if known else None


def first_look(claims: list[Claim], rule: str, round_seeds: int, max_seeds: int) -> int:
    """The smallest first look at which every family of ``claims`` can decide: its plan is that
    look, then every ``round_seeds`` up to ``max_seeds``, and the first look spends that plan's
    first increment of alpha. ``max_seeds`` when no smaller look can."""
    families: dict[str, list[Claim]] = {}
    for c in claims:
        families.setdefault(c.family, []).append(c)
    for n1 in range(MIN_SEEDS, max_seeds + 1):
        plan = [n1] + [n for n in looks(round_seeds, max_seeds) if n > n1]
        ok = True
        for family in families.values():
            alpha = min(c.alpha for c in family)
            floor = family_floor([e for c in family for e in c.elements()], increments(alpha, plan, rule)[0])
            if floor is None or floor > n1:
                ok = False
                break
        if ok:
            return n1
    return max_seeds


def planned(claims: list[Claim], rule: str, round_seeds: int, max_seeds: int) -> list[int]:
    """The looks of an adaptive run over ``claims``: every ``round_seeds`` up to ``max_seeds``, the
    first moved up to :func:`first_look` (a look below it would spend alpha on nothing). Rounds
    below the guard's seeds are left as asked."""
    plan = looks(round_seeds, max_seeds)
    if plan[0] < MIN_SEEDS or not claims:
        return plan
    first = first_look(claims, rule, round_seeds, max_seeds)
    return [first] + [n for n in plan if n > first] if first > plan[0] else plan


__all__ = ["smallest_p", "decisive_seeds", "family_floor", "first_look", "planned", "LIMIT"]
