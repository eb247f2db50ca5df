"""Learner plug-ins (``learner = "package.module:Factory"``): checked on load, their records checked as
they come, measured by the suite's own evaluations, and the shipped example (examples/my_method)
through run, report and leaderboard."""

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_cli import cli
from test_cluster import cluster  # noqa: F401  (the fixture: a local Ray head with token authentication)

from rlbnk_baselines.records import EpisodeRecord
from suites.definition import protocol
from suites.definition.registry import DefinitionError, extended, load_tasks, suite_named
from suites.envs.vector import VectorCartPole
from suites.definition.plugins import PluginError, PluginPolicy
from suites.execution.plugin import PluginRecordError, checked_records, plugin_env
from suites.execution.plan import artifact_key, blocks, plan
from suites.execution.runner import cluster_runtime_env, prepare_artifacts
from suites.execution.trial import make_spec, run_trial
from suites.store import phases
from suites.store.runs import COLUMNS, WALL_TIME_COLUMNS

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "my_method" / "kickstart.toml"

# A plug-in package of the test's own: a learner that acts at random and yields whatever BAD says.
PACKAGE = '''
import numpy as np
from rlbnk_baselines.records import EpisodeRecord

BAD = {}  # episode -> the record to yield instead (set by the test through params)


class Random:
    def __init__(self, task, params, seed):
        self.n, self.params, self.rng = task.n_actions, params, np.random.default_rng(seed)

    def act(self, obs):
        return int(self.params.get("action", 0))

    def learn(self, env, episodes):
        steps = 0
        for episode in range(1, episodes + 1 + self.params.get("extra", 0)):
            obs, _ = env.reset()
            done, length, total = False, 0, 0.0
            while not done:
                obs, reward, terminated, truncated, _ = env.step(int(self.rng.integers(self.n)))
                done, length, total = terminated or truncated, length + 1, total + reward
            steps += length
            record = dict(episode=episode, env_steps=steps, length=length, true_return=total, agent_return=total)
            record.update(self.params.get("bad", {}).get(str(episode), {}))
            yield record

    def save(self, path):
        with open(path, "w") as fh:
            fh.write(str(self.params.get("action", 0)))

    def load(self, path):
        with open(path) as fh:
            self.params = {**self.params, "action": int(fh.read())}


class NoAct:
    def learn(self, env, episodes):
        yield from ()

    def save(self, path):
        pass

    def load(self, path):
        pass


class Greedy(Random):
    needs_knowledge = "yes"


class Where(Random):
    """Writes where its module was imported from (a cluster's workers: the shipped copy)."""

    def __init__(self, task, params, seed):
        super().__init__(task, params, seed)
        with open(params["out"], "w") as fh:
            fh.write(__file__)


NOT_CALLABLE = 3
'''


def plugin_folder(tmp_path, learner="mine:Random", params="{}", setting=""):
    where = tmp_path / "suite"
    (where / "mine").mkdir(parents=True, exist_ok=True)
    (where / "mine" / "__init__.py").write_text(PACKAGE)
    (where / "methods.toml").write_text(f'[mine]\nlearner = "{learner}"\nlabel = "Mine"\nparams = {params}\n')
    (where / "s.toml").write_text(textwrap.dedent('''
        seeds = 2
        methods = ["ppo", "mine"]
        [[settings]]
        name = "cartpole"
        task = "cartpole"
        episodes = 4
    ''') + setting)
    return where / "s.toml"


@pytest.mark.parametrize("learner,expect", [
    ("nosuchpackage.learner:Factory", "cannot import 'nosuchpackage.learner' (ModuleNotFoundError"),
    ("mine:Nothing", "module 'mine' has no attribute 'Nothing'"),
    ("mine:NOT_CALLABLE", "'mine:NOT_CALLABLE' is not callable"),
    ("mine:NoAct", "'mine:NoAct' has no method act; a plug-in has learn, act, save, load"),
    ("mine:Greedy", "mine:Greedy.needs_knowledge must be True or False, got 'yes'"),
    ("mine:", "'mine:' is not of the form 'package.module:Factory'"),
])
def test_a_plugin_that_cannot_be_used_is_one_line_naming_the_file_and_field(tmp_path, learner, expect):
    path = plugin_folder(tmp_path, learner)
    with pytest.raises(DefinitionError) as info:
        suite_named(str(path))
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{path.parent / 'methods.toml'}: field 'mine.learner': "), msg
    assert expect in msg, msg


