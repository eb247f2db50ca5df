"""Claims on a per-seed table: once (a fixed number of seeds), or look by look (adaptive seeds).

:func:`evaluate_claims` runs every claim's tests (:mod:`.evaluators`), corrects them with Holm
within each family (the claims of one figure: ``Claim.family``), once in the direction *for* the
claims and once *against* them, and decides the verdicts (:mod:`.verdict`). A test shared by
several claims of a family counts once.

:func:`sequential_claims` replays the looks of an adaptive run (:mod:`.spending`): at look ``k``
only the seeds below ``n_k`` count, each family faces the alpha spent at that look, and whatever a
look decides stays decided: only the tests a look decided are frozen, so a test an open claim shares
with a decided one is computed afresh at every later look. A test whose seeds all sit at the cap
is "tied at the cap" only at the last look; before it, it stays open and asks for seeds (a tie
never rejects, so waiting spends no error rate, and a tie frozen at 5 seeds cost the near-cap
claim its power). The runner and the report call the same function on the same records, so they
agree on every verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import wraps

import numpy as np
import pandas as pd

from suites.analysis import stats
from suites.analysis.claims.decisive import decisive_seeds
from suites.analysis.claims.evaluators import MIN_SEEDS, Arms, below, evaluate_element, split, margin_of
from suites.analysis.claims.hypotheses import pointed_verdict, seeds_for_power
from suites.analysis.claims.resampling import cap_floor_seeds
from suites.analysis.claims.results import DECIDED, ClaimResult, ElementResult
from suites.analysis.claims.spending import fractions
from suites.analysis.claims.verdict import claim_verdict, test_verdict
from suites.definition.claims import CENSORED_METRICS, Claim, load_claims

POWER = 0.8


def _one_blas_thread(decide):
    """The resampling tests' matrix products are small (2,000 x 60): OpenBLAS's other threads only
    spin on them, and beside other work (a run's trials, the tests' other workers) that spinning
    slows every process down. Measured on the claims' simulation: twice the CPU time with two."""
    @wraps(decide)
    def run(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            return decide(*args, **kwargs)
    return run


@dataclass
class State:
    """What earlier looks decided: tests by element key, claims by id."""
    tests: dict = field(default_factory=dict)
    claims: dict = field(default_factory=dict)


def _check(per_seed: pd.DataFrame) -> None:
    missing = [c for c in ("setting", "method", "seed") if c not in per_seed.columns]
    if missing:
        raise ValueError(f"per_seed lacks column(s) {', '.join(missing)}")
    dup = per_seed.duplicated(["setting", "method", "seed"])
    if dup.any():
        r = per_seed[dup].iloc[0]
        raise ValueError(f"per_seed has more than one row for setting={r['setting']!r}, method={r['method']!r}, "
                         f"seed={r['seed']!r}")


def _seeds_needed(r: ElementResult, level: float) -> tuple[float, str]:
    """Seeds per arm a fixed-seed run would need for power 0.8 at one-sided ``level`` to reach the
    verdict the estimate points to, if the truth were one margin (``effect_unit``) beyond the
    boundary on that side, with the spread measured here; never fewer than the test needs to reach
    ``level`` at all (:mod:`.decisive`); nan when that is above the cap."""
    e = r.element
    if r.tied or math.isnan(r.estimate):
        return math.nan, ""
    verdict = pointed_verdict(e.hypothesis, r.estimate, margin_of(e))
    if e.hypothesis == "equivalence" and verdict == "not reproduced":
        level /= 2  # its test against is Bonferroni over two sides
    n = seeds_for_power(r.effect_unit, r.sd_unit, level, POWER)
    floor = decisive_seeds(e, level)
    if n is None or floor is None:
        return math.nan, verdict
    return float(max(n, floor)), verdict


def _why_open(own: list[ElementResult], res: ClaimResult, floor: int | None, seeds_run: int) -> None:
    """Why an undecided claim is undecided (``ClaimResult.seeds_reason``), and its seeds needed
    never at or below the seeds already run."""
    open_tests = [t for t in own if t.verdict == "inconclusive"]
    if floor is None or seeds_run < floor:
        res.seeds_reason, res.seeds_floor = "family", floor
    elif any(t.tied for t in open_tests):  # an adaptive look before the last: the next round may part them
        res.seeds_reason = "cap so far"
    elif any(t.cap_floor > t.level for t in open_tests):  # returns in [0, cap]: no test could say more
        res.seeds_reason = "cap floor"
        fewest = [cap_floor_seeds(t.cap_rate, t.level) for t in open_tests if t.cap_floor > t.level]
        res.seeds_floor = max((n for n in fewest if n is not None), default=None)
    elif any(t.sd_unit == 0 or math.isnan(t.estimate) for t in open_tests):
        res.seeds_reason = "no spread"
    elif res.seeds_verdict == "inconclusive":
        res.seeds_reason = "directions"
    elif not math.isnan(res.seeds_needed) and res.seeds_needed <= seeds_run:
        res.seeds_reason = "within"  # seeds that would do at a margin's distance did not: it is nearer
    if res.seeds_reason in ("cap so far", "cap floor", "no spread", "within", "directions"):
        res.seeds_needed = math.nan


def _family(arms: Arms, claims: list[Claim], level: float, alpha: float, state: State, look: int | None,
            n_boot: int, seed: int, ties_final: bool = True) -> list[ClaimResult]:
    # Every test of the family keeps its place at every look (so m never shrinks): a decided test
    # by its verdict (p 0 where it was rejected, 1 elsewhere), a test no open claim needs any more
    # as p 1, the others freshly computed on this look's seeds
    open_keys = {e.key for c in claims if c.id not in state.claims for e in c.elements()}
    parked = {t.element.key: t for c in claims if c.id in state.claims for t in state.claims[c.id].tests}
    tests, fresh, frozen = {}, {}, {}
    for c in claims:
        for e in c.elements():
            k = e.key
            if k in tests:
                continue
            if k in state.tests:
                tests[k] = frozen[k] = state.tests[k]
            elif k in open_keys:
                tests[k] = fresh[k] = evaluate_element(arms, e, n_boot, seed)
            else:
                tests[k] = frozen[k] = parked[k]
    keys = list(tests)

    def p_of(r: ElementResult, side: str) -> float:
        if r.element.key in frozen:
            wanted = "reproduced" if side == "for" else "not reproduced"
            return 0.0 if r.verdict == wanted and r.element.key in state.tests else 1.0
        return r.p_for if side == "for" else r.p_against

    _, adj_for = stats.holm([p_of(tests[k], "for") for k in keys])
    _, adj_against = stats.holm([p_of(tests[k], "against") for k in keys])
    m = len(keys)  # a fixed-seed rerun would test every test of the family
    for k, a, b in zip(keys, adj_for, adj_against):
        if k not in fresh:
            continue
        r = fresh[k]
        r.p_for_adj, r.p_against_adj, r.level = float(a), float(b), level
        r.verdict = "not run" if r.missing else test_verdict(r.p_for_adj, r.p_against_adj, level,
                                                             r.tied and ties_final)
        if r.tied and not ties_final:
            r.note = "every seed of every arm at the task's largest return so far: more seeds may part them"
        r.look = look if r.verdict in DECIDED else None
        if r.verdict == "inconclusive":
            r.seeds_needed, r.seeds_verdict = _seeds_needed(r, alpha / m)

    out = []
    for c in claims:
        if c.id in state.claims:
            out.append(state.claims[c.id])
            continue
        own = [tests[e.key] for e in c.elements()]
        verdicts = [t.verdict for t in own]
        verdict = claim_verdict(verdicts, c.required)
        res = ClaimResult(c, own, verdict, _detail(c, own))
        if verdict == "inconclusive":
            open_tests = [t for t in own if t.verdict == "inconclusive"]
            pointed = [t.seeds_verdict or "inconclusive" if t.verdict == "inconclusive" else t.verdict for t in own]
            res.seeds_verdict = claim_verdict(pointed, c.required)
            needed = [t.seeds_needed for t in open_tests]
            res.seeds_needed = max(needed) if needed and not any(math.isnan(x) for x in needed) else math.nan
            # below its open tests' floor (Holm's first step, level / m) none of them can reject
            sizes = [decisive_seeds(t.element, level / m) for t in open_tests]
            _why_open(own, res, None if None in sizes else max(sizes, default=MIN_SEEDS), seeds_per_arm(arms, c))
        elif verdict == "not run":
            res.detail = "; ".join(f"{t.element.label}: {t.missing}" for t in own if t.missing)
        out.append(res)
    return out


def _detail(c: Claim, own: list[ElementResult]) -> str:
    if len(own) == 1:
        return own[0].note
    counts = {v: sum(t.verdict == v for t in own) for v in ("reproduced", "not reproduced")}
    return (f"{counts['reproduced']}/{len(own)} tests reproduced, {counts['not reproduced']} not (need "
            f"{c.required}): " + "; ".join(f"{t.element.label} {t.verdict}" for t in own))


def _families(claims: list[Claim]) -> dict[str, list[Claim]]:
    out: dict[str, list[Claim]] = {}
    for c in claims:
        out.setdefault(c.family, []).append(c)
    return out


def _missing_data(arms: Arms, c: Claim) -> str:
    """Why the claim cannot be tested on these arms ("" when it can)."""
    absent, empty = [], []
    for e in c.elements():
        for method in (e.method, e.baseline):
            if method is None:
                continue
            for s in e.settings:
                cols = arms.get((s, method))
                v = cols.get(c.metric) if cols is not None else None
                if cols is None or cols["seed"].size == 0:
                    absent.append(f"{method} in {s}")
                elif v is None or (np.isnan(v).all() and c.metric not in CENSORED_METRICS):
                    empty.append(f"{method} in {s}")  # e.g. a run made before the evaluation checkpoints
    parts = ([f"no runs of {', '.join(dict.fromkeys(absent))}"] if absent else []) + \
        ([f"no {c.metric} values for {', '.join(dict.fromkeys(empty))}"] if empty else [])
    return "; ".join(parts)


def _look(arms: Arms, claims, state: State, level_of, look: int | None, n_boot: int,
          seed: int, ties_final: bool = True) -> list[ClaimResult]:
    results = {}
    for family in _families(claims).values():
        ran = []
        for c in family:
            gap = _missing_data(arms, c) if c.id not in state.claims else ""
            if gap:
                results[c.id] = ClaimResult(c, [], "not run", gap)
            else:
                ran.append(c)
        if ran:
            alpha = min(c.alpha for c in ran)
            for r in _family(arms, ran, level_of(alpha), alpha, state, look, n_boot, seed, ties_final):
                results[r.claim.id] = r
    return [results[c.id] for c in claims]


@_one_blas_thread
def evaluate_claims(per_seed: pd.DataFrame, claims: list[Claim] | None = None, *, n_boot: int = 2000,
                    seed: int = 0) -> list[ClaimResult]:
    """Verdicts of ``claims`` (default: the shipped registry) on ``per_seed``, at each claim's alpha.

    ``per_seed``: one row per (setting, method, seed) with metric columns. Every bootstrap uses
    ``seed``, so the results are deterministic; ``n_boot = 0`` skips the intervals (fast).
    """
    claims = load_claims() if claims is None else claims
    _check(per_seed)
    return _look(split(per_seed), claims, State(), lambda alpha: alpha, None, n_boot, seed)


def seeds_per_arm(arms: Arms, c: Claim) -> int:
    """The fewest seeds any arm of the claim has."""
    counts = [np.unique(arms[(s, m)]["seed"]).size if (s, m) in arms else 0
              for e in c.elements() for m in (e.method, e.baseline) if m is not None for s in e.settings]
    return min(counts) if counts else 0


@_one_blas_thread
def sequential_claims(per_seed: pd.DataFrame, claims: list[Claim], planned: list[int], rule: str, *,
                      raised: list[dict] | None = None, n_boot: int = 2000,
                      seed: int = 0) -> tuple[list[ClaimResult], int]:
    """Replay the looks of an adaptive run; returns (results, looks completed).

    Look ``k`` happens once every arm of every claim still undecided has its ``planned[k]`` seeds
    (seeds 0 .. planned[k] - 1); the replay stops at the first look the run has not reached yet.
    Claims decided at a look carry ``look`` and ``seeds``; claims still undecided after the last
    planned look have ``cap_reached``. ``raised``: the manifest's record of caps raised during the
    run (:func:`suites.analysis.claims.spending.fractions`), whose looks spend only what was left.
    """
    _check(per_seed)
    schedules: dict[float, list[float]] = {}

    def level(alpha: float, k: int) -> float:
        if alpha not in schedules:
            schedules[alpha] = fractions(alpha, planned, rule, raised or [])
        return schedules[alpha][k]
    state, results, done = State(), [], 0
    everything = split(per_seed)
    for k, n in enumerate(planned):
        arms = below(everything, n)
        open_claims = [c for c in claims if c.id not in state.claims]
        covered = [c for c in open_claims if not _missing_data(arms, c)]
        if k > 0 and any(seeds_per_arm(arms, c) < n for c in covered):
            break
        # a tie is a verdict only at the last look: seeds all at the cap so far may part later
        # (a baseline at the cap on 80% of its seeds shows no other seed in 5 a third of the time)
        results = _look(arms, claims, state, lambda alpha, k=k: level(alpha, k), k, n_boot, seed,
                        ties_final=k + 1 == len(planned))
        done = k + 1
        for r in results:
            for t in r.tests:
                if t.verdict in DECIDED:
                    state.tests.setdefault(t.element.key, t)  # only what this look decided is frozen
            if r.verdict in DECIDED + ("tied at the cap",) and r.claim.id not in state.claims:
                r.look, r.seeds = k, n
                state.claims[r.claim.id] = r
        if all(r.verdict != "inconclusive" for r in results):
            break
    if done == len(planned):
        results = [replace(r, cap_reached=True) if r.verdict == "inconclusive" else r for r in results]
    return results, done


def undecided(results: list[ClaimResult]) -> list[ClaimResult]:
    return [r for r in results if r.verdict == "inconclusive"]
