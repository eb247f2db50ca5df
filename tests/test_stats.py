"""suites.analysis.stats against hand-computed values and scipy references."""

import math

import numpy as np
import pytest
from scipy import stats as st

from suites.analysis import stats

A = np.array([1.0, 2.0, 3.0, 4.0])   # mean 2.5, var (ddof=1) 5/3
B = np.array([3.0, 5.0, 7.0])        # mean 5,   var (ddof=1) 4


pytestmark = pytest.mark.usefixtures("no_warnings")  # degenerate inputs must not spam warnings


# ---------------------------------------------------------------------------------------- aggregates
def test_iqm_known_array():
    x = np.array([1, 2, 3, 4, 5, 6, 7, 100.0])
    assert stats.iqm(x) == pytest.approx(4.5)          # mean of the middle four: 3, 4, 5, 6
    assert stats.mean(x) == pytest.approx(16.0)
    m = np.arange(16.0).reshape(2, 8)
    np.testing.assert_allclose(stats.iqm(m), [3.5, 11.5])  # per row, over the last axis


def test_iqm_matches_scipy():
    x = np.random.default_rng(3).normal(size=37)
    assert stats.iqm(x) == pytest.approx(st.trim_mean(x, 0.25))


# ----------------------------------------------------------------------------------------- bootstrap
def test_bootstrap_ci_deterministic_and_contains_mean():
    x = np.random.default_rng(0).normal(10, 2, size=20)
    lo, hi = stats.bootstrap_ci(x, seed=7)
    assert (lo, hi) == stats.bootstrap_ci(x, seed=7)
    assert lo < x.mean() < hi
    assert (lo, hi) != stats.bootstrap_ci(x, seed=8)
    # a statistic without an axis argument takes the per-resample path and must give the same result
    assert stats.bootstrap_ci(x, statistic=lambda v: float(np.mean(v)), seed=7) == pytest.approx((lo, hi))
    lo_i, hi_i = stats.bootstrap_ci(x, statistic=stats.iqm, seed=7)
    assert lo_i < stats.iqm(x) < hi_i


def test_bootstrap_ci_matches_definition():
    """Same indices as a hand-written percentile bootstrap."""
    x = np.array([3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0])
    rng = np.random.default_rng(0)
    boot = x[rng.integers(0, x.size, size=(500, x.size))].mean(axis=1)
    expected = tuple(np.percentile(boot, [5, 95]))
    assert stats.bootstrap_ci(x, n_boot=500, confidence=0.90, seed=0) == pytest.approx(expected)


def test_bootstrap_ci_degenerate():
    assert all(math.isnan(v) for v in stats.bootstrap_ci([]))
    assert stats.bootstrap_ci([4.0]) == (4.0, 4.0)
    assert stats.bootstrap_ci([1.0, np.nan, 1.0]) == (1.0, 1.0)   # NaN dropped


def test_stratified_bootstrap_keeps_group_sizes():
    # pooled mean of a 2-value group of 0s and an 8-value group of 10s is 8 in every stratified
    # resample (an unstratified bootstrap would vary the mix)
    groups = {"a": np.zeros(2), "b": np.full(8, 10.0)}
    assert stats.stratified_bootstrap_ci(groups) == (8.0, 8.0)


def test_stratified_bootstrap_deterministic_order_free_and_two_sample():
    rng = np.random.default_rng(1)
    groups = {"t1": (rng.normal(1, 1, 5), rng.normal(0, 1, 6)), "t2": (rng.normal(3, 1, 5), rng.normal(0, 1, 4))}

    def diff(r):
        return np.mean([a.mean(-1) - b.mean(-1) for a, b in r.values()], axis=0)

    ci = stats.stratified_bootstrap_ci(groups, diff, n_boot=1000, seed=3)
    assert ci == stats.stratified_bootstrap_ci(dict(reversed(list(groups.items()))), diff, n_boot=1000, seed=3)
    point = np.mean([a.mean() - b.mean() for a, b in groups.values()])
    assert ci[0] < point < ci[1]
    with pytest.raises(ValueError):
        stats.stratified_bootstrap_ci(groups, lambda r: np.zeros(3), n_boot=10)


