"""``--seeds auto``: rounds of seeds, added only for undecided claims, resumable; the executor is a
stand-in that writes synthetic records, so the round logic is tested without Ray (the CLI test
runs the real one)."""

import numpy as np
import pandas as pd
import pytest

from suites.analysis.claims import sequential_claims
from suites.analysis.per_seed import per_seed_table
from suites.definition.registry import load_suite, load_tasks
from suites.execution import adaptive
from suites.execution.plan import RunError
from suites.store import runs

EPISODES = 200  # the checkpoint after episode 200 exists (the level claims' metric)
# true mean return per method: switch and concat clearly above PPO and DQfD; table2 noisy
MEANS = {"ppo": 150.0, "dqfd": 120.0, "rlbnk_switch": 480.0, "rlbnk_concat": 300.0, "rlbnk_switch_table2": 400.0}
SPREAD = {"rlbnk_concat": 150.0}  # concat's seeds differ a lot: its claims need more rounds


class FakeExecutor:
    """Writes each planned trial's records (training curve + greedy checkpoints) like a run would."""

    def __init__(self, fail_in_round: int | None = None):
        self.calls, self.fail_in_round = [], fail_in_round

    def __call__(self, the_plan, run_dir, resume=False, log=print, **kwargs):
        self.calls.append(sorted(t.id for t in the_plan.trials))
        manifest = runs.read_manifest(run_dir) if resume else {"run_format": runs.RUN_FORMAT, "plan": the_plan.key(),
                                                              "suite": the_plan.suite.to_dict(), "trials": {}}
        assert manifest["plan"] == the_plan.key()  # every round is a resume of one plan
        done = runs.finished_trials(run_dir)
        written = 0
        for t in the_plan.trials:
            manifest["trials"][t.id] = {"seed": t.seed, "method": t.method.name}
            if t.id not in done:
                if len(self.calls) == self.fail_in_round and written == 2:
                    raise KeyboardInterrupt  # the run is interrupted part-way through a round
                runs.write_trial(run_dir, t.id, records(t.setting.name, t.method.name, t.seed))
                written += 1
        runs.write_manifest(run_dir, manifest)
        runs.combine(run_dir)
        return run_dir, []


def records(setting: str, method: str, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng([seed, sum(map(ord, setting + method))])
    level = MEANS[method] - 10 * int(setting.split("T")[1]) / 25 + rng.normal(0, SPREAD.get(method, 15.0))
    train = np.clip(level + rng.normal(0, 5, EPISODES), 0, 500)
    rows = [dict(phase="train", after_episode=0, episode=e + 1, true_return=r) for e, r in enumerate(train)]
    for after in (50, 100, 150, 200):
        rows += [dict(phase="eval", after_episode=after, episode=j + 1, true_return=float(np.clip(level, 0, 500)))
                 for j in range(10)]
    frame = pd.DataFrame(rows)
    frame = frame.assign(suite="sparse_reward", setting=setting, method=method, seed=seed, env_steps=1, length=1,
                         agent_return=frame["true_return"], knowledge_share=0.0, wall_time=1.0,
                         **runs.setting_columns({"sparse_T": int(setting.split("T")[1])}, "cartpole"))
    return frame[runs.COLUMNS]


@pytest.fixture
def fake(monkeypatch):
    executor = FakeExecutor()
    monkeypatch.setattr(adaptive, "execute", executor)
    return executor


def run(tmp_path, **kw):
    kw = {"round_seeds": 5, "max_seeds": 15, "episodes": EPISODES, "log": lambda line: None, **kw}
    return adaptive.run_adaptive(load_suite("sparse_reward"), tmp_path / "run", **kw)


def test_claim_arms_map_noise_levels_to_their_setting():
    suite = load_suite("noise")
    claims = adaptive.covered_claims(suite)
    assert claims and all(c.id.startswith("fig10") for c in claims)
    pairs = adaptive.claim_pairs(next(c for c in claims if c.id == "fig10-concat-over-ppo"), suite)
    assert pairs == {(suite.settings[0].name, "rlbnk_concat"), (suite.settings[0].name, "ppo")}
    assert adaptive.claim_pairs(claims[0], load_suite("normal")) is None


@pytest.mark.slow  # every look tests the sparse-reward claims
def test_rounds_add_seeds_only_where_claims_are_undecided(tmp_path, fake):
    run_dir, failed = run(tmp_path)
    assert not failed
    manifest = runs.read_manifest(run_dir)
    rounds = manifest["adaptive"]["rounds"]
    assert [r["seeds"] for r in rounds] == [5, 10, 15][:len(rounds)] and len(rounds) >= 2
    every = {f"{s.name}/{m}" for s in load_suite("sparse_reward").settings for m in s.methods}
    assert set(rounds[0]["arms"]) == every  # the first round runs the whole suite
    assert not any("rlbnk_switch_table2" in a for a in rounds[1]["arms"])  # in no claim: never extended

    # the replay of the records gives the decisions the rounds were based on
    table = per_seed_table(runs.read_records(run_dir), adaptive.settings_table(load_suite("sparse_reward")),
                           {n: t.solved_return for n, t in load_tasks().items()})
    claims = adaptive.covered_claims(load_suite("sparse_reward"))
    results, looks = sequential_claims(table, claims, [5, 10, 15], "pocock", n_boot=0)
    assert looks == len(rounds)
    first = min(r.look for r in results if r.look is not None)  # the first look that decided anything
    decided_first = {r.claim.id for r in results if r.look == first}
    assert first < len(rounds) - 1 and all(r.seeds == [5, 10, 15][first] for r in results if r.look == first)
    assert set(rounds[first + 1]["arms"]) < every  # later rounds run only the arms of undecided claims
    for r in results:
        if r.claim.id in decided_first:  # a claim decided in round 1 got no arm of its own extended...
            own = adaptive.claim_pairs(r.claim, load_suite("sparse_reward"))
            still = set().union(*(adaptive.claim_pairs(o.claim, load_suite("sparse_reward")) for o in results
                                  if o.claim.id not in decided_first))
            for s, m in own - still:
                assert table[(table["setting"] == s) & (table["method"] == m)]["seed"].max() == [5, 10, 15][first] - 1
    assert all(r.cap_reached for r in results if r.verdict == "inconclusive") or looks < 3


@pytest.mark.slow  # every look tests the sparse-reward claims
def test_an_interrupted_adaptive_run_resumes(tmp_path, monkeypatch):
    whole = FakeExecutor()
    monkeypatch.setattr(adaptive, "execute", whole)
    run(tmp_path / "a")
    broken = FakeExecutor(fail_in_round=2)
    monkeypatch.setattr(adaptive, "execute", broken)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path / "b")
    resumed = FakeExecutor()
    monkeypatch.setattr(adaptive, "execute", resumed)
    run(tmp_path / "b", resume=True)
    assert runs.finished_trials(tmp_path / "a" / "run") == runs.finished_trials(tmp_path / "b" / "run")
    assert resumed.calls[0] == whole.calls[1]  # round 1 was complete: the resumed run starts in round 2
    assert (runs.read_manifest(tmp_path / "a" / "run")["adaptive"]
            == runs.read_manifest(tmp_path / "b" / "run")["adaptive"])


