"""Helpers shared by the PLE games: pygame-``Rect`` integer conversion, PLE's
default rewards and numpy drawing (the game base class is in ``_game.py``).

Positions that PLE keeps in a ``pygame.Rect`` are integers; how a float becomes
an int depends on the pygame version (spec ``docs/ple-games.md`` section 0):

* ``"trunc"`` (default): truncation toward zero, as in pygame <= 2.2, pygame 1.9.x
  and pygame-ce (the behaviour PLE was written against).
* ``"round"``: round half away from zero, as in pygame >= 2.3.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

__all__ = [
    "DEFAULT_REWARDS",
    "INT_CONVERSIONS",
    "fill_rect",
    "get_int_conversion",
    "make_rewards",
    "round_half_away",
]


def round_half_away(value: float) -> int:
    """Round to the nearest int, ties away from zero (C ``round``): 25.5 -> 26, -0.5 -> -1.

    Exact for every float: ``value - int(value)`` is computed without rounding error,
    unlike ``floor(value + 0.5)``, which is wrong for 0.49999999999999994.
    """
    whole = int(value)
    frac = value - whole
    if frac >= 0.5:
        return whole + 1
    if frac <= -0.5:
        return whole - 1
    return whole


#: Name -> float-to-int function, for the ``int_conversion`` constructor option.
INT_CONVERSIONS: dict[str, Callable[[float], int]] = {
    "trunc": int,
    "round": round_half_away,
}


def get_int_conversion(mode: str) -> Callable[[float], int]:
    """Return the float-to-int function for ``mode`` ("trunc" or "round")."""
    try:
        return INT_CONVERSIONS[mode]
    except KeyError:
        raise ValueError(
            f"int_conversion must be one of {sorted(INT_CONVERSIONS)}, got {mode!r}"
        ) from None


#: PLE's default reward values (``pygamewrapper.py``; spec section 1). A game's
#: per-step reward is the change of its accumulated score, built from these terms.
DEFAULT_REWARDS: dict[str, float] = {
    "positive": 1.0,
    "negative": -1.0,
    "tick": 0.0,
    "loss": -5.0,
    "win": 5.0,
}


def make_rewards(overrides: Mapping[str, float] | None) -> dict[str, float]:
    """PLE's default rewards with ``overrides`` applied.

    PLE silently ignores unknown keys; here an unknown key raises ``KeyError`` so
    that a typo cannot pass unnoticed.
    """
    rewards = dict(DEFAULT_REWARDS)
    for key, value in (overrides or {}).items():
        if key not in rewards:
            raise KeyError(
                f"unknown reward key {key!r}; PLE's keys are {sorted(DEFAULT_REWARDS)}"
            )
        rewards[key] = float(value)
    return rewards


def fill_rect(
    frame: np.ndarray, left: int, top: int, width: int, height: int, color
) -> None:
    """Fill the pixel rectangle [left, left+width) x [top, top+height), clipped to ``frame``."""
    frame_h, frame_w = frame.shape[:2]
    x0, x1 = max(left, 0), min(left + width, frame_w)
    y0, y1 = max(top, 0), min(top + height, frame_h)
    if x0 < x1 and y0 < y1:
        frame[y0:y1, x0:x1] = color
