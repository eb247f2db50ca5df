"""The claims registry and the verdict layer on synthetic per-seed tables."""

import math

import numpy as np
import pandas as pd
import pytest

from suites.analysis import claims as C
from suites.definition.claims import Claim, ClaimDefinitionError, load_claims
from suites.analysis import stats

N_BOOT = 400
SEEDS = range(5)

# fixed, hand-picked per-seed values (5 seeds)
HIGH = np.array([98.0, 102.0, 100.0, 97.0, 103.0])
LOW = np.array([50.0, 55.0, 45.0, 52.0, 48.0])
NOISY_A = np.array([10.0, 14.0, 8.0, 12.0, 12.0])    # mean 11.2
NOISY_B = np.array([11.0, 9.0, 13.0, 10.0, 12.0])    # mean 11.0


pytestmark = pytest.mark.usefixtures("no_warnings")


def frame(spec: dict) -> pd.DataFrame:
    """``{(setting, method): {metric: values}}`` -> a per-seed table."""
    rows = []
    for (setting, method), metrics in spec.items():
        n = len(next(iter(metrics.values())))
        for i in range(n):
            rows.append({"setting": setting, "method": method, "seed": i,
                         **{k: float(v[i]) for k, v in metrics.items()}})
    return pd.DataFrame(rows)


def claim(cid, setting="s", metric="final", method="m", baseline="b", direction="greater", test="welch",
          kind="compare", settings=None, alpha=0.05):
    return Claim(cid, f"claim {cid}", kind, tuple(settings) if settings else (setting,), metric, method,
                   baseline, direction, test, alpha)


def evaluate(df, claims):
    return C.evaluate_claims(df, claims, n_boot=N_BOOT).set_index("id")


# ------------------------------------------------------------------------------------------ registry
def test_shipped_registry_loads():
    claims = load_claims()
    ids = [c.id for c in claims]
    assert len(ids) == len(set(ids)) >= 20
    for required in ["fig7-cartpole-jumpstart", "fig7-catcher-jumpstart", "fig7-flappybird-jumpstart",
                     "fig7-cartpole-switch-final", "fig7-cartpole-concat-auc", "fig7-cartpole-dqfd-over-concat",
                     "fig8-T25-switch-final", "fig8-T50-switch-final", "fig8-T100-switch-final",
                     "fig8-trend-ppo-vs-switch", "fig9-pole_length-switch-over-ppo",
                     "fig9-cart_mass-switch-over-finetune", "fig9-cart_mass-bc-below-switch",
                     "fig10-concat-over-ppo", "fig10-concat-over-switch"]:
        assert required in ids
    by_id = {c.id: c for c in claims}
    trend = by_id["fig8-trend-ppo-vs-switch"]
    assert trend.kind == "trend" and trend.settings == ("sparse_T25", "sparse_T50", "sparse_T100")
    assert (trend.method, trend.baseline, trend.direction) == ("rlbnk_switch", "ppo", "less")
    maj = by_id["fig10-concat-over-ppo"]
    assert maj.kind == "majority" and maj.metric == "eval_return" and len(maj.settings) == 5
    dq = by_id["fig7-cartpole-dqfd-over-concat"]
    assert (dq.method, dq.baseline, dq.direction) == ("dqfd", "rlbnk_concat", "greater")
    for c in claims:
        if c.metric == "episodes_to_solved":
            assert c.direction == "less" and c.test == "mannwhitney_censored"


def test_shipped_registry_on_empty_table_is_not_run():
    df = pd.DataFrame(columns=["setting", "method", "seed", "final"])
    table = C.evaluate_claims(df, n_boot=10)
    assert (table["verdict"] == "not run").all()
    assert len(C.verdict_markdown(table).splitlines()) == len(table) + 2


