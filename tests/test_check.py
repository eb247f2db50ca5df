import numpy as np
import pandas as pd
import pytest
from scipy import stats

from suites.analysis.regression import (GATE_FILE, calibration_rate, compare, only_speed_failed, reference_of,
                                       welch_upper_bound)
from suites.definition.registry import load_suite


def frame(method, jump, final, speed, calibration=None):
    calibration = np.full(len(jump), 40.0) if calibration is None else np.asarray(calibration, float)
    return pd.DataFrame({"setting": "g", "method": method, "seed": range(len(jump)), "jump_start": jump,
                         "final": final, "steps_per_s": speed, "calibration": calibration,
                         "relative_speed": np.asarray(speed, float) / calibration})


def test_welch_upper_bound_by_hand():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0])
    va, vb = 1.0 / 3, 4.0 / 3
    df = (va + vb) ** 2 / (va ** 2 / 2 + vb ** 2 / 2)
    expected = -2.0 + stats.t.ppf(0.95, df) * np.sqrt(va + vb)
    assert welch_upper_bound(a, b) == pytest.approx(expected)
    assert welch_upper_bound(np.array([5.0, 5.0]), np.array([5.0, 5.0])) == 0.0


def test_identical_results_pass_and_a_disabled_knowledge_module_fails():
    ref = frame("rlbnk_switch", [44.0, 48.0, 41.0], [200.0, 260.0, 230.0], [20000, 21000, 19000])
    same = compare(ref, ref)
    assert all(c.passed for c in same)
    # threshold 1.01: the switch falls back to plain PPO, jump-start ~25
    broken = frame("rlbnk_switch", [25.0, 24.0, 27.0], [190.0, 250.0, 240.0], [20000, 21000, 19000])
    out = {c.metric: c for c in compare(broken, ref)}
    assert not out["jump_start"].passed and out["final"].passed
    assert "FAIL" in out["jump_start"].line()


def test_seed_noise_within_the_margin_passes_and_throughput_has_a_floor():
    ref = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [20000, 20000, 20000])
    noisy = frame("ppo", [23.0, 27.0, 24.0], [280.0, 380.0, 300.0], [12000, 11000, 13000])
    out = {c.metric: c for c in compare(noisy, ref)}
    assert out["jump_start"].passed and out["final"].passed
    assert out["relative_speed"].passed  # 0.6 of the reference: above the 0.5 floor
    slow = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [8000, 9000, 8500])
    assert not {c.metric: c for c in compare(slow, ref)}["relative_speed"].passed


def test_speed_is_judged_relative_to_the_calibration_of_the_same_run():
    ref = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [20000, 20000, 20000], [40, 40, 40])
    # a busy (or slower) machine: the trials and the calibration beside them slow alike
    busy = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [7000, 8000, 7500], [15, 16, 15])
    assert {c.metric: c for c in compare(busy, ref)}["relative_speed"].passed
    # the learner itself slowed (a sleep in its step loop): the calibration did not
    regressed = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [7000, 8000, 7500], [40, 41, 39])
    out = {c.metric: c for c in compare(regressed, ref)}["relative_speed"]
    assert not out.passed and "ratio 0.38" in out.line()


def test_a_speed_verdict_takes_the_best_of_the_gate_runs_and_a_slower_code_still_fails():
    ref = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [20000, 20000, 20000])
    busy = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [8000, 9000, 8500])  # 0.43 of the reference
    calm = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [19000, 21000, 20000])
    one = compare(busy.assign(run=0), ref)
    assert only_speed_failed(one)
    two = {c.metric: c for c in compare(pd.concat([busy.assign(run=0), calm.assign(run=1)]), ref)}
    assert two["relative_speed"].passed and two["relative_speed"].bound == pytest.approx(1.0)
    # slower in every run: the best run fails too
    slower = pd.concat([busy.assign(run=i) for i in range(3)])
    assert not {c.metric: c for c in compare(slower, ref)}["relative_speed"].passed
    # a worse return is not a speed failure: no rerun
    worse = frame("ppo", [12.0, 13.0, 12.5], [300.0, 350.0, 320.0], [8000, 9000, 8500])
    assert not only_speed_failed(compare(worse.assign(run=0), ref))
    assert not only_speed_failed(compare(calm.assign(run=0), ref)) and not only_speed_failed("no reference")


