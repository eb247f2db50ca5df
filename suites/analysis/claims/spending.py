"""Error control for adaptive seeds over looks: a union bound with Lan-DeMets spending increments.

An adaptive run looks at its claims after every round of seeds, at the planned seed counts
``n_1 < n_2 < ... < n_K = max_seeds`` (:func:`looks`). Look ``k`` has information fraction
``t_k = n_k / n_K`` and tests at the increment ``alpha(t_k) - alpha(t_{k-1})`` of a spending
function (Lan & DeMets 1983):

- ``pocock`` (default): the Pocock-type ``alpha * ln(1 + (e - 1) t)``: spends evenly, so claims with
  clear effects stop early;
- ``obrien-fleming``: the O'Brien-Fleming-type ``2 - 2 Phi(z_{1 - alpha/2} / sqrt(t))``: spends
  almost nothing early and keeps nearly all of alpha for the last look.

The rule is the *union bound over looks* with those increments, not group-sequential boundaries
computed from the looks' joint distribution: each look tests at its raw increment. It is
conservative (the real Lan-DeMets boundaries are less strict, because successive looks share their
seeds), but it holds for any test and any dependence between looks, so it
needs no normal approximation of the permutation and sign tests. Within a look Holm's procedure
runs at the increment; decisions already made stay in the family. So the family-wise rate of a
false "reproduced" (and, in the other family, of a false "not reproduced") is at most
``sum_k increment_k = alpha`` (``python -m suites validate-stats`` measures it).

A cap raised during a run (:func:`fractions`) spends only the alpha its looks have not spent yet:
the looks already taken keep their increments, and the raised plan's later looks share the rest in
the proportions of its spending function. A finished run has spent all of alpha, so its cap cannot
be raised: that would test the same claims again at a fresh alpha.
"""

from __future__ import annotations

import math
from statistics import NormalDist

SPENDING = ("pocock", "obrien-fleming")


def spent(t: float, alpha: float, rule: str) -> float:
    """Cumulative alpha spent by information fraction ``t`` in (0, 1]."""
    if t <= 0:
        return 0.0
    t = min(t, 1.0)
    if rule == "pocock":
        return alpha * math.log(1 + (math.e - 1) * t)
    if rule == "obrien-fleming":
        z = NormalDist()
        return 2 - 2 * z.cdf(z.inv_cdf(1 - alpha / 2) / math.sqrt(t))
    raise ValueError(f"unknown spending rule {rule!r}; allowed: {', '.join(SPENDING)}")


def looks(round_seeds: int, max_seeds: int) -> list[int]:
    """The planned seed counts of the looks: every ``round_seeds`` up to the cap (always included)."""
    if round_seeds < 2 or max_seeds < round_seeds:
        raise ValueError(f"need 2 <= round_seeds <= max_seeds, got {round_seeds} and {max_seeds}")
    n = list(range(round_seeds, max_seeds + 1, round_seeds))
    return n if n[-1] == max_seeds else n + [max_seeds]


def increments(alpha: float, planned: list[int], rule: str) -> list[float]:
    """The alpha each look spends (sums to ``alpha``)."""
    cumulative = [spent(n / planned[-1], alpha, rule) for n in planned]
    return [b - a for a, b in zip([0.0] + cumulative[:-1], cumulative)]


def fractions(alpha: float, planned: list[int], rule: str, raised: list[dict] = ()) -> list[float]:
    """The alpha each look of the run's current plan ``planned`` tests at (sums to ``alpha``).

    ``raised``: the caps raised during the run, oldest first, each ``{"after_look": j, "looks_before":
    [...]}`` (the plan in force before it, and how many of its looks had been taken). Looks before
    ``j`` keep the increments of the plan they were taken under; the later looks of the next plan
    share what was left, in the proportions of its own increments. A record without ``after_look``
    (made when a finished run could be raised) took every look of its old plan first.
    """
    plans = [list(r["looks_before"]) for r in raised] + [list(planned)]
    share = increments(alpha, plans[0], rule)
    for r, nxt in zip(raised, plans[1:]):
        j = int(r.get("after_look", len(r["looks_before"])))
        kept = share[:j]
        new = increments(alpha, nxt, rule)[j:]
        left = max(0.0, alpha - sum(kept))
        total = sum(new)
        share = kept + [x * left / total if total > 0 else 0.0 for x in new]
    return share
