"""Adaptive seeds (``run SUITE --seeds auto``): seeds in rounds, added only where claims are undecided.

Round ``k`` brings the arms (setting x method) it runs up to ``n_k`` seeds, the planned looks of
:func:`planned_looks` (every ``round_seeds`` up to ``max_seeds``, the first at the smallest seed
count at which the covered claims' families can decide: 7 for Figure 7 under Pocock). The
first round runs the whole suite. After each round the claims the suite covers are replayed look
by look with alpha spending (:func:`suites.analysis.claims.sequential_claims`, the same function
the report calls), and the next round runs only the arms of the claims still undecided. It stops
when every claim is decided or the cap is reached.

All rounds write one run folder; each round is a resumed run of the same plan, so an interrupted
adaptive run resumes with ``--resume`` like any other: finished seeds are kept, and the replay of
the looks finds the round it was in.

An adaptive run's cap can be raised on resume (``--resume RUN --max-seeds 30``) while the run is
still under way, never lowered, and never once its last look is taken: the looks already taken keep
the alpha they spent and the raised plan's later looks share only what is left
(:func:`suites.analysis.claims.spending.fractions`). A finished run has spent all of its alpha; a
raise after seeing its verdicts would test the undecided claims again at fresh alpha (a referee's
simulation found 0.063 false verdicts after one such raise from 10 to 30 seeds, 0.085 going on to
60). Decide the cap before the run, or raise it before its last look.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from suites.analysis.claims import VERDICTS, sequential_claims, undecided
from suites.analysis.claims.decisive import planned
from suites.analysis.claims.evaluators import MIN_SEEDS
from suites.analysis.claims.spending import SPENDING, looks
from suites.analysis.claims.variants import with_variants
from suites.analysis.per_seed import per_seed_table
from suites.definition.claims import Claim, load_claims
from suites.definition.registry import MAX_SEEDS, Suite, load_tasks, noise_setting_name
from suites.execution.plan import LIMITS, RunError, plan
from suites.execution.runner import execute
from suites.store import runs

DEFAULT_MAX_SEEDS = 30
DEFAULT_ROUND_SEEDS = 5
DEFAULT_SPENDING = "pocock"


def arms_of(suite: Suite) -> dict[str, str]:
    """Every setting name a claim can name (the noise levels' too) -> the suite setting that runs it."""
    out = {}
    for s in suite.settings:
        out[s.name] = s.name
        for phi in s.noise:
            out[noise_setting_name(s.name, phi)] = s.name
    return out


def claim_pairs(claim: Claim, suite: Suite) -> set[tuple[str, str]] | None:
    """The (suite setting, method) pairs a claim needs; None when the suite does not run them all."""
    arms = arms_of(suite)
    methods = {s.name: set(s.methods) for s in suite.settings}
    pairs = set()
    for e in claim.elements():
        for s in e.settings:
            for m in (e.method, e.baseline):
                if m is None:
                    continue
                if s not in arms or m not in methods[arms[s]]:
                    return None
                pairs.add((arms[s], m))
    return pairs


def covered_claims(suite: Suite, claims: list[Claim] | None = None) -> list[Claim]:
    """The claims (with their copies on the suite's stand-in settings, ``claims_as``) the suite can test."""
    claims = with_variants(load_claims() if claims is None else claims, settings_table(suite), load_tasks())
    return [c for c in claims if claim_pairs(c, suite) is not None]


def settings_table(suite: Suite) -> list[dict]:
    return [dataclasses.asdict(s) for s in suite.settings]


def replay(run_dir: Path, suite: Suite, claims: list[Claim], planned: list[int], rule: str, upto: int | None = None):
    """(claim results, looks completed) of the run folder's records so far, seeds below ``upto`` only:
    a resumed run whose folder holds later rounds' seeds already still takes each round's look in turn.
    It reads records.parquet, which the round's run (or the combine of a round with nothing to run)
    has just written: combining again would rewrite every record to records.csv at each look."""
    records = runs.read_records(run_dir)
    tasks = load_tasks()
    solved = {name: t.solved_return for name, t in tasks.items()}
    caps = {name: t.max_return for name, t in tasks.items()}
    table = per_seed_table(records, settings_table(suite), solved, caps)
    if upto is not None:
        table = table[table["seed"] < upto]
    raised = runs.read_manifest(run_dir).get("cap_raised") or []
    return sequential_claims(table, claims, planned, rule, raised=raised, n_boot=0)


def check_options(round_seeds: int, max_seeds: int, spending: str) -> list[int]:
    if spending not in SPENDING:
        raise RunError(f"--spending {spending!r}: allowed: {', '.join(SPENDING)}")
    if max_seeds > MAX_SEEDS:  # before the looks are listed: their number grows with the cap
        raise RunError(f"--max-seeds {max_seeds}: at most {MAX_SEEDS:,} ({LIMITS['seeds']})")
    try:
        return looks(round_seeds, max_seeds)
    except ValueError:
        raise RunError(f"--round-seeds {round_seeds} and --max-seeds {max_seeds}: need 2 <= round seeds <= "
                       "max seeds") from None


def planned_looks(suite: Suite, round_seeds: int, max_seeds: int, spending: str) -> list[int]:
    """The looks of an adaptive run of ``suite``: :func:`suites.analysis.claims.decisive.planned`
    over the claims it covers (the first at the smallest seed count at which their families can
    decide), after the options are checked."""
    check_options(round_seeds, max_seeds, spending)
    return planned(covered_claims(suite), spending, round_seeds, max_seeds)


def run_adaptive(suite: Suite, run_dir: Path, *, round_seeds: int = DEFAULT_ROUND_SEEDS,
                 max_seeds: int = DEFAULT_MAX_SEEDS, spending: str = DEFAULT_SPENDING, episodes: int | None = None,
                 smoke: bool = False, resume: bool = False, log=print, **execute_kwargs) -> tuple[Path, list[str]]:
    """Run ``suite`` in rounds of seeds until its claims are decided or ``max_seeds`` is reached."""
    planned = planned_looks(suite, round_seeds, max_seeds, spending)
    if planned[0] < MIN_SEEDS:
        log(f"note: a look at {planned[0]} seeds decides nothing (a verdict needs {MIN_SEEDS} seeds per arm); "
            f"--round-seeds {MIN_SEEDS} or more uses every round's alpha")
    claims = covered_claims(suite)
    if not claims:
        raise RunError(f"suite {suite.name!r} covers none of the claims in suites/config/claims.toml, so "
                       "--seeds auto has nothing to decide; give a number of seeds")
    if planned[0] > round_seeds:
        log(f"first look at {planned[0]} seeds: below it no family of these claims can decide (docs/claims.md)")
    adaptive = {"round_seeds": round_seeds, "max_seeds": max_seeds, "spending": spending, "looks": planned}
    if resume:
        first_round = dataclasses.replace(plan(suite, seeds=planned[0], episodes=episodes, smoke=smoke),
                                          adaptive=adaptive)
        _continue_fixed_run(run_dir, first_round)
        _raise_cap(run_dir, first_round)
    wanted = {(s.name, m) for s in suite.settings for m in s.methods}  # the first round runs everything
    failed: list[str] = []
    for k, n in enumerate(planned):
        base = plan(suite, seeds=n, episodes=episodes, smoke=smoke)
        trials = tuple(t for t in base.trials if (t.setting.name, t.method.name) in wanted)
        the_plan = dataclasses.replace(base, trials=trials, adaptive=adaptive)
        done = runs.finished_trials(run_dir) if run_dir.exists() else set()
        todo = [t for t in trials if t.id not in done]
        log(f"round {k + 1}/{len(planned)}: {len(wanted)} arms at {n} seeds, {len(todo)} trials to run")
        if todo or not (run_dir / "manifest.json").exists():
            run_dir, failed = execute(the_plan, run_dir, resume=resume or k > 0, log=log, **execute_kwargs)
            if failed:
                return run_dir, failed  # a later round would test claims on missing seeds
        else:  # a resumed round with nothing left to run: records.parquet may predate its last trials
            runs.combine(run_dir)
        _note_round(run_dir, adaptive, k, n, wanted)
        results, completed = replay(run_dir, suite, claims, planned, spending, upto=n)
        still = undecided(results)
        counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS if v != "not run"}
        log(f"round {k + 1}: look {completed} of {len(planned)}: " + ", ".join(f"{c} {v}" for v, c in counts.items()))
        if not still or k + 1 == len(planned):
            break
        wanted = set().union(*(claim_pairs(r.claim, suite) for r in still))
    return run_dir, failed


