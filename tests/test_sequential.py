"""Adaptive seeds keep their error rates: simulations of the looks on synthetic per-seed tables.

The procedure simulated is the one the runner and the report use
(:func:`suites.analysis.claims.sequential_claims`): looks at 5, 10, ..., 30 seeds, Pocock or
O'Brien-Fleming alpha spending, Holm within the family for and against the claims.
"""

import math

import numpy as np
import pandas as pd
import pytest

from suites.analysis.claims import sequential_claims
from suites.analysis.claims.spending import increments, looks, spent
from suites.definition.claims import Claim

ALPHA = 0.05
PLANNED = looks(5, 30)
REPLICATIONS = 2000
SD = 20.0
MARGIN = 25.0


def claim(i, **kw) -> Claim:
    base = dict(id=f"sim-{i}", text="synthetic", section="-", figure="-", kind="compare", hypothesis="superiority",
                metric="final", direction="greater", settings=(f"s{i}",), methods=("m",), baselines=("b",),
                margin=MARGIN)
    return Claim(**{**base, **kw})


# One family as the registry has them: superiority, non-inferiority, equivalence and an
# "almost all" claim (4 of 5 settings); `shift[setting]` is the true mean of m minus that of b.
FAMILY = [claim(0), claim(1), claim(2), claim(3, hypothesis="noninferiority"), claim(4, hypothesis="equivalence"),
          claim(5, settings=tuple(f"s5_{j}" for j in range(5)), at_least=4)]
SETTINGS = [s for c in FAMILY for s in c.settings]


ARMS = [(s, m) for s in SETTINGS for m in ("m", "b")]


def table(rng, shift: dict) -> pd.DataFrame:
    n = PLANNED[-1]
    means = np.array([100.0 + (shift[s] if m == "m" else 0.0) for s, m in ARMS])
    return pd.DataFrame({"setting": np.repeat([s for s, _ in ARMS], n), "method": np.repeat([m for _, m in ARMS], n),
                         "seed": np.tile(np.arange(n), len(ARMS)),
                         "final": rng.normal(np.repeat(means, n), SD)})


def simulate(shift: dict, rule: str = "pocock", reps: int = REPLICATIONS, seed: int = 0):
    """Per replication: the verdict of every claim and the seeds it used."""
    rng = np.random.default_rng(seed)
    verdicts, seeds = [], []
    for _ in range(reps):
        results, _ = sequential_claims(table(rng, shift), FAMILY, PLANNED, rule, n_boot=0)
        verdicts.append([r.verdict for r in results])
        seeds.append([r.seeds if r.seeds is not None else PLANNED[-1] for r in results])
    return np.array(verdicts), np.array(seeds)


def test_looks_and_spending():
    assert PLANNED == [5, 10, 15, 20, 25, 30]
    assert looks(5, 12) == [5, 10, 12]
    for rule in ("pocock", "obrien-fleming"):
        inc = increments(ALPHA, PLANNED, rule)
        assert math.isclose(sum(inc), ALPHA) and all(x > 0 for x in inc)
    assert math.isclose(spent(1 / 6, ALPHA, "pocock"), ALPHA * math.log(1 + (math.e - 1) / 6))
    assert spent(1 / 6, ALPHA, "obrien-fleming") < 1e-5 < spent(1 / 6, ALPHA, "pocock")
    with pytest.raises(ValueError):
        looks(1, 30)


# Null for "reproduced": every claim false at its boundary (superiority: no difference;
# non-inferiority: worse by exactly the margin; equivalence: off by exactly the margin).
NULL_FOR = {s: 0.0 for s in SETTINGS} | {"s3": -MARGIN, "s4": MARGIN}
# Null for "not reproduced": every claim true at the boundary of the test against it
# (superiority: better by exactly the margin; non-inferiority: worse by exactly the margin;
# equivalence: off by exactly the margin, the boundary of both of its tests).
NULL_AGAINST = {s: MARGIN for s in SETTINGS} | {"s3": -MARGIN, "s4": MARGIN}


@pytest.mark.parametrize("rule", ["pocock", "obrien-fleming"])
def test_family_wise_false_reproduced_rate_is_at_most_alpha(rule):
    verdicts, _ = simulate(NULL_FOR, rule)
    rate = float(np.mean((verdicts == "reproduced").any(axis=1)))
    print(f"{rule}: family-wise false 'reproduced' rate {rate:.4f} over {REPLICATIONS} null replications")
    assert rate <= ALPHA


def test_family_wise_false_not_reproduced_rate_is_at_most_alpha():
    verdicts, _ = simulate(NULL_AGAINST)
    rate = float(np.mean((verdicts == "not reproduced").any(axis=1)))
    print(f"family-wise false 'not reproduced' rate {rate:.4f} over {REPLICATIONS} replications")
    assert rate <= ALPHA


def test_looking_every_round_at_full_alpha_would_inflate_the_error():
    """Why spending is needed: the same looks, each at the full alpha (no spending)."""
    rng = np.random.default_rng(1)
    false = 0
    for _ in range(500):
        t = table(rng, NULL_FOR)
        hit = False
        for n in PLANNED:  # six independent-looking fixed-sample analyses, stop at the first win
            results, _ = sequential_claims(t[t["seed"] < n], FAMILY, [n], "pocock", n_boot=0)
            hit = hit or any(r.verdict == "reproduced" for r in results)
        false += hit
    print(f"six looks at the full alpha each: false 'reproduced' rate {false / 500:.4f} over 500 null replications")
    assert false / 500 > ALPHA


def test_power_and_early_stopping_with_a_true_effect():
    # a true improvement of 1.5 standard deviations (30, above the margin of 25) on every
    # superiority test; non-inferiority and equivalence hold with no difference at all
    shift = {s: 1.5 * SD for s in SETTINGS} | {"s3": 0.0, "s4": 0.0}
    verdicts, seeds = simulate(shift, reps=1000, seed=2)
    power = (verdicts == "reproduced").mean(axis=0)
    wrong = float(np.mean((verdicts == "not reproduced").any(axis=1)))
    print("power per claim:", dict(zip([c.id for c in FAMILY], power.round(3))),
          "mean seeds per claim:", dict(zip([c.id for c in FAMILY], seeds.mean(axis=0).round(1))),
          f"any false 'not reproduced': {wrong:.4f}")
    assert power.min() >= 0.8
    assert seeds.mean() < PLANNED[-1]  # decided before the cap on average: rounds were saved
    assert wrong <= ALPHA
