"""Claim results as a table: markdown for the report, a flat frame for ``claims.csv``."""

from __future__ import annotations

import math

import pandas as pd

from suites.analysis.claims.hypotheses import SEEDS_CAP
from suites.analysis.claims.results import ClaimResult
from suites.analysis.tables import markdown_table

HYPOTHESIS_WORDS = {"superiority": "superiority", "noninferiority": "non-inferiority", "equivalence": "equivalence (TOST)"}


def _fmt(x, sign: bool = False, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return ("+inf" if sign else "inf") if x > 0 else "-inf"
    return f"{x:+.{digits}g}" if sign else f"{x:.{digits}g}"


def fmt_p(p) -> str:
    if p is None or math.isnan(p):
        return "n/a"
    return "<0.001" if p < 0.001 else f"{p:.3g}"


def test_words(r: ClaimResult) -> str:
    """The test, the hypothesis and its margin, and the rule over several tests, in a few words."""
    c, main = r.claim, r.main
    kind = main.test if main is not None else c.kind
    words = f"{kind}, {HYPOTHESIS_WORDS[c.hypothesis]}"
    if c.margin is not None:
        words += f", margin {c.margin:g}"
    n = len(c.elements())
    if n > 1:
        words += f"; {c.required} of {n} tests"
    return words


def effect(r: ClaimResult) -> str:
    t = r.main
    if r.verdict == "not run" or t is None:
        return "n/a"
    label = {"mean": "Δ", "median": "median − level", "slope": "slope", "slope difference": "Δslope",
             "sd ratio": "SD ratio", "poi": "PoI"}[t.center]
    unsigned = t.center in ("sd ratio", "poi")
    text = f"{label} = {_fmt(t.difference, not unsigned, digits=3 if unsigned else 4)}"
    if not math.isnan(t.poi) and t.center != "poi":
        text += f" (PoI {_fmt(t.poi, digits=3)})"
    if len(r.tests) > 1:
        text += f" [{t.element.label}]"
    return text


def ci(r: ClaimResult) -> str:
    t = r.main
    if t is None or math.isnan(t.ci[0]):
        return "n/a"
    return f"[{_fmt(t.ci[0])}, {_fmt(t.ci[1])}]"


def seeds_words(r: ClaimResult) -> str:
    """What more seeds would do for an undecided claim, in words (never inf, never 1e+06)."""
    if r.verdict != "inconclusive":
        return ""
    if r.seeds_reason == "family":
        words = (f"this family cannot decide it below {r.seeds_floor} seeds per arm" if r.seeds_floor is not None
                 else f"this family cannot decide it below {SEEDS_CAP} seeds per arm")
        if r.seeds_verdict and r.seeds_verdict != "inconclusive" and not math.isnan(r.seeds_needed):
            words += f"; ~{int(r.seeds_needed)} seeds per arm for {r.seeds_verdict}"
        return words
    if r.seeds_reason == "cap so far":
        return "every seed at the task's largest return so far: the next round may part the arms"
    if r.seeds_reason == "cap floor":
        floor = max((t.cap_floor for t in r.tests), default=0.0)
        fewest = (f"; no test valid for every return in [0, cap] decides it below {r.seeds_floor} seeds per arm"
                  if r.seeds_floor is not None else "")
        return (f"near the cap: the seeds at it cannot rule out rare bad seeds that would matter (cap bound "
                f"p >= {floor:.2g}; it falls only as seeds are added){fewest}")
    if r.seeds_reason == "no spread":
        return "no seed count planned (no spread: an arm's seeds all alike)"
    if r.seeds_reason == "within":
        return ("the estimate lies within the margin of its boundary: the seeds run would do at a margin's "
                "distance, so no count is planned")
    if not r.seeds_verdict or r.seeds_verdict == "inconclusive":
        return "no seed count planned (its tests point different ways)" if r.seeds_verdict else \
            "no seed count planned (no spread or margin measured)"
    if math.isnan(r.seeds_needed):
        return f"{r.seeds_verdict} not reachable below {SEEDS_CAP} seeds per arm"
    return f"~{int(r.seeds_needed)} seeds per arm for {r.seeds_verdict}"


def decided(r: ClaimResult) -> str:
    if r.verdict == "inconclusive":
        return ("cap reached; " if r.cap_reached else "") + seeds_words(r)
    if r.look is not None:
        return f"round {r.look + 1} ({r.seeds} seeds)"
    if r.verdict == "tied at the cap":
        return r.main.note if r.main is not None and r.main.note else ""
    return ""


def verdict_markdown(results: list[ClaimResult], adaptive: bool = False) -> str:
    """One row per claim: id, sentence, protocol, test, verdict, effect, 95% CI, p for / against
    (Holm), and when it was decided (adaptive) or how many seeds an undecided claim would need."""
    header = ["claim id", "claim", "protocol", "test", "verdict", "effect", "95% CI", "p for / against (Holm)",
              "decided" if adaptive else "seeds needed"]
    rows = []
    for r in results:
        t = r.main
        p = "n/a" if t is None else f"{fmt_p(t.p_for_adj)} / {fmt_p(t.p_against_adj)}"
        rows.append([r.claim.id, r.claim.text, r.claim.protocol, test_words(r), f"**{r.verdict}**", effect(r), ci(r),
                     p, decided(r) if r.verdict != "not run" else r.detail])
    return markdown_table(header, rows) + "\n"


def results_frame(results: list[ClaimResult]) -> pd.DataFrame:
    """One row per claim test (a claim over several tests has several rows), for ``claims.csv``."""
    rows = []
    for r in results:
        c = r.claim
        base = dict(id=c.id, section=c.section, figure=c.figure, kind=c.kind, hypothesis=c.hypothesis,
                    metric=c.metric, protocol=c.protocol, margin=c.margin, required=c.required,
                    claim_verdict=r.verdict, claim_look=r.look, claim_seeds=r.seeds, cap_reached=r.cap_reached,
                    claim_seeds_needed=r.seeds_needed, claim_seeds_verdict=r.seeds_verdict,
                    claim_seeds_reason=r.seeds_reason, claim_seeds_floor=r.seeds_floor)
        if not r.tests:
            rows.append({**base, "detail": r.detail})
        for t in r.tests:
            e = t.element
            rows.append({**base, "test": t.test, "settings": ", ".join(e.settings), "method": e.method,
                         "baseline": e.baseline if e.baseline is not None else e.value, "direction": e.direction,
                         "n_method": t.n_method, "n_baseline": t.n_baseline, "center": t.center,
                         "mean_method": t.mean_method, "mean_baseline": t.mean_baseline, "difference": t.difference,
                         "ci_low": t.ci[0], "ci_high": t.ci[1], "poi": t.poi, "p_for": t.p_for,
                         "p_against": t.p_against, "p_for_holm": t.p_for_adj, "p_against_holm": t.p_against_adj,
                         "level": t.level, "verdict": t.verdict, "look": t.look, "seeds_needed": t.seeds_needed,
                         "seeds_verdict": t.seeds_verdict, "bounds": " ".join(f"{b:g}" for b in t.bounds),
                         "detail": t.note or t.missing})
    return pd.DataFrame(rows)


test_words.__test__ = False