def test_plugin_params_pass_through_but_must_be_a_table(tmp_path):
    suite = suite_named(str(plugin_folder(tmp_path, params='{ anything = [1, "two"] }')))
    with extended(suite.definitions):
        assert plan(suite).trials[-1].params == {"anything": [1, "two"]}
    with pytest.raises(DefinitionError, match="field 'mine.params': must be a table"):
        suite_named(str(plugin_folder(tmp_path, params='"fast"')))


def test_a_plugin_trains_one_seed_per_block(tmp_path):
    the_plan = plan(suite_named(str(plugin_folder(tmp_path))), seeds=3)
    sizes = {(g[0].method.name, len(g)) for g in blocks(the_plan.trials, cpus=1)}
    assert sizes == {("ppo", 3), ("mine", 1)}
    assert {len(g) for g in blocks(the_plan.trials, cpus=1, seeds_per_trial=3) if g[0].method.name == "mine"} == {1}


def test_on_a_cluster_the_plugins_package_is_shipped_with_the_suites(tmp_path):
    suite = suite_named(str(EXAMPLE))
    with extended(suite.definitions):
        methods = [t.method for t in plan(suite).trials]
    modules = cluster_runtime_env(methods)["py_modules"]
    assert [m.name for m in modules] == ["rlbnk", "rlbnk_baselines", "suites", "kickstart_reinforce"]
    assert modules[-1] == EXAMPLE.parent / "kickstart_reinforce" and (modules[-1] / "__init__.py").exists()
    assert [m.name for m in cluster_runtime_env([])["py_modules"]] == ["rlbnk", "rlbnk_baselines", "suites"]


def good(episode, steps, length=5, **changes):
    return {"episode": episode, "env_steps": steps, "length": length, "true_return": 5.0, "agent_return": 5.0,
            **changes}


@pytest.mark.parametrize("items,expect", [
    ([good(2, 5)], "episode 1: episode is 2; episodes are numbered 1, 2, ... in order"),
    ([good(1, 5), good(1, 10)], "episode 2: episode is 1"),
    ([good(1, 5), good(2, 7)], "env_steps 7 must count every step so far: at least 5 (the episodes before) + 5"),
    ([good(1, 5.0)], "env_steps must be an integer, got 5.0"),
    ([good(1, 5, length=0)], "length must be >= 1"),
    ([good(1, 5, true_return=math.nan)], "true_return must be finite, got nan"),
    ([good(1, 5, agent_return=math.inf)], "agent_return must be finite, got inf"),
    ([good(1, 5, true_return="5")], "true_return must be a number"),
    ([good(1, 5, knowledge_share=1.5)], "knowledge_share must be in [0, 1] or NaN, got 1.5"),
    ([good(1, 5, wall_time=-1.0)], "wall_time must be a finite number of seconds >= 0"),
    ([good(1, 5, reward=1.0)], "unknown field 'reward'"),
    ([{"episode": 1, "env_steps": 5, "length": 5, "true_return": 5.0}], "missing field 'agent_return'"),
    ([(1, 5, 5, 5.0, 5.0, 0.0, 0.1)], "got tuple; allowed: rlbnk_baselines.records.EpisodeRecord or a dict"),
    ([good(1, 5), good(2, 10)], "learn() stopped after 2 of 3 episodes"),
    ([good(1, 5), good(2, 10), good(3, 15), good(4, 20)], "learn() yielded more than the 3 episodes asked for"),
])
def test_bad_records_fail_with_a_clear_message(items, expect):
    with pytest.raises(PluginRecordError) as info:
        list(checked_records(iter(items), 3, "pkg:Learner"))
    assert str(info.value).startswith("plug-in pkg:Learner: ") and expect in str(info.value), str(info.value)


