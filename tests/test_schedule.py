"""The run as a schedule: list scheduling, block sizes from the simulation, measured rates and the
estimate against a run's clocks. No training: plans, hand-made cases and a hand-made run folder."""

import json
import os

import pandas as pd
import pytest

from suites.definition.registry import load_suite
from suites.execution.estimate import cost, rates
from suites.execution.plan import MAX_BLOCK, blocks, plan
from suites.execution.estimate.schedule import Pair, block_sizes, order, simulate, split
from suites.store import runs


@pytest.fixture
def no_calibration(tmp_path, monkeypatch):
    """The rates a checkout without a calibration uses (published timings, else the fallback table),
    whatever this machine's cache holds."""
    source = rates.load(cache_dir=tmp_path / "empty-cache")
    monkeypatch.setattr(rates, "current", lambda cache_dir=None: source)
    return source


def test_list_scheduling_on_hand_made_cases():
    s = simulate([3, 3, 2, 2, 2], cpus=2)  # the classic case where most-expensive-first is not optimal
    assert s.starts == (0, 0, 3, 3, 5) and s.cpu_of == (0, 1, 0, 1, 0)
    assert s.makespan == 7 and s.work == 12 and s.lower_bound == 6 and s.bound_kind == "work / CPUs"
    assert s.critical_path() == [0, 2, 4]
    one = simulate([5, 1, 1], cpus=1)
    assert one.makespan == 7 == one.lower_bound and one.critical_path() == [0, 1, 2]
    wide = simulate([4, 9, 1], cpus=8)  # more CPUs than blocks: the longest block is the run
    assert wide.makespan == 9 == wide.lower_bound and wide.bound_kind == "longest block"
    assert wide.critical_path() == [1]
    assert order([2.0, 5.0, 2.0, 7.0]) == [3, 1, 0, 2]  # most expensive first, ties in plan order
    assert simulate([], cpus=3).makespan == 0.0


def test_near_equal_block_sizes():
    assert block_sizes(13, 2) == [6, 7] and block_sizes(20, 3) == [7, 6, 7] and block_sizes(4, 4) == [1] * 4


def test_split_cuts_a_costly_pair_only_when_the_schedule_gains():
    def cost(key, size):  # 10 s of set-up per block, then 5 s a seed: larger blocks do less work
        return 10 + 5 * size

    one = [Pair("a", 4, 1, 4)]
    assert split(one, cpus=1, cost=cost) == {"a": 1}  # one CPU: the least work
    assert split(one, cpus=2, cost=cost) == {"a": 2}  # 20 s on two CPUs beats 30 s on one
    # a long pair beside short ones: only the long one is cut
    pairs = [Pair("long", 4, 1, 4), *(Pair(f"short{i}", 1, 1, 1) for i in range(4))]
    got = split(pairs, cpus=4, cost=lambda key, size: 100 * size if key == "long" else 50)
    assert got["long"] == 4 and all(got[f"short{i}"] == 1 for i in range(4))
    fixed = [Pair("plugin", 3, 3, 3)]  # one seed a block, whatever the CPUs
    assert split(fixed, cpus=1, cost=cost) == {"plugin": 3}


@pytest.mark.parametrize("cpus", [2, 16, 64, 256])
def test_all_20_seeds_is_within_115_percent_of_its_lower_bound(cpus, no_calibration):
    the_plan = plan(load_suite("all"), seeds=20)
    groups = blocks(the_plan.trials, cpus)
    assert sum(map(len, groups)) == len(the_plan.trials) and max(map(len, groups)) <= MAX_BLOCK
    costs = [cost.estimate_seconds(g) for g in groups]
    s = simulate([costs[i] for i in order(costs)], cpus)
    assert s.makespan <= 1.15 * s.lower_bound, (cpus, s.makespan, s.lower_bound)
    if cpus == 64:  # the old rule's longest block, DQfD's 10 seeds, ran past work / CPUs: now it is cut
        dqfd = [len(g) for g in groups if g[0].method.name == "dqfd" and g[0].setting.name == "cartpole"]
        assert max(dqfd) < 10