BAD = {
    "unknown field": ('colour = "red"', "colour", "allowed: id, text"),
    "bad metric": ('metric = "speed"', "metric", "allowed: jump_start, final, auc, episodes_to_solved, eval_return"),
    "bad direction": ('direction = "up"', "direction", "allowed: greater, less"),
    "bad test": ('test = "ttest"', "test", "allowed: welch, mannwhitney_censored, linregress"),
}
GOOD_ENTRY = {"metric": 'metric = "final"', "direction": 'direction = "greater"', "test": 'test = "welch"'}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_claims_file_one_line_error(tmp_path, case):
    line, field, allowed = BAD[case]
    entry = dict(GOOD_ENTRY)
    key = line.split(" = ")[0]
    entry[key] = line
    body = "\n".join(['[[claims]]', 'id = "x-claim"', 'text = "t"', 'setting = "s"', 'method = "m"',
                      'baseline = "b"', *entry.values()])
    path = tmp_path / "bad_claims.toml"
    path.write_text(body + "\n")
    with pytest.raises(ClaimDefinitionError) as err:
        load_claims(path)
    msg = str(err.value)
    assert isinstance(err.value, ValueError)
    assert "\n" not in msg
    assert "bad_claims.toml" in msg and "'x-claim'" in msg and f"'{field}'" in msg and allowed in msg


def test_bad_claims_file_structure(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[[claims]]\nid = "a"\ntext = "t"\nsetting = "s"\nmetric = "episodes_to_solved"\n'
                    'method = "m"\nbaseline = "b"\ndirection = "less"\ntest = "welch"\n')
    with pytest.raises(ClaimDefinitionError, match="'a': field 'test'.*allowed: mannwhitney_censored"):
        load_claims(path)
    path.write_text('[[claims]]\nid = "a"\ntext = "t"\nkind = "trend"\nsetting = "s"\nmetric = "final"\n'
                    'method = "m"\nbaseline = "b"\ndirection = "less"\ntest = "linregress"\n')
    with pytest.raises(ClaimDefinitionError, match="field 'setting'"):
        load_claims(path)
    path.write_text("[[claims]\n")
    with pytest.raises(ClaimDefinitionError, match="not valid TOML"):
        load_claims(path)
    with pytest.raises(ClaimDefinitionError, match="file not found"):
        load_claims(tmp_path / "missing.toml")


# ------------------------------------------------------------------------------------------ verdicts
def test_compare_verdicts():
    df = frame({("win", "m"): {"final": HIGH}, ("win", "b"): {"final": LOW},
                ("lose", "m"): {"final": LOW}, ("lose", "b"): {"final": HIGH},
                ("tie", "m"): {"final": NOISY_A}, ("tie", "b"): {"final": NOISY_B}})
    claims = [claim("win", "win"), claim("lose", "lose"), claim("tie", "tie"), claim("absent", "nowhere"),
              claim("absent-method", "win", method="other")]
    t = evaluate(df, claims)
    assert t.loc["win", "verdict"] == "reproduced"
    assert t.loc["lose", "verdict"] == "not reproduced"
    assert t.loc["tie", "verdict"] == "inconclusive"
    assert t.loc["absent", "verdict"] == "not run" and "nowhere" in t.loc["absent", "detail"]
    assert t.loc["absent-method", "verdict"] == "not run"

    win = t.loc["win"]
    assert (win["test"], win["metric"], win["method"], win["baseline"]) == ("welch", "final", "m", "b")
    assert win["n_method"] == 5 and win["n_baseline"] == 5
    assert win["mean_method"] == pytest.approx(100.0) and win["difference"] == pytest.approx(50.0)
    assert win["hedges_g"] == pytest.approx(stats.hedges_g(HIGH, LOW))
    assert win["poi"] == 1.0
    assert win["ci_low"] < 50 < win["ci_high"] and win["ci_low"] > 0
    p = stats.welch_t(HIGH, LOW, alternative="greater")[1]
    assert win["p"] == pytest.approx(p)
    assert math.isnan(win["seeds_needed"])             # only for inconclusive claims

    tie = t.loc["tie"]
    assert tie["ci_low"] < 0 < tie["ci_high"]
    # 3 tests ran (absent ones are left out of the family): seeds at alpha / 3, one-sided
    assert tie["seeds_needed"] == stats.seeds_needed(NOISY_A, NOISY_B, 0.05 / 3, 0.8, "greater")
    assert math.isfinite(tie["seeds_needed"]) and tie["seeds_needed"] > 5


