"""Adaptive seeds keep their error rates: the CI part of ``python -m suites validate-stats``.

The procedure simulated is the one the runner and the report use
(:func:`suites.analysis.claims.sequential_claims`): looks at 5, 10, ..., 30 seeds, Pocock-type or
O'Brien-Fleming-type spending increments (a union bound over looks), Holm within the family for and
against the claims, on the synthetic family of every claim kind of :mod:`suites.analysis.claims.simulate`.
"""

import math

import numpy as np
import pandas as pd
import pytest

from suites.analysis.claims import sequential_claims
from suites.analysis.claims import simulate as S
from suites.analysis.claims.spending import fractions, increments, looks, spent
from suites.definition.claims import Claim

ALPHA = 0.05
PLANNED = looks(5, 30)
REPLICATIONS = 150


def test_looks_and_spending():
    assert PLANNED == [5, 10, 15, 20, 25, 30]
    assert looks(5, 12) == [5, 10, 12]
    for rule in ("pocock", "obrien-fleming"):
        inc = increments(ALPHA, PLANNED, rule)
        assert math.isclose(sum(inc), ALPHA) and all(x > 0 for x in inc)
        assert fractions(ALPHA, PLANNED, rule) == pytest.approx(inc)
    assert math.isclose(spent(1 / 6, ALPHA, "pocock"), ALPHA * math.log(1 + (math.e - 1) / 6))
    assert spent(1 / 6, ALPHA, "obrien-fleming") < 1e-5 < spent(1 / 6, ALPHA, "pocock")
    with pytest.raises(ValueError):
        looks(1, 30)


@pytest.mark.parametrize("rule", ["pocock", "obrien-fleming"])
def test_a_raised_cap_spends_only_the_alpha_left(rule):
    old, new = looks(5, 15), looks(5, 30)
    for after in (1, 2):
        share = fractions(ALPHA, new, rule, [{"from": 15, "to": 30, "looks_before": old, "after_look": after}])
        assert len(share) == len(new) and math.isclose(sum(share), ALPHA)
        assert share[:after] == pytest.approx(increments(ALPHA, old, rule)[:after])  # the looks taken keep theirs
        rest = increments(ALPHA, new, rule)[after:]
        assert share[after:] == pytest.approx([x / sum(rest) * (ALPHA - sum(share[:after])) for x in rest])
    # a run raised after its last look (as an older version allowed) has nothing left to spend
    share = fractions(ALPHA, new, rule, [{"from": 15, "to": 30, "looks_before": old}])
    assert share[:3] == pytest.approx(increments(ALPHA, old, rule)) and share[3:] == [0.0, 0.0, 0.0]


@pytest.mark.slow  # a simulation of hundreds of adaptive runs
@pytest.mark.parametrize("dist,rule", [("normal", "pocock"), ("capped", "pocock"), ("capped", "obrien-fleming"),
                                       ("t3", "pocock")])
def test_family_wise_false_rates_on_every_boundary(dist, rule):
    verdicts, _ = S.run(S.arms_of(dist, "boundary"), S.FAMILY, REPLICATIONS, rule, seed=1,
                        cap=S.CAP if dist == "capped" else None)
    rates = S.family_rates(verdicts, S.FAMILY, "boundary")
    print(dist, rule, {k: str(v) for k, v in rates.items()})
    assert rates["reproduced"].value <= ALPHA and rates["not reproduced"].value <= ALPHA


@pytest.mark.slow  # a simulation of hundreds of adaptive runs
def test_capped_arms_identical():
    verdicts, _ = S.run(S.arms_of("capped", "identical"), S.FAMILY, REPLICATIONS, seed=2, cap=S.CAP)
    rates = S.family_rates(verdicts, S.FAMILY, "identical")
    print({k: str(v) for k, v in rates.items()})
    assert rates["reproduced"].value <= ALPHA and rates["not reproduced"].value <= ALPHA


@pytest.mark.slow  # a simulation of hundreds of adaptive runs
def test_near_the_cap_an_improvement_that_matters_is_not_refuted():
    rates = S.near_cap(REPLICATIONS, "pocock", seed=3)
    print({k: str(v) for k, v in rates.items()})
    assert rates["not reproduced"].value <= ALPHA


@pytest.mark.slow  # a simulation of hundreds of adaptive runs
def test_looking_every_round_at_full_alpha_would_inflate_the_error():
    """Why spending is needed: the same looks, each at the full alpha (no spending)."""
    claims = [S._claim(f"superiority-{i}", settings=(f"s{i}",)) for i in range(4)]
    arms = {(f"s{i}", m): S.Arm("normal", S.BASE + (S.MARGIN if m == "m" else 0.0)) for i in range(4) for m in "mb"}
    rng = np.random.default_rng(4)
    false = 0
    reps = 150
    for _ in range(reps):
        t = S.table(rng, arms)
        hit = False
        for n in PLANNED:  # six fixed-sample analyses, stop at the first win
            results, _ = sequential_claims(t[t["seed"] < n], claims, [n], "pocock", n_boot=0)
            hit = hit or any(r.verdict == "reproduced" for r in results)
        false += hit
    print(f"six looks at the full alpha each: false 'reproduced' rate {false / reps:.4f} over {reps} replications")
    assert false / reps > ALPHA