def test_blocks_keep_their_constraints(no_calibration, tmp_path):
    the_plan = plan(load_suite("normal"), seeds=5)
    assert {len(g) for g in blocks(the_plan.trials, cpus=2, seeds_per_trial=2)} == {1, 2}  # 5 seeds: 2 + 1 + 2
    for cpus in (1, 2, 64):
        for group in blocks(the_plan.trials, cpus):
            assert len({(t.setting.name, t.method.name) for t in group}) == 1
            assert [t.seed for t in group] == sorted(t.seed for t in group)


def test_dry_run_prints_the_schedule(no_calibration):
    text = plan(load_suite("normal"), seeds=5).describe(cpus=2)
    lines = text.splitlines()
    assert lines[0].startswith("suite normal: 120 trials")
    assert any(line.startswith("schedule on 2 CPUs") and "lower bound" in line and "x the bound" in line
               for line in lines)
    assert any(line.startswith("critical path") for line in lines)
    assert lines[-1].startswith("rates: ")


def test_a_plan_with_no_trials_says_so(no_calibration):
    import dataclasses

    the_plan = dataclasses.replace(plan(load_suite("normal"), seeds=1), trials=())
    assert "no trials to run" in the_plan.describe(cpus=2)


def test_rates_interpolate_and_extrapolate_with_the_batching_gain():
    source = rates.Rates("test", True, points={"dqfd": {5: 1000.0}, "eval": {1: 10.0, 10: 100.0}},
                         gain={"dqfd": {1: 1.0, 5: 2.0, 10: 3.0}})
    assert source.rate("dqfd", 5) == 1000.0
    assert source.rate("dqfd", 10) == pytest.approx(1500.0) and source.rate("dqfd", 1) == pytest.approx(500.0)
    assert source.rate("eval", 4) == pytest.approx(40.0) and source.rate("eval", 20) == 100.0  # flat: no gain
    assert source.rate("checkpoint", 10) == 100.0  # unmeasured: a fixed policy's
    assert source.rate("dqfd", 5, task="catcher") == 1000.0
    source.points["dqfd@catcher"] = {5: 400.0}
    assert source.rate("dqfd", 10, task="catcher") == pytest.approx(600.0)


def fake_run(path, cpu="Test CPU 1", set_up=(0.5, 2.0), run_wall=20.0):
    """A finished run of two blocks, seeds 0-1 of cartpole/ppo and seed 0 of cartpole/expert, with
    clocks chosen by hand; ``set_up``: each block's seconds before its learner's clock (None: a run
    from before the workers measured it). ``cpu``: its workers' CPU identity; every fake CPU has the
    model name "Same Name"."""
    rows = []
    for seed in (0, 1):
        for e, (steps, wall) in enumerate([(100, 1.0), (250, 3.0), (400, 4.0 + seed)], start=1):
            rows.append({"setting": "cartpole", "method": "ppo", "seed": seed, "phase": "train", "after_episode": 0,
                         "episode": e, "env_steps": steps, "length": 150 if e > 1 else 100, "wall_time": wall})
        # a checkpoint after episode 2: from the training row's 3.0 s to its rows' 3.5 s
        rows += [{"setting": "cartpole", "method": "ppo", "seed": seed, "phase": "eval", "after_episode": 2,
                  "episode": k, "env_steps": 250, "length": 50, "wall_time": 3.5} for k in (1, 2)]
    rows += [{"setting": "cartpole", "method": "expert", "seed": 0, "phase": "eval", "after_episode": 0,
              "episode": k, "env_steps": 500 * k, "length": 500, "wall_time": 0.5 * k} for k in (1, 2)]
    frame = pd.DataFrame(rows).assign(suite="normal", true_return=1.0, agent_return=1.0, knowledge_share=0.0)
    for col in runs.COLUMNS:
        if col not in frame:
            frame[col] = float("nan")
    path.mkdir()
    frame[runs.COLUMNS].to_parquet(path / "records.parquet")
    setting = {"name": "cartpole", "task": "cartpole", "noise": []}
    ppo = {"name": "ppo", "learner": "ppo", "guide": "none", "eval_episodes": 10}
    expert = {"name": "expert", "learner": "expert", "guide": "none", "eval_episodes": 2}
    trials = {f"cartpole__ppo__seed{s}": {"block": "cartpole__ppo__seeds0-1", "setting": setting, "method": ppo,
                                          "seed": s, "episodes": 3,
                                          "worker": {"cpu_model": "Same Name", "cpu": cpu}}
              for s in (0, 1)}
    trials["cartpole__expert__seed0"] = {"block": "cartpole__expert__seeds0", "setting": setting, "method": expert,
                                         "seed": 0, "episodes": 2,
                                         "worker": {"cpu_model": "Same Name", "cpu": cpu}}
    if set_up is not None:
        for entry in trials.values():
            entry["worker"]["set_up_s"] = set_up[entry["method"]["name"] == "expert"]
    manifest = {"run_format": runs.RUN_FORMAT, "status": "finished", "wall_time_s": run_wall,
                "command": ["suites", "run", "normal", "--num-cpus", "2"],
                "machine": {"cpu_model": "Same Name", "cpus": 8}, "plan": {"suite": "normal", "seeds": 2}, "trials": trials}
    (path / "manifest.json").write_text(json.dumps(manifest))
    return path


