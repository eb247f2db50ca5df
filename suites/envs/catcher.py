"""PLE Catcher as an env kind (the game itself: suites/envs/ple/catcher.py): no physics to set, no
ceiling on a return, the controller of suites/experts/ple.py as its expert."""

from __future__ import annotations

from functools import partial

from suites.envs.kind import EnvKind
from suites.envs.ple import Catcher, frame_rate, make_game

ENV = EnvKind(make=partial(make_game, Catcher), controllers={"controller": "suites.experts.ple:catcher_controller"},
              frame_rate=frame_rate)
