"""PLE FlappyBird as a headless, pure-Python/numpy Gymnasium environment.

Reproduces ``ple/games/flappybird/__init__.py`` of PyGame-Learning-Environment
exactly (state, reward, termination and RNG use), as specified in ``docs/ple-games.md``
section 3, including the velocity carried over between episodes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from suites.envs.ple._game import PLEGame
from suites.envs.ple._rect import fill_rect

__all__ = ["FlappyBird"]

# Sprite sizes in px, from PLE's PNG assets (spec 3.1).
_BIRD_W, _BIRD_H = 34, 24
_PIPE_W = 52

# Bird physics, px per frame (spec 3.1; scale = 30 / fps = 1).
_FLAP_POWER = 9
_GRAVITY = 1.0
_MAX_DROP_SPEED = 10.0
_PIPE_SPEED = 4.0

_SKY = (78, 192, 202)
_PIPE_COLOR = (84, 168, 46)
_GROUND_COLOR = (222, 216, 149)
_BIRD_COLOR = (250, 200, 40)


class FlappyBird(PLEGame):
    """PLE FlappyBird: flap to keep the bird between the pipes.

    Observation: ``getGameState()`` of PLE as a vector in the order ``STATE_KEYS``
    (px, y grows downward; velocities in px per frame, positive = falling):

    ====  =================================  =============================================
    idx   key                                meaning
    ====  =================================  =============================================
    0     ``player_y``                       bird y (the top edge in collision tests)
    1     ``player_vel``                     bird velocity, in [-16, 10]
    2     ``next_pipe_dist_to_player``       next pipe's right edge x minus bird x (57)
    3     ``next_pipe_top_y``                next gap's top y (int, in [25, 192])
    4     ``next_pipe_bottom_y``             next gap's bottom y (int, top + pipe_gap)
    5     ``next_next_pipe_dist_to_player``  the same for the pipe after it
    6     ``next_next_pipe_top_y``
    7     ``next_next_pipe_bottom_y``
    ====  =================================  =============================================

    "Next" is the nearest pipe whose right edge is still right of the bird's x.
    The vector is float64 by default (``dtype``) so every value is exact (e.g. the
    pipe distances 362.6, ...); ``info["state"]`` holds the same values as a dict.

    Actions (``Discrete(2)``), PLE's ``getActionSet()`` order: ``0`` = flap (K_w),
    ``1`` = no-op.

    Rewards are PLE's defaults (``reward_values`` overrides them): +1 when a pipe's
    left edge reaches the bird (``positive``), -5 (``loss``) on the terminal step,
    ``tick`` (0) per frame. The episode terminates on hitting a pipe, the ground or
    the ceiling (y <= 0); it is truncated after ``max_steps`` calls to ``step``
    (``truncated=True``, like gymnasium's ``TimeLimit``).

    PLE quirks kept (spec 3.2, 3.5): every episode starts with a pending flap, the
    bird's velocity carries over from the previous episode (``reset()`` without a
    seed), a flap on consecutive frames gives velocity 0, and collisions are tested
    before the move, so the terminal state can show the bird past the ground.

    Parity with PLE (fps 30, ``force_fps``, ``num_steps`` 1): ``reset(seed=s)`` gives the
    state of ``PLE(FlappyBird(), rng=s)`` right after construction (bird built with
    velocity 0; RNG: 1 ``rand``, 3 discarded pipe draws, then ``init()``: 3 colour
    choices and 3 pipe draws); each ``reset()`` without a seed is ``reset_game()``
    (3 colour choices, 3 pipe draws, velocity kept); ``step(i)`` is
    ``act(getActionSet()[i])``. The first reset without any seed seeds from OS
    entropy (PLE's own default would be ``rng=24``).

    Args:
        width, height: screen size in px (PLE default 288 x 512; PLE says gameplay
            is only consistent at the default).
        pipe_gap: gap height in px (PLE default 100).
        frame_skip: game frames per ``step``; the action is applied on each frame
            and the rewards are summed (PLE ``frame_skip``).
        reward_values: overrides of PLE's reward keys ``positive``, ``negative``,
            ``tick``, ``loss``, ``win`` (unknown keys raise ``KeyError``; FlappyBird
            does not use ``negative`` or ``win``).
        int_conversion: ``"trunc"`` (pygame <= 2.2, default) or ``"round"`` (half
            away from zero, pygame >= 2.3) for the collision rects.
        max_steps: step limit per episode (default 1000, about 27 pipes); ``None``
            disables it.
        render_mode: ``None`` or ``"rgb_array"`` (an (height, width, 3) uint8 frame).
        dtype: observation dtype, float64 (exact) by default.
    """

    STATE_KEYS = (
        "player_y",
        "player_vel",
        "next_pipe_dist_to_player",
        "next_pipe_top_y",
        "next_pipe_bottom_y",
        "next_next_pipe_dist_to_player",
        "next_next_pipe_top_y",
        "next_next_pipe_bottom_y",
    )
    ACTION_NAMES = ("flap", "noop")
    ACTION_FLAP = 0
    ACTION_NOOP = 1

    def __init__(
        self,
        width: int = 288,
        height: int = 512,
        pipe_gap: int = 100,
        frame_skip: int = 1,
        reward_values: Mapping[str, float] | None = None,
        int_conversion: str = "trunc",
        max_steps: int | None = 1000,
        render_mode: str | None = None,
        dtype: Any = np.float64,
    ) -> None:
        super().__init__(width, height, frame_skip, reward_values, int_conversion, max_steps, render_mode, dtype)
        self.pipe_gap = int(pipe_gap)

        w, h, gap = self.width, self.height, self.pipe_gap
        self.bird_x = int(0.2 * w)
        self.start_y = int(h / 2)
        #: Ground line y in px; the bird dies once its y (top edge) reaches
        #: ground_y - 24 (spec 3.1).
        self.ground_y = 0.79 * h
        self._death_y = self.ground_y - _BIRD_H
        # Inclusive range of gap_start (random_integers, spec 3.1).
        self.pipe_min = int(gap / 4)
        self.pipe_max = int(0.79 * h * 0.6 - gap / 2)
        self._pipe_start_x = (w + _PIPE_W + 0.0, w + _PIPE_W + 0.5 * w, w + _PIPE_W + w)
        self._pipe_recycle_x = w + _PIPE_W + 0.2 * w
        # Pipe rect: the whole column, centre (x, h/2), height h (spec 3.1).
        self._pipe_top = self._conv(h / 2) - h // 2
        # Bird rect left edge once the bird has been updated (0 before that).
        self._flying_bird_left = self.bird_x - _BIRD_W // 2

        self._flap_by_action = {self.ACTION_FLAP: True, self.ACTION_NOOP: False}
        self.action_space = gym.spaces.Discrete(2)
        # Bounds (px): the bird is stepped only while 0 < y < ground_y - 24 and moves
        # at most 16 px per frame, twice after the last check (spec 3.5).
        dist_max = 2.0 * w + _PIPE_W
        low = np.array(
            [-48.0, -16.0, 0.0, self.pipe_min, self.pipe_min + gap,
             0.0, self.pipe_min, self.pipe_min + gap],
            dtype=np.float64,
        )
        high = np.array(
            [self.ground_y, _MAX_DROP_SPEED, dist_max, self.pipe_max, self.pipe_max + gap,
             dist_max, self.pipe_max, self.pipe_max + gap],
            dtype=np.float64,
        )
        self.observation_space = gym.spaces.Box(
            low.astype(self._dtype), high.astype(self._dtype), dtype=self._dtype
        )

        # Bird.
        self._y: float = 0.0
        self._vel: float = 0.0
        self._flapped = False
        self._thrusting = False  # PLE's thrust_time != 0
        self._bird_top = 0
        self._bird_rect_left = 0
        # Pipes, in creation order: x (float, px), gap top y (int), rect centre x (int).
        self._pipe_x = [0.0, 0.0, 0.0]
        self._pipe_gap_y = [0, 0, 0]
        self._pipe_rx = [0, 0, 0]
        self._lead = 0  # index of the leftmost pipe; pipes stay in cyclic x order

    # ----------------------------------------------------------------- game logic
    def _draw_gap(self) -> int:
        # random_integers(min, max) == randint(min, max + 1), same RNG stream.
        return int(self._rng.randint(self.pipe_min, self.pipe_max + 1))

    def _construct(self) -> None:
        """What PLE's first ``init()`` does before the regular one: build the bird
        (velocity 0; its random start offset is overwritten but uses one ``rand``)
        and three pipes whose gaps are redrawn at once (spec 3.2)."""
        self._vel = 0.0
        self._rng.rand()
        for _ in range(3):
            self._draw_gap()

    def _init_game(self) -> None:
        """PLE ``FlappyBird.init()`` (spec 3.2). The velocity is *not* reset."""
        rng = self._rng
        # Background, bird colour and pipe colour choices: no effect on the state,
        # but they consume RNG (choice(seq) == randint(0, len(seq))).
        rng.randint(0, 2)
        rng.randint(0, 3)
        rng.randint(0, 2)
        self._y = self.start_y
        self._flapped = True  # every episode starts with a scheduled flap
        self._thrusting = False
        # The bird rect is (0, 0, 34, 24) until the first update; the pipes start
        # right of the screen, so it never collides.
        self._bird_top = 0
        self._bird_rect_left = 0
        for i in range(3):
            self._pipe_gap_y[i] = self._draw_gap()
            self._pipe_x[i] = self._pipe_start_x[i]
            self._pipe_rx[i] = self._conv(self._pipe_start_x[i])
        self._lead = 0
        self._score = 0.0
        self._lives = 1
        self._steps = 0

    def _state(self) -> dict[str, float]:
        xs, gaps = self._pipe_x, self._pipe_gap_y
        i = self._lead
        # Only the leftmost pipe can already be behind the bird (pipes >= 144 px apart).
        if not xs[i] + _PIPE_W / 2 > self.bird_x:
            i = (i + 1) % 3
        j = (i + 1) % 3
        return {
            "player_y": self._y,
            "player_vel": self._vel,
            "next_pipe_dist_to_player": xs[i] + _PIPE_W / 2 - self.bird_x,
            "next_pipe_top_y": gaps[i],
            "next_pipe_bottom_y": gaps[i] + self.pipe_gap,
            "next_next_pipe_dist_to_player": xs[j] + _PIPE_W / 2 - self.bird_x,
            "next_next_pipe_top_y": gaps[j],
            "next_next_pipe_bottom_y": gaps[j] + self.pipe_gap,
        }

    def _obs_from_state(self, state: dict[str, float]) -> np.ndarray:
        return np.array(tuple(state.values()), dtype=self._dtype)

    # ---------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. With ``seed``: a fresh ``RandomState(seed)`` and a fresh
        bird (velocity 0), like a new ``PLE(..., rng=seed)``; without: continue the
        RNG and keep the bird's velocity, like ``reset_game()``."""
        if self._seed(seed):
            self._construct()
        self._init_game()
        state = self._state()
        return self._obs_from_state(state), {"state": state}

    def step(self, action):
        flap = self._flap_by_action[action]  # KeyError for an invalid action
        conv = self._conv
        rewards = self.rewards
        bird_x = self.bird_x
        gap = self.pipe_gap
        xs, gaps, rxs = self._pipe_x, self._pipe_gap_y, self._pipe_rx
        y, vel = self._y, self._vel
        flapped, thrusting = self._flapped, self._thrusting
        bird_top, bird_left = self._bird_top, self._bird_rect_left
        lives, score = self._lives, self._score
        reward = 0.0
        for _ in range(self.frame_skip):
            if lives <= 0:
                break  # PLE's _oneStepAct returns 0 without stepping a finished game
            score_before = score
            # Spec 3.4, in this exact order; all tests use the position before the move.
            score += rewards["tick"]
            if flap and y > -2 * _BIRD_H:
                vel = 0.0
                flapped = True
            for i in (0, 1, 2):
                x = xs[i]
                if x - _PIPE_W / 2 - 20 <= bird_x < x + _PIPE_W / 2:  # in_pipe
                    # Every pipe h overlapping the bird rect is tested against the
                    # gap of h, gated by the in_pipe test of pipe i (spec 3.4).
                    for h in (0, 1, 2):
                        pl = rxs[h] - _PIPE_W // 2
                        pt = self._pipe_top
                        if (
                            pl < bird_left + _BIRD_W
                            and bird_left < pl + _PIPE_W
                            and pt < bird_top + _BIRD_H
                            and bird_top < pt + self.height
                        ):
                            if y - _BIRD_H / 2 + 12 <= gaps[h]:
                                lives -= 1
                            if y + _BIRD_H > gaps[h] + gap:
                                lives -= 1
                # A point when the pipe's left edge reaches the bird (spec 3.5).
                if x - _PIPE_W / 2 <= bird_x < x - _PIPE_W / 2 + _PIPE_SPEED:
                    score += rewards["positive"]
                if x < -_PIPE_W:
                    gaps[i] = int(self._rng.randint(self.pipe_min, self.pipe_max + 1))
                    xs[i] = self._pipe_recycle_x
                    self._lead = (i + 1) % 3
            if y >= self._death_y:
                lives -= 1
            if y <= 0:
                lives -= 1
            # Bird update: no gravity on the thrust frame's successor (spec 3.4 step 5;
            # at 30 fps PLE's thrust_time is either 0 or one frame).
            if vel < _MAX_DROP_SPEED and not thrusting:
                vel += _GRAVITY
            if flapped and not thrusting:
                thrusting = True
                vel -= _FLAP_POWER
            else:
                thrusting = False
                flapped = False
            y += vel
            bird_top = conv(y) - _BIRD_H // 2
            bird_left = self._flying_bird_left
            for i in (0, 1, 2):
                x = xs[i] - _PIPE_SPEED
                xs[i] = x
                rxs[i] = conv(x)
            if lives <= 0:
                score += rewards["loss"]  # once, however far lives fell
            reward += score - score_before  # PLE: change of the accumulated score
        self._y, self._vel = y, vel
        self._flapped, self._thrusting = flapped, thrusting
        self._bird_top, self._bird_rect_left = bird_top, bird_left
        self._lives, self._score = lives, score
        truncated = self._count_step()
        state = self._state()
        obs = np.array(tuple(state.values()), dtype=self._dtype)
        return obs, reward, lives <= 0, truncated, {"state": state}

    @property
    def lives(self) -> int:
        """Lives left (PLE starts each episode with 1; it can go negative)."""
        return self._lives

    def _draw(self) -> np.ndarray:
        """Pipes, ground and the bird drawn at their collision geometry (not PLE's sprites)."""
        h, w = self.height, self.width
        frame = np.empty((h, w, 3), dtype=np.uint8)
        frame[:] = _SKY
        for rx, top in zip(self._pipe_rx, self._pipe_gap_y):
            left = rx - _PIPE_W // 2
            fill_rect(frame, left, 0, _PIPE_W, top, _PIPE_COLOR)
            bottom = top + self.pipe_gap
            fill_rect(frame, left, bottom, _PIPE_W, h - bottom, _PIPE_COLOR)
        ground = int(self.ground_y)
        fill_rect(frame, 0, ground, w, h - ground, _GROUND_COLOR)
        fill_rect(
            frame,
            self.bird_x - _BIRD_W // 2,
            self._conv(self._y) - _BIRD_H // 2,
            _BIRD_W,
            _BIRD_H,
            _BIRD_COLOR,
        )
        return frame