def test_block_timings_read_a_runs_clocks(tmp_path):
    t = rates.block_timings(fake_run(tmp_path / "run")).set_index("block")
    ppo, expert = t.loc["cartpole__ppo__seeds0-1"], t.loc["cartpole__expert__seeds0"]
    # seed 1 ends last, at 5 s on the learner's clock, after 0.5 s of set-up
    assert (ppo.seeds, ppo.kind, ppo.env_steps, ppo.seconds, ppo.set_up_seconds) == (2, "ppo", 800, 5.5, 0.5)
    assert ppo.checkpoint_seconds == pytest.approx(1.0) and ppo.checkpoint_steps == 200
    assert ppo.learn_seconds == pytest.approx(4.0) and ppo.mean_length == pytest.approx(400 / 3)
    assert (expert.seeds, expert.kind, expert.env_steps, expert.seconds) == (1, "eval", 1000, 3.0)
    older = rates.block_timings(fake_run(tmp_path / "older", set_up=None)).set_index("block")
    assert older.loc["cartpole__ppo__seeds0-1", "seconds"] == 5.0 and older["set_up_seconds"].isna().all()
    assert (ppo.run_cpus, ppo.run_seconds, ppo.cpu_model, ppo.cpu) == (2, 20.0, "Same Name", "Test CPU 1")


