"""Claim x condition -> verdict: does a Figure 7 (CartPole) verdict change with a silent choice?

A *condition* is what one arm of a claim ran with: the episode limit (CartPole-v1's 500 steps or the
authors' v0 200), the training budget and, for a method that reads demonstrations, the protocol,
demonstrator, pairs and whether each seed has its own set; for a knowledge-using method the
thresholds' source and Lambda too (docs/choices.md). Any normal-reward CartPole setting of any run
supplies conditions: the main job gives the defaults, ``cartpole_v0`` the 200-step limit, the
sensitivity suite one factor at a time at 300 episodes.

In each condition a claim is tested alone, with its own test, margin and alpha (a v0 copy with the
margins rescaled as :mod:`.variants` does): this maps where a verdict holds. It is not the run's
verdict, whose Holm family spans every claim of the run.
"""

from __future__ import annotations

import dataclasses
import math

import pandas as pd

from suites.analysis.claims.conditions import demo_protocol_of
from suites.analysis.claims.evaluate import evaluate_claims
from suites.analysis.claims.variants import with_variants
from suites.definition.roles import figure7_setting

# in the order a column's name lists them; what differs from the defaults names the column
FIELDS = ("episode_limit", "budget", "demo_protocol", "demonstrator", "demo_pairs", "demos", "thresholds",
          "switch_threshold")
DEMO_FIELDS = ("demo_protocol", "demonstrator", "demo_pairs", "demos")
BASE = figure7_setting()  # suites/config/roles.toml: the Figure 7(a) setting, named like its task


def figure7_claims(claims: list) -> list:
    """The claims about the CartPole normal-reward setting alone (Figure 7(a))."""
    return [c for c in claims if c.settings == (BASE,)]


def is_plain(setting: dict, task) -> bool:
    """A normal-reward setting of CartPole or a variant of it: no sparse reward, noise or changed physics."""
    base = task.variant_of or task.name
    physics = setting.get("physics") or {}
    return (base == BASE and not setting.get("sparse_T") and not setting.get("noise")
            and physics == (setting.get("source_physics") or physics)
            and all(float(v) == 1.0 for v in physics.values()) and setting.get("obs_norm", "none") == "none")


def depends_on(method) -> tuple[str, ...]:
    """The fields of a condition a method's results can depend on."""
    out = ("episode_limit", "budget")
    if method.needs_demos:
        out += DEMO_FIELDS
    if method.needs_knowledge:
        out += ("thresholds",)
    if method.guide == "switch":
        out += ("switch_threshold",)
    return out


def arm_conditions(setting: dict, method, task) -> dict:
    """The condition one (setting, method) ran under; None for what the method does not depend on."""
    run_as = method
    if setting.get("switch_threshold") is not None and method.guide == "switch":
        run_as = dataclasses.replace(run_as, threshold=float(setting["switch_threshold"]))
    if setting.get("knowledge_thresholds") and method.needs_knowledge:
        run_as = dataclasses.replace(run_as, thresholds=setting["knowledge_thresholds"])
    eps = float(setting.get("expert_epsilon") or 0.0)
    values = {"episode_limit": int(task.max_episode_steps), "budget": int(setting["episodes"]),
              "demo_protocol": demo_protocol_of(setting, task),
              "demonstrator": (setting.get("expert") or task.expert) + (f" eps{eps:g}" if eps else ""),
              "demo_pairs": int(setting.get("demo_pairs") or task.demo_pairs),
              "demos": setting.get("demos") or "shared", "thresholds": run_as.thresholds,
              "switch_threshold": float(run_as.threshold)}
    used = depends_on(method)
    return {k: (v if k in used else None) for k, v in values.items()}


def arms(per_seed: pd.DataFrame, settings: list[dict], tasks: dict, methods: dict) -> pd.DataFrame:
    """One row per (setting, method, seed) of the run's plain CartPole settings, with its condition."""
    by_name = {s["name"]: s for s in settings}
    rows = []
    for (name, method), group in per_seed.groupby(["setting", "method"], sort=False):
        s = by_name.get(name)
        if s is None or method not in methods or s["task"] not in tasks or not is_plain(s, tasks[s["task"]]):
            continue
        # the budget the seeds ran (a run's --episodes overrides its settings'), from the records
        ran = dict(s, episodes=int(group["episodes"].max())) if group.get("episodes", pd.Series()).notna().any() else s
        rows.append(group.assign(task=s["task"], **arm_conditions(ran, methods[method], tasks[s["task"]])))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def _arm(table: pd.DataFrame, method: str, task: str, cell: dict) -> pd.DataFrame:
    sub = table[(table["method"] == method) & (table["task"] == task)]
    for k, v in cell.items():
        if v is not None and sub[k].notna().any():
            sub = sub[sub[k] == v]
    return sub.drop_duplicates("seed")  # one condition two settings share counts once


def _claim_on(claim, task: str, tasks: dict):
    """``claim`` as tested on ``task`` (a variant: margins rescaled, setting renamed ``task``)."""
    if task == BASE:
        return claim
    copies = with_variants([claim], [{"name": task, "task": task, "claims_as": BASE}], tasks)
    return copies[-1]