def test_good_records_pass_and_a_dict_may_leave_out_share_and_wall_time():
    items = [good(1, 5), EpisodeRecord(2, 12, 7, 7.0, 0.0, math.nan, 0.5), good(3, 20, length=8, knowledge_share=1)]
    out = list(checked_records(iter(items), 3, "pkg:Learner"))
    assert [i for i, _ in out] == [0, 0, 0] and [r.episode for _, r in out] == [1, 2, 3]
    assert out[0][1].knowledge_share == 0.0 and out[0][1].wall_time >= 0.0 and math.isnan(out[1][1].knowledge_share)
    assert isinstance(out[2][1].knowledge_share, float)


def test_the_plugins_env_starts_where_the_built_in_learners_do():
    task = load_tasks()["cartpole"]
    env = plugin_env({"setting": {"physics": {"gravity": 12.0}, "sparse_T": 25, "sparse_flush": False}}, task, 7)
    first, _ = env.reset()
    np.testing.assert_array_equal(first, VectorCartPole(1, gravity=12.0).reset([7])[0])
    assert env.unwrapped.gravity == 12.0 and env.unwrapped.length == 0.5
    _, reward, *_, info = env.step(0)
    assert reward == 0.0 and info["true_reward"] == 1.0  # the sparse-reward wrapper
    assert not np.array_equal(env.reset()[0], first)  # later resets continue the stream

    def samples():
        env = plugin_env({"setting": {"physics": {}, "sparse_T": None, "sparse_flush": False}}, task, 7)
        return [int(env.action_space.sample()) for _ in range(20)]

    assert samples() == samples()  # the action space follows the trial seed too


def test_the_evaluations_see_the_plugins_act_row_by_row():
    class Learner:
        def act(self, obs):
            return int(obs[0] > 0)

    policy = PluginPolicy(Learner(), 2, "pkg:L")
    actions, knowledge = policy.decide_batch(np.array([[-1.0, 0], [1.0, 0], [2.0, 0]]))
    assert actions.tolist() == [0, 1, 1] and knowledge.tolist() == [False, False, False]
    bad = type("Bad", (), {"act": lambda self, obs: 2, "save": lambda self, path: None})()
    with pytest.raises(PluginError, match=r"act\(\) returned 2; allowed: an int in 0..1"):
        PluginPolicy(bad, 2, "pkg:L").act_batch(np.zeros((1, 4)))
    with pytest.raises(PluginError, match=r"save\(path\) wrote no file at the path it was given"):
        PluginPolicy(bad, 2, "pkg:L").saved_bytes()


def trial_spec(path, run_dir, method, seed=0, episodes=None):
    suite = suite_named(str(path))
    the_plan = plan(suite, seeds=seed + 1, episodes=episodes, smoke=True)
    t = next(t for t in the_plan.trials if t.method.name == method and t.seed == seed)
    with extended(suite.definitions):
        artifacts = prepare_artifacts(the_plan, run_dir, [t], log=lambda *_: None)
    spec = make_spec(run_dir, suite.name, t.setting, t.method, [seed], t.episodes, t.params,
                     *artifacts[artifact_key(t)])
    spec["definitions"] = suite.definitions  # as the runner sends it
    return spec


def test_a_plugin_yielding_a_bad_record_fails_its_trial_and_writes_no_records(tmp_path):
    path = plugin_folder(tmp_path, params='{ bad = { "3" = { true_return = nan } } }')
    spec = trial_spec(path, tmp_path / "run", "mine")
    with pytest.raises(PluginRecordError, match="episode 3: true_return must be finite, got nan"):
        run_trial(spec)
    trials = tmp_path / "run" / "trials"
    assert not list(trials.glob("*.parquet"))
    assert "PluginRecordError: plug-in mine:Random: learn() yielded a bad record for episode 3" in (
        trials / "cartpole__mine__seed0.error").read_text()
    spec = trial_spec(plugin_folder(tmp_path, params="{ extra = 1 }"), tmp_path / "run2", "mine")
    with pytest.raises(PluginRecordError, match="yielded more than the 4 episodes"):
        run_trial(spec)  # caught before the last record, so no complete-looking record file
    assert not list((tmp_path / "run2" / "trials").glob("*.parquet"))


