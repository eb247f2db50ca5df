"""Null and power simulations of the verdict procedure, for a referee to rerun: ``python -m suites validate-stats``.

The procedure simulated is the one the runner and the report use (:func:`.sequential_claims`): looks
at 5, 10, ..., 30 seeds, union-bound alpha spending, Holm within the family for and against the
claims, the resampling and sign tests of :mod:`.evaluators`. One synthetic family holds a claim of
every kind the registry uses (:data:`FAMILY`). Each scenario sets every test's truth, and so which
verdicts would be false:

- ``boundary``: every test exactly on the boundary its verdicts share (a mean difference of the
  margin, a median at the level, a slope of the margin, an SD ratio of the margin, a PoI of 0.5),
  where both "reproduced" and "not reproduced" are false;
- ``identical``: the two arms of every two-arm test drawn from one distribution (no trend for a
  slope; the level test stays on its boundary), where "reproduced" is false for the superiority
  claims and "not reproduced" for the non-inferiority, equivalence and rank claims;
- ``for`` / ``against``: every test one standard deviation beyond its boundary on the side of the
  claim / against it (power, and the seeds it took).

Data: ``normal`` (SD 20), ``t3`` (Student's t with 3 df, scaled to SD 20), ``capped`` (returns of a
task capped at 500: a mass at 500, the rest uniform on [100, 500]; "never reached" for episodes),
and ``near-cap`` (one claim: a method always at 500 against a baseline at 500 on 80% of its seeds,
a true difference of +40 over a margin of 25: "not reproduced" is false). :func:`suite_null` draws
the registry's compare claims from a stored run's per-seed values, each setting's arms pooled
(so every difference is 0), and :func:`exact_splits` decides each compare claim alone at 5 vs 5 on
every split of its pooled seeds, as Welch's t did and as the permutation test does.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as st

from suites.analysis.claims.decisive import planned
from suites.analysis.claims.evaluate import evaluate_claims, sequential_claims
from suites.analysis.claims.spending import looks
from suites.definition.claims import Claim

ALPHA = 0.05
PLANNED = looks(5, 30)
SD = 20.0
MARGIN = 25.0
FACTOR = 1.25          # the spread claim's margin
BASE = 420.0           # the baseline's mean (normal, t3); the capped baseline's mean is 420 too
LEVEL = 475.0          # the level claim's value; with the margin its boundary is a median of 450
CAP = 500.0
DISTRIBUTIONS = ("normal", "t3", "capped")
SCENARIOS = ("boundary", "identical", "for", "against")


def _claim(cid: str, **kw) -> Claim:
    base = dict(id=f"sim-{cid}", text="synthetic", section="-", figure="-", kind="compare", hypothesis="superiority",
                metric="final", direction="greater", settings=(f"s_{cid}",), methods=("m",), baselines=("b",),
                margin=MARGIN)
    return Claim(**{**base, **kw})


# One family with every kind of claim in suites/config/claims.toml
FAMILY = [
    _claim("superiority"),
    _claim("superiority-less", direction="less"),
    _claim("noninferiority", hypothesis="noninferiority"),
    _claim("equivalence", hypothesis="equivalence"),
    _claim("level", kind="level", hypothesis="noninferiority", metric="eval_after_200", baselines=(), value=LEVEL),
    _claim("slope", kind="slope", direction="less", settings=("sl0", "sl1", "sl2"), baselines=()),
    _claim("slope-difference", kind="slope_difference", direction="less", settings=("sd0", "sd1", "sd2")),
    _claim("spread", kind="spread", direction="less", margin=FACTOR),
    _claim("episodes", metric="episodes_to_solved", direction="less", margin=None),
    _claim("almost-all", settings=tuple(f"aa{j}" for j in range(5)), at_least=4),
]
# The verdicts each scenario makes false, per claim (by id suffix)
_SUPERIORITY = ("superiority", "superiority-less", "slope", "slope-difference", "spread", "almost-all")
_HOLDS_AT_ZERO = ("noninferiority", "equivalence")


def false_verdicts(scenario: str, cid: str) -> tuple[str, ...]:
    if scenario == "boundary" or cid in ("level", "episodes") and scenario == "identical":
        return ("reproduced", "not reproduced")
    if scenario == "identical":
        return ("reproduced",) if cid in _SUPERIORITY else ("not reproduced",)
    return ("not reproduced",) if scenario == "for" else ("reproduced",)


@dataclass(frozen=True)
class Arm:
    """One arm's distribution: ``loc`` and ``scale`` (normal, t3: mean and SD factor; capped: the
    mass at the cap and the factor on the distance below it); ``censor``: an episodes arm whose
    capped mass means "never reached"."""
    dist: str
    loc: float
    scale: float = 1.0
    censor: bool = False

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.dist == "normal":
            return self.loc + self.scale * SD * rng.standard_normal(n)
        if self.dist == "t3":
            return self.loc + self.scale * SD * rng.standard_t(3, n) / math.sqrt(3)
        at_cap = rng.random(n) < self.loc
        below = CAP - self.scale * rng.uniform(0.0, 400.0, n)
        return np.where(at_cap, np.nan if self.censor else CAP, below)


def _mean_arm(dist: str, mean: float) -> Arm:
    if dist == "capped":  # mean = 500 q + 300 (1 - q)
        return Arm(dist, (mean - 300.0) / 200.0)
    return Arm(dist, mean)


def _median_arm(dist: str, median: float) -> Arm:
    if dist == "capped":  # P(X > t) = q + (1 - q) (500 - t) / 400 = 1/2
        r = (CAP - median) / 400.0
        return Arm(dist, (0.5 - r) / (1 - r))
    return Arm(dist, median)


def arms_of(dist: str, scenario: str) -> dict[tuple[str, str], Arm]:
    """Every arm of :data:`FAMILY` for one data distribution and scenario."""
    step = {"boundary": 0.0, "identical": 0.0, "for": SD, "against": -SD}[scenario]
    same = scenario == "identical"
    out = {}

    def pair(setting, diff, base=BASE):
        out[(setting, "b")] = _mean_arm(dist, base)
        out[(setting, "m")] = _mean_arm(dist, base + diff)

    pair("s_superiority", 0.0 if same else MARGIN + step)
    pair("s_superiority-less", 0.0 if same else -(MARGIN + step))
    pair("s_noninferiority", 0.0 if same else -MARGIN + step)
    pair("s_equivalence", 0.0 if same else {"for": 0.0}.get(scenario, MARGIN + max(0.0, -step)))
    out[("s_level", "m")] = _median_arm(dist, LEVEL - MARGIN + step)
    for k in range(3):
        slope = 0.0 if same else -(MARGIN + step)
        out[(f"sl{k}", "m")] = _mean_arm(dist, BASE + slope * (k - 1))
        out[(f"sd{k}", "b")] = _mean_arm(dist, BASE)
        out[(f"sd{k}", "m")] = _mean_arm(dist, BASE + slope * (k - 1))
    ratio = 1.0 if same else {"boundary": 1 / FACTOR, "for": 0.5, "against": 1.0}[scenario]
    base_spread = _mean_arm(dist, BASE)
    out[("s_spread", "b")] = base_spread
    out[("s_spread", "m")] = Arm(dist, base_spread.loc, ratio)
    shift = {"boundary": 0.0, "identical": 0.0, "for": -SD, "against": SD}[scenario]  # fewer episodes is better
    start = 0.6 if dist == "capped" else 200.0
    out[("s_episodes", "b")] = Arm(dist, start, censor=True)
    out[("s_episodes", "m")] = Arm(dist, start + shift / 200.0 if dist == "capped" else start + shift, censor=True)
    for j in range(5):
        pair(f"aa{j}", 0.0 if same else MARGIN + step)
    return out


def table(rng: np.random.Generator, arms: dict, n: int = PLANNED[-1], cap: float | None = None) -> pd.DataFrame:
    """A per-seed table of ``n`` seeds per arm, the metric of every claim filled from one draw."""
    values = np.concatenate([arm.draw(rng, n) for arm in arms.values()])  # one frame: a replication builds one
    k = len(arms)
    return pd.DataFrame({"setting": np.repeat([s for s, _ in arms], n), "method": np.repeat([m for _, m in arms], n),
                         "seed": np.tile(np.arange(n), k), "final": values, "eval_after_200": values,
                         "episodes_to_solved": values, "return_cap": np.full(k * n, np.nan if cap is None else cap)})


def run(arms: dict, claims: list[Claim], reps: int, rule: str = "pocock", seed: int = 0,
        cap: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(verdicts ``(reps, claims)``, seeds used ``(reps, claims)``) of the adaptive procedure."""
    rng = np.random.default_rng(seed)
    verdicts, seeds = [], []
    looks_ = planned(claims, rule, PLANNED[1] - PLANNED[0], PLANNED[-1])  # the runner's looks for these claims
    for _ in range(reps):
        results, _ = sequential_claims(table(rng, arms, cap=cap), claims, looks_, rule, n_boot=0)
        verdicts.append([r.verdict for r in results])
        seeds.append([r.seeds if r.seeds is not None else PLANNED[-1] for r in results])
    return np.array(verdicts), np.array(seeds)


