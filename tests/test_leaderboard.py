import numpy as np
import pandas as pd

from suites.analysis.html import markdown_to_html
from suites.analysis.leaderboard import bootstrap_ranks, leaderboard, to_markdown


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


def test_markdown_to_html_subset():
    page = markdown_to_html("# T\n\nsome **bold** `x`\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n![f](f.png)\n\n- item")
    assert "<h1>T</h1>" in page and "<strong>bold</strong>" in page and "<code>x</code>" in page
    assert "<th>a</th>" in page and "<td>2</td>" in page and '<img src="f.png"' in page and "<li>item</li>" in page
    assert "---" not in page
