import math

import numpy as np
import pandas as pd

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


def test_a_window_whose_mean_is_exactly_the_threshold_reaches_it_on_every_blas_kernel():
    # Catcher, 20-episode window, threshold 25: seed 19 of normal-auto's RLBNK-concat, whose window
    # ending at episode 186 sums to 500. A mean taken as a dot with 1/20 gave 24.999999999999996 under
    # OpenBLAS's SkylakeX kernel (so 187) and 25.0 under Haswell (186)
    window = [7, 25, 5, 27, 27, 27, 26, 29, 29, 27, 27, 27, 24, 25, 29, 27, 29, 26, 29, 28]
    r = np.r_[np.zeros(5), window]
    assert sum(window) == 500 and metrics.episodes_to_threshold(r, 25, window=20) == 25


def test_moving_average():
    np.testing.assert_allclose(metrics.moving_average([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])


def _curve(method, seed, returns):
    return [{"method": method, "seed": seed, "phase": "train", "after_episode": 0, "episode": e, "true_return": r,
             "length": 10, "knowledge_share": 0.0, "env_steps": 10 * e, "wall_time": 0.1 * e}
            for e, r in enumerate(returns, start=1)]


def _checkpoint(method, seed, after, returns):
    return [{"method": method, "seed": seed, "phase": "eval", "after_episode": after, "episode": k, "true_return": r}
            for k, r in enumerate(returns, start=1)]


def test_final_eval_is_the_greedy_return_of_the_checkpoint_after_the_last_episode():
    train = pd.DataFrame(_curve("ppo", 0, np.arange(120.0)) + _curve("ppo", 1, np.ones(120)))
    checkpoints = pd.DataFrame(_checkpoint("ppo", 0, 50, [10.0, 20.0]) + _checkpoint("ppo", 0, 100, [30.0, 40.0])
                               + _checkpoint("ppo", 0, 120, [450.0, 500.0]) + _checkpoint("ppo", 1, 50, [7.0]))
    per_seed = metrics.per_seed_metrics(train, 475, checkpoints).set_index("seed")
    assert per_seed.loc[0, "final_eval"] == 475.0  # the last checkpoint's mean, not the earlier ones
    assert per_seed.loc[0, "final"] == np.mean(np.arange(70.0, 120.0))  # the training window is unchanged
    assert math.isnan(per_seed.loc[1, "final_eval"])  # no checkpoint after its last episode
    assert math.isnan(metrics.per_seed_metrics(train, 475)["final_eval"].iloc[0])  # records without any


def test_a_fixed_policys_final_eval_is_its_evaluation_return():
    evals = pd.DataFrame({"setting": "s", "method": "expert", "seed": [0, 0, 1], "true_return": [500.0, 480, 300]})
    out = metrics.per_seed_evals(evals).set_index("seed")
    assert out.loc[0, "final_eval"] == out.loc[0, "eval_return"] == 490.0 and out.loc[1, "final_eval"] == 300.0
    assert "final_eval" in metrics.per_seed_evals(evals.iloc[:0]).columns