def test_holm_family_is_the_claims_evaluated_together():
    a = np.array([12.0, 10.0, 14.0, 11.0, 13.0])
    b = np.array([10.0, 9.0, 12.0, 8.0, 11.0])
    p = stats.welch_t(a, b, alternative="greater")[1]
    assert 0.0125 < p < 0.05                            # significant alone, not after Holm over 4
    df = frame({(f"s{i}", m): {"final": v} for i in range(4) for m, v in (("m", a), ("b", b))})
    alone = evaluate(df, [claim("c0", "s0")])
    assert alone.loc["c0", "verdict"] == "reproduced"
    together = evaluate(df, [claim(f"c{i}", f"s{i}") for i in range(4)])
    assert (together["verdict"] == "inconclusive").all()
    np.testing.assert_allclose(together["p_holm"], min(1.0, 4 * p))


def test_ci_on_wrong_side_is_not_reproduced():
    t = C._Test(alpha=0.05, p=0.97, p_opp=0.03, ci=(-4.0, -0.5), wrong_side=True, p_holm=1.0, p_opp_holm=0.3)
    assert t.verdict == "not reproduced"
    t.wrong_side = False
    assert t.verdict == "inconclusive"


def test_direction_less_and_censored_episodes():
    fast = np.array([100.0, 120.0, 90.0, 110.0, 130.0])
    never = np.full(5, np.nan)
    slow_some = np.array([400.0, np.nan, np.nan, 450.0, np.nan])
    df = frame({("cp", "m"): {"episodes_to_solved": fast}, ("cp", "b"): {"episodes_to_solved": never},
                ("cp", "c"): {"episodes_to_solved": slow_some}})
    claims = [claim("faster", "cp", "episodes_to_solved", "m", "b", "less", "mannwhitney_censored"),
              claim("slower", "cp", "episodes_to_solved", "b", "m", "less", "mannwhitney_censored"),
              claim("vs-partial", "cp", "episodes_to_solved", "m", "c", "less", "mannwhitney_censored")]
    t = evaluate(df, claims)
    assert t.loc["faster", "verdict"] == "reproduced"      # never reached counts as worse
    assert t.loc["faster", "poi"] == 1.0 and t.loc["faster", "ci_of"] == "P(improvement)"
    assert t.loc["slower", "verdict"] == "not reproduced"
    assert t.loc["vs-partial", "verdict"] == "reproduced"
    assert t.loc["vs-partial", "center"] == "median" and t.loc["vs-partial", "difference"] < 0


def test_majority_claim():
    phis = [f"noise_phi0.{i}0" for i in range(1, 6)]
    spec = {}
    wins = {"noise_phi0.10", "noise_phi0.20", "noise_phi0.30"}
    for s in phis:
        spec[(s, "m")] = {"eval_return": HIGH if s in wins else NOISY_A}
        spec[(s, "b")] = {"eval_return": LOW if s in wins else NOISY_B}
    df = frame(spec)
    t = evaluate(df, [claim("most", kind="majority", settings=phis, metric="eval_return"),
                      claim("fails", kind="majority", settings=phis, metric="eval_return", method="b",
                            baseline="m")])
    assert t.loc["most", "verdict"] == "reproduced"
    assert "3/5 settings reproduced" in t.loc["most", "detail"]
    assert t.loc["most", "n_method"] == 25
    assert t.loc["fails", "verdict"] == "not reproduced"
    two = evaluate(df[df["setting"] != "noise_phi0.30"],
                   [claim("partial", kind="majority", settings=phis, metric="eval_return")])
    assert two.loc["partial", "verdict"] == "not run"     # a setting without runs


