"""The per-seed table claims are tested on: one row per (setting, method, seed) of a run.

Learners contribute their training-curve metrics (:func:`suites.analysis.metrics.per_seed_metrics`)
and their greedy checkpoints (``final_eval``: the one after the last training episode;
``eval_after_200``: the one after episode 200, the paper's "within 200 episodes"); fixed policies
their evaluation mean (``eval_return``, also under the names of the other metrics); noise settings
one row per Phi (setting ``<name>_phi<Phi>``) with the trained policy's ``eval_return``. The report
and the adaptive runner build it with this one function, so they test the same numbers.
"""

from __future__ import annotations

import pandas as pd

from suites.analysis.metrics import per_seed_evals, per_seed_metrics
from suites.definition.protocol import SOLVED_WITHIN
from suites.store.phases import checkpoint_rows, fixed_policy_rows, noise_rows, training_rows


def checkpoint_metric(checkpoints: pd.DataFrame, after: int, name: str) -> pd.DataFrame:
    """Per (method, seed): the mean greedy return of the checkpoint that follows training episode ``after``."""
    at = checkpoints[checkpoints["after_episode"] == after]
    return at.groupby(["method", "seed"], sort=True)["true_return"].mean().rename(name).reset_index()


def per_seed_table(records: pd.DataFrame, settings: list[dict], solved: dict[str, float],
                   caps: dict[str, float | None] | None = None) -> pd.DataFrame:
    """``settings``: the manifest's suite settings (``name``, ``task``, ``noise``, ...); ``solved``:
    the solved return per task name; ``caps``: the largest return per task name (None: no ceiling),
    the ``return_cap`` column the claims read to tell a tie at the cap."""
    parts = []
    for setting in settings:
        start = len(parts)
        name = setting["name"]
        checkpoints = checkpoint_rows(records, name)
        learners = per_seed_metrics(training_rows(records, name), solved[setting["task"]], checkpoints)
        if not learners.empty:
            extra = checkpoint_metric(checkpoints, SOLVED_WITHIN, "eval_after_200")
            learners = learners.merge(extra, on=["method", "seed"], how="left") if not extra.empty else \
                learners.assign(eval_after_200=float("nan"))
            learners.insert(0, "setting", name)
        parts += [learners, per_seed_evals(fixed_policy_rows(records, name))]
        if setting.get("noise"):
            parts.append(per_seed_evals(noise_rows(records, setting)))
        cap = (caps or {}).get(setting["task"])
        parts[start:] = [p.assign(return_cap=float("nan") if cap is None else float(cap)) for p in parts[start:]]
    parts = [p for p in parts if not p.empty]
    if not parts:
        return pd.DataFrame(columns=["setting", "method", "seed"])
    return pd.concat(parts, ignore_index=True)