# --------------------------------------------------------------------------------------------- welch
def test_welch_against_hand_computation():
    se2 = (5 / 3) / 4 + 4 / 3                         # 0.41667 + 1.33333 = 1.75
    t_hand = (2.5 - 5.0) / math.sqrt(se2)            # -1.88982
    df_hand = se2**2 / (((5 / 3) / 4) ** 2 / 3 + (4 / 3) ** 2 / 2)   # 3.2347
    assert t_hand == pytest.approx(-1.889822, abs=1e-6)
    assert df_hand == pytest.approx(3.2347, abs=1e-4)
    assert stats.welch_df(A, B) == pytest.approx(df_hand)
    t, p = stats.welch_t(A, B)
    assert t == pytest.approx(t_hand)
    assert p == pytest.approx(2 * st.t.sf(abs(t_hand), df_hand))
    t, p_less = stats.welch_t(A, B, alternative="less")
    assert p_less == pytest.approx(st.t.cdf(t_hand, df_hand))
    assert stats.welch_t(A, B, alternative="greater")[1] == pytest.approx(1 - p_less)


def test_welch_degenerate():
    assert all(math.isnan(v) for v in stats.welch_t([1.0], [1.0, 2.0]))
    assert all(math.isnan(v) for v in stats.welch_t([], []))
    assert stats.welch_t([2.0, 2.0], [2.0, 2.0, 2.0]) == (0.0, 1.0)
    assert stats.welch_t([3.0, 3.0], [2.0, 2.0]) == (math.inf, 0.0)
    assert stats.welch_t([3.0, 3.0], [2.0, 2.0], alternative="greater") == (math.inf, 0.0)
    assert stats.welch_t([3.0, 3.0], [2.0, 2.0], alternative="less") == (math.inf, 1.0)
    t, p = stats.welch_t([500.0] * 5, [480.0, 490.0, 500.0, 470.0, 495.0], alternative="greater")
    assert t > 0 and 0 < p < 0.05                      # one side constant: an ordinary test
    with pytest.raises(ValueError):
        stats.welch_t(A, B, alternative="bigger")


# ---------------------------------------------------------------------------------------------- holm
def test_holm_textbook_example():
    # sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> max(0.06, 0.04) = 0.06
    rejected, adjusted = stats.holm([0.01, 0.04, 0.03, 0.005], alpha=0.05)
    np.testing.assert_allclose(adjusted, [0.03, 0.06, 0.06, 0.02])
    assert rejected.tolist() == [True, False, False, True]


def test_holm_nan_cap_and_monotone():
    rejected, adjusted = stats.holm([0.5, np.nan, 0.001, 0.6])
    # m = 3 (NaN not counted): 0.001*3 = 0.003, 0.5*2 = 1.0, 0.6*1 -> max(1.0, 0.6) = 1.0
    np.testing.assert_allclose(adjusted[[0, 2, 3]], [1.0, 0.003, 1.0])
    assert math.isnan(adjusted[1]) and not rejected[1]
    assert rejected.tolist() == [False, False, True, False]
    p = np.random.default_rng(2).uniform(size=30)
    _, adj = stats.holm(p)
    order = np.argsort(p)
    assert np.all(np.diff(adj[order]) >= 0) and np.all(adj <= 1) and np.all(adj >= p)
    rej, adj = stats.holm([np.nan, np.nan])
    assert not rej.any() and np.isnan(adj).all()


# ------------------------------------------------------------------------------------- effect sizes
def test_probability_of_improvement_brute_force_and_u():
    a = np.array([1.0, 3.0, 3.0, 7.0, 2.0])
    b = np.array([3.0, 2.0, 5.0, 0.0])
    wins = sum((x > y) + 0.5 * (x == y) for x in a for y in b)
    assert stats.probability_of_improvement(a, b) == pytest.approx(wins / (a.size * b.size))
    u = st.mannwhitneyu(a, b).statistic
    assert stats.probability_of_improvement(a, b) == pytest.approx(u / (a.size * b.size))
    assert stats.probability_of_improvement([5.0], [1.0, 2.0]) == 1.0
    assert stats.probability_of_improvement([1.0, 1.0], [1.0]) == 0.5
    assert math.isnan(stats.probability_of_improvement([], [1.0]))