def test_rates_come_from_calibration_then_published_timings_then_the_table(tmp_path):
    published = tmp_path / "published"
    (published / "normal-2").mkdir(parents=True)
    rates.block_timings(fake_run(tmp_path / "run")).to_csv(published / "normal-2" / "timings.csv", index=False)
    from_run = rates.load(tmp_path / "no-cache", published, cpu="Test CPU 1")
    assert from_run.calibrated and "published normal-2" in from_run.source
    assert from_run.points["ppo"] == {2: pytest.approx(800 / 4.0)} and from_run.points["eval"] == {1: 1000.0}
    assert from_run.points["checkpoint"] == {10: pytest.approx(200.0)}
    assert from_run.length("cartpole", "cartpole", "ppo") == pytest.approx(400 / 3)
    # its wall time less its blocks scheduled on its 2 CPUs (5.5 s and 3 s): the start-up
    assert from_run.start_up == pytest.approx(14.5)
    # a run whose blocks do not carry their set-up has it in its gap (40 - 5): one that does is preferred
    older = tmp_path / "older"
    (older / "normal-old").mkdir(parents=True)
    rates.block_timings(fake_run(tmp_path / "old", set_up=None, run_wall=40.0)).to_csv(
        older / "normal-old" / "timings.csv", index=False)
    assert rates.load(tmp_path / "no-cache", older, cpu="Test CPU 1").start_up == pytest.approx(35.0)
    (older / "normal-2").mkdir()
    (older / "normal-2" / "timings.csv").write_bytes((published / "normal-2" / "timings.csv").read_bytes())
    assert rates.load(tmp_path / "no-cache", older, cpu="Test CPU 1").start_up == pytest.approx(14.5)
    elsewhere = rates.load(tmp_path / "no-cache", published, cpu="Other CPU")
    assert not elsewhere.calibrated and elsewhere.source.startswith("UNCALIBRATED: rates of Same Name (Test CPU 1)")
    assert "assumed 1.00x on this CPU (Other CPU)" in elsewhere.source

    cache = tmp_path / "cache"
    rates.write_cache(cache, {"rates": {"ppo": {"1": 50.0, "2": 100.0, "4": 150.0}}, "fit": {"bc": 0.002},
                              "cpu_model": "Same Name", "cpu": "Test CPU 1", "at": "now"})
    calibrated = rates.load(cache, published, cpu="Test CPU 1")
    assert calibrated.source.startswith("calibrated on this machine") and calibrated.fit["bc"] == 0.002
    # the published run ran PPO at 200 steps/s at S = 2, twice the short timing: the curve doubles
    assert calibrated.rate("ppo", 4) == pytest.approx(300.0) and calibrated.rate("ppo", 1) == pytest.approx(100.0)
    assert rates.load(cache, published, cpu="Other CPU").source == elsewhere.source  # not this machine's


def test_rates_of_a_cpu_with_the_same_name_and_another_identity_are_not_reused(tmp_path):
    """Two CPUs sold under one model name ("AMD EPYC": a Zen 1 and a Zen 4) are other machines: neither
    the calibration cache nor the published timings of one are the other's rates, and the estimate
    says whose rates it assumes, at which factor."""
    published = tmp_path / "published"
    (published / "normal-2").mkdir(parents=True)
    rates.block_timings(fake_run(tmp_path / "run", cpu="Zen 1 identity")).to_csv(published / "normal-2" / "timings.csv",
                                                                                index=False)
    cache = tmp_path / "cache"
    rates.write_cache(cache, {"rates": {"ppo": {"1": 50.0}}, "fit": {}, "cpu_model": "Same Name", "cpu": "Zen 1 identity",
                              "at": "then"})
    mine = rates.load(cache, published, cpu="Zen 1 identity")
    assert mine.calibrated and mine.source.startswith("calibrated on this machine")
    other = rates.load(cache, published, cpu="Zen 4 identity")
    # the published run's numbers (not the cache's), said to be another CPU's
    assert not other.calibrated and other.points["ppo"] == {2: pytest.approx(800 / 4.0)}
    assert other.source.startswith("UNCALIBRATED: rates of Same Name (Zen 1 identity)")
    assert "assumed 1.00x on this CPU (Zen 4 identity)" in other.source
    assert "calibrated" not in other.source

    nothing = rates.load(tmp_path / "no-cache", tmp_path / "no-published")
    assert not nothing.calibrated and nothing.source.startswith("UNCALIBRATED")


def test_a_run_made_beside_other_work_does_not_slow_the_estimate(tmp_path):
    """Two published runs of one CPU, one of them at half speed (another process shared its CPUs): the
    rates are the faster run's, not the pool of both, which the longer, slowed run would dominate."""
    published = tmp_path / "published"
    for name in ("alone", "shared"):
        (published / name).mkdir(parents=True)
    alone = rates.block_timings(fake_run(tmp_path / "run"))
    alone.to_csv(published / "alone" / "timings.csv", index=False)
    shared = alone.assign(seconds=alone["seconds"] * 2, learn_seconds=alone["learn_seconds"] * 2,
                          checkpoint_seconds=alone["checkpoint_seconds"] * 2)
    shared.to_csv(published / "shared" / "timings.csv", index=False)
    both = rates.load(tmp_path / "no-cache", published, cpu="Test CPU 1")
    assert both.points["ppo"] == {2: pytest.approx(800 / 4.0)} and both.points["eval"] == {1: 1000.0}
    assert both.points["checkpoint"] == {10: pytest.approx(200.0)}
    assert "alone" in both.source and "shared" in both.source


