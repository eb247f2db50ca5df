"""The knowledge module K(s) -> p (paper sections 3.2, 4.1.2, 4.2; eq. 6-11 and 17).

A discrete Bayesian network with the structure of the paper's Figure 2 (every concept node is a
parent of the action node) is fitted on the abstracted demonstrations with pgmpy, by maximum
likelihood (eq. 9, the paper's text: unseen parent combinations are uniform) or with a BDeu prior
(equivalent sample size 5, the authors' code). Because every state node is a parent of the action,
the exact posterior P(a | concepts) that variable elimination returns is one column of the action's
CPD; the module compiles that CPD into a (3^k, |A|) table once, so K(s) is one index computation and
one row lookup instead of a pgmpy query per step.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlbnk.abstraction import CONCEPTS, N_CONCEPTS, Abstraction, discretize

ACTION_NODE = "action"
ESTIMATORS = ("mle", "bdeu")
FORMAT_VERSION = 1


def build_network(abstraction: Abstraction, codes: np.ndarray, actions: np.ndarray, n_actions: int,
                  estimator: str = "mle", equivalent_sample_size: float = 5.0):
    """Fit the pgmpy network of Figure 2 on concept codes (N, k) and actions (N,)."""
    import pandas as pd  # pgmpy pulls in heavy packages: imported only when fitting
    from pgmpy.models import DiscreteBayesianNetwork
    from pgmpy.parameter_estimator import DiscreteBayesianEstimator, DiscreteMLE

    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; allowed: {', '.join(ESTIMATORS)}")
    names = abstraction.names
    if ACTION_NODE in names:
        raise ValueError(f"a feature may not be called {ACTION_NODE!r}")
    data = pd.DataFrame({name: codes[:, j].astype(int) for j, name in enumerate(names)})
    data[ACTION_NODE] = np.asarray(actions, dtype=int)
    # Listing every state keeps concepts that never occur in the demonstrations in the tables.
    state_names = {name: list(range(N_CONCEPTS)) for name in names}
    state_names[ACTION_NODE] = list(range(n_actions))
    model = DiscreteBayesianNetwork([(name, ACTION_NODE) for name in names])
    if estimator == "mle":
        model.fit(data, estimator=DiscreteMLE(state_names=state_names))
    else:
        model.fit(
            data,
            estimator=DiscreteBayesianEstimator(
                prior_type="BDeu", equivalent_sample_size=equivalent_sample_size, state_names=state_names
            ),
        )
    return model


def compile_table(model, names: list[str], n_actions: int) -> np.ndarray:
    """The action CPD as a (3^k, |A|) table indexed like :meth:`Abstraction.index`."""
    cpd = model.get_cpds(ACTION_NODE)
    parents = list(cpd.variables[1:])  # pgmpy sorts parents by name
    values = np.asarray(cpd.values, dtype=np.float64)  # (|A|, |S_p1|, ..., |S_pk|)
    order = [parents.index(name) + 1 for name in names]
    table = np.transpose(values, order + [0])  # (3, ..., 3, |A|) in our feature order
    return table.reshape(N_CONCEPTS ** len(names), n_actions)


@dataclass
class KnowledgeModule:
    """Compiled knowledge: P(action | abstract state) for every abstract state.

    ``table[i]`` is the decision-confidence vector p for abstract state i; ``counts[i]`` is how many
    demonstration pairs fell in state i (0 means the row is the estimator's prior, e.g. uniform).
    """

    abstraction: Abstraction
    table: np.ndarray  # (3^k, |A|), rows sum to 1
    counts: np.ndarray  # (3^k,)
    estimator: str = "mle"
    action_names: tuple[str, ...] = ()

    @classmethod
    def fit(cls, abstraction: Abstraction, obs: np.ndarray, actions: np.ndarray, n_actions: int,
            estimator: str = "mle", equivalent_sample_size: float = 5.0,
            action_names: tuple[str, ...] = ()) -> "KnowledgeModule":
        """Algorithm 1: abstract the demonstrations (N, d) and fit the network on them."""
        codes = abstraction.codes(obs)
        model = build_network(abstraction, codes, actions, n_actions, estimator, equivalent_sample_size)
        table = compile_table(model, abstraction.names, n_actions)
        counts = np.bincount(abstraction.indices(obs), minlength=abstraction.n_states)
        module = cls(abstraction, table, counts, estimator, tuple(action_names) or tuple(map(str, range(n_actions))))
        module.network = model  # kept (not saved) so callers can cross-check against pgmpy inference
        return module

    @property
    def n_actions(self) -> int:
        return self.table.shape[1]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """p = K(s) for one observation (d,): a row of the table (do not modify it)."""
        return self.table[self.abstraction.index(obs)]

    def batch(self, obs: np.ndarray) -> np.ndarray:
        """p for a batch of observations (N, d) -> (N, |A|)."""
        return self.table[self.abstraction.indices(obs)]

    def for_seed(self, i: int) -> "KnowledgeModule":
        """The module seed i of a block uses: this one (every seed shares it)."""
        return self

    def coverage(self, obs: np.ndarray, threshold: float) -> float:
        """Share of the observations (N, d) where max(p) > threshold (where RLBNK-switch lets K act)."""
        return float((self.batch(obs).max(axis=1) > threshold).mean())

    def explain(self, only_seen: bool = True) -> list[dict]:
        """The CPT as readable rows: concept of each feature, demonstration count, P(action).

        Sorted by count, most frequent first.
        """
        rows = []
        for i in np.argsort(-self.counts, kind="stable"):
            if only_seen and self.counts[i] == 0:
                continue
            codes = self.abstraction.decode(int(i))
            row = {name: CONCEPTS[c] for name, c in zip(self.abstraction.names, codes)}
            row["count"] = int(self.counts[i])
            for a, name in enumerate(self.action_names):
                row[f"P({name})"] = float(self.table[i, a])
            rows.append(row)
        return rows

    def to_dict(self) -> dict:
        return {
            "format_version": FORMAT_VERSION,
            "abstraction": self.abstraction.to_dict(),
            "table": self.table.tolist(),
            "counts": self.counts.tolist(),
            "estimator": self.estimator,
            "action_names": list(self.action_names),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "KnowledgeModule":
        if data.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"unsupported knowledge-module format {data.get('format_version')!r}")
        return cls(
            Abstraction.from_dict(data["abstraction"]),
            np.asarray(data["table"], dtype=np.float64),
            np.asarray(data["counts"], dtype=np.int64),
            data["estimator"],
            tuple(data["action_names"]),
        )

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> "KnowledgeModule":
        return cls.from_dict(json.loads(Path(path).read_text()))


class SeedKnowledge:
    """One knowledge module per seed of a block (``demos = "per_seed"``: each seed abstracted and fitted
    its own demonstrations), read like one module on batches with one row per seed: row i of
    ``batch(obs)`` is ``modules[i].batch(obs[i:i+1])``, bit for bit (the same comparisons and table
    rows, all rows in one pass). ``for_seed(i)`` is seed i's own module, for any other batch (its
    greedy evaluations)."""

    def __init__(self, modules: list[KnowledgeModule]):
        if not modules:
            raise ValueError("SeedKnowledge needs at least one module")
        first = modules[0].abstraction
        for m in modules:
            ab = m.abstraction
            same_map = (ab.projection is None) == (first.projection is None) and (
                ab.projection is None or (np.array_equal(ab.projection, first.projection)
                                          and np.array_equal(ab.offset, first.offset)))
            if ab.names != first.names or not same_map or m.n_actions != modules[0].n_actions:
                raise ValueError("the seeds' knowledge modules must abstract the same features of one task")
        self.modules = list(modules)
        self._thresholds = np.array([m.abstraction.thresholds for m in modules], dtype=np.float64)  # (S, k)
        self._weights = np.asarray(first._weights, dtype=np.int64)
        self._tables = np.stack([m.table for m in modules])  # (S, 3^k, |A|)
        self._rows = np.arange(len(modules))

    @property
    def n_actions(self) -> int:
        return self.modules[0].n_actions

    def for_seed(self, i: int) -> KnowledgeModule:
        return self.modules[i]

    def batch(self, obs: np.ndarray) -> np.ndarray:
        """p for one observation per seed, (S, d) -> (S, |A|)."""
        obs = np.asarray(obs)
        if len(obs) != len(self.modules):
            raise ValueError(f"{len(obs)} observations for {len(self.modules)} seeds' modules (one row per seed)")
        feats = np.atleast_2d(self.modules[0].abstraction.features(obs))
        return self._tables[self._rows, discretize(feats, self._thresholds) @ self._weights]
