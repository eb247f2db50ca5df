"""A fixed observation scaling every learner can take: each coordinate from a range [low, high] to [-1, 1].

The PLE games observe in pixels (tens to hundreds), far outside the range a 2x64 Tanh network starts
in; the paper says nothing about input scaling, so it is an option, off by default. The ranges are
the task's documented ones, given by the caller: no running statistics, no state, no seed.

    x' = 2 (x - low) / (high - low) - 1, in float32 (low, high and x cast to float32 first).
"""

from __future__ import annotations

import numpy as np


class ObsScale:
    """x -> 2 (x - low) / (high - low) - 1 per coordinate, on (d,), (N, d) or (S, N, d) arrays."""

    def __init__(self, low, high):
        try:
            shown = (np.array(low, dtype=np.float64), np.array(high, dtype=np.float64))  # for the messages
            with np.errstate(over="ignore"):  # a bound beyond float32 becomes inf, rejected below
                low32, high32 = np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"ObsScale: low and high must be numbers ({exc})") from None
        if low32.ndim != 1 or high32.ndim != 1:
            raise ValueError(f"ObsScale: low and high must be 1-D, got shapes {low32.shape} and {high32.shape}")
        if len(low32) != len(high32) or len(low32) == 0:
            raise ValueError(f"ObsScale: low and high need the same non-zero length, got {len(low32)} and "
                             f"{len(high32)}")
        # checked in float32, where the arithmetic happens: a bound that overflows, two bounds that round
        # to the same float32 or a span that overflows would give inf, nan or a division by zero
        with np.errstate(over="ignore", invalid="ignore"):
            span = high32 - low32
        for j, (lo, hi) in enumerate(zip(*shown)):
            if not (np.isfinite(low32[j]) and np.isfinite(high32[j])):
                raise ValueError(f"ObsScale: index {j}: low = {lo} and high = {hi} must be finite (in float32)")
            if not high32[j] > low32[j]:
                raise ValueError(f"ObsScale: index {j}: high = {hi} must be greater than low = {lo} (in float32)")
            if not np.isfinite(span[j]):
                raise ValueError(f"ObsScale: index {j}: high - low = {hi - lo} overflows float32")
        self._low, self._high, self._span = low32, high32, span
        for a in (self._low, self._high, self._span):
            a.flags.writeable = False  # shared by every call (and exposed as low, high)

    @property
    def dim(self) -> int:
        return len(self._low)

    @property
    def low(self) -> np.ndarray:
        return self._low

    @property
    def high(self) -> np.ndarray:
        return self._high

    def __call__(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim == 0 or x.shape[-1] != self.dim:
            raise ValueError(f"ObsScale of dimension {self.dim} got observations of shape {x.shape}")
        # written as the formula (not a precomputed 2 / span): low, the midpoint and high map to -1, 0, 1 exactly
        out = x - self._low
        out *= np.float32(2.0)
        out /= self._span
        out -= np.float32(1.0)
        return out

    def to_dict(self) -> dict:
        """{"low": [...], "high": [...]} as Python floats (each float32 bound exactly)."""
        return {"low": [float(v) for v in self._low], "high": [float(v) for v in self._high]}

    @classmethod
    def from_dict(cls, data: dict) -> "ObsScale":
        return cls(data["low"], data["high"])

    def __eq__(self, other) -> bool:
        if not isinstance(other, ObsScale):
            return NotImplemented
        return np.array_equal(self._low, other._low) and np.array_equal(self._high, other._high)

    def __repr__(self) -> str:
        return f"ObsScale(low={self._low.tolist()}, high={self._high.tolist()})"
