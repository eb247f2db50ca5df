import numpy as np
import pandas as pd
import pytest
from scipy import stats

from suites.check import GATE_FILE, compare, welch_upper_bound
from suites.registry import load_suite


def frame(method, jump, final, speed):
    return pd.DataFrame({"setting": "g", "method": method, "seed": range(len(jump)), "jump_start": jump,
                         "final": final, "steps_per_s": speed})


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
    assert out["steps_per_s"].passed  # 0.6 of the reference: above the 0.5 floor
    slow = frame("ppo", [24.0, 26.0, 25.0], [300.0, 350.0, 320.0], [8000, 9000, 8500])
    assert not {c.metric: c for c in compare(slow, ref)}["steps_per_s"].passed


def test_a_method_missing_from_the_new_run_fails():
    ref = frame("dqfd", [500.0] * 3, [500.0] * 3, [2500] * 3)
    out = compare(frame("ppo", [1.0] * 3, [1.0] * 3, [1] * 3), ref)
    assert len(out) == 1 and not out[0].passed


def test_gate_definition_loads():
    gate = load_suite("gate", GATE_FILE)
    assert gate.seeds >= 3 and {"ppo", "rlbnk_switch", "dqfd"} <= set(gate.methods)
