"""The weaker shipped PPO experts of CartPole (ppo100, ppo250) for the demonstrator-quality study: they
load, say what they were selected for, and really are of the quality they claim, on fresh seeds."""

import numpy as np
import pytest

import suites.experts.train as train
from rlbnk_baselines.expert import evaluate
from suites.cli import build_parser, cmd_expert
from suites.definition.registry import load_tasks
from suites.envs.cartpole import make_cartpole
from suites.experts import available, load_expert

FRESH_SEED = 50_000  # neither training (0) nor checkpoint selection (10_000, 10_001) used it
LEVELS = {"ppo100": (100.0, (50.0, 200.0)), "ppo250": (250.0, (150.0, 400.0))}


def greedy_mean(kind: str, episodes: int = 20, seed: int = FRESH_SEED) -> float:
    policy, _ = load_expert("cartpole", kind)
    act_rows = lambda obs: np.array([policy(o) for o in obs])  # noqa: E731
    return float(np.mean([r.true_return for _, r in evaluate(act_rows, make_cartpole(), episodes, [seed])]))


@pytest.fixture(scope="module")
def fresh_means():
    return {kind: greedy_mean(kind) for kind in ("ppo100", "ppo250", "ppo")}


@pytest.mark.parametrize("kind", sorted(LEVELS))
def test_the_weaker_experts_load_and_record_their_selection(kind):
    target = LEVELS[kind][0]
    _, meta = load_expert("cartpole", kind)
    assert meta["kind"] == kind and meta["target"] == target and meta["band"] == train.BAND
    assert (meta["band_low"], meta["band_high"]) == pytest.approx((0.8 * target, 1.2 * target))
    assert meta["eval_episodes"] == 100
    assert meta["band_low"] <= meta["eval_return_mean"] <= meta["band_high"]
    assert meta["band_low"] <= meta["selection_return_mean"] <= meta["band_high"]
    assert meta["train_episodes"] % meta["eval_every"] == 0 and meta["seed"] == 0


def test_available_lists_the_weaker_experts():
    assert {"ppo", "ppo100", "ppo250"} <= set(available("cartpole"))


@pytest.mark.parametrize("kind", sorted(LEVELS))
def test_a_fresh_greedy_evaluation_is_near_the_target(kind, fresh_means):
    low, high = LEVELS[kind][1]
    assert low <= fresh_means[kind] <= high


def test_the_experts_are_of_different_quality_on_the_same_seeds(fresh_means):
    assert fresh_means["ppo100"] < fresh_means["ppo250"] < 500.0
    assert fresh_means["ppo"] == 500.0


def test_the_band_is_closed_and_relative():
    assert train.band_limits(100.0) == pytest.approx((80.0, 120.0))
    assert train.in_band(80.0, 100.0) and train.in_band(120.0, 100.0) and train.in_band(100.0, 100.0)
    assert not train.in_band(79.9, 100.0) and not train.in_band(120.1, 100.0)
    assert train.in_band(260.0, 250.0, band=0.05) and not train.in_band(240.0, 250.0, band=0.01)


def scripted_returns(monkeypatch, quick: float, full: list[float]):
    """Replace the greedy evaluations: 20-episode checks return ``quick``, 100-episode measurements
    ``full`` in turn. Training itself is the real PPO."""
    calls = iter(full)

    def fake(agent, episodes, seed, task):
        value = quick if episodes == 20 else next(calls)
        return np.full(episodes, value)

    monkeypatch.setattr(train, "greedy_returns", fake)


@pytest.fixture()
def saved(monkeypatch, tmp_path):
    """Where the trainer saves (a temporary folder, never the shipped experts)."""
    monkeypatch.setattr(train, "weights_path", lambda task, kind: tmp_path / f"{task}-{kind}.npz")
    return tmp_path


def test_a_checkpoint_whose_100_episodes_leave_the_band_is_rejected_and_training_goes_on(monkeypatch, saved):
    scripted_returns(monkeypatch, quick=100.0, full=[60.0, 130.0, 110.0])
    meta = train.train_expert(load_tasks()["cartpole"], seed=0, target=100.0, name="levelcheck", max_episodes=40, log=lambda s: None)
    every = train.BAND_EVAL_EVERY
    assert meta["train_episodes"] == 3 * every and meta["eval_return_mean"] == 110.0
    assert meta["rejected"] == [[every, 60.0], [2 * every, 130.0]]
    assert meta["target"] == 100.0 and meta["band"] == train.BAND
    assert [p.name for p in saved.iterdir()] == ["cartpole-levelcheck.npz"]


def test_no_checkpoint_in_the_band_is_a_clear_error_and_saves_nothing(monkeypatch, saved):
    scripted_returns(monkeypatch, quick=100.0, full=[10.0] * 10)
    with pytest.raises(train.ExpertTrainingError, match=r"no greedy checkpoint within 10 episodes.*another --seed"):
        train.train_expert(load_tasks()["cartpole"], seed=0, target=100.0, name="levelcheck", max_episodes=10, log=lambda s: None)
    assert list(saved.iterdir()) == []


@pytest.mark.parametrize("target", ["0", "-5", "500.5", "nan", "inf", "many"])
def test_the_cli_refuses_a_target_outside_0_500(target, capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["expert", "train", "cartpole", "--target", target])
    assert exit_.value.code == 2 and "--target" in capsys.readouterr().err


def test_the_cli_passes_target_and_name_and_keeps_ppo_for_the_full_expert(monkeypatch, capsys):
    seen = []
    monkeypatch.setattr(train, "train_expert", lambda task, **kw: seen.append((task, kw)) or {})
    args = build_parser().parse_args(["expert", "train", "cartpole", "--target", "250", "--name", "ppo250"])
    assert cmd_expert(args) == 0 and seen == [(load_tasks()["cartpole"], {"seed": 0, "target": 250.0, "name": "ppo250"})]
    default = build_parser().parse_args(["expert", "train", "cartpole"])
    assert (default.target, default.name) == (500.0, "ppo")
    clash = build_parser().parse_args(["expert", "train", "cartpole", "--target", "100"])  # would overwrite ppo
    assert cmd_expert(clash) == 2 and len(seen) == 1
    assert "--name ppo100" in capsys.readouterr().err
