"""What the two PLE games share: the constructor's options, PLE's rewards and seeding, the step limit,
and the lives / score / state accessors. Each game keeps its own step loop, in its own file.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from suites.envs.ple._rect import get_int_conversion, make_rewards

FPS = 30  # PLE's FlappyBird only allows 30; Catcher runs at the same rate (docs/ple-games.md section 1)


class PLEGame(gym.Env):
    """A PLE game as a Gymnasium environment; subclasses define ``_state``, ``_draw`` and the game."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}
    STATE_KEYS: tuple[str, ...] = ()

    def __init__(self, width: int, height: int, frame_skip: int, reward_values: Mapping[str, float] | None,
                 int_conversion: str, max_steps: int | None, render_mode: str | None, dtype: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unsupported render_mode {render_mode!r}")
        if frame_skip < 1:
            raise ValueError("frame_skip must be >= 1")
        if max_steps is not None and max_steps < 1:
            raise ValueError("max_steps must be >= 1 or None")
        self.width = int(width)
        self.height = int(height)
        self.frame_skip = int(frame_skip)
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.int_conversion = int_conversion
        self.rewards = make_rewards(reward_values)
        self._conv = get_int_conversion(int_conversion)
        self._dtype = np.dtype(dtype)
        self._rng: np.random.RandomState | None = None
        self._lives = 0
        self._score = 0.0
        self._steps = 0

    def _seed(self, seed: int | None) -> bool:
        """PLE's seeding: a seed (or the first reset) makes a fresh ``RandomState``, like a new
        ``PLE(..., rng=seed)``; a reset without one continues it, like ``reset_game()``.
        Returns whether the RandomState is new."""
        super().reset(seed=seed)
        if seed is not None or self._rng is None:
            self._rng = np.random.RandomState(seed)
            return True
        return False

    def _count_step(self) -> bool:
        """One more ``step`` call; True once ``max_steps`` is reached (truncated, like ``TimeLimit``)."""
        self._steps += 1
        return self.max_steps is not None and self._steps >= self.max_steps

    def _state(self) -> dict[str, float]:
        raise NotImplementedError

    def _draw(self) -> np.ndarray:
        raise NotImplementedError

    @property
    def lives(self) -> int:
        """Lives left in the current episode."""
        return self._lives

    @property
    def score(self) -> float:
        """PLE's accumulated score (sum of the episode's rewards)."""
        return self._score

    def get_state(self) -> dict[str, float]:
        """PLE ``getGameState()`` of the current frame."""
        return self._state()

    def frame(self) -> np.ndarray:
        """The current (height, width, 3) uint8 frame, drawn from the game state whatever the
        ``render_mode`` (``python -m suites watch`` draws the suite's own environments)."""
        return self._draw()

    def render(self):
        """An (height, width, 3) uint8 frame in ``rgb_array`` mode (else None)."""
        if self.render_mode != "rgb_array":
            return None
        return self.frame()