def interval(k: int, n: int) -> tuple[float, float]:
    """Clopper-Pearson 95% interval of a binomial proportion."""
    lo = 0.0 if k == 0 else float(st.beta.ppf(0.025, k, n - k + 1))
    hi = 1.0 if k == n else float(st.beta.ppf(0.975, k + 1, n - k))
    return lo, hi


@dataclass
class Rate:
    hits: int
    reps: int

    @property
    def value(self) -> float:
        return self.hits / self.reps

    def __str__(self) -> str:
        lo, hi = interval(self.hits, self.reps)
        return f"{self.value:.3f} [{lo:.3f}, {hi:.3f}]"


def family_rates(verdicts: np.ndarray, claims: list[Claim], scenario: str) -> dict[str, Rate]:
    """Family-wise false "reproduced" and false "not reproduced" over the replications."""
    ids = [c.id.removeprefix("sim-") for c in claims]
    out = {}
    for verdict in ("reproduced", "not reproduced"):
        false = np.array([verdict in false_verdicts(scenario, cid) for cid in ids])
        hits = int(np.sum(((verdicts == verdict) & false[None, :]).any(axis=1))) if false.any() else 0
        out[verdict] = Rate(hits, verdicts.shape[0])
    return out


def near_cap(reps: int, rule: str, seed: int = 0) -> dict[str, Rate]:
    """A method always at 500 against a baseline at 500 on 80% of its seeds (true +40, margin 25)."""
    claim = FAMILY[0]
    arms = {("s_superiority", "m"): Arm("capped", 1.0), ("s_superiority", "b"): Arm("capped", 0.8)}
    verdicts, _ = run(arms, [claim], reps, rule, seed, cap=CAP)
    return {"reproduced": Rate(0, reps),
            "not reproduced": Rate(int(np.sum(verdicts[:, 0] == "not reproduced")), reps),
            "power": Rate(int(np.sum(verdicts[:, 0] == "reproduced")), reps)}


