"""PLE FlappyBird as an env kind (the game itself: suites/envs/ple/flappybird.py): no physics to set,
no ceiling on a return, the controller of suites/experts/ple.py as its expert."""

from __future__ import annotations

from functools import partial

from suites.envs.kind import EnvKind
from suites.envs.ple import FlappyBird, frame_rate, make_game

ENV = EnvKind(make=partial(make_game, FlappyBird),
              controllers={"controller": "suites.experts.ple:flappybird_controller"}, frame_rate=frame_rate)
