"""The claims registry, the tests each claim kind runs, and the verdict rule, on synthetic per-seed tables."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from suites.analysis import claims as C
from suites.analysis.claims import resampling
from suites.analysis.claims.hypotheses import pointed_verdict, pvalues, thresholds
from suites.analysis.claims.verdict import claim_verdict
from suites.definition.claims import Claim, ClaimDefinitionError, load_claims
from suites.definition.registry import load_suite, load_tasks
from suites.execution.adaptive import covered_claims

N_BOOT = 400

# fixed, hand-picked per-seed values (5 seeds)
HIGH = np.array([98.0, 102.0, 100.0, 97.0, 103.0])
LOW = np.array([50.0, 55.0, 45.0, 52.0, 48.0])
NOISY_A = np.array([10.0, 14.0, 8.0, 12.0, 12.0])    # mean 11.2
NOISY_B = np.array([11.0, 9.0, 13.0, 10.0, 12.0])    # mean 11.0
CAP = np.full(5, 500.0)

pytestmark = pytest.mark.usefixtures("no_warnings")


def frame(spec: dict, cap: float | None = None) -> pd.DataFrame:
    """``{(setting, method): {metric: values}}`` -> a per-seed table (``cap``: the task's largest return)."""
    rows = []
    for (setting, method), metrics in spec.items():
        n = len(next(iter(metrics.values())))
        for i in range(n):
            rows.append({"setting": setting, "method": method, "seed": i, "return_cap": np.nan if cap is None else cap,
                         **{k: float(v[i]) for k, v in metrics.items()}})
    return pd.DataFrame(rows)


def claim(cid, **kw) -> Claim:
    base = dict(id=cid, text=f"claim {cid}", section="-", figure="-", kind="compare", hypothesis="superiority",
                metric="final", direction="greater", settings=("s",), methods=("m",), baselines=("b",), margin=None)
    return Claim(**{**base, **kw})


def evaluate(df, claims):
    return {r.claim.id: r for r in C.evaluate_claims(df, claims, n_boot=N_BOOT)}


# ------------------------------------------------------------------------------------------ registry
def test_shipped_registry_covers_section_5():
    claims = load_claims()
    ids = {c.id for c in claims}
    assert len(ids) == len(claims) >= 50
    for required in [  # the claims of 5.2.1-5.4 the review listed as missing, and the old ones
            "fig7-cartpole-switch-near-optimal-200", "fig7-catcher-switch-near-optimal-200",
            "fig7-flappybird-switch-near-optimal-200", "fig7-catcher-switch-episodes",
            "fig7-flappybird-switch-episodes", "fig8-T25-concat-final", "fig8-switch-over-dqfd",
            "fig8-concat-over-dqfd", "fig8-switch-converges-200", "fig8-switch-smaller-variance",
            "fig8-dqfd-degrades-with-T", "fig8-switch-less-influenced-than-ppo", "fig9-pole_length-switch-best",
            "fig9-cart_mass-switch-best", "fig9-pole_length-finetune-comparable-concat", "fig9-pole_length-dqfd-worst",
            "fig9-cart_mass-dqfd-worst", "fig10-every-policy-degrades", "fig10-concat-over-switch",
            "fig7-cartpole-switch-jumpstart", "fig9-cart_mass-finetune-over-concat"]:
        assert required in ids, required
    by_id = {c.id: c for c in claims}
    assert by_id["fig9-pole_length-finetune-comparable-concat"].hypothesis == "equivalence"
    assert by_id["fig8-switch-less-influenced-than-ppo"].kind == "slope_difference"
    assert by_id["fig10-concat-over-ppo"].required == 4 and len(by_id["fig10-concat-over-ppo"].elements()) == 5
    assert by_id["fig9-cart_mass-dqfd-worst"].required == 5
    for c in claims:
        assert c.section and c.figure and c.text
        if c.metric == "final":
            raise AssertionError(f"{c.id}: final-policy claims use greedy evaluation (final_eval)")


def test_every_shipped_claim_is_run_by_the_all_suite():
    claims = load_claims()
    assert [c.id for c in covered_claims(load_suite("all"), claims)] == [c.id for c in claims]


def test_level_claims_test_against_the_tasks_solved_return():
    solved = {name: t.solved_return for name, t in load_tasks().items()}
    for c in load_claims():
        if c.kind == "level":
            task = "cartpole" if c.settings[0].startswith("sparse") else c.settings[0]
            assert c.value == solved[task], c.id


BAD = {
    "unknown field": ('colour = "red"', "colour", "allowed: id, text"),
    "bad metric": ('metric = "speed"', "metric", "allowed: jump_start, final, auc"),
    "bad kind": ('kind = "trend"', "kind", "allowed: compare, level, slope, slope_difference, spread"),
    "bad hypothesis": ('hypothesis = "better"', "hypothesis", "allowed: superiority, noninferiority, equivalence"),
    "no margin": ('hypothesis = "equivalence"', "margin", "needs a margin"),
    "fixed policy on the training curve": ('baseline = "bc"', "metric", "fixed policies, scored by greedy evaluation"),
    "at_least too large": ("at_least = 2", "at_least", "between 1 and the claim's 1 elementary tests"),
    "spread without a factor": ('kind = "spread"', "margin", "factor between the standard deviations"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_claims_file_one_line_error(tmp_path, case):
    line, field, allowed = BAD[case]
    entry = {"section": 'section = "5"', "figure": 'figure = "7"', "metric": 'metric = "final"',
             "baseline": 'baseline = "ppo"'}
    entry[line.split(" = ")[0]] = line
    body = "\n".join(['[[claims]]', 'id = "x-claim"', 'text = "t"', 'setting = "s"', 'method = "m"', *entry.values()])
    path = tmp_path / "bad_claims.toml"
    path.write_text(body + "\n")
    with pytest.raises(ClaimDefinitionError) as err:
        load_claims(path)
    msg = str(err.value)
    assert "\n" not in msg and "bad_claims.toml" in msg and "'x-claim'" in msg and f"'{field}'" in msg
    assert allowed in msg


# ---------------------------------------------------------------------------------- the hypotheses
def test_pvalues_follow_the_hypothesis_table():
    calls = []

    def pv(c):  # a stand-in test that records the thresholds it is asked about
        calls.append(c)
        return 0.01 * (1 + c / 100), 0.02 * (1 + c / 100)

    m = 25.0
    assert pvalues("superiority", pv, m) == pv(m) and calls[:1] == [m]  # one threshold for both verdicts
    calls.clear()
    assert pvalues("noninferiority", pv, m) == pv(-m) and calls[0] == -m
    p_for, p_against = pvalues("equivalence", pv, m)
    assert p_for == max(pv(-m)[0], pv(m)[1]) and p_against == min(1.0, 2 * min(pv(m)[0], pv(-m)[1]))
    assert thresholds("superiority", None) == (0.0,)
    for d, verdict in ((30.0, "reproduced"), (20.0, "not reproduced")):
        assert pointed_verdict("superiority", d, m) == verdict
    assert pointed_verdict("equivalence", 10.0, m) == "reproduced" and pointed_verdict("equivalence", -30, m) == \
        "not reproduced"


def test_superiority_verdicts_are_symmetric():
    df = frame({("s", "m"): {"final": HIGH}, ("s", "b"): {"final": LOW}})
    r = evaluate(df, [claim("win", margin=10.0)])["win"]
    assert r.verdict == "reproduced" and r.main.p_for_adj <= 0.05
    r = evaluate(df, [claim("lose", methods=("b",), baselines=("m",), margin=10.0)])["lose"]
    assert r.verdict == "not reproduced" and r.main.p_against_adj <= 0.05  # a corrected test, not a CI
    noisy = frame({("s", "m"): {"final": NOISY_A}, ("s", "b"): {"final": NOISY_B}})
    assert evaluate(noisy, [claim("tie", margin=10.0)])["tie"].verdict == "not reproduced"  # |diff| << 10
    assert evaluate(noisy, [claim("tie")])["tie"].verdict == "inconclusive"  # no margin: nothing refutes it


def test_an_improvement_smaller_than_the_margin_is_not_reproduced():
    # one margin for both verdicts: better by 8 (clearly) against a margin of 25 is no improvement that matters
    df = frame({("s", "m"): {"final": HIGH + 8}, ("s", "b"): {"final": HIGH}})
    r = evaluate(df, [claim("small", margin=25.0)])["small"]
    assert r.verdict == "not reproduced" and r.main.bounds == (25.0,)
    assert evaluate(df, [claim("small", margin=1.0)])["small"].verdict == "reproduced"


def test_a_tie_is_a_verdict_only_from_the_five_seed_guard_on():
    df = frame({("s", "m"): {"final_eval": CAP}, ("s", "b"): {"final_eval": CAP}}, cap=500.0)
    for n in (2, 4):
        r = evaluate(df[df["seed"] < n], [claim("cap", metric="final_eval", margin=25.0)])["cap"]
        assert r.verdict == "inconclusive" and "a verdict needs 5" in r.main.note
    assert evaluate(df[df["seed"] < 5], [claim("cap", metric="final_eval", margin=25.0)])["cap"].verdict == \
        "tied at the cap"


def test_both_at_the_cap_is_tied_at_the_cap():
    df = frame({("s", "m"): {"final_eval": CAP}, ("s", "b"): {"final_eval": CAP}}, cap=500.0)
    r = evaluate(df, [claim("cap", metric="final_eval", margin=25.0)])["cap"]
    assert r.verdict == "tied at the cap" and r.main.difference == 0 and math.isnan(r.main.p_for_adj)
    assert "largest return" in C.verdict_markdown([r])
    eq = evaluate(df, [claim("eq", metric="final_eval", hypothesis="equivalence", margin=25.0)])["eq"]
    assert eq.verdict == "tied at the cap"
    # the same numbers on a task without a ceiling are no variance, not a tie: no verdict either
    assert evaluate(frame({("s", "m"): {"final_eval": CAP}, ("s", "b"): {"final_eval": CAP}}),
                    [claim("cap", metric="final_eval", margin=25.0)])["cap"].verdict == "inconclusive"
    # one seed off the cap is no tie
    off = CAP.copy()
    off[0] = 450.0
    df = frame({("s", "m"): {"final_eval": CAP}, ("s", "b"): {"final_eval": off}}, cap=500.0)
    assert evaluate(df, [claim("cap", metric="final_eval", margin=25.0)])["cap"].verdict == "inconclusive"


ZERO_VARIANCE_KINDS = {
    "compare": dict(),
    "noninferiority": dict(hypothesis="noninferiority", margin=25.0),
    "equivalence": dict(hypothesis="equivalence", margin=25.0),
    "slope": dict(kind="slope", settings=("t1", "t2", "t3"), baselines=(), direction="less", margin=25.0),
    "slope difference": dict(kind="slope_difference", settings=("t1", "t2", "t3"), margin=25.0),
    "spread": dict(kind="spread", direction="less", margin=1.25),
    "level": dict(kind="level", hypothesis="noninferiority", baselines=(), value=475.0, margin=25.0),
}


@pytest.mark.parametrize("kind", sorted(ZERO_VARIANCE_KINDS))
def test_two_seeds_without_variance_decide_nothing(kind):
    kw = ZERO_VARIANCE_KINDS[kind]
    settings = kw.get("settings", ("s",))
    for a, b in ((500.0, 500.0), (500.0, 300.0), (100.0, 500.0)):
        spec = {(s, "m"): {"final": np.full(2, a)} for s in settings} | \
            {(s, "b"): {"final": np.full(2, b + 10 * i)} for i, s in enumerate(settings)}
        r = evaluate(frame(spec), [claim("z", **kw)])["z"]
        assert r.verdict not in ("reproduced", "not reproduced"), (a, b, r.verdict)


def test_500_against_499_on_every_seed_is_not_reproduced_evidence():
    df = frame({("s", "m"): {"final_eval": CAP}, ("s", "b"): {"final_eval": CAP - 1}}, cap=500.0)
    for margin in (None, 25.0):
        r = evaluate(df, [claim("near", metric="final_eval", margin=margin)])["near"]
        assert r.verdict == "inconclusive" and "zero standard error" in r.main.note


def test_noninferiority_and_equivalence():
    near = frame({("s", "m"): {"final": HIGH - 3}, ("s", "b"): {"final": HIGH}})
    ni = claim("ni", hypothesis="noninferiority", margin=25.0)
    eq = claim("eq", hypothesis="equivalence", margin=25.0)
    out = evaluate(near, [ni, eq])
    assert out["ni"].verdict == "reproduced" and out["eq"].verdict == "reproduced"
    far = frame({("s", "m"): {"final": LOW}, ("s", "b"): {"final": HIGH}})
    out = evaluate(far, [ni, eq])
    assert out["ni"].verdict == "not reproduced" and out["eq"].verdict == "not reproduced"


def test_level_claim_is_a_sign_test_of_the_median():
    good = frame({("s", "m"): {"eval_after_200": np.array([490.0, 500, 495, 500, 485])}})
    bad = frame({("s", "m"): {"eval_after_200": np.array([300.0, 350, 280, 320, 310])}})
    c = claim("lvl", kind="level", hypothesis="noninferiority", metric="eval_after_200", baselines=(), value=475.0,
              margin=25.0)
    r = evaluate(good, [c])["lvl"]
    assert r.verdict == "reproduced" and math.isclose(r.main.p_for, 0.5**5) and r.main.test == "sign test"
    r = evaluate(bad, [c])["lvl"]
    assert r.verdict == "not reproduced" and r.main.mean_baseline == 475.0 and r.main.difference == 310 - 475
    # every seed at the cap is evidence for a median (no variance needed), at the sign test's exact level
    at_cap = frame({("s", "m"): {"eval_after_200": np.full(5, 500.0)}}, cap=500.0)
    assert evaluate(at_cap, [c])["lvl"].verdict == "reproduced"
    four = frame({("s", "m"): {"eval_after_200": np.full(4, 500.0)}}, cap=500.0)
    assert evaluate(four, [c])["lvl"].verdict == "inconclusive"  # fewer seeds than a verdict needs


def test_slope_and_slope_difference():
    settings = ("t1", "t2", "t3")
    spec = {}
    for i, s in enumerate(settings):
        spec[(s, "b")] = {"auc": HIGH - 100 * i}   # degrades by 100 per step
        spec[(s, "m")] = {"auc": HIGH + NOISY_A - 11.2}  # flat
    df = frame(spec)
    slope = claim("sl", kind="slope", settings=settings, methods=("b",), baselines=(), metric="auc",
                  direction="less", margin=25.0)
    flat = claim("flat", kind="slope", settings=settings, methods=("m",), baselines=(), metric="auc",
                 direction="less", margin=25.0)
    diff = claim("diff", kind="slope_difference", settings=settings, metric="auc", margin=25.0)
    out = evaluate(df, [slope, flat, diff])
    assert out["sl"].verdict == "reproduced" and math.isclose(out["sl"].main.difference, -100)
    assert out["flat"].verdict == "not reproduced"  # its slope is shown to be above -25 per step
    assert out["diff"].verdict == "reproduced" and math.isclose(out["diff"].main.difference, 100, abs_tol=1e-9)
    # the same degradation for both: less influenced is refuted
    same = frame({(s, m): {"auc": HIGH - 100 * i + (NOISY_A - 11.2 if m == "m" else 0)}
                  for i, s in enumerate(settings) for m in ("m", "b")})
    assert evaluate(same, [diff])["diff"].verdict == "not reproduced"


def test_spread_is_a_permutation_test_of_the_sd_ratio():
    tight = np.array([500.0, 499, 500, 498, 500, 500])
    wide = np.array([500.0, 200, 350, 100, 480, 60])
    df = frame({("s", "m"): {"final_eval": tight}, ("s", "b"): {"final_eval": wide}})
    c = claim("var", kind="spread", metric="final_eval", direction="less", margin=1.25)
    r = evaluate(df, [c])["var"]
    assert math.isclose(r.main.difference, tight.std(ddof=1) / wide.std(ddof=1))
    assert r.main.p_for == resampling.sd_ratio(tight, wide, 1 / 1.25)[1] and r.main.bounds == (0.8,)
    assert r.verdict == "reproduced"
    same = frame({("s", "m"): {"final_eval": wide[::-1] + 3}, ("s", "b"): {"final_eval": wide}})
    assert evaluate(same, [c])["var"].verdict != "reproduced"


def test_censored_episodes_to_solved():
    fast = np.array([40.0, 55, 60, 48, 52])
    never = np.full(5, np.nan)
    df = frame({("s", "m"): {"episodes_to_solved": fast}, ("s", "b"): {"episodes_to_solved": never}})
    c = claim("ep", metric="episodes_to_solved", direction="less")
    r = evaluate(df, [c])["ep"]
    assert r.main.test == "permutation (PoI)" and r.main.poi == 1.0 and r.verdict == "reproduced"
    assert math.isclose(r.main.p_for, 1 / 252)  # the one split of 10 seeds that puts every fast run first
    assert "reached 5/5 vs 0/5" in r.detail and C.verdict_markdown([r]).count("PoI = 1") == 1
    nobody = frame({("s", "m"): {"episodes_to_solved": never}, ("s", "b"): {"episodes_to_solved": never}})
    assert evaluate(nobody, [c])["ep"].verdict == "inconclusive"


def test_seeds_needed_is_per_arm_at_the_margin_and_names_its_verdict():
    rng = np.random.default_rng(3)
    a, b = 440 + 40 * rng.standard_normal(5), 400 + 40 * rng.standard_normal(5)
    r = evaluate(frame({("s", "m"): {"final": a}, ("s", "b"): {"final": b}}), [claim("n", margin=25.0)])["n"]
    assert r.verdict == "inconclusive" and r.seeds_verdict == pointed_verdict("superiority", a.mean() - b.mean(), 25)
    sd = math.sqrt(a.var(ddof=1) + b.var(ddof=1))
    z = st.norm.ppf(1 - 0.05) + st.norm.ppf(0.8)
    assert r.seeds_needed == max(5, math.ceil((z * sd / 25.0) ** 2))  # one margin beyond the boundary
    text = C.verdict_markdown([r])
    assert f"~{int(r.seeds_needed)} seeds per arm for {r.seeds_verdict}" in text
    # a tiny margin against a wide spread: no plan above the cap, said in words
    wide = evaluate(frame({("s", "m"): {"final": a * 0 + 400 + 300 * rng.standard_normal(5)},
                           ("s", "b"): {"final": 400 + 300 * rng.standard_normal(5)}}), [claim("n", margin=1.0)])["n"]
    words = C.verdict_markdown([wide])
    assert math.isnan(wide.seeds_needed) and "not reachable below 1000 seeds per arm" in words
    assert "inf" not in words and "e+" not in words


def test_slope_seeds_needed_count_seeds_per_setting_not_points():
    settings = ("t1", "t2", "t3")
    rng = np.random.default_rng(4)
    spec = {(s, "m"): {"auc": 400 - 20 * i + 60 * rng.standard_normal(5)} for i, s in enumerate(settings)}
    c = claim("sl", kind="slope", settings=settings, baselines=(), metric="auc", direction="less", margin=25.0)
    r = evaluate(frame(spec), [c])["sl"]
    x = np.repeat(np.arange(3.0), 5)
    y = np.concatenate([spec[(s, "m")]["auc"] for s in settings])
    fit = st.linregress(x, y)
    resid_sd = math.sqrt(np.sum((y - fit.intercept - fit.slope * x) ** 2) / (y.size - 2))
    per_setting = resid_sd / math.sqrt(2.0)  # positions 0, 1, 2: sum of squares 2 per seed of each setting
    z = st.norm.ppf(1 - 0.05) + st.norm.ppf(0.8)
    assert r.verdict == "inconclusive"
    assert r.seeds_needed == max(5, math.ceil((z * per_setting / 25.0) ** 2))


def test_at_least_rule():
    assert claim_verdict(["reproduced"] * 4 + ["not reproduced"], 4) == "reproduced"
    assert claim_verdict(["reproduced"] * 3 + ["not reproduced"] * 2, 4) == "not reproduced"
    assert claim_verdict(["reproduced"] * 3 + ["not reproduced", "inconclusive"], 4) == "inconclusive"
    assert claim_verdict(["reproduced", "not run"], 1) == "not run"
    settings = [f"p{i}" for i in range(5)]
    spec = {(s, "m"): {"eval_return": HIGH} for s in settings} | {(s, "b"): {"eval_return": LOW} for s in settings}
    spec[("p4", "m")] = {"eval_return": LOW - 40}
    c = claim("maj", settings=tuple(settings), metric="eval_return", at_least=4, margin=10.0)
    r = evaluate(frame(spec), [c])["maj"]
    assert r.verdict == "reproduced" and [t.verdict for t in r.tests].count("not reproduced") == 1
    assert "4/5 tests reproduced" in r.detail
    assert r.main.verdict == "reproduced"  # the summary row shows the 4th best test for the claim
    spec[("p3", "m")] = {"eval_return": LOW - 40}
    r = evaluate(frame(spec), [c])["maj"]
    assert r.verdict == "not reproduced" and r.main.verdict == "not reproduced"  # ... or one that refutes it


def test_holm_family_counts_a_shared_test_once():
    df = frame({("s", "m"): {"final": HIGH}, ("s", "b"): {"final": HIGH - 6 + NOISY_A - 11.2},
                ("s", "c"): {"final": HIGH + NOISY_B - 11.0}})  # c: no real difference, the larger p
    one = evaluate(df, [claim("f-a"), claim("f-z", baselines=("c",))])  # family "f": 2 tests
    shared = evaluate(df, [claim("f-a"), claim("f-z", baselines=("c",)), claim("f-again", baselines=("b", "c"))])
    assert math.isclose(one["f-a"].main.p_for_adj, shared["f-a"].main.p_for_adj)  # still a family of 2 tests
    alone = evaluate(df, [claim("f-a"), claim("g-z", baselines=("c",))])  # "g" is another family
    assert math.isclose(2 * alone["f-a"].main.p_for_adj, one["f-a"].main.p_for_adj)  # the smallest of 2: Holm x2


def test_missing_runs_are_not_run_and_stay_out_of_the_family():
    df = frame({("s", "m"): {"final": HIGH}, ("s", "b"): {"final": LOW}})
    out = evaluate(df, [claim("a"), claim("gone", settings=("elsewhere",))])
    assert out["gone"].verdict == "not run" and "no runs of m in elsewhere" in out["gone"].detail
    assert math.isclose(out["a"].main.p_for_adj, out["a"].main.p_for)
    one_seed = frame({("s", "m"): {"final": HIGH[:1]}, ("s", "b"): {"final": LOW[:1]}})
    assert evaluate(one_seed, [claim("a")])["a"].verdict == "not run"


def test_shipped_registry_on_empty_table_is_not_run_and_renders():
    df = pd.DataFrame(columns=["setting", "method", "seed", "final_eval"])
    results = C.evaluate_claims(df, n_boot=10)
    assert {r.verdict for r in results} == {"not run"}
    text = C.verdict_markdown(results)
    assert len(text.splitlines()) == len(results) + 2 and "protocol" in text.splitlines()[0]


def test_results_frame_has_one_row_per_test():
    settings = [f"p{i}" for i in range(5)]
    spec = {(s, "m"): {"eval_return": HIGH} for s in settings} | {(s, "b"): {"eval_return": LOW} for s in settings}
    results = C.evaluate_claims(frame(spec), [claim("maj", settings=tuple(settings), metric="eval_return",
                                                     at_least=4)], n_boot=0)
    out = C.results_frame(results)
    assert len(out) == 5 and set(out["claim_verdict"]) == {"reproduced"} and out["p_for_holm"].notna().all()
    with pytest.raises(ValueError, match="more than one row"):
        C.evaluate_claims(pd.concat([frame(spec)] * 2), n_boot=0)