CAPPED_SD = 400.0 / math.sqrt(12)  # the capped baseline of capped_power: uniform on [100, 500]
FIGURE_TESTS = 24  # the main job's family (Figure 7)


def capped_power(reps: int, rule: str, seed: int = 0) -> dict:
    """Power of one mean claim on capped data one SD beyond its margin: the baseline uniform on
    [100, 500] (mean 300, SD 115), the method at 500 on 70% of its seeds and uniform below (mean
    300 + 25 + 115); superiority at margin 25. Alone at fixed 5, 7, 10, 20, 30 seeds (alpha 0.05),
    and in a family of 24 (the main job's; the other 23 on their boundary) adaptive from the main
    job's first look to 30 seeds."""
    claim = FAMILY[0]
    arms = {("s_superiority", "m"): _mean_arm("capped", 300.0 + MARGIN + CAPPED_SD),
            ("s_superiority", "b"): Arm("capped", 0.0)}
    rng = np.random.default_rng(seed)
    out: dict = {}
    for n in (5, 7, 10, 20, 30):
        hits = sum(evaluate_claims(table(rng, arms, n=n, cap=CAP), [claim], n_boot=0)[0].verdict == "reproduced"
                   for _ in range(reps))
        out[f"alone, {n} seeds"] = Rate(int(hits), reps)
    family = [claim] + [_claim(f"null-{i}", settings=(f"n{i}",)) for i in range(FIGURE_TESTS - 1)]
    family_arms = dict(arms)
    for i in range(FIGURE_TESTS - 1):
        family_arms[(f"n{i}", "m")] = _mean_arm("capped", BASE + MARGIN)
        family_arms[(f"n{i}", "b")] = _mean_arm("capped", BASE)
    looks_ = planned(family, rule, PLANNED[1] - PLANNED[0], PLANNED[-1])
    at_first, decided = 0, []
    for _ in range(reps):
        r = sequential_claims(table(rng, family_arms, cap=CAP), family, looks_, rule, n_boot=0)[0][0]
        if r.verdict == "reproduced":
            at_first += r.look == 0
            decided.append(r.seeds)
    out[f"in 24, first look ({looks_[0]} seeds)"] = Rate(int(at_first), reps)
    out[f"in 24, adaptive to {PLANNED[-1]}"] = Rate(len(decided), reps)
    out["mean seeds when decided"] = float(np.mean(decided)) if decided else math.nan
    return out


