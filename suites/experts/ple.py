"""Hand-written experts for the PLE games (``suites/envs/ple``): plain functions ``obs -> action``.

Both act on the observation vector alone (PLE's ``getGameState()`` in the env's ``STATE_KEYS``
order), keep no state between calls and never touch the environment, so they can be called on
any observation, in any order, as the demonstrator of ``suites.execution.demos.collect``.

Catcher (``catcher_controller``)
    ``dx = fruit_x - player_x``: right if ``dx > 0``, left if ``dx < 0``, no-op if 0.
    ``player_x`` is the paddle's *centre* (docs/ple-games.md 2.2/2.7: the paddle rect spans
    ``px - pw//2 .. px - pw//2 + pw``), and ``fruit_x`` the fruit's centre, so steering the centre
    onto the fruit is right; the catch window is ``-8 < dx < 9`` at 64 x 64 (spec 2.5). Measured
    over 100 episodes of 1000 steps (seeds 0..99): mean return 29.16 (min 28), no fruit missed;
    every fruit that reaches the paddle line within the episode is caught.

FlappyBird (``flappybird_controller``)
    A reactive controller with a short model-based lookahead on the *observation*: it simulates
    the bird's own dynamics exactly as PLE steps them (docs/ple-games.md 3.4/3.5) against the two pipes
    the observation shows, and plays the first action of a safe flight found by a depth-first
    search, trying first what a simple hover rule would do. Nothing hidden is used: no copy of
    the environment, no future pipes beyond "next next" (the third pipe cannot reach the hit zone
    within the horizon, see below). The model:

    * flap: ``vel = 0``; then gravity ``+1`` unless on the frame after a flap (thrust) or at the
      maximum drop speed 10; then ``-9`` on the flap frame. So a flap gives ``-8, -8, -7, ... ``;
      a flap on the frame right after a flap only stops the bird (``vel 0``).
    * death checks use the position *before* the move: ground ``y >= 0.79*512 - 24 = 380.48``,
      ceiling ``y <= 0``; a pipe with ``0 < dist < 69`` (state ``next_pipe_dist_to_player``,
      spec 3.5) kills unless ``top_y < y <= bottom_y - 24`` (``y`` is the bird's top edge, the
      bird is 24 px tall); pipes move 4 px per frame.
    * the target switches from the next pipe to the next-next one once the bird is past the
      current pipe (``dist - 4k <= 0`` at lookahead step ``k``), as the state itself does.
    * the horizon runs to the end of the next-next pipe's hit zone (``ceil(dist2 / 4) + 1``
      frames, at most ``horizon`` frames); the pipe after it is at least 144 px further and
      cannot reach its hit zone before then.
    * one hidden bit: whether the last frame was a flap (thrust, no gravity now). It only shows
      as an ambiguous ``vel == -8``; the controller never flaps at ``vel == -8`` and its search
      obeys the same rule, so its model never depends on that bit (cost: climbing at 23 px per
      3 frames instead of 8 px per frame).
    * safety margins of ``margin`` px on every wall and ``zone_margin`` px on the pipe's zone.

    A pure rule ("flap if player_y > next_pipe_bottom_y - 50") passes ~15 pipes per episode and
    dies in ~2/3 of the episodes: after a low pipe, a much higher one cannot be reached in time
    without climbing early, and the reverse needs braking (flap twice) ahead of time. Measured
    over 100 episodes of 1000 steps (seeds 1000..1099): 25.0 pipes, no deaths, ~80 us per call.
"""

from __future__ import annotations

import math

import numpy as np

# ---------------------------------------------------------------------------------------- Catcher
CATCHER_LEFT, CATCHER_RIGHT, CATCHER_NOOP = 0, 1, 2


def catcher_controller(obs: np.ndarray) -> int:
    """Move the paddle centre towards the fruit's x (obs: player_x, player_vel, fruit_x, fruit_y)."""
    dx = obs[2] - obs[0]
    if dx > 0:
        return CATCHER_RIGHT
    if dx < 0:
        return CATCHER_LEFT
    return CATCHER_NOOP


# ------------------------------------------------------------------------------------- FlappyBird
FLAP, NOOP = 0, 1
_BIRD_H = 24
_DEATH_Y = 0.79 * 512 - _BIRD_H  # ground: dead once y >= 380.48 (spec 3.1)
_ZONE = 69.0  # a pipe kills while 0 < next_pipe_dist_to_player < 69 (spec 3.5)
_PIPE_SPEED = 4.0
_THRUST_VEL = -8.0  # the velocity a flap gives; ambiguous in the observation (thrust or not)


