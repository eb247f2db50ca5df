"""State abstraction: Negative/Small/Positive concepts (paper eq. 12) and the NIW search (eq. 13-16).

A continuous feature s_i becomes a concept with threshold delta_i:

    Small     if |s_i| <  delta_i
    Positive  if  s_i >= delta_i
    Negative  if  s_i <= -delta_i

(checked in that order, so with delta = 0 a zero value is Positive: "sign only").

NIW scores how much knowing a feature's concept moves the action distribution:

    NIW = (1/u) * sum_i eta_i * W(P(Y), P(Y | X = x_i))

u = 3 concepts, eta_i = share of samples with concept x_i, W = 1-D Wasserstein distance over the
action labels in their physical order. An empty concept contributes 0. The delta with the largest
NIW on a grid is chosen (first one on ties).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NEGATIVE, SMALL, POSITIVE = 0, 1, 2
CONCEPTS = ("Negative", "Small", "Positive")
N_CONCEPTS = len(CONCEPTS)


def discretize(values: np.ndarray, delta) -> np.ndarray:
    """Concept codes (0 Negative, 1 Small, 2 Positive) of ``values`` for threshold ``delta`` (a number,
    or one per column of ``values``)."""
    values = np.asarray(values, dtype=np.float64)
    return np.where(values >= delta, POSITIVE, np.where(values > -delta, SMALL, NEGATIVE)).astype(np.int64)


def niw(feature: np.ndarray, actions: np.ndarray, delta: float, n_actions: int) -> float:
    """NIW score (eq. 13) of one feature discretised with ``delta`` against the actions.

    ``actions`` are integer labels 0..n_actions-1 whose numeric order is the physical order
    (the Wasserstein distance depends on it when there are more than two actions).
    """
    from scipy.stats import wasserstein_distance  # here: scipy.stats takes seconds to import

    actions = np.asarray(actions, dtype=np.int64)
    if len(actions) == 0:
        raise ValueError("NIW needs at least one sample")
    codes = discretize(feature, delta)
    labels = np.arange(n_actions)
    p_y = np.bincount(actions, minlength=n_actions) / len(actions)
    total = 0.0
    for concept in range(N_CONCEPTS):
        mask = codes == concept
        n = int(mask.sum())
        if n == 0:
            continue
        p_y_given_x = np.bincount(actions[mask], minlength=n_actions) / n
        eta = n / len(actions)
        total += eta * wasserstein_distance(labels, labels, p_y, p_y_given_x)
    return total / N_CONCEPTS


@dataclass(frozen=True)
class NIWRow:
    """NIW scores of one feature over its grid of thresholds."""

    feature: str
    label: str
    deltas: tuple[float, ...]
    scores: tuple[float, ...]

    @property
    def best_index(self) -> int:
        return int(np.argmax(self.scores))

    @property
    def best_delta(self) -> float:
        return self.deltas[self.best_index]


@dataclass(frozen=True)
class NIWTable:
    """The result of a NIW grid search, one row per feature (the shape of the paper's Tables 2-4)."""

    rows: tuple[NIWRow, ...]

    @property
    def thresholds(self) -> dict[str, float]:
        return {row.feature: row.best_delta for row in self.rows}

    def to_text(self, digits: int = 3) -> str:
        """Plain-text version for the terminal; the chosen threshold is marked with ``*``."""
        lines = []
        for row in self.rows:
            cells = [f"{d:>8g}" for d in row.deltas]
            scores = [f"{s:>7.{digits}f}" + ("*" if i == row.best_index else " ") for i, s in enumerate(row.scores)]
            lines.append(f"{row.label:<24} delta " + " ".join(cells))
            lines.append(f"{'':<24} NIW   " + " ".join(scores))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "rows": [
                {"feature": r.feature, "label": r.label, "deltas": list(r.deltas), "scores": list(r.scores)}
                for r in self.rows
            ]
        }

    @classmethod
    def from_dict(cls, data: dict) -> "NIWTable":
        return cls(
            tuple(
                NIWRow(r["feature"], r["label"], tuple(r["deltas"]), tuple(r["scores"])) for r in data["rows"]
            )
        )


