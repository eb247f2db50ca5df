"""The paper's claims on settings that stand in for the paper's own (``claims_as`` in a suite file).

A setting with ``claims_as = "cartpole"`` (CartPole-v0, normalised inputs on FlappyBird, ...) gets a
copy of every claim whose settings all have such a stand-in in the run. The copy's id puts it in a
Holm family of its own (``fig7@cartpole_v0-...``), so the stand-ins never change the verdicts of the
paper's settings. On a task variant the returns are rescaled with the step limit (CartPole's return
is its length): margins scale, and a level at the base task's solved return becomes the variant's.
"""

from __future__ import annotations

import dataclasses

from suites.definition.claims import Claim


def stand_ins(settings: list[dict]) -> dict[str, list[dict]]:
    """claims_as -> the run's settings standing in for it, in run order."""
    out: dict[str, list[dict]] = {}
    for s in settings:
        if s.get("claims_as"):
            out.setdefault(s["claims_as"], []).append(s)
    return out


def _scale(task, tasks) -> float:
    base = tasks.get(task.variant_of) if task.variant_of else None
    if base is None or not task.kind.return_cap_is_step_limit:  # a return in steps (CartPole's) scales
        return 1.0
    return task.max_episode_steps / base.max_episode_steps


def with_variants(claims: list[Claim], settings: list[dict], tasks: dict) -> list[Claim]:
    """``claims`` plus their copies on the stand-in settings of ``settings`` (the manifest's suite
    settings: ``name``, ``task``, ``claims_as``)."""
    by_base = stand_ins(settings)
    out = list(claims)
    if not by_base:
        return out
    for claim in claims:
        if not all(s in by_base for s in claim.settings):
            continue
        for k in range(max(len(by_base[s]) for s in claim.settings)):
            mapped = [by_base[s][min(k, len(by_base[s]) - 1)] for s in claim.settings]
            task = tasks[mapped[0]["task"]]
            if any(m["task"] != task.name for m in mapped):
                continue  # one claim, one task: its margin is in that task's units
            scale = _scale(task, tasks)
            where = task.name if task.variant_of else "+".join(dict.fromkeys(m["name"] for m in mapped))
            family, _, rest = claim.id.partition("-")
            value = claim.value
            if value is not None and scale != 1.0:
                base = tasks[task.variant_of]
                value = task.solved_return if value == base.solved_return else value * scale
            out.append(dataclasses.replace(
                claim, id=f"{family}@{where}-{rest}", text=f"[{where}] {claim.text}",
                settings=tuple(m["name"] for m in mapped),
                margin=None if claim.margin is None or claim.kind == "spread" else claim.margin * scale, value=value,
                note=(claim.note + " " if claim.note else "") + (f"Margins and levels x {scale:g} (the step limit "
                                                                  f"{task.max_episode_steps})." if scale != 1.0 else "")))
    return out