def test_hedges_g_by_hand():
    # pooled var = (3 * 5/3 + 2 * 4) / 5 = 2.6; d = -2.5 / sqrt(2.6); J = 1 - 3 / (4 * 7 - 9) = 16/19
    expected = (16 / 19) * (-2.5 / math.sqrt(2.6))
    assert expected == pytest.approx(-1.30563, abs=1e-5)
    assert stats.hedges_g(A, B) == pytest.approx(expected)
    assert stats.hedges_g(B, A) == pytest.approx(-expected)
    assert math.isnan(stats.hedges_g([1.0], B))
    assert stats.hedges_g([2.0, 2.0], [2.0, 2.0]) == 0.0
    assert stats.hedges_g([3.0, 3.0], [2.0, 2.0]) == math.inf


# ------------------------------------------------------------------------------------------- power
def test_episodes_to_threshold_summary():
    s = stats.episodes_to_threshold_summary([100.0, np.nan, 300.0, 200.0, np.nan])
    assert s == (5, 3, 200.0)
    assert s.n_reached == 3
    none = stats.episodes_to_threshold_summary([np.nan, np.nan])
    assert none.n_reached == 0 and math.isnan(none.median_reached)


def test_censored_run_counts_as_worse():
    reached = np.array([400.0, 450.0, 500.0, 420.0])
    never = np.array([np.nan, np.nan, np.nan])
    u, p = stats.censored_mann_whitney(reached, never, alternative="less")
    assert u == 0 and p < 0.05                 # every reached run needed fewer episodes
    assert stats.censored_mann_whitney(reached, never, alternative="greater")[1] > 0.5
    # a run that never reached ranks behind a slow run that did
    slow = np.array([990.0, 995.0, 999.0])
    assert stats.censored_mann_whitney(slow, never, alternative="less")[0] == 0
    # identical to the test with a sentinel larger than any budget
    a, b = np.array([10.0, np.nan, 30.0, 25.0]), np.array([np.nan, 40.0, np.nan, 35.0, 50.0])
    ref = st.mannwhitneyu(np.nan_to_num(a, nan=1e9), np.nan_to_num(b, nan=1e9), alternative="two-sided")
    assert stats.censored_mann_whitney(a, b) == pytest.approx((ref.statistic, ref.pvalue))
    u, p = stats.censored_mann_whitney(never, never)
    assert u == 4.5 and math.isnan(p)          # nobody reached: no information
    assert all(math.isnan(v) for v in stats.censored_mann_whitney([], never))


# ------------------------------------------------------------------------------------------- trend
def test_slope_test_against_linregress():
    x = np.repeat([0.0, 1.0, 2.0], 4)
    y = np.random.default_rng(5).normal(size=12) - 2 * x
    ref = st.linregress(x, y, alternative="less")
    slope, p, se = stats.slope_test(x, y, "less")
    assert (slope, p, se) == pytest.approx((ref.slope, ref.pvalue, ref.stderr))
    assert all(math.isnan(v) for v in stats.slope_test([0.0, 1.0], [1.0, 2.0]))
    assert all(math.isnan(v) for v in stats.slope_test([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]))
    assert stats.slope_test([0.0, 1.0, 2.0], [3.0, 2.0, 1.0], "less")[:2] == (pytest.approx(-1.0), 0.0)
    assert stats.slope_test([0.0, 1.0, 2.0], [5.0, 5.0, 5.0], "less")[:2] == (0.0, 1.0)


# ------------------------------------------------------------------------------------------ curves
def test_area_under_curve():
    assert stats.area_under_curve([1.0, 2.0, 3.0, 6.0]) == 3.0
    np.testing.assert_allclose(stats.area_under_curve([[1.0, 3.0], [2.0, np.nan]]), [2.0, 2.0])


def test_aligned_curves_truncate_and_grid():
    curves = [np.array([0.0, 10.0, 20.0, 30.0]), np.array([5.0, 15.0])]
    np.testing.assert_array_equal(stats.aligned_curves(curves), [[0.0, 10.0], [5.0, 15.0]])
    out = stats.aligned_curves(curves, grid=[1, 1.5, 2, 4])
    np.testing.assert_allclose(out[0], [0.0, 5.0, 10.0, 30.0])
    np.testing.assert_allclose(out[1, :3], [5.0, 10.0, 15.0])
    assert math.isnan(out[1, 3])                  # past the end of the shorter run: not extrapolated
    assert stats.aligned_curves(curves).shape == (2, 2)