def _continue_fixed_run(run_dir: Path, first_round) -> None:
    """A finished run of ``round_seeds`` seeds is the first round of an adaptive one: ``--resume`` it
    with ``--seeds auto`` and it goes on with the second round (its records stay as they are)."""
    manifest = runs.read_manifest(run_dir)
    before, key = manifest.get("plan") or {}, first_round.key()
    if before.get("seeds") == "auto":
        return
    fixed = {**key, "seeds": len(first_round.seeds)}
    fixed.pop("adaptive")
    if before != fixed:
        raise RunError(f"--resume {run_dir} with --seeds auto: that run was made with {before}; it can become the "
                       f"first round of this adaptive run only if made with {fixed} (its seeds = the first look)")
    manifest["plan"] = key
    manifest["continued_from_fixed_seeds"] = before["seeds"]
    runs.write_manifest(run_dir, manifest)


def _raise_cap(run_dir: Path, first_round) -> None:
    """An adaptive run resumed with a higher ``--max-seeds`` before its last look goes on under the
    raised plan, its later looks spending only the alpha left (the module's docstring says why); a
    lower cap, or a raise of a finished run, is refused."""
    manifest = runs.read_manifest(run_dir)
    before, key = manifest.get("plan") or {}, first_round.key()
    old, new = before.get("adaptive") or {}, key["adaptive"]
    if before.get("seeds") != "auto" or old == new:
        return
    same = {k: v for k, v in before.items() if k != "adaptive"} == {k: v for k, v in key.items() if k != "adaptive"}
    if not same or any(old.get(k) != new[k] for k in ("round_seeds", "spending")):
        raise RunError(f"--resume {run_dir}: that run was made with {before}; only its --max-seeds can change "
                       f"on resume, not {key}")
    if new["max_seeds"] < old["max_seeds"]:
        raise RunError(f"--resume {run_dir} --max-seeds {new['max_seeds']}: that run's cap is {old['max_seeds']}; a "
                       "cap can be raised on resume, not lowered (a lower cap would loosen the looks already taken)")
    taken = len((manifest.get("adaptive") or {}).get("rounds") or [])
    if taken >= len(old["looks"]):
        raise RunError(f"--resume {run_dir} --max-seeds {new['max_seeds']}: that run has taken all {taken} looks of its "
                       f"cap of {old['max_seeds']} seeds and spent all of its alpha; raising the cap now would test its "
                       "undecided claims again at fresh alpha. Start a new run with the larger --max-seeds")
    manifest["plan"] = key
    manifest.setdefault("cap_raised", []).append({"from": old["max_seeds"], "to": new["max_seeds"],
                                                  "looks_before": old["looks"], "after_look": taken})
    runs.write_manifest(run_dir, manifest)


def _note_round(run_dir: Path, adaptive: dict, k: int, n: int, wanted: set) -> None:
    """The manifest says which arms each round ran (the records say the rest)."""
    manifest = runs.read_manifest(run_dir)
    manifest["adaptive"] = {**adaptive, "rounds": (manifest.get("adaptive") or {}).get("rounds", [])[:k]
                            + [{"round": k + 1, "seeds": n, "arms": sorted(f"{s}/{m}" for s, m in wanted)}]}
    manifest["seeds"] = sorted({t["seed"] for t in manifest.get("trials", {}).values()})
    runs.write_manifest(run_dir, manifest)
