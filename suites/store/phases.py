"""The kinds of rows in a run's records, and the one place that tells them apart.

Per (setting, method, seed) a run stores (columns: ``suites.store.runs.COLUMNS``):

- training rows: ``phase == "train"``, one per learning episode (``after_episode`` 0);
- checkpoint rows: a learner's greedy evaluations, ``phase == "eval"`` in the training setting with
  ``after_episode`` >= 1 (the training episode they follow; ``episode`` 1..EVAL_EPISODES within it);
- fixed-policy rows: ``phase == "eval"`` in the training setting with ``after_episode == 0`` (the
  expert, behaviour cloning, the knowledge module: no training precedes them);
- noise rows: ``phase == "eval"`` in a noise setting ``<name>_phi<Phi>`` (a trained policy under
  observation noise, after the final training episode).

Every function takes the records of a run and a setting's name (or, for noise rows, the manifest's
setting) and returns only that setting's rows of the kind.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from suites.definition.registry import noise_names

if TYPE_CHECKING:  # annotations only: pandas is imported where frames are made
    import pandas as pd


def training_rows(records: pd.DataFrame, setting: str) -> pd.DataFrame:
    return records[(records["setting"] == setting) & (records["phase"] == "train")]


def is_checkpoint(evals: pd.DataFrame) -> pd.Series:
    """Which evaluation rows are a learner's greedy checkpoints (``after_episode`` >= 1); rows from
    before the column existed (absent, or NaN after concatenation with newer runs) are not."""
    if "after_episode" not in evals:
        import pandas as pd  # only here: the frames come from the caller, and the CLI starts without pandas

        return pd.Series(False, index=evals.index)
    return evals["after_episode"].fillna(0) >= 1


def checkpoint_rows(records: pd.DataFrame, setting: str) -> pd.DataFrame:
    evals = records[(records["setting"] == setting) & (records["phase"] == "eval")]
    return evals[is_checkpoint(evals)]


def fixed_policy_rows(records: pd.DataFrame, setting: str) -> pd.DataFrame:
    evals = records[(records["setting"] == setting) & (records["phase"] == "eval")]
    return evals[~is_checkpoint(evals)]


def noise_rows(records: pd.DataFrame, setting: dict) -> pd.DataFrame:
    """The evaluation rows of every noise level of a (manifest) setting; none when it has no noise."""
    return records[records["setting"].isin(noise_names(setting)) & (records["phase"] == "eval")]
