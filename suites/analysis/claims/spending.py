"""Group-sequential error control for adaptive seeds: looks, information fractions, alpha spending.

An adaptive run looks at its claims after every round of seeds, at the planned seed counts
``n_1 < n_2 < ... < n_K = max_seeds`` (:func:`looks`). Look ``k`` has information fraction
``t_k = n_k / n_K`` and may spend ``alpha(t_k) - alpha(t_{k-1})`` of the error rate
(Lan & DeMets 1983), with the spending function

- ``pocock`` (default): ``alpha * ln(1 + (e - 1) t)``: spends evenly, so claims with clear effects
  stop early (cheap rounds matter more here than a final look at nearly full alpha);
- ``obrien-fleming``: ``2 - 2 Phi(z_{1 - alpha/2} / sqrt(t))``: spends almost nothing early and
  keeps nearly all of alpha for the last look.

Each look runs the claims' Holm procedure at its increment; decisions already made stay in the
family (a rejected test keeps its rejection). By the union bound over looks, and Holm's bound
within a look, the family-wise rate of a false "reproduced" (and, in the other family, of a
false "not reproduced") stays at most ``sum_k increment_k = alpha`` whatever the looks decide
(tests/test_sequential.py measures it on null data).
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