def test_majority_inconclusive_gives_kth_seeds():
    phis = ["p1", "p2", "p3"]
    spec = {}
    for s in phis:
        spec[(s, "m")] = {"eval_return": HIGH if s == "p1" else NOISY_A}
        spec[(s, "b")] = {"eval_return": LOW if s == "p1" else NOISY_B}
    t = evaluate(frame(spec), [claim("maj", kind="majority", settings=phis, metric="eval_return")])
    row = t.loc["maj"]
    assert row["verdict"] == "inconclusive"
    assert "1/3 settings reproduced" in row["detail"]
    # k = 2 of 3: the second-smallest per-setting seeds needed (family of 3 tests): a noisy setting's
    per_setting = sorted([stats.seeds_needed(HIGH, LOW, 0.05 / 3, 0.8, "greater")]
                         + 2 * [stats.seeds_needed(NOISY_A, NOISY_B, 0.05 / 3, 0.8, "greater")])
    assert row["seeds_needed"] == per_setting[1] == stats.seeds_needed(NOISY_A, NOISY_B, 0.05 / 3, 0.8, "greater")


def test_trend_claim():
    ts = ["sparse_T25", "sparse_T50", "sparse_T100"]
    falling = [HIGH, HIGH - 30, HIGH - 60]
    flat = [NOISY_A + 100, NOISY_B + 100, NOISY_A + 100]
    spec = {}
    for i, s in enumerate(ts):
        spec[(s, "ppo")] = {"final": falling[i]}
        spec[(s, "rlbnk")] = {"final": flat[i]}
        spec[(s, "falls_too")] = {"final": falling[i] + 5}
    df = frame(spec)
    t = evaluate(df, [claim("trend", kind="trend", settings=ts, method="rlbnk", baseline="ppo", direction="less",
                            test="linregress"),
                      claim("both-fall", kind="trend", settings=ts, method="falls_too", baseline="ppo",
                            direction="less", test="linregress"),
                      claim("reverse", kind="trend", settings=ts, method="ppo", baseline="rlbnk", direction="less",
                            test="linregress")])
    row = t.loc["trend"]
    assert row["verdict"] == "reproduced"
    assert row["mean_baseline"] == pytest.approx(-30.0) and row["center"] == "slope"
    assert row["ci_high"] < 0
    assert t.loc["both-fall", "verdict"] == "not reproduced"   # the method's slope is significant too
    assert t.loc["reverse", "verdict"] == "not reproduced"     # the "method" falls significantly


def test_markdown_and_input_checks():
    df = frame({("s", "m"): {"final": HIGH}, ("s", "b"): {"final": LOW}})
    c = [Claim("c|1", "a | b", "compare", ("s",), "final", "m", "b", "greater", "welch")]
    md = C.verdict_markdown(C.evaluate_claims(df, c, n_boot=N_BOOT))
    lines = md.strip().splitlines()
    assert lines[0] == "| claim id | claim | verdict | effect | 95% CI | p (Holm) | seeds needed |"
    assert len(lines) == 3 and "c\\|1" in lines[2] and "**reproduced**" in lines[2]
    with pytest.raises(ValueError, match="more than one row"):
        C.evaluate_claims(pd.concat([df, df]), c, n_boot=10)
    with pytest.raises(ValueError, match="lacks column"):
        C.evaluate_claims(df.drop(columns="seed"), c, n_boot=10)
    t = C.evaluate_claims(df, c, n_boot=N_BOOT)
    assert t.equals(C.evaluate_claims(df, c, n_boot=N_BOOT))   # deterministic
    missing = C.evaluate_claims(df, [claim("j", "s", metric="jump_start")], n_boot=10)
    assert missing.loc[0, "verdict"] == "not run" and "jump_start" in missing.loc[0, "detail"]


def test_one_seed_per_side_is_never_a_verdict():
    # a single seed makes the bootstrap CI a point: even a clear loss is only inconclusive
    df = frame({("s", "m"): {"final": LOW[:1]}, ("s", "b"): {"final": HIGH[:1]}})
    out = evaluate(df, [claim("one")])
    assert out.loc["one", "verdict"] == "inconclusive"
    df = frame({("s", "m"): {"final": LOW}, ("s", "b"): {"final": HIGH}})
    assert evaluate(df, [claim("five")]).loc["five", "verdict"] == "not reproduced"