def test_a_block_that_shared_its_cpu_is_no_rate_of_this_cpu(tmp_path):
    """Each seed's worker info carries the block's CPU seconds and clock so far; the last one's share
    below SHARED (here 0.4: half the CPU was another process's) keeps the block out of the rates, while
    a block at full share and a block of a run from before (no share: NaN) count."""
    run = fake_run(tmp_path / "run")
    manifest = json.loads((run / "manifest.json").read_text())
    clocks = {0: {"cpu_s": 0.9, "run_s": 1.0}, 1: {"cpu_s": 2.0, "run_s": 5.0}}  # ppo's seeds: seed 1 sent last
    for entry in manifest["trials"].values():
        ppo = entry["method"]["name"] == "ppo"
        entry["worker"].update(clocks[entry["seed"]] if ppo else {"cpu_s": 2.9, "run_s": 3.0})
    (run / "manifest.json").write_text(json.dumps(manifest))
    t = rates.block_timings(run).set_index("block")
    assert t.loc["cartpole__ppo__seeds0-1", "cpu_share"] == pytest.approx(0.4)
    assert t.loc["cartpole__expert__seeds0", "cpu_share"] == pytest.approx(2.9 / 3.0)
    points = rates.measured_points(t.reset_index().assign(run="r"))
    assert "ppo" not in points and points["eval"] == {1: 1000.0}
    older = rates.block_timings(fake_run(tmp_path / "older")).assign(run="o")
    assert older["cpu_share"].isna().all() and rates.measured_points(older)["ppo"] == {2: pytest.approx(200.0)}


def test_blocks_resumed_from_a_published_part_have_no_clock_and_no_say(tmp_path):
    """A run resumed from a published part: the part's records carry no wall_time, so its blocks have
    no clock. They neither count their steps against no seconds in the rates, nor give their run a
    start-up (the estimate would read NaN)."""
    run = fake_run(tmp_path / "run")
    records = pd.read_parquet(run / "records.parquet")
    records.loc[records["method"] == "ppo", "wall_time"] = float("nan")
    records.to_parquet(run / "records.parquet")
    t = rates.block_timings(run).assign(run="resumed")
    assert t.set_index("block").loc["cartpole__ppo__seeds0-1", ["seconds", "learn_seconds"]].isna().all()
    points = rates.measured_points(t)
    assert "ppo" not in points and points["eval"] == {1: 1000.0}
    whole = rates.block_timings(fake_run(tmp_path / "whole")).assign(run="whole")
    assert rates.start_up(t) == 0.0 and rates.start_up(pd.concat([t, whole])) == pytest.approx(14.5)


def test_the_estimate_against_a_finished_runs_clocks(tmp_path):
    from suites.execution.estimate.accuracy import estimate_vs_measured

    source = rates.Rates("hand-made", True, points={"ppo": {2: 100.0}, "eval": {1: 1000.0}, "checkpoint": {10: 200.0}},
                         gain={}, lengths={("cartpole", "ppo"): 400 / 3, ("cartpole", "expert"): 500.0}, start_up=15.0)
    text = estimate_vs_measured(fake_run(tmp_path / "run"), source)
    lines = text.splitlines()
    assert lines[0].startswith("run: 2 blocks on 2 CPUs; rates hand-made")
    # the plan's evaluation episodes (not the fake run's 2) x 500 steps at 1000 steps/s, against 3 s
    # measured (1 s on the learner's clock after 2 s of set-up)
    episodes = next(t.method.eval_episodes for t in plan(load_suite("normal"), seeds=2).trials
                    if t.method.name == "expert")
    expert = next(line.split() for line in lines if line.strip().startswith("cartpole__expert__seeds0"))
    assert expert[2:] == ["0:03", f"{episodes * 500 / 1000 / 3:.2f}"]
    assert lines[-1].startswith("wall: measured 0:20; expected ")


