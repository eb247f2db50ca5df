"""The smallest seed counts at which a test, a family and an adaptive run's first look can decide
(suites.analysis.claims.decisive), and what an undecided claim says about why it is undecided."""

import math

import numpy as np
import pandas as pd
import pytest

from suites.analysis.claims import evaluate_claims, resampling as R
from suites.analysis.claims.decisive import decisive_seeds, family_floor, first_look, smallest_p
from suites.analysis.claims.render import seeds_words
from suites.analysis.claims.spending import increments
from suites.definition.claims import Claim, load_claims


def _c(cid, **kw) -> Claim:
    base = dict(id=f"fam-{cid}", text="t", section="-", figure="fam", kind="compare", hypothesis="superiority",
                metric="final", direction="greater", settings=("s",), methods=("m",), baselines=("b",), margin=10.0)
    return Claim(**{**base, **kw})


def _table(values: dict) -> pd.DataFrame:
    return pd.DataFrame([{"setting": s, "method": m, "seed": i, "final": float(v)}
                         for (s, m), vals in values.items() for i, v in enumerate(vals)])


def test_the_smallest_p_is_the_tests_own():
    e = _c("x").elements()[0]
    for n in (5, 7, 8):  # enumerated relabellings: the separated split is the one most extreme
        a, b = np.arange(n) + 100.0, np.arange(n, dtype=float)
        assert R.two_sample(a, b, 0.0)[0] == pytest.approx(smallest_p(e, n))
    assert smallest_p(e, 9) == 1 / (1 + R.N_FINE)  # drawn: the refined Monte Carlo floor
    level = _c("l", kind="level", value=5.0, baselines=()).elements()[0]
    assert R.sign_test(np.full(9, 10.0) - 5.0, 0.0)[0] == smallest_p(level, 9) == 0.5 ** 9


def test_a_24_test_family_cannot_decide_below_its_floor_and_can_at_it():
    fig7 = [c for c in load_claims() if c.family == "fig7"]
    elements = [e for c in fig7 for e in c.elements()]
    assert len({e.key for e in elements}) == 24
    assert family_floor(elements, 0.05) == 6  # 1/C(10, 5) = 1/252 > 0.05/24 = 1/480 > 1/C(12, 6) = 1/924
    # a family of 24 such tests with every effect huge: nothing at 5 seeds, every test at 6
    claims = [_c(f"t{i}", settings=(f"s{i}",)) for i in range(24)]
    values = {(f"s{i}", arm): np.arange(6) + (1000.0 if arm == "m" else 0.0) for i in range(24) for arm in "mb"}
    at5 = evaluate_claims(_table({k: v[:5] for k, v in values.items()}), claims, n_boot=0)
    assert {r.verdict for r in at5} == {"inconclusive"}
    assert all(r.seeds_reason == "family" and r.seeds_floor == 6 for r in at5)
    assert "this family cannot decide it below 6 seeds per arm" in seeds_words(at5[0])
    assert {r.verdict for r in evaluate_claims(_table(values), claims, n_boot=0)} == {"reproduced"}


def test_the_main_jobs_first_look_is_the_smallest_at_which_figure_7_can_decide():
    fig7 = [c for c in load_claims() if c.family == "fig7"]
    elements = [e for c in fig7 for e in c.elements()]
    n1 = first_look(fig7, "pocock", 5, 30)
    assert n1 == 7
    for n, ok in ((n1 - 1, False), (n1, True)):
        plan = [n] + list(range(10, 31, 5))
        floor = family_floor(elements, increments(0.05, plan, "pocock")[0])
        assert (floor is not None and floor <= n) is ok
    assert first_look(fig7, "obrien-fleming", 5, 30) > n1  # it spends less at the first look


def test_seeds_needed_is_never_below_the_familys_smallest_decisive_size():
    rng = np.random.default_rng(0)
    claims = [_c(f"t{i}", settings=(f"s{i}",)) for i in range(24)]
    values = {(f"s{i}", arm): rng.normal(100 if arm == "m" else 80, 10, 5) for i in range(24) for arm in "mb"}
    for r in evaluate_claims(_table(values), claims, n_boot=0):
        if r.verdict == "inconclusive" and not math.isnan(r.seeds_needed):
            assert r.seeds_needed >= 6 and r.seeds_reason == "family"


def test_seeds_needed_is_never_a_count_below_the_seeds_already_run():
    rng = np.random.default_rng(1)
    # 40 seeds a side, the difference right at the margin: a fixed run planned at a margin's distance
    # would need fewer seeds than ran, so no count is given, and the reason is the estimate's place
    values = {("s", "m"): 110 + rng.normal(0, 10, 40), ("s", "b"): 100 + rng.normal(0, 10, 40)}
    r = evaluate_claims(_table(values), [_c("edge")], n_boot=0)[0]
    assert r.verdict == "inconclusive" and r.seeds_reason == "within" and math.isnan(r.seeds_needed)
    assert "within the margin" in seeds_words(r) and "~" not in seeds_words(r)


def test_no_spread_is_said_when_it_is_the_reason():
    # 5 x 500 against 5 x 400, no cap: a zero standard error, not "1000 seeds"
    r = evaluate_claims(_table({("s", "m"): np.full(5, 500.0), ("s", "b"): np.full(5, 400.0)}),
                        [_c("flat", margin=25.0)], n_boot=0)[0]
    assert r.verdict == "inconclusive" and r.seeds_reason == "no spread"
    assert "no spread" in seeds_words(r) and "1000" not in seeds_words(r)


def test_a_one_test_spread_claim_with_an_arm_at_zero_sd_says_no_spread_not_directions():
    spread = _c("sd", kind="spread", hypothesis="superiority", direction="less", margin=1.25)
    # the method's SD is 0; the baseline's seeds mostly equal it, so the relabellings cannot tell
    values = {("s", "m"): np.full(8, 300.0), ("s", "b"): np.r_[np.full(6, 300.0), 260.0, 340.0]}
    r = evaluate_claims(_table(values), [spread], n_boot=0)[0]
    assert r.verdict == "inconclusive" and r.seeds_reason == "no spread"
    assert "different ways" not in seeds_words(r)


def test_near_the_cap_an_undecided_claim_names_the_cap_bound():
    # the baseline at 500 on all 20 seeds cannot rule out a 5% rate of seeds far below (0.95^20 = 0.36)
    values = {("s", "m"): np.r_[np.full(18, 500.0), 440.0, 470.0], ("s", "b"): np.full(20, 500.0)}
    frame = _table(values).assign(return_cap=500.0)
    r = evaluate_claims(frame, [_c("cap", margin=25.0)], n_boot=0)[0]
    assert r.verdict == "inconclusive" and r.seeds_reason == "cap floor"
    assert "near the cap" in seeds_words(r) and "0.36" in seeds_words(r)
    # and how many seeds any test valid on [0, 500] would need: 0.95^n <= 0.05 from n = 59 on
    assert r.seeds_floor == 59 and "below 59 seeds per arm" in seeds_words(r)


def test_the_cap_floors_fewest_seeds_are_where_the_floor_first_falls_to_the_level():
    fewest = R.cap_floor_seeds(25 / 500, 0.05)
    for n in (58, 59, 60):  # a method and a baseline at the cap on every seed: the floor alone binds
        p = R.cap_floor(np.full(n, 500.0), np.full(n, 500.0), 25.0, 500.0)[1]
        assert (p <= 0.05) == (n >= fewest)
    assert fewest == 59 and R.cap_floor_seeds(25 / 500, 0.05 / 24) == 121
    assert R.cap_floor_seeds(0.0, 0.05) is None