@pytest.mark.slow  # a simulation of hundreds of adaptive runs
def test_power_grows_with_the_effect_and_early_stopping_saves_seeds():
    one, seeds = S.run(S.arms_of("normal", "for"), S.FAMILY, 100, seed=5)
    power = (one == "reproduced").mean(axis=0)
    wrong = float(np.mean((one == "not reproduced").any(axis=1)))
    print("power per claim:", dict(zip([c.id for c in S.FAMILY], power.round(3))),
          "mean seeds:", dict(zip([c.id for c in S.FAMILY], seeds.mean(axis=0).round(1))), f"wrong {wrong:.3f}")
    assert wrong <= ALPHA and seeds.mean() < PLANNED[-1]  # decided before the cap on average: rounds were saved
    boundary, _ = S.run(S.arms_of("normal", "boundary"), S.FAMILY, 100, seed=5)
    at_boundary = (boundary == "reproduced").mean(axis=0)
    assert (power > at_boundary).all()


# --------------------------------------------------------------- which tests a look freezes
def _table(values: dict) -> pd.DataFrame:
    rows = [{"setting": s, "method": m, "seed": i, "final": float(v)}
            for (s, m), vals in values.items() for i, v in enumerate(vals)]
    return pd.DataFrame(rows)


def _c(cid, **kw) -> Claim:
    base = dict(id=f"f-{cid}", text="t", section="-", figure="-", kind="compare", hypothesis="superiority",
                metric="final", direction="greater", settings=("s1",), methods=("m",), baselines=("b",), margin=1.0)
    return Claim(**{**base, **kw})


def test_a_decided_claim_freezes_only_the_tests_it_decided():
    rng = np.random.default_rng(6)
    values = {("s1", "m"): 200 + rng.normal(0, 1, 10), ("s1", "b"): 100 + rng.normal(0, 1, 10),  # decided at 5 seeds
              # undecided at 5 seeds (a difference of about 1), clear at 10
              ("s2", "m"): [101, 99, 103, 100, 102, 110, 111, 109, 112, 110],
              ("s2", "b"): [100, 101, 99, 102, 98, 98, 99, 100, 97, 101]}
    either = _c("either", settings=("s1", "s2"), at_least=1)  # decided by its s1 test at look 1
    second = _c("second", settings=("s2",))                   # shares the s2 test, still open
    results, done = sequential_claims(_table(values), [either, second], [5, 10], "pocock", n_boot=0)
    by = {r.claim.id: r for r in results}
    assert by["f-either"].verdict == "reproduced" and by["f-either"].look == 0
    assert done == 2 and by["f-second"].verdict == "reproduced" and by["f-second"].look == 1
    assert by["f-second"].tests[0].look == 1  # computed afresh at look 2, not frozen as look 1's "inconclusive"


def test_a_tie_before_the_last_look_keeps_asking_for_seeds_and_is_a_verdict_at_the_last():
    cap = np.full(10, 500.0)
    rng = np.random.default_rng(7)  # s2: on the boundary (a difference of 25), undecided at both looks
    values = {("s1", "m"): cap, ("s1", "b"): cap, ("s2", "m"): 325 + rng.normal(0, 20, 10),
              ("s2", "b"): 300 + rng.normal(0, 20, 10)}
    table = _table(values).assign(return_cap=500.0)
    tied, other = _c("tied", metric="final"), _c("other", settings=("s2",), margin=25.0)
    # the tied arms stopped at 5 seeds: look 2 cannot happen, the tie is no verdict at look 1
    short = table[~((table["setting"] == "s1") & (table["seed"] >= 5))]
    results, done = sequential_claims(short, [tied, other], [5, 10], "pocock", n_boot=0)
    by = {r.claim.id: r for r in results}
    assert done == 1 and by["f-tied"].verdict == "inconclusive" and "so far" in by["f-tied"].tests[0].note
    assert by["f-tied"].seeds_reason == "cap so far"
    results, done = sequential_claims(table, [tied, other], [5, 10], "pocock", n_boot=0)
    by = {r.claim.id: r for r in results}
    assert done == 2 and by["f-tied"].verdict == "tied at the cap" and by["f-tied"].look == 1
    assert by["f-other"].verdict == "inconclusive"


def test_a_baseline_that_leaves_the_cap_after_the_first_look_is_still_tested():
    # the method always at 500; the baseline at 500 on its first 5 seeds, then far below: the tie at
    # look 1 was chance, and the improvement is decided at look 2
    m = np.full(10, 500.0)
    b = np.r_[np.full(5, 500.0), [200.0, 150.0, 180.0, 220.0, 170.0]]
    table = _table({("s1", "m"): m, ("s1", "b"): b}).assign(return_cap=500.0)
    results, done = sequential_claims(table, [_c("up", metric="final", margin=25.0)], [5, 10], "pocock", n_boot=0)
    assert done == 2 and results[0].verdict == "reproduced" and results[0].look == 1
