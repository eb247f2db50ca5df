"""The randomisation tests behind the verdicts, against their definitions (scipy, brute force)."""

import math
from itertools import combinations

import numpy as np
import pytest
from scipy import stats as st

from suites.analysis.claims import resampling as R

A = np.array([12.0, 15.0, 11.0, 18.0, 14.0])
B = np.array([10.0, 9.0, 13.0, 8.0, 11.0, 10.0])


def welch(x, y, axis=-1):
    return st.ttest_ind(x, y, equal_var=False, axis=axis).statistic


@pytest.mark.parametrize("c", [0.0, 2.5, -1.0])
def test_two_sample_is_the_exact_studentized_permutation_test(c):
    p_gt, p_lt = R.two_sample(A, B, c)
    for alternative, p in (("greater", p_gt), ("less", p_lt)):
        ref = st.permutation_test((A - c, B), welch, permutation_type="independent", n_resamples=np.inf,
                                  alternative=alternative, vectorized=True)
        assert math.isclose(p, ref.pvalue, rel_tol=1e-12), (alternative, p, ref.pvalue)


def test_relabellings_exact_below_the_limit_and_drawn_above_it():
    idx, exact = R.relabellings(5, 6)
    assert exact and idx.shape == (math.comb(11, 5), 5) and len({tuple(r) for r in idx}) == idx.shape[0]
    idx, exact = R.relabellings(15, 15, 500, 0)
    assert not exact and idx.shape == (500, 15)
    assert all(len(set(r)) == 15 and r.max() < 30 for r in idx)
    assert np.array_equal(idx, R.relabellings(15, 15, 500, 0)[0])  # the same draw every time


def test_monte_carlo_p_counts_the_observed_split():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, 20), rng.normal(0, 1, 20)
    p_gt, p_lt = R.two_sample(a, b, 0.0, n_perm=999)
    assert p_gt >= 1 / 1000 and p_lt >= 1 / 1000 and p_gt + p_lt >= 1.0  # (1 + hits) / (1 + draws) both sides


def test_ties_at_a_cap_are_exact_not_decisive():
    cap = np.full(5, 500.0)
    assert R.two_sample(cap, cap, 0.0) == (1.0, 1.0)  # every relabelling is the same: nothing to learn
    mixed = np.array([500.0, 500, 500, 500, 300])
    p_gt, _ = R.two_sample(cap, mixed, 0.0)
    # the one seed below the cap lands in the baseline in 5 of 10 places: p = 126/252 of the splits tie or beat it
    assert math.isclose(p_gt, 0.5)


def test_sign_test_is_binomial_with_ties_against_both():
    x = np.array([3.0, 5.0, 2.0, 0.0, 7.0, 1.0, -1.0])
    p_gt, p_lt = R.sign_test(x, 0.0)
    assert math.isclose(p_gt, st.binomtest(5, 7, alternative="greater").pvalue)
    assert math.isclose(p_lt, st.binomtest(1, 7, alternative="greater").pvalue)
    assert R.sign_test(np.full(5, 2.0), 2.0) == (1.0, 1.0)


def test_poi_permutation_by_brute_force():
    a = np.array([1.0, 3.0, 3.0, np.inf])
    b = np.array([2.0, 3.0, 0.5, np.inf, np.inf])

    def poi(x, y):
        return np.mean([(u > v) + 0.5 * (u == v) for u in x for v in y])

    pooled = np.concatenate([a, b])
    obs = poi(a, b)
    null = []
    for idx in combinations(range(pooled.size), a.size):
        mask = np.zeros(pooled.size, bool)
        mask[list(idx)] = True
        null.append(poi(pooled[mask], pooled[~mask]))
    null = np.array(null)
    p_gt, p_lt = R.poi(a, b)
    assert math.isclose(p_gt, np.mean(null >= obs - 1e-12)) and math.isclose(p_lt, np.mean(null <= obs + 1e-12))


def test_slope_permutation_against_linregress_and_the_threshold():
    x = np.repeat(np.arange(3.0), 6)
    rng = np.random.default_rng(1)
    y = 100 - 30 * x + rng.normal(0, 10, x.size)
    p_gt, p_lt = R.slope(x, y, 0.0)
    assert p_lt <= 1 / 4001 * 2 and p_gt > 0.99  # a clear fall
    assert R.slope(x, y, -60.0)[0] < 0.01 and R.slope(x, y, 0.0) == R.slope(x, y, 0.0)  # steeper than -60: no
    p_mid = R.slope(x, y, st.linregress(x, y).slope)
    assert 0.3 < p_mid[0] < 0.7 and 0.3 < p_mid[1] < 0.7  # at its own estimate the test is undecided