def test_calibrate_times_every_kind_and_the_estimate_uses_it(tmp_path, monkeypatch):
    from suites.execution.estimate import calibrate as timing

    for name, value in {"PPO_UPDATE": 20, "BUDGET_S": 0.05, "DEMO_PAIRS": 200, "DQFD_PRETRAIN": 2,
                        "PPO_SEEDS": (1, 2), "DQFD_SEEDS": (1, 2), "GUIDE_SEEDS": 2}.items():
        monkeypatch.setattr(timing, name, value)
    monkeypatch.setattr(timing, "STEPS_PER_SEED", {"ppo": 41, "dqfd": 20})
    result = timing.calibrate(jobs=1, log=lambda line: None)
    assert set(result["rates"]) == {"ppo", "ppo_switch", "ppo_concat", "dqfd", "eval", "checkpoint", "eval@catcher",
                                    "eval@flappybird"}
    assert all(r > 0 for row in result["rates"].values() for r in row.values()) and result["fit"]["bc"] > 0
    rates.write_cache(tmp_path, result)
    source = rates.load(tmp_path, tmp_path / "no-published")
    assert source.calibrated and source.source.startswith("calibrated on this machine")
    assert source.rate("ppo", 2) == pytest.approx(result["rates"]["ppo"]["2"])


