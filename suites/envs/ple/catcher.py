"""PLE Catcher as a headless, pure-Python/numpy Gymnasium environment.

Reproduces ``ple/games/catcher.py`` of PyGame-Learning-Environment exactly (state,
reward, termination and RNG use), as specified in ``docs/ple-games.md`` section 2.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from suites.envs.ple._game import FPS, PLEGame
from suites.envs.ple._rect import fill_rect

__all__ = ["Catcher"]

#: Frame duration in ms: PLE's ``force_fps`` tick is exactly 1000.0 / fps (spec section 0).
_DT_MS = 1000.0 / FPS

_BACKGROUND = (0, 0, 0)
_PADDLE_COLOR = (255, 255, 255)
_FRUIT_COLOR = (255, 120, 120)


class Catcher(PLEGame):
    """PLE Catcher: move a paddle along the bottom of the screen to catch falling fruit.

    Observation: ``getGameState()`` of PLE as a vector in the order ``STATE_KEYS``:

    ====  ==============  ==========================================================
    idx   key             meaning (units)
    ====  ==============  ==========================================================
    0     ``player_x``    paddle centre x (int-valued, px), in [0, width - paddle_w]
    1     ``player_vel``  paddle velocity (px per frame, positive = right)
    2     ``fruit_x``     fruit centre x (int-valued, px)
    3     ``fruit_y``     fruit centre y (int-valued, px, y grows downward;
                          negative while above the screen)
    ====  ==============  ==========================================================

    The vector is float64 by default (``dtype``) so every value is exact;
    ``info["state"]`` holds the same values as a dict, with Python ints for the
    int-valued keys, exactly as PLE returns them.

    Actions (``Discrete(3)``), in PLE's ``getActionSet()`` order, which is **not**
    the physical order: ``0`` = left (K_a), ``1`` = right (K_d), ``2`` = no-op.
    ``ACTION_LEFT``, ``ACTION_RIGHT`` and ``ACTION_NOOP`` name them;
    ``PHYSICAL_ORDER = (0, 2, 1)`` lists them in the physical order left / no-op / right.

    Rewards are PLE's defaults (``reward_values`` overrides them): +1 per catch
    (``positive``), -1 per missed fruit (``negative``), a further -5 (``loss``) on the
    step that loses the last life (so that step gives -6), ``tick`` (0) per frame.
    The episode terminates when all ``init_lives`` lives are lost; it is truncated
    after ``max_steps`` calls to ``step`` (``truncated=True``, like gymnasium's
    ``TimeLimit``; ``terminated`` is then the game's own flag).

    Parity with PLE (fps 30, ``force_fps``, ``num_steps`` 1): ``reset(seed=s)`` gives the
    state of ``PLE(Catcher(), rng=s)`` right after construction (one ``init()``:
    2 RNG draws); each ``reset()`` without a seed continues the same RandomState
    like ``reset_game()``; ``step(i)`` is ``act(getActionSet()[i])``. The first reset
    without any seed seeds from OS entropy (PLE's own default would be ``rng=24``).

    Args:
        width, height: screen size in px (PLE default 64 x 64).
        init_lives: lives per episode (PLE default 3).
        frame_skip: game frames per ``step``; the action is applied on each frame and
            the rewards are summed (PLE ``frame_skip``).
        reward_values: overrides of PLE's reward keys ``positive``, ``negative``,
            ``tick``, ``loss``, ``win`` (unknown keys raise ``KeyError``).
        int_conversion: ``"trunc"`` (pygame <= 2.2, default) or ``"round"`` (half away
            from zero, pygame >= 2.3) for positions held in a pygame Rect.
        max_steps: step limit per episode (default 1000); ``None`` disables it.
        render_mode: ``None`` or ``"rgb_array"`` (an (height, width, 3) uint8 frame).
        dtype: observation dtype, float64 (exact) by default.
    """

    STATE_KEYS = ("player_x", "player_vel", "fruit_x", "fruit_y")
    ACTION_NAMES = ("left", "right", "noop")
    ACTION_LEFT = 0
    ACTION_RIGHT = 1
    ACTION_NOOP = 2
    PHYSICAL_ORDER = (ACTION_LEFT, ACTION_NOOP, ACTION_RIGHT)

    def __init__(
        self,
        width: int = 64,
        height: int = 64,
        init_lives: int = 3,
        frame_skip: int = 1,
        reward_values: Mapping[str, float] | None = None,
        int_conversion: str = "trunc",
        max_steps: int | None = 1000,
        render_mode: str | None = None,
        dtype: Any = np.float64,
    ) -> None:
        super().__init__(width, height, frame_skip, reward_values, int_conversion, max_steps, render_mode, dtype)
        self.init_lives = int(init_lives)

        w, h = self.width, self.height
        # Sizes use PLE's percent_round_int, i.e. np.round (half to even) (spec 2.1).
        self.fruit_size = int(np.round(0.06 * h))
        self.paddle_width = int(np.round(0.2 * w))
        self.paddle_height = int(np.round(0.04 * h))
        #: Fruit fall per frame in px: 0.00095 * height px/ms times the frame's ms.
        self.fruit_fall = 0.00095 * h * _DT_MS
        #: Velocity added by one key press, px per frame (spec 2.4).
        self.paddle_push = 0.021 * w
        self.paddle_y = h - self.paddle_height - 3
        fs = self.fruit_size
        self._fruit_xs = tuple(range(2 * fs, w - 2 * fs, fs))
        self._fruit_offsets = tuple(range(fs, int(h / 2), fs))
        if not self._fruit_xs or not self._fruit_offsets:
            raise ValueError(f"screen {w}x{h} is too small for Catcher")

        # Collision rects in pygame layout (spec 0 and 2.5): left = cx - w//2 etc.
        pw, ph = self.paddle_width, self.paddle_height
        self._paddle_half = pw // 2
        self._paddle_top = self.paddle_y - ph // 2
        self._fruit_half = fs // 2
        self._x_max = w - pw

        self._push_by_action = {
            self.ACTION_LEFT: -self.paddle_push,
            self.ACTION_RIGHT: self.paddle_push,
            self.ACTION_NOOP: 0.0,
        }
        self.action_space = gym.spaces.Discrete(3)
        vmax = 10.0 * self.paddle_push  # |vel| stays below 9 pushes (0.9 damping)
        low = np.array([0.0, -vmax, 0.0, -(h // 2)], dtype=np.float64)
        high = np.array(
            [self._x_max, vmax, w, h + np.ceil(self.fruit_fall) + 1], dtype=np.float64
        )
        self.observation_space = gym.spaces.Box(
            low.astype(self._dtype), high.astype(self._dtype), dtype=self._dtype
        )

        self._px = 0
        self._vel = 0.0
        self._fx = 0
        self._fy = 0

    # ----------------------------------------------------------------- game logic
    def _spawn_fruit(self) -> None:
        """Fruit.reset: x is drawn before y; ``choice(seq)`` uses the same RNG stream
        as ``seq[randint(0, len(seq))]`` (spec 2.3)."""
        rng = self._rng
        xs, offsets = self._fruit_xs, self._fruit_offsets
        self._fx = xs[rng.randint(0, len(xs))]
        self._fy = -offsets[rng.randint(0, len(offsets))]

    def _init_game(self) -> None:
        """PLE ``Catcher.init()`` (spec 2.3): fresh score, lives, paddle and fruit."""
        self._score = 0.0
        self._lives = self.init_lives
        self._px = self._conv(self.width / 2 - self.paddle_width / 2)
        self._vel = 0.0
        self._spawn_fruit()
        self._steps = 0

    def _obs(self) -> np.ndarray:
        return np.array((self._px, self._vel, self._fx, self._fy), dtype=self._dtype)

    def _state(self) -> dict[str, float]:
        return {
            "player_x": self._px,
            "player_vel": self._vel,
            "fruit_x": self._fx,
            "fruit_y": self._fy,
        }

    # ---------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. With ``seed``: a fresh ``RandomState(seed)`` (like a new
        ``PLE(..., rng=seed)``); without: continue the RNG (like ``reset_game()``)."""
        self._seed(seed)
        self._init_game()
        return self._obs(), {"state": self._state()}

    def step(self, action):
        push = self._push_by_action[action]  # KeyError for an invalid action
        conv = self._conv
        rewards = self.rewards
        height = self.height
        px, vel, fx, fy = self._px, self._vel, self._fx, self._fy
        lives, score = self._lives, self._score
        reward = 0.0
        for _ in range(self.frame_skip):
            if lives == 0:
                break  # PLE's _oneStepAct returns 0 without stepping a finished game
            score_before = score
            # Spec 2.5, in this exact order.
            score += rewards["tick"]
            if fy >= height:  # miss: uses the fruit position before this frame's move
                score += rewards["negative"]
                lives -= 1
                self._spawn_fruit()
                fx, fy = self._fx, self._fy
            fl = fx - self._fruit_half
            pl = px - self._paddle_half
            ft = fy - self._fruit_half
            pt = self._paddle_top
            if (
                pl < fl + self.fruit_size
                and fl < pl + self.paddle_width
                and pt < ft + self.fruit_size
                and ft < pt + self.paddle_height
            ):  # strict pygame colliderect
                score += rewards["positive"]
                self._spawn_fruit()
                fx, fy = self._fx, self._fy
            # Paddle physics ignore dt (spec 2.5 step 4); the clamp acts on the centre.
            vel = (vel + push) * 0.9
            nx = px + vel
            if nx <= 0:
                vel = 0.0
                nx = 0.0
            if nx + self.paddle_width >= self.width:
                vel = 0.0
                nx = self._x_max
            px = conv(nx)
            # A fruit respawned this frame already falls this frame (spec 2.5 step 5).
            fy = conv(fy + self.fruit_fall)
            if lives == 0:
                score += rewards["loss"]
            reward += score - score_before  # PLE: change of the accumulated score
        self._px, self._vel, self._fx, self._fy = px, vel, fx, fy
        self._lives, self._score = lives, score
        truncated = self._count_step()
        obs = np.array((px, vel, fx, fy), dtype=self._dtype)
        info = {"state": {"player_x": px, "player_vel": vel, "fruit_x": fx, "fruit_y": fy}}
        return obs, reward, lives == 0, truncated, info

    def _draw(self) -> np.ndarray:
        """Paddle and fruit drawn at their collision rects (PLE's sprite offset quirk, spec
        section 0, is not copied)."""
        frame = np.empty((self.height, self.width, 3), dtype=np.uint8)
        frame[:] = _BACKGROUND
        fill_rect(
            frame,
            self._px - self._paddle_half,
            self._paddle_top,
            self.paddle_width,
            self.paddle_height,
            _PADDLE_COLOR,
        )
        fill_rect(
            frame,
            self._fx - self._fruit_half,
            self._fy - self._fruit_half,
            self.fruit_size,
            self.fruit_size,
            _FRUIT_COLOR,
        )
        return frame