def test_bad_adaptive_options_are_one_line_errors(tmp_path, fake):
    with pytest.raises(RunError, match="--spending 'fast'"):
        run(tmp_path, spending="fast")
    with pytest.raises(RunError, match="need 2 <= round seeds <= max seeds"):
        run(tmp_path, round_seeds=10, max_seeds=5)
    assert not fake.calls


@pytest.mark.slow  # every look tests the sparse-reward claims
def test_a_finished_fixed_run_continues_as_the_first_round(tmp_path, monkeypatch):
    from suites.execution.plan import plan

    monkeypatch.setattr(adaptive, "execute", FakeExecutor())
    run(tmp_path / "auto")
    fixed = FakeExecutor()
    fixed(plan(load_suite("sparse_reward"), seeds=5, episodes=EPISODES), tmp_path / "fixed")  # run ... --seeds 5
    with pytest.raises(RunError, match="only if made with"):  # 5 seeds cannot be a round of 4
        adaptive.run_adaptive(load_suite("sparse_reward"), tmp_path / "fixed", round_seeds=4, max_seeds=12,
                              episodes=EPISODES, resume=True, log=lambda line: None)
    monkeypatch.setattr(adaptive, "execute", FakeExecutor())
    adaptive.run_adaptive(load_suite("sparse_reward"), tmp_path / "fixed", round_seeds=5, max_seeds=15,
                          episodes=EPISODES, resume=True, log=lambda line: None)
    assert runs.finished_trials(tmp_path / "fixed") == runs.finished_trials(tmp_path / "auto" / "run")
    manifest = runs.read_manifest(tmp_path / "fixed")
    assert manifest["plan"]["seeds"] == "auto" and manifest["continued_from_fixed_seeds"] == 5


@pytest.mark.slow  # every look tests the sparse-reward claims
def test_a_cap_is_raised_only_before_the_last_look_and_spends_what_is_left(tmp_path, monkeypatch):
    monkeypatch.setattr(adaptive, "execute", FakeExecutor())
    run(tmp_path / "finished", max_seeds=10)
    with pytest.raises(RunError, match="not lowered"):
        run(tmp_path / "finished", max_seeds=5, resume=True)
    with pytest.raises(RunError, match="spent all of its alpha"):  # raising after the verdicts: refused
        run(tmp_path / "finished", max_seeds=15, resume=True)
    # a run interrupted in its second (last) round has taken one look: its cap can still be raised
    monkeypatch.setattr(adaptive, "execute", FakeExecutor(fail_in_round=2))
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path / "raised", max_seeds=10)
    monkeypatch.setattr(adaptive, "execute", FakeExecutor())
    lines = []
    run(tmp_path / "raised", max_seeds=15, resume=True, log=lines.append)
    manifest = runs.read_manifest(tmp_path / "raised" / "run")
    assert manifest["cap_raised"] == [{"from": 10, "to": 15, "looks_before": [5, 10], "after_look": 1}]
    assert manifest["plan"]["adaptive"]["looks"] == [5, 10, 15]
    assert any("look 1 of 3" in line for line in lines)
    with pytest.raises(RunError, match="only its --max-seeds"):
        run(tmp_path / "raised", max_seeds=20, spending="obrien-fleming", resume=True)
