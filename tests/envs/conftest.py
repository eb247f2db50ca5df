"""What the PLE game tests share: the real-PLE traces (``GAME`` of the test module) and their replay."""

import json
from pathlib import Path

import pytest

TRACE_DIR = Path(__file__).parent.parent / "data" / "ple_traces"


def trace_files(game: str) -> list[Path]:
    return sorted(TRACE_DIR.glob(f"{game}_*.json"))


def pytest_generate_tests(metafunc):
    """A test that takes ``trace`` runs once per real-PLE trace of its module's ``GAME``."""
    if "trace" in metafunc.fixturenames:
        paths = trace_files(metafunc.module.GAME)
        metafunc.parametrize("trace", [json.loads(p.read_text()) for p in paths], ids=[p.name for p in paths])


@pytest.fixture()
def traces(request) -> list[dict]:
    """Every real-PLE trace of the module's ``GAME``; the test fails when there is none."""
    paths = trace_files(request.module.GAME)
    assert paths, f"no {request.module.GAME} traces in {TRACE_DIR}"
    return [json.loads(p.read_text()) for p in paths]


def replay_trace(env, trace):
    """Replay a trace the way it was recorded: ``PLE(Game(), rng=seed)``, then
    ``act(getActionSet()[a])`` per step and ``reset_game()`` after each game over.
    States, rewards and done flags must match exactly."""
    _, info = env.reset(seed=trace["seed"])
    assert info["state"] == trace["initial_state"]
    for i, rec in enumerate(trace["steps"]):
        obs, reward, terminated, truncated, info = env.step(rec["a"])
        assert info["state"] == rec["s"], f"step {i}"
        assert reward == rec["r"], f"step {i}"
        assert terminated == rec["done"], f"step {i}"
        assert not truncated
        assert obs.tolist() == [rec["s"][k] for k in env.STATE_KEYS], f"step {i}"
        if rec["done"]:
            _, info = env.reset()
            assert info["state"] == rec["reset_state"], f"reset after step {i}"


@pytest.fixture()
def replay():
    return replay_trace