def test_a_plugins_trained_policy_is_evaluated_under_noise_through_its_act(tmp_path):
    path = plugin_folder(tmp_path, params="{ action = 1 }",
                         setting="noise = { phi = [0.1, 0.3], rollouts = 5 }\n")
    spec = trial_spec(path, tmp_path / "run", "mine")
    run_trial(spec)
    records = pd.read_parquet(tmp_path / "run" / "trials" / "cartpole__mine__seed0.parquet")
    for phi in (0.1, 0.3):
        rows = records[records["setting"] == f"cartpole_phi{phi:.2f}"]
        assert len(rows) == 5 and (rows["after_episode"] == 4).all() and (rows["noise_phi"] == phi).all()
        assert rows["length"].max() < 20  # always pushing right (act = 1) drops the pole within a few steps
    assert len(phases.checkpoint_rows(records, "cartpole")) == protocol.EVAL_EPISODES


@pytest.fixture(scope="module")
def example_trial(tmp_path_factory):
    """The shipped plug-in, one seed at the example suite's smoke budget, run twice (no Ray)."""
    base = tmp_path_factory.mktemp("example")
    frames = []
    for name in ("a", "b"):
        spec = trial_spec(EXAMPLE, base / name, "kickstart")
        run_trial(spec)
        frames.append(pd.read_parquet(base / name / "trials" / "cartpole__kickstart__seed0.parquet"))
    return spec, frames


def test_the_example_plugin_is_measured_by_the_suites_protocol(example_trial):
    spec, (records, _) = example_trial
    assert spec["knowledge_path"] and spec["seeds"] == [0]  # needs_knowledge: the runner built its teacher
    train = records[records["phase"] == "train"]
    assert train["episode"].tolist() == list(range(1, 13)) and (train["knowledge_share"] == 0.0).all()
    assert np.all(np.diff(train["env_steps"]) == train["length"].iloc[1:].to_numpy())
    evals = phases.checkpoint_rows(records, "cartpole")
    assert (evals["after_episode"] == 12).all() and len(evals) == protocol.EVAL_EPISODES
    assert (evals["env_steps"] == train["env_steps"].iloc[-1]).all()


def test_the_example_plugins_final_policy_is_saved_and_replays_its_last_checkpoint(example_trial):
    from suites.execution.evaluation import greedy_episodes
    from suites.execution.reevaluate import reevaluate
    from suites.store.policies import load_policy, policy_path

    spec, (records, _) = example_trial
    run_dir = Path(spec["run_dir"])
    saved = load_policy(policy_path(run_dir, "cartpole__kickstart__seed0"), run_dir)
    assert saved.meta["kind"] == "plugin" and saved.meta["knowledge"]["file"] == Path(spec["knowledge_path"]).name
    task = load_tasks()["cartpole"]
    from suites.envs.vector import make_vector_env

    replay = greedy_episodes(saved.decide_batch, make_vector_env(task, protocol.EVAL_EPISODES), saved.meta["eval_seeds"])
    final = phases.checkpoint_rows(records, "cartpole")
    assert replay["true_return"].tolist() == final["true_return"].tolist()
    frame = reevaluate(run_dir, physics={"gravity": 12.0}, log=lambda *_: None)[1]
    assert set(frame["method"]) == {"kickstart"} and (frame["gravity"] == 12.0).all() and len(frame) == 10


def test_the_example_plugins_records_follow_its_seed(example_trial):
    _, (a, b) = example_trial
    keep = [c for c in COLUMNS if c not in WALL_TIME_COLUMNS]
    pd.testing.assert_frame_equal(a[keep], b[keep])


