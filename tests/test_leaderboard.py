import numpy as np
import pandas as pd

from suites.analysis.html import markdown_to_html
from suites.analysis.leaderboard import bootstrap_ranks, collect, leaderboard, to_markdown
from suites.store import runs


def test_bootstrap_ranks_share_ties_and_order_clear_winners():
    ranks = bootstrap_ranks({"a": np.full(3, 500.0), "b": np.array([1.0, 2, 3]), "c": np.full(3, 500.0)})
    assert (ranks["a"] == 1).all() and (ranks["c"] == 1).all()  # two perfect policies: both first
    assert (ranks["b"] == 3).all()
    close = bootstrap_ranks({"x": np.array([5.0, 6, 7]), "y": np.array([5.5, 6.5, 4.0])}, n_boot=500)
    assert 0 < (close["x"] == 1).mean() < 1  # overlapping seeds: the rank is uncertain


def test_leaderboard_table_ranks_by_mean_with_ci():
    per_seed = pd.DataFrame({"setting": "s", "method": ["ppo"] * 3 + ["rlbnk_switch"] * 3, "seed": [0, 1, 2] * 2,
                             "final": [100.0, 120, 110, 300, 310, 290]})
    costs = {("s", "ppo"): {"env_steps": 1000, "wall_time_s": 2.0, "machine": "m", "demonstrations": 0}}
    table = leaderboard(per_seed, costs)
    assert table["method"].tolist() == ["rlbnk_switch", "ppo"]
    assert table["rank"].tolist() == [1, 2]
    top = table.iloc[0]
    assert top["ci_low"] <= top["final_mean"] <= top["ci_high"] and top["p_rank1"] == 1.0
    md = to_markdown(table)
    assert "| 1 | RLBNK-switch |" in md and "## s" in md


def test_greedy_returns_rank_when_every_method_has_them():
    per_seed = pd.DataFrame({"setting": "s", "method": ["ppo"] * 3 + ["rlbnk_switch"] * 3, "seed": [0, 1, 2] * 2,
                             "final": [100.0, 120, 110, 300, 310, 290], "final_eval": [500.0, 480, 490, 200, 210, 190]})
    table = leaderboard(per_seed, {})
    assert table["method"].tolist() == ["ppo", "rlbnk_switch"] and set(table["scored_by"]) == {"greedy evaluation"}
    assert "Scored by greedy evaluation." in to_markdown(table)
    per_seed.loc[0, "final_eval"] = float("nan")  # one seed without a checkpoint: the training curve for all
    assert leaderboard(per_seed, {})["method"].tolist() == ["rlbnk_switch", "ppo"]


def test_markdown_to_html_subset():
    page = markdown_to_html("# T\n\nsome **bold** `x`\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n![f](f.png)\n\n- item")
    assert "<h1>T</h1>" in page and "<strong>bold</strong>" in page and "<code>x</code>" in page
    assert "<th>a</th>" in page and "<td>2</td>" in page and '<img src="f.png"' in page and "<li>item</li>" in page
    assert "---" not in page


def test_a_learners_checkpoints_are_not_ranked_as_a_fixed_policy(tmp_path):
    """One run folder with PPO's training and greedy checkpoints, the expert's evaluations and PPO's
    noise rollouts: one row per (setting, method, seed), each from its own kind of rows."""
    base = {"suite": "s", "seed": 0, "length": 10, "agent_return": 0.0, "knowledge_share": 0.0, "wall_time": 1.0}
    rows = [{"setting": "cartpole", "method": "ppo", "phase": "train", "after_episode": 0, "episode": e,
             "env_steps": 10 * e, "true_return": 100.0} for e in range(1, 61)]
    rows += [{"setting": "cartpole", "method": "ppo", "phase": "eval", "after_episode": a, "episode": k,
              "env_steps": 10 * a, "true_return": 500.0} for a in (50, 60) for k in range(1, 11)]
    rows += [{"setting": "cartpole", "method": "expert", "phase": "eval", "after_episode": 0, "episode": k,
              "env_steps": 500 * k, "true_return": 480.0} for k in range(1, 6)]
    rows += [{"setting": "cartpole_phi0.10", "method": "ppo", "phase": "eval", "after_episode": 60, "episode": k,
              "env_steps": 50 * k, "true_return": 50.0} for k in range(1, 4)]
    runs.write_manifest(tmp_path, {"run_format": runs.RUN_FORMAT, "suite": {"name": "s", "settings": [
        {"name": "cartpole", "task": "cartpole", "noise": [0.1]}]}})
    pd.DataFrame([{**base, **r} for r in rows], columns=runs.COLUMNS).to_parquet(tmp_path / "records.parquet")
    per_seed, costs = collect([tmp_path])
    final = per_seed.set_index(["setting", "method"])["final"]
    assert final.to_dict() == {("cartpole", "ppo"): 100.0, ("cartpole", "expert"): 480.0,
                               ("cartpole_phi0.10", "ppo"): 50.0}
    assert costs[("cartpole", "ppo")]["env_steps"] == 600  # the training's steps; checkpoints add none