# ------------------------------------------------------------------------------ the suite's own data
def _compare_claims(claims: list[Claim], per_seed: pd.DataFrame) -> list[Claim]:
    """The compare claims whose every arm has the claim's metric in ``per_seed``."""
    out = []
    for c in claims:
        if c.kind != "compare" or c.metric not in per_seed.columns:
            continue
        rows = per_seed[per_seed[c.metric].notna()] if c.metric != "episodes_to_solved" else per_seed
        have = set(zip(rows["setting"], rows["method"]))
        if all((s, m) in have for e in c.elements() for s in e.settings for m in (e.method, e.baseline)):
            out.append(c)
    return out


def suite_null(per_seed: pd.DataFrame, claims: list[Claim], reps: int, rule: str = "pocock",
               seed: int = 0) -> tuple[dict[str, Rate], int]:
    """Family-wise false rates of the registry's compare claims on a stored run's per-seed values,
    resampled under the null: within each setting every arm draws its seeds (with replacement) from
    the pooled values of every method the claims compare there. Returns (rates, claims simulated)."""
    chosen = _compare_claims(claims, per_seed)
    if not chosen:
        return {}, 0
    rng = np.random.default_rng(seed)
    pools = {}
    for c in chosen:
        for e in c.elements():
            s = e.settings[0]
            pools.setdefault((s, c.metric), set()).update((e.method, e.baseline))
    n = PLANNED[-1]
    arms = sorted({(s, m) for (s, _), methods in pools.items() for m in methods})
    cap = per_seed.groupby("setting")["return_cap"].max().to_dict() if "return_cap" in per_seed else {}
    false_r = false_nr = 0
    for _ in range(reps):
        cols = {}
        for (s, metric), methods in pools.items():
            pooled = np.concatenate([per_seed.loc[(per_seed["setting"] == s) & (per_seed["method"] == m),
                                                  metric].to_numpy(dtype=float) for m in sorted(methods)])
            for m in methods:
                cols.setdefault((s, m), {})[metric] = pooled[rng.integers(0, pooled.size, n)]
        frame = pd.concat([pd.DataFrame({"setting": s, "method": m, "seed": np.arange(n),
                                         "return_cap": cap.get(s, np.nan), **cols[(s, m)]}) for s, m in arms],
                          ignore_index=True)
        results, _ = sequential_claims(frame, chosen, planned(chosen, rule, PLANNED[1] - PLANNED[0], PLANNED[-1]),
                                       rule, n_boot=0)
        r_false = [r.verdict == "reproduced" and (r.claim.hypothesis == "superiority") for r in results]
        nr_false = [r.verdict == "not reproduced" and (r.claim.hypothesis != "superiority" or
                                                      r.claim.metric == "episodes_to_solved") for r in results]
        false_r += any(r_false)
        false_nr += any(nr_false)
    return {"reproduced": Rate(false_r, reps), "not reproduced": Rate(false_nr, reps)}, len(chosen)