def test_the_reference_keeps_the_returns_and_takes_each_seeds_median_speed():
    runs = pd.concat([frame("ppo", [24.0, 26.0], [300.0, 350.0], speed).assign(run=i)
                      for i, speed in enumerate(([100, 400], [300, 200], [200, 900]))])
    ref = reference_of(runs)
    assert list(ref.columns) == list(frame("ppo", [1.0], [1.0], [1]).columns)
    assert ref["steps_per_s"].tolist() == [200.0, 400.0] and ref["jump_start"].tolist() == [24.0, 26.0]
    assert ref["relative_speed"].tolist() == [5.0, 10.0]


def test_calibration_rate_is_the_mean_of_before_and_after():
    assert calibration_rate({"calibration_before": 30.0, "calibration_after": 50.0}) == 40.0
    assert np.isnan(calibration_rate(None)) and np.isnan(calibration_rate({"node": "x"}))


def test_calibration_leaves_the_trials_random_streams_alone():
    import torch

    from suites.execution.speed_unit import calibrate

    torch.manual_seed(7)
    np.random.seed(7)
    expected_torch, expected_np = torch.rand(3), np.random.rand(3)
    torch.manual_seed(7)
    np.random.seed(7)
    assert calibrate(repeats=1) > 0
    assert torch.equal(torch.rand(3), expected_torch) and np.array_equal(np.random.rand(3), expected_np)


def test_a_method_missing_from_the_new_run_fails():
    ref = frame("dqfd", [500.0] * 3, [500.0] * 3, [2500] * 3)
    out = compare(frame("ppo", [1.0] * 3, [1.0] * 3, [1] * 3), ref)
    assert len(out) == 1 and not out[0].passed


def test_gate_definition_loads():
    gate = load_suite("gate", GATE_FILE)
    assert gate.seeds >= 3 and {"ppo", "rlbnk_switch", "dqfd"} <= set(gate.methods)


def test_checkpoint_time_leaves_the_blocks_learning_clock():
    from suites.analysis.regression import checkpoint_seconds

    def rows(seed, walls, checkpoints):
        train = [dict(phase="train", after_episode=0, episode=e + 1, wall_time=w) for e, w in enumerate(walls)]
        evals = [dict(phase="eval", after_episode=a, episode=k + 1, wall_time=w) for a, w in checkpoints.items()
                 for k in range(2)]
        return pd.DataFrame(train + evals).assign(setting="s", method="ppo", seed=seed)

    # two seeds in one block; seed 0's checkpoint after episode 2 took 0.5 s, seed 1's 0.25 s, and
    # seed 1's checkpoint after its last episode (4.0 s) ends after the block's last training row
    records = pd.concat([rows(0, [1.0, 2.0, 3.5], {2: 2.5}), rows(1, [1.0, 2.0, 3.0], {2: 2.25, 3: 4.0})])
    block_of = {("ppo", 0): "b", ("ppo", 1): "b"}
    assert checkpoint_seconds(records, "s", block_of, {"b": 3.5}) == {"b": 0.75}


def test_speed_is_judged_only_on_the_references_cpu_identity():
    """Another CPU runs learners and the calibration workload at other ratios: there the floor is not
    judged (and says so); the returns still are."""
    ref = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [20000, 20000, 20000], [40, 40, 40])
    slow = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [7000, 8000, 7500], [40, 41, 39])
    out = {c.metric: c for c in compare(slow, ref, other_cpu="AuthenticAMD family 25 model 17, AVX-512")}
    assert out["relative_speed"].passed and out["relative_speed"].line().startswith("skip g/ppo relative_speed")
    assert "another CPU (AuthenticAMD family 25 model 17, AVX-512" in out["relative_speed"].line()
    broken = frame("ppo", [5.0, 6.0, 5.5], [300.0, 350.0, 320.0], [20000, 20000, 20000], [40, 40, 40])
    assert not {c.metric: c for c in compare(broken, ref, other_cpu="another")}["jump_start"].passed