def test_the_example_plugin_saves_and_loads_its_policy(example_trial, tmp_path):
    from suites.store.knowledge import load_knowledge

    spec, _ = example_trial
    suite = suite_named(str(EXAMPLE))
    with extended(suite.definitions):
        from kickstart_reinforce import KickstartedReinforce  # the folder is on sys.path now

        task = load_tasks()["cartpole"]
    knowledge = load_knowledge(spec["knowledge_path"])[0]
    trained = KickstartedReinforce(task, {}, 3, knowledge)
    for _ in trained.learn(plugin_env(spec, task, 3), 5):
        pass
    trained.save(tmp_path / "policy.npz")
    fresh = KickstartedReinforce(task, {}, 4, knowledge)
    obs = np.random.default_rng(0).uniform(-0.2, 0.2, size=(200, 4)).astype(np.float32)
    assert [fresh.act(o) for o in obs] != [trained.act(o) for o in obs]
    fresh.load(tmp_path / "policy.npz")
    assert [fresh.act(o) for o in obs] == [trained.act(o) for o in obs]


@pytest.mark.slow
def test_the_example_runs_and_appears_in_the_report_and_the_leaderboard(tmp_path):
    run_dir = tmp_path / "run"
    out = cli("run", str(EXAMPLE.relative_to(ROOT)), "--smoke", "--num-cpus", "1", "--out", str(run_dir),
              "--cache-dir", str(tmp_path / "cache"), "--no-report")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "cartpole__kickstart__seeds0" in out.stdout
    records = pd.read_parquet(run_dir / "records.parquet")
    assert set(records["method"]) == {"ppo", "rlbnk_switch", "kickstart"}
    mine = records[records["method"] == "kickstart"]
    assert (mine["phase"] == "train").sum() == 12 and len(phases.checkpoint_rows(mine, "cartpole")) == 10
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["trials"]["cartpole__kickstart__seed0"]["knowledge"].startswith("knowledge-")
    assert cli("report", str(run_dir)).returncode == 0
    report = (run_dir / "report" / "report.md").read_text()
    assert "Kickstarted REINFORCE" in report
    board = cli("leaderboard", str(run_dir), "--out", str(tmp_path / "board"))
    assert board.returncode == 0, board.stderr
    table = pd.read_csv(tmp_path / "board" / "leaderboard.csv")
    row = table[table["method"] == "kickstart"].iloc[0]
    assert row["label"] == "Kickstarted REINFORCE" and row["kind"] == "learner" and row["scored_by"] == "greedy evaluation"
    assert row["demonstrations"] == 2000  # it used the demonstrations, through its knowledge module
    assert "Kickstarted REINFORCE" in (tmp_path / "board" / "leaderboard.md").read_text()
    # its saved policy, played and re-evaluated like the built-in learners'
    shown = cli("watch", str(run_dir), "--setting", "cartpole", "--method", "kickstart", "--seed", "0")
    assert shown.returncode == 0, shown.stderr
    assert (run_dir / "watch" / "cartpole__kickstart__seed0.gif").stat().st_size > 1000
    noisy = cli("evaluate", str(run_dir), "--noise", "0.3")
    assert noisy.returncode == 0, noisy.stderr
    assert "| cartpole@noise0.30 | kickstart |" in noisy.stdout and "(60 records of 3 policies)" in noisy.stdout


@pytest.mark.slow
def test_on_a_cluster_the_workers_import_the_shipped_package(cluster, tmp_path):  # noqa: F811
    where = tmp_path / "where.txt"
    path = plugin_folder(tmp_path, learner="mine:Where", params=f'{{ out = "{where}" }}')
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=str(ROOT), HOME=str(tmp_path), RAY_AUTH_TOKEN_PATH=cluster["token"])
    out = subprocess.run([sys.executable, "-m", "suites", "run", str(path), "--smoke", "--address", cluster["address"],
                          "--out", str(tmp_path / "run"), "--cache-dir", str(tmp_path / "cache"), "--no-report"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    imported = Path(where.read_text())
    assert imported.name == "__init__.py" and imported.parent.name == "mine"
    assert path.parent not in imported.parents  # Ray's copy of the package, not the folder's
    assert set(pd.read_parquet(tmp_path / "run" / "records.parquet")["method"]) == {"ppo", "mine"}
