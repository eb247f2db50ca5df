import math

import numpy as np

from suites.analysis import metrics


def test_jump_start_and_final():
    r = np.arange(100, dtype=float)
    assert metrics.jump_start(r, 20) == np.mean(np.arange(20))
    assert metrics.final_performance(r, 50) == np.mean(np.arange(50, 100))


def test_episodes_to_threshold_and_censoring():
    r = np.array([0, 0, 10, 10, 10, 0], dtype=float)
    # trailing means over 3: [3.33, 6.67, 10, 6.67] -> first >= 10 ends at episode 5
    assert metrics.episodes_to_threshold(r, 10, window=3) == 5
    assert math.isnan(metrics.episodes_to_threshold(r, 11, window=3))  # never reached: censored
    assert math.isnan(metrics.episodes_to_threshold(r[:2], 0, window=3))  # no full window


def test_moving_average():
    np.testing.assert_allclose(metrics.moving_average([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
