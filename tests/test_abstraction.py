import numpy as np
import pytest
from scipy.stats import wasserstein_distance

from rlbnk.abstraction import NEGATIVE, POSITIVE, SMALL, Abstraction, discretize, niw, niw_search


def test_discretize_follows_equation_12():
    values = np.array([-0.3, -0.1, -0.05, 0.0, 0.05, 0.1, 0.3])
    assert discretize(values, 0.1).tolist() == [NEGATIVE, NEGATIVE, SMALL, SMALL, SMALL, POSITIVE, POSITIVE]


def test_discretize_with_zero_threshold_is_the_sign():
    # |s| < 0 never holds, so delta = 0 splits by sign; 0 itself is Positive (s >= delta comes first)
    assert discretize(np.array([-1e-9, 0.0, 1e-9]), 0.0).tolist() == [NEGATIVE, POSITIVE, POSITIVE]


def test_niw_hand_computed_two_actions():
    # feature: 2 Negative, 2 Small, 4 Positive at delta 0.5
    x = np.array([-1, -1, 0, 0, 1, 1, 1, 1], dtype=float)
    a = np.array([0, 0, 0, 1, 1, 1, 1, 0])
    # P(a=1) = 4/8 = 0.5; P(a=1|N) = 0, P(a=1|S) = 0.5, P(a=1|P) = 0.75
    # W for two labels 0/1 = |P(1) - P(1|x)|: 0.5, 0, 0.25; eta: 2/8, 2/8, 4/8
    expected = (0.25 * 0.5 + 0.25 * 0.0 + 0.5 * 0.25) / 3
    assert niw(x, a, 0.5, 2) == pytest.approx(expected, abs=1e-12)


def test_niw_three_actions_uses_label_order():
    x = np.array([-1, -1, 1, 1], dtype=float)
    a = np.array([0, 0, 2, 2])
    # P = (0.5, 0, 0.5); P|N = (1, 0, 0); P|P = (0, 0, 1); W over labels 0,1,2 = 1.0 each
    assert niw(x, a, 0.5, 3) == pytest.approx((0.5 * 1.0 + 0.5 * 1.0) / 3)
    labels = np.arange(3)
    assert wasserstein_distance(labels, labels, [0.5, 0, 0.5], [1, 0, 0]) == pytest.approx(1.0)


def test_niw_empty_concept_contributes_zero_and_constant_feature_scores_zero():
    x = np.zeros(10)
    a = np.array([0, 1] * 5)
    assert niw(x, a, 0.5, 2) == 0.0  # all Small: P(Y|Small) = P(Y)


def test_niw_search_picks_the_argmax_and_formats_like_table_2():
    rng = np.random.default_rng(0)
    x = rng.normal(size=2000)
    a = (x > 0.3).astype(int)  # the action flips at 0.3: the threshold nearest it explains most
    table = niw_search(x[:, None], a, {"f": [0.0, 0.3, 1.0]}, ["f"], 2, {"f": "Feature f"})
    scores = table.rows[0].scores
    assert table.thresholds == {"f": 0.3}
    assert scores[1] == max(scores)
    from suites.analysis.report import niw_markdown

    md = niw_markdown(table)
    assert "| Feature f | delta | 0 | 0.3 | 1 |" in md
    assert f"**{scores[1]:.3f}**" in md
    assert "*" in table.to_text()


def test_abstraction_index_matches_batched_codes(rng):
    ab = Abstraction(["a", "b", "c", "d"], [0.1, 0.2, 0.0, 0.05])
    obs = rng.normal(scale=0.2, size=(500, 4)).astype(np.float32)
    singles = np.array([ab.index(o) for o in obs])
    assert np.array_equal(singles, ab.indices(obs))
    assert set(singles) <= set(range(81))
    codes = ab.codes(obs)
    assert np.array_equal(np.ravel_multi_index(codes.T, (3, 3, 3, 3)), singles)
    assert ab.decode(int(singles[0])) == tuple(codes[0])


def test_abstraction_projection_builds_features():
    # feature 0 = obs[1] - obs[0], feature 1 = obs[2] + 1
    ab = Abstraction(["dx", "y"], [1.0, 1.0], projection=[[-1, 1, 0], [0, 0, 1]], offset=[0, 1])
    obs = np.array([2.0, 5.0, -3.0])
    assert ab.features(obs).tolist() == [3.0, -2.0]
    assert ab.index(obs) == POSITIVE * 3 + NEGATIVE
    assert Abstraction.from_dict(ab.to_dict()).index(obs) == ab.index(obs)