def test_slope_difference_permutes_within_settings():
    x = np.repeat(np.arange(3.0), 5)
    rng = np.random.default_rng(2)
    ym = 50 + 0 * x + rng.normal(0, 5, x.size)
    yb = 80 - 20 * x + rng.normal(0, 5, x.size)  # a different intercept is not under test
    p_gt, p_lt = R.slope_difference(x, ym, x, yb, 0.0)
    assert p_gt < 0.01 and p_lt > 0.99
    assert R.slope_difference(x, ym, x, yb, 40.0)[1] < 0.01  # the difference (20) is below 40


def test_sd_ratio_scales_the_method_by_the_ratio_under_test():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, 10), rng.normal(0, 5, 10)
    assert R.sd_ratio(a, b, 1.0)[1] < 0.01  # a's SD is smaller
    assert R.sd_ratio(a, b, 0.01)[0] < 0.01  # but not 100 times smaller
    assert R.sd_ratio(a * 3, b, 3.0) == R.sd_ratio(a, b, 1.0)  # what the scaling means


def test_bootstrap_t_and_mean_difference():
    p = R.bootstrap_t(A, B, 0.0)
    assert p == R.bootstrap_t(A, B, 0.0) and p[0] < 0.05 < p[1]
    both = R.mean_difference(A, B, 1.0)
    assert both == tuple(max(x, y) for x, y in zip(R.two_sample(A, B, 1.0), R.bootstrap_t(A, B, 1.0)))
    # a method always at 500 against a baseline with one bad seed in 5: the cap's floor keeps the test
    # from calling the difference small on 5 seeds (the permutation test alone would)
    cap, base = np.full(5, 500.0), np.array([500.0, 500, 500, 500, 490])
    assert R.two_sample(cap, base, 25.0)[1] < 0.01 and R.mean_difference(cap, base, 25.0, 500.0)[1] > 0.2


def test_a_small_monte_carlo_p_is_drawn_again_finer():
    rng = np.random.default_rng(5)
    a, b = rng.normal(10, 1, 15), rng.normal(0, 1, 15)  # C(30, 15) relabellings: drawn, not enumerated
    p_gt, p_lt = R.two_sample(a, b, 0.0)
    assert p_gt == 1 / (1 + R.N_FINE) and p_lt == 1.0  # below 1 / (1 + N_PERM): Holm's levels need it
    coarse = R.two_sample.__wrapped__(a, b, 0.0, n_perm=R.N_PERM, seed=0)
    assert coarse[0] == 1 / (1 + R.N_PERM)


def test_near_the_cap_the_p_value_falls_as_seeds_are_added_both_ways():
    """A method at 500 on every seed against a baseline at 500 but one seed at 480 (and the mirror):
    a difference of 0.2, far below the margin of 25, which more seeds must be able to show. The
    floor is the binomial bound on the seeds below the cap, valid for any returns in [0, 500]."""
    against, mirror = [], []
    for n in (5, 10, 30, 100, 150):
        a, b = np.full(n, 500.0), np.r_[np.full(n - 1, 500.0), 480.0]
        against.append(R.mean_difference(a, b, 25.0, 500.0)[1])
        mirror.append(R.mean_difference(b, a, 25.0, 500.0)[1])
        assert against[-1] == pytest.approx(max(st.binom.cdf(1, n, 0.05), 1 / (1 + R.N_FINE)), rel=1e-9)
    assert all(x > y for x, y in zip(against, against[1:])) and against[-1] < 0.005
    assert all(x > y for x, y in zip(mirror, mirror[1:])) and mirror[-1] < 0.005
    assert against[2] > 0.5  # 30 seeds with one off the cap cannot rule out a 5% rate of seeds 500 below it
    # without a cap (a task with no ceiling) no floor: the tests alone decide
    a, b = np.full(30, 500.0), np.r_[np.full(29, 500.0), 480.0]
    assert R.mean_difference(a, b, 25.0)[1] < 0.001


def test_the_cap_floor_binds_only_where_the_arm_at_risk_sits_at_the_cap():
    rng = np.random.default_rng(0)
    far = np.clip(300 + rng.normal(0, 20, 10), 0, 500)  # the method far below the cap: no floor
    capped = np.r_[np.full(8, 500.0), 420.0, 380.0]
    assert R.cap_floor(far, capped, 25.0, 500.0) == (0.0, 0.0)
    assert R.cap_floor(np.full(10, 500.0), capped, 25.0, 500.0)[1] == pytest.approx(st.binom.cdf(2, 10, 0.05))
    # non-inferiority ("> -25") of a method near the cap against a baseline at it: the mirror
    assert R.cap_floor(capped, np.full(10, 500.0), -25.0, 500.0)[0] == pytest.approx(st.binom.cdf(2, 10, 0.05))
    assert R.cap_floor(capped, np.full(10, 500.0), -25.0, None) == (0.0, 0.0)