def test_a_runs_cache_dir_holds_the_calibration_its_dry_run_uses(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from suites.execution.provenance import cpu_identity, identity_key

    cache = tmp_path / "elsewhere"
    rates.write_cache(cache, {"rates": {"ppo": {"1": 50.0, "5": 100.0}}, "fit": {"bc": 0.002},
                              "cpu": identity_key(cpu_identity()), "at": "the test's"})

    def dry_run(*extra):
        out = subprocess.run([sys.executable, "-m", "suites", "run", "normal", "--dry-run", "--num-cpus", "2", *extra],
                             cwd=tmp_path, env={**os.environ,
                                                "PYTHONPATH": str(Path(__file__).resolve().parent.parent)},
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        return next(line for line in out.stdout.splitlines() if line.startswith("rates: "))

    assert dry_run("--cache-dir", str(cache)).startswith("rates: calibrated on this machine (the test's")
    assert not dry_run().startswith("rates: calibrated")  # the default folder (results/cache here) has none


def test_an_episode_length_comes_from_the_nearest_measured_budget():
    """A learner's episodes lengthen as it learns: a 1000-episode plan takes the 1000-episode run's
    mean length, not a pool weighted toward whichever run had more episodes."""
    timings = pd.DataFrame({"task": ["cartpole"] * 3, "setting": ["cartpole"] * 3, "method": ["ppo"] * 3,
                            "episodes": [100, 1000, 1000], "seeds": [5, 5, 5], "mean_length": [50.0, 300.0, 500.0]})
    at = rates.budget_lengths(timings)
    assert at[("cartpole", "ppo")] == {100: 50.0, 1000: pytest.approx(400.0)}
    source = rates.Rates("t", True, points={}, gain={}, lengths=rates.measured_lengths(timings), lengths_at=at)
    assert source.length("cartpole", "cartpole", "ppo", 1000) == pytest.approx(400.0)
    assert source.length("cartpole", "cartpole", "ppo", 12) == 50.0
    assert source.length("cartpole", "cartpole", "ppo", 300) == 50.0  # 3x from 100, 3.3x from 1000
    assert source.length("cartpole", "cartpole", "ppo") == pytest.approx((50 * 500 + 300 * 5000 + 500 * 5000) / 10500)
    assert source.length("catcher", "catcher", "ppo", 300) is None


def test_the_cpu_identity_names_the_kernels_torch_and_numpy_picked():
    import torch
    from threadpoolctl import threadpool_info

    from suites.execution.provenance import cpu_identity, identity_key, vector_isa
    from suites.store.machines import run_identity

    me = cpu_identity()
    assert me["torch"] == torch.backends.cpu.get_cpu_capability()  # derived from the flags, torch not needed
    assert me["blas"] == next(p["architecture"] for p in threadpool_info() if p["user_api"] == "blas")
    zen1 = {"avx", "avx2", "fma", "sse4_2"}  # a Zen 1's vector flags: no AVX-512
    assert vector_isa(zen1) == "avx2" and vector_isa(zen1 | {"avx512f", "avx512bw", "avx512vl", "avx512dq"}) == "avx512"
    assert vector_isa({"sse4_2"}) == "sse" and vector_isa(zen1 | {"avx512f"}) == "avx2"
    # a run from before identities were recorded: what its manifest says, and it matches no machine
    old = {"machine": {"cpu_model": me["name"]}, "compute": {"torch_cpu_capability": me["torch"], "thread_pools": [
        {"user_api": "blas", "architecture": me["blas"]}]}}
    assert run_identity(old)["torch"] == me["torch"] and identity_key(run_identity(old)) != identity_key(me)
    assert "family ? model ?" in identity_key(run_identity(old))
    assert run_identity({"machine": {"cpu": me}}) == me


def test_a_kind_timed_at_one_block_size_takes_its_learners_batching_gain():
    """calibrate times each RLBNK guide at S = 5 only: a 1-seed block of it must not be priced at the
    5-seed rate (that made the scheduler split runs into 1-seed blocks, 2.7x slower per step)."""
    source = rates.Rates("hand-made", True, points={"ppo": {1: 20000.0, 5: 50000.0}, "ppo_switch": {5: 40000.0}},
                         gain={"ppo": {1: 20000.0, 5: 50000.0}, "ppo_switch": {5: 40000.0}})
    assert source.rate("ppo_switch", 5) == 40000.0
    assert source.rate("ppo_switch", 1) == pytest.approx(40000.0 * 20000 / 50000)


def test_a_blas_kernel_chosen_by_the_environment_is_said(monkeypatch):
    from suites.execution import provenance

    avx512 = {"flags": "avx2 fma avx512f avx512bw avx512vl avx512dq"}
    monkeypatch.setattr(provenance, "_cpuinfo", lambda: avx512)
    monkeypatch.delenv("OPENBLAS_CORETYPE", raising=False)
    assert provenance.kernel_warning() is None  # OpenBLAS chose: nothing to say
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")
    monkeypatch.setattr(provenance, "blas_kernel", lambda: "Haswell")
    line = provenance.kernel_warning()
    assert "OPENBLAS_CORETYPE=Haswell" in line and "AVX2 kernels, slower" in line
    monkeypatch.setattr(provenance, "blas_kernel", lambda: "SkylakeX")  # forced to what the CPU does anyway
    line = provenance.kernel_warning()
    assert "OPENBLAS_CORETYPE=Haswell" in line and "slower" not in line
    monkeypatch.setattr(provenance, "_cpuinfo", lambda: {"flags": "avx2 fma"})  # a Zen 1: AVX2 is its best
    monkeypatch.setattr(provenance, "blas_kernel", lambda: "Haswell")
    assert "slower" not in provenance.kernel_warning()


def test_an_adaptive_runs_rounds_share_its_start_up():
    """Each round of an adaptive run is a plan of its own, run after the one before: scheduling all its
    blocks as one plan called the rounds' waits start-up (1:31 for a 5-seed plan against about 0:25)."""
    def block(name, seconds, round_):
        return {"block": name, "seconds": seconds, "set_up_seconds": 0.0, "run": "auto", "run_cpus": 2,
                "run_seconds": 2 * 100.0 + 2 * 20.0, "round": round_}

    # two rounds of two 100 s blocks on 2 CPUs, 20 s of start and look each: 240 s in all
    t = pd.DataFrame([block("a", 100.0, 0), block("b", 100.0, 0), block("c", 100.0, 1), block("d", 100.0, 1)])
    assert rates.start_up(t) == pytest.approx(20.0)
    assert rates.start_up(t.assign(round=float("nan"))) == pytest.approx(40.0)  # a fixed plan: one schedule