def exact_splits(per_seed: pd.DataFrame, claims: list[Claim], seeds: int = 5) -> pd.DataFrame:
    """Each compare claim with ``seeds`` seeds an arm, decided alone at alpha on every split of its
    two arms' pooled seeds into two arms of ``seeds`` (exchangeable, so every "reproduced" is
    false): the share of splits where Welch's t (H1: difference > 0) and the permutation test at the
    same threshold reject. Rows: claim, splits, welch, permutation."""
    from itertools import combinations

    from suites.analysis.claims import resampling as perm

    rows = []
    for c in _compare_claims(claims, per_seed):
        if c.metric == "episodes_to_solved" or len(c.elements()) != 1:
            continue
        e = c.elements()[0]
        s = e.settings[0]
        sign = 1.0 if e.direction == "greater" else -1.0
        a = per_seed.loc[(per_seed["setting"] == s) & (per_seed["method"] == e.method), c.metric].dropna()
        b = per_seed.loc[(per_seed["setting"] == s) & (per_seed["method"] == e.baseline), c.metric].dropna()
        if a.size != seeds or b.size != seeds:
            continue
        pooled = sign * np.concatenate([a.to_numpy(float), b.to_numpy(float)])
        welch = permutation = total = 0
        for idx in combinations(range(pooled.size), seeds):
            mask = np.zeros(pooled.size, bool)
            mask[list(idx)] = True
            x, y = pooled[mask], pooled[~mask]
            total += 1
            if x.var() == 0 and y.var() == 0:
                welch += x.mean() > y.mean()  # what the old rule did: p = 0 from a zero standard error
            else:
                with warnings.catch_warnings():  # nearly constant arms: scipy's precision notice
                    warnings.simplefilter("ignore", RuntimeWarning)
                    welch += st.ttest_ind(x, y, equal_var=False, alternative="greater").pvalue <= ALPHA
            permutation += (x.var() > 0 or y.var() > 0) and perm.mean_difference(x, y, 0.0)[0] <= ALPHA
        rows.append({"claim": c.id, "splits": total, "welch": welch / total, "permutation": permutation / total})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------- the command
def _task(job: tuple) -> tuple:
    """One simulation (a process-pool job): its key and what it measured."""
    kind, dist, scenario, rule, reps, seed, extra = job
    if kind == "near-cap":
        return job, near_cap(reps, rule, seed), None
    if kind == "capped-power":
        return job, capped_power(reps, rule, seed), None
    if kind == "suite":
        rates, n = suite_null(extra, _registry(), reps, rule, seed)
        return job, rates, n
    verdicts, seeds = run(arms_of(dist, scenario), FAMILY, reps, rule, seed, cap=CAP if dist == "capped" else None)
    if kind == "power":
        right = "reproduced" if scenario == "for" else "not reproduced"
        per_claim = {c.id.removeprefix("sim-"): (float(np.mean(verdicts[:, i] == right)), float(seeds[:, i].mean()))
                     for i, c in enumerate(FAMILY)}
        return job, family_rates(verdicts, FAMILY, scenario), per_claim
    return job, family_rates(verdicts, FAMILY, scenario), float(np.mean(verdicts == "tied at the cap"))


def _registry() -> list[Claim]:
    from suites.definition.claims import load_claims

    return load_claims()