def niw_search(
    features: np.ndarray,
    actions: np.ndarray,
    grids: dict[str, list[float]],
    names: list[str],
    n_actions: int,
    labels: dict[str, str] | None = None,
) -> NIWTable:
    """Grid search per feature: ``features`` is (N, k) with column j named ``names[j]``."""
    features = np.asarray(features, dtype=np.float64)
    labels = labels or {}
    rows = []
    for j, name in enumerate(names):
        deltas = tuple(float(d) for d in grids[name])
        scores = tuple(niw(features[:, j], actions, d, n_actions) for d in deltas)
        rows.append(NIWRow(name, labels.get(name, name), deltas, scores))
    return NIWTable(tuple(rows))


@dataclass
class Abstraction:
    """Maps an observation to its abstract state: features -> concepts -> one index in [0, 3^k).

    Features are a linear map of the observation, ``features = projection @ obs + offset``
    (identity for CartPole; differences of positions for the PLE games). The index is row-major
    over the features in order, so ``table.reshape(3, ..., 3, A)`` is indexed by concept codes.
    """

    names: list[str]
    thresholds: list[float]
    projection: np.ndarray | None = None  # (k, obs_dim); None = identity
    offset: np.ndarray | None = None  # (k,)
    _weights: list[int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if len(self.names) != len(self.thresholds):
            raise ValueError("one threshold per feature is needed")
        k = len(self.names)
        self.thresholds = [float(t) for t in self.thresholds]
        self._weights = [N_CONCEPTS ** (k - 1 - i) for i in range(k)]
        if self.projection is not None:
            self.projection = np.asarray(self.projection, dtype=np.float64)
            self.offset = np.zeros(k) if self.offset is None else np.asarray(self.offset, dtype=np.float64)

    @property
    def n_states(self) -> int:
        return N_CONCEPTS ** len(self.names)

    def features(self, obs: np.ndarray) -> np.ndarray:
        """Feature values of one observation (d,) or a batch (N, d)."""
        obs = np.asarray(obs, dtype=np.float64)
        if self.projection is None:
            return obs
        return obs @ self.projection.T + self.offset

    def index(self, obs: np.ndarray) -> int:
        """Abstract-state index of one observation; the hot path, so plain Python on floats."""
        values = (self.projection @ obs + self.offset).tolist() if self.projection is not None else obs.tolist()
        idx = 0
        for v, d, w in zip(values, self.thresholds, self._weights):
            if v >= d:
                idx += POSITIVE * w
            elif v > -d:
                idx += SMALL * w
        return idx

    def codes(self, obs: np.ndarray) -> np.ndarray:
        """Concept codes, (N, k) for a batch of observations (N, d)."""
        # every feature in one pass (delta broadcast along the rows): a learner asks at every step
        return discretize(np.atleast_2d(self.features(obs)), np.asarray(self.thresholds))

    def indices(self, obs: np.ndarray) -> np.ndarray:
        """Abstract-state indices of a batch of observations (N, d) -> (N,)."""
        return self.codes(obs) @ np.asarray(self._weights, dtype=np.int64)

    def decode(self, index: int) -> tuple[int, ...]:
        """Concept codes of an abstract-state index."""
        return tuple(int(c) for c in np.unravel_index(index, (N_CONCEPTS,) * len(self.names)))

    def to_dict(self) -> dict:
        return {
            "names": list(self.names),
            "thresholds": list(self.thresholds),
            "projection": None if self.projection is None else self.projection.tolist(),
            "offset": None if self.offset is None else self.offset.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Abstraction":
        return cls(data["names"], data["thresholds"], data.get("projection"), data.get("offset"))