def verdicts(per_seed: pd.DataFrame, settings: list[dict], claims: list, tasks: dict, methods: dict,
             run: str = "") -> list[dict]:
    """Each Figure 7 claim tested alone in each condition of one run where all its arms ran."""
    table = arms(per_seed, settings, tasks, methods)
    if table.empty:
        return []
    out = []
    for claim in figure7_claims(claims):
        names = sorted({e.method for e in claim.elements()} | {e.baseline for e in claim.elements() if e.baseline})
        if not all(n in methods for n in names):
            continue
        used = tuple(f for f in FIELDS if any(f in depends_on(methods[n]) for n in names))
        sub = table[table["method"].isin(names)]
        for task in dict.fromkeys(sub["task"]):
            for values in sub[sub["task"] == task][list(used)].drop_duplicates().itertuples(index=False):
                cell = dict(zip(used, values))
                if any(v is None or v != v for v in cell.values()):
                    continue  # a row of the one method that does not depend on a field
                parts = [_arm(table, n, task, cell) for n in names]
                if any(len(p) < 2 for p in parts):
                    continue
                tested = _claim_on(claim, task, tasks)
                frame = pd.concat(parts, ignore_index=True).assign(setting=tested.settings[0])
                result = evaluate_claims(frame, [tested], n_boot=0)[0]
                main = result.main
                out.append({"claim": claim.id, "run": run, **{f: cell.get(f) for f in FIELDS},
                            "verdict": result.verdict,
                            "estimate": main.estimate if main is not None else math.nan,
                            "seeds": min(len(p) for p in parts)})
    return out


def defaults_of(tasks: dict, methods: dict, episodes: int) -> dict:
    """The defaults' condition: the task's own (episode limit, demonstrations), RLBNK-switch's
    (thresholds, Lambda), ``episodes`` (the main job's budget)."""
    return arm_conditions({"episodes": episodes, "demo_protocol": None}, methods["rlbnk_switch"], tasks[BASE])


WORDS = {"episode_limit": lambda v: f"{v}-step episodes", "budget": lambda v: f"{v} episodes",
             "demo_protocol": lambda v: f"{v} demonstrations", "demonstrator": lambda v: f"{v} demonstrator",
             "demo_pairs": lambda v: f"{v} pairs",
             "demos": lambda v: "a set per seed" if v == "per_seed" else "one set for all seeds",
             "thresholds": lambda v: "Table 2 thresholds" if v == "paper" else f"{v.upper()} thresholds",
             "switch_threshold": lambda v: f"Lambda {v:g}"}


def describe(row: dict) -> str:
    """Every field of a condition, in words."""
    return ", ".join(WORDS[f](row[f]) for f in FIELDS if row.get(f) is not None and row[f] == row[f])


def label(row: dict, defaults: dict) -> str:
    """A condition's name: what differs from the defaults ('defaults' where nothing does)."""
    parts = [WORDS[f](row[f]) for f in FIELDS if row.get(f) is not None and row[f] == row[f]
             and row[f] != defaults.get(f)]
    return ", ".join(parts) or "defaults"


SHORT = {"reproduced": "reproduced", "not reproduced": "NOT reproduced", "inconclusive": "inconclusive",
         "tied at the cap": "tied at the cap"}


def table(rows: list[dict], defaults: dict) -> pd.DataFrame:
    """Long form: claim, condition, verdict, estimate, seeds, run, ``against`` and ``changes``.

    A condition is held against the defaults at its own budget and episode limit where some run has
    them (a sensitivity cell at 300 episodes against the sensitivity suite's 300-episode defaults,
    so one factor's effect is not the budget's), else against the defaults; the defaults at another
    budget or limit are held against the defaults. ``changes``: the verdict differs there (NaN where
    that condition did not run the claim)."""
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    records = frame.to_dict("records")
    frame["condition"] = [label(r, defaults) for r in records]
    frame = frame.drop_duplicates(["claim", "condition"])  # the same condition in two runs: the first run's
    records = frame.to_dict("records")
    present = set(frame["condition"])

    def against(r: dict) -> str:
        own = label(dict(defaults, budget=r["budget"], episode_limit=r["episode_limit"]), defaults)
        return own if own in present and own != r["condition"] else "defaults"

    frame["against"] = [against(r) for r in records]
    verdict = frame.set_index(["claim", "condition"])["verdict"]
    frame["changes"] = [(r["verdict"] != verdict[(r["claim"], r["against"])])
                        if (r["claim"], r["against"]) in verdict.index and r["condition"] != "defaults" else math.nan
                        for r in frame.to_dict("records")]
    return frame[["claim", "condition", "verdict", "estimate", "seeds", "run", "against", "changes"]]


def markdown(frame: pd.DataFrame) -> str:
    """One row per condition, one column per claim: the verdict and its estimate; a change from the
    verdict of the condition it is held against (:func:`table`) is in bold."""
    if frame.empty:
        return "No run has a normal-reward CartPole setting with a claim's arms.\n"
    claims = list(dict.fromkeys(frame["claim"]))
    conditions = list(dict.fromkeys(["defaults", *frame["condition"]]))
    conditions = [c for c in conditions if c in set(frame["condition"])]
    cells = {(r["claim"], r["condition"]): r for r in frame.to_dict("records")}
    lines = ["| condition | held against | " + " | ".join(f"`{c.removeprefix('fig7-cartpole-')}`" for c in claims)
             + " |", "|---|---|" + "---|" * len(claims)]
    for cond in conditions:
        row = []
        for c in claims:
            r = cells.get((c, cond))
            if r is None:
                row.append("")
                continue
            text = SHORT.get(r["verdict"], r["verdict"])
            if r["estimate"] == r["estimate"]:
                text += f" ({r['estimate']:+.1f}, n={r['seeds']})"
            row.append(f"**{text}**" if r["changes"] in (True,) else text)  # NaN: no defaults to differ from
        ref = frame.loc[frame["condition"] == cond, "against"].iloc[0]
        lines.append(f"| {cond} | {'' if cond == 'defaults' else ref} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["verdicts", "defaults_of", "describe", "table", "markdown", "label", "arms", "arm_conditions",
           "figure7_claims", "is_plain"]