def jobs(reps: int, rules: tuple[str, ...], tables: dict[str, pd.DataFrame], quick: bool,
         synthetic: bool = True) -> list[tuple]:
    """The simulations of one validation: (kind, data, scenario, rule, reps, seed, extra). Each has
    its own seed, so a simulation gives the same numbers whatever else runs with it."""
    out = []
    dists = ("normal", "capped") if quick else DISTRIBUTIONS
    scenarios = ("boundary",) if quick else ("boundary", "identical")
    for r, rule in enumerate(rules):
        if synthetic:
            for d, dist in enumerate(dists):
                for k, sc in enumerate(scenarios if dist != "capped" else ("boundary", "identical")):
                    out.append(("null", dist, sc, rule, reps, 100 * r + 10 * d + k, None))
            out.append(("near-cap", "capped", "near-cap", rule, reps, 100 * r + 50, None))
        for t, (name, table) in enumerate(tables.items()):
            out.append(("suite", name, "pooled", rule, max(reps // 2, 20) if quick else reps, 100 * r + 60 + t, table))
    if synthetic and not quick:
        out.append(("capped-power", "capped", "for", rules[0], reps, 900, None))
        for dist in ("normal", "t3"):
            for sc in ("for", "against"):
                out.append(("power", dist, sc, rules[0], reps, 1000 + len(out), None))
    return out


def validate(reps: int, tables: dict[str, pd.DataFrame], rules: tuple[str, ...] = ("pocock", "obrien-fleming"),
             quick: bool = False, workers: int = 1, synthetic: bool = True, log=print) -> tuple[str, list[tuple]]:
    """Every simulation of :func:`jobs`, on ``workers`` processes; returns (markdown, raw results)."""
    todo = jobs(reps, rules, tables, quick, synthetic)
    log(f"validate-stats: {len(todo)} simulations of {reps} replications, looks every {PLANNED[1] - PLANNED[0]} "
        f"seeds up to {PLANNED[-1]} (the first where each family can decide, as the runner plans them), "
        f"{workers} process(es)")
    done = []
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            for i, res in enumerate(pool.map(_task, todo), 1):
                done.append(res)
                log(f"  ... {i}/{len(todo)} done: {res[0][0]} {res[0][1]} {res[0][2]} {res[0][3]}")
    else:
        for i, job in enumerate(todo, 1):
            done.append(_task(job))
            log(f"  ... {i}/{len(todo)} done: {job[0]} {job[1]} {job[2]} {job[3]}")
    text = markdown(done, reps)
    registry = _registry() if tables else []
    for name, table in tables.items():
        splits = exact_splits(table, registry)
        if not splits.empty:
            text += (f"\nEach compare claim of {name} decided alone at 5 vs 5 seeds on every split of its pooled "
                     "seeds (every \"reproduced\" false), at alpha 0.05, H1: difference > 0:\n\n"
                     "| claim | splits | Welch's t (before) | permutation + bootstrap-t |\n|---|---|---|---|\n" +
                     "\n".join(f"| {r.claim} | {r.splits} | {r.welch:.3f} | {r.permutation:.3f} |"
                                for r in splits.itertuples()) + "\n")
    return text, done


def markdown(done: list[tuple], reps: int) -> str:
    """The validation's tables: family-wise false rates with Clopper-Pearson 95% intervals, then power."""
    lines = ["| data | scenario | spending | false \"reproduced\" | false \"not reproduced\" | notes |",
             "|---|---|---|---|---|---|"]
    for job, rates, extra in done:
        kind, dist, scenario, rule, n = job[:5]
        if kind in ("power", "capped-power"):
            continue
        note = ""
        if kind == "null":
            note = f"{extra:.1%} of claim verdicts tied at the cap" if extra else ""
        elif kind == "near-cap":
            note = f"power (reproduced) {rates['power']}"
        elif kind == "suite":
            note = f"{extra} compare claims of the registry"
        where = f"{dist}, per-seed values resampled" if kind == "suite" else dist
        r = "n/a (reproduced is right)" if kind == "near-cap" else str(rates["reproduced"])
        lines.append(f"| {where} | {scenario} | {rule} | {r} | {rates['not reproduced']} | {note} |")
    out = "\n".join(lines) + "\n"
    power = [d for d in done if d[0][0] == "power"]
    if power:
        claims = list(power[0][2])
        head = "| data | truth | " + " | ".join(claims) + " | wrong verdict, family-wise |"
        rows = [head, "|" + "---|" * (len(claims) + 3)]
        for job, rates, per in power:
            wrong = rates["reproduced" if job[2] == "against" else "not reproduced"]
            rows.append(f"| {job[1]} | 1 SD {'for' if job[2] == 'for' else 'against'} the claim | " +
                        " | ".join(f"{p:.2f} ({s:.1f})" for p, s in per.values()) + f" | {wrong} |")
        out += ("\nPower: the share of replications that reached the right verdict (mean seeds per arm when it "
                "was decided, the cap otherwise), one standard deviation (20) beyond each test's boundary; "
                "spread: an SD ratio of 0.5 (for) or 1 (against) around its boundary 0.8.\n\n" + "\n".join(rows) + "\n")
    for job, rates, _ in (d for d in done if d[0][0] == "capped-power"):
        rates = dict(rates)
        mean_seeds = rates.pop("mean seeds when decided")
        out += (f"\nPower on capped data ({job[3]} spending): one mean claim one SD (115) beyond its margin of "
                "25, the baseline uniform on [100, 500], the method at 500 on 70% of its seeds; alone at a fixed "
                "seed count (alpha 0.05), and in a family of 24 (the main job's; the 23 others on their "
                "boundary) from the main job's first look, adaptive to 30 seeds "
                f"(mean seeds per arm when decided: {mean_seeds:.1f}):\n\n"
                "| " + " | ".join(rates) + " |\n|" + "---|" * len(rates) + "\n| "
                + " | ".join(str(r) for r in rates.values()) + " |\n")
    return out