def _bird_step(y: float, v: float, thrust: bool, action: int) -> tuple[float, float, bool]:
    """One frame of PLE's bird (spec 3.4 steps 2 and 5), the flap being scheduled this frame."""
    flap = action == FLAP and y > -2 * _BIRD_H
    if flap:
        v = 0.0
    if v < 10.0 and not thrust:
        v += 1.0
    if flap and not thrust:
        return y + v - 9.0, v - 9.0, True
    return y + v, v, False


class FlappyBirdController:
    """Model-based lookahead on the observation (see the module docstring); ``obs -> action``."""

    def __init__(self, margin: float = 2.0, zone_margin: float = 2.0, hover: float = 8.0, horizon: int = 120):
        self.margin, self.zone_margin, self.hover, self.horizon = margin, zone_margin, hover, horizon

    def bounds(self, obs) -> tuple[list[float], list[float], list[float]]:
        """Per lookahead frame k: the bird is alive iff lo[k] < y <= hi[k]; target[k] = hover line."""
        y, v, d1, t1, b1, d2, t2, b2 = (float(x) for x in obs)
        m, zm = self.margin, self.zone_margin
        h = max(1, min(self.horizon, int(math.ceil(d2 / _PIPE_SPEED)) + 1))
        lo = [m] * (h + 1)
        hi = [_DEATH_Y - m - 1e-9] * (h + 1)
        for d, t, b in ((d1, t1, b1), (d2, t2, b2)):
            # frames k with -zm < d - 4k < 69 + zm
            first = max(0, math.floor((d - _ZONE - zm) / _PIPE_SPEED) + 1)
            last = min(h, math.ceil((d + zm) / _PIPE_SPEED) - 1)
            for k in range(first, last + 1):
                lo[k] = max(lo[k], t + m)
                hi[k] = min(hi[k], b - _BIRD_H - m)
        passed = min(h + 1, max(0, math.ceil(d1 / _PIPE_SPEED)))  # first k with d1 - 4k <= 0
        target = [b1 - _BIRD_H - self.hover] * passed + [b2 - _BIRD_H - self.hover] * (h + 1 - passed)
        return lo, hi, target

    def __call__(self, obs) -> int:
        y, v = float(obs[0]), float(obs[1])
        if v == _THRUST_VEL:
            return NOOP
        lo, hi, target = self.bounds(obs)
        if not lo[0] < y <= hi[0]:
            return NOOP  # already dying this frame, whatever we do
        h = len(lo) - 1
        failed: set = set()

        def preferred(y, v, thrust, k):
            if v == _THRUST_VEL:
                return (NOOP,)
            v_next = v + 1.0 if (v < 10.0 and not thrust) else v
            return (FLAP, NOOP) if y + v_next > target[k] else (NOOP, FLAP)

        def safe(y, v, thrust, k):  # is there a safe flight from this state at frame k to frame h?
            if not lo[k] < y <= hi[k]:
                return False
            if k == h:
                return True
            key = (y, v, thrust, k)
            if key in failed:
                return False
            for a in preferred(y, v, thrust, k):
                if safe(*_bird_step(y, v, thrust, a), k + 1):
                    return True
            failed.add(key)
            return False

        # The observation does not show thrust; but vel != -8 here, so there is none (a thrust frame
        # always shows vel -8, and the first frame of an episode carries a scheduled flap we ignore).
        order = preferred(y, v, False, 0)
        if self._hover_flight_is_safe(y, v, lo, hi, target):
            return order[0]
        for a in order:
            if safe(*_bird_step(y, v, False, a), 1):
                return a
        return order[0]  # no safe flight: do what the hover rule says

    @staticmethod
    def _hover_flight_is_safe(y, v, lo, hi, target) -> bool:
        """Fast path, the search's first descent: does the hover rule alone stay safe to the horizon?"""
        thrust = False
        for k in range(len(lo)):
            if not lo[k] < y <= hi[k]:
                return False
            v_next = v + 1.0 if (v < 10.0 and not thrust) else v
            flap = v != _THRUST_VEL and y + v_next > target[k]
            y, v, thrust = _bird_step(y, v, thrust, FLAP if flap else NOOP)
        return True


flappybird_controller = FlappyBirdController()
