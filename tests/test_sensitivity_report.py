"""The sensitivity section: cells from the settings' factors, the heatmaps, the Lambda curve and the
claims tested per cell, on a synthetic per-seed table whose effects are known."""

import numpy as np
import pandas as pd
from PIL import Image

from suites.analysis import sensitivity
from suites.definition.claims import load_claims
from suites.definition.registry import load_methods, load_tasks

METRICS = ("jump_start", "final", "auc", "final_eval", "eval_after_200")


def settings():
    out = [{"name": "sens", "task": "cartpole", "factors": {}}]
    for expert in ("ppo", "ppo100"):
        for n in (150, 2000):
            out.append({"name": f"sens-expert{expert}-pairs{n}", "task": "cartpole", "expert": expert,
                        "demo_pairs": n, "factors": {"expert": expert, "demo_pairs": n}})
    for lam in (0.6, 0.8, 0.95):
        out.append({"name": f"sens-lambda{lam}", "task": "cartpole", "switch_threshold": lam,
                    "factors": {"switch_threshold": lam}})
    return out


def table(rng):
    """PPO at 100; switch at +200 with the ppo expert and 2000 pairs, +0 elsewhere; Lambda 0.95 at -50."""
    rows = []
    for seed in range(6):
        rows.append({"setting": "sens", "method": "ppo", "seed": seed, **{m: 100 + rng.normal(0, 5) for m in METRICS}})
        for s in settings()[1:]:
            good = s.get("expert") == "ppo" and s.get("demo_pairs") == 2000
            shift = 200 if good else -50 if s.get("switch_threshold") == 0.95 else 0
            if "switch_threshold" in s:
                shift = -50 if s["switch_threshold"] == 0.95 else 200
            rows.append({"setting": s["name"], "method": "rlbnk_switch", "seed": seed,
                         **{m: 100 + shift + rng.normal(0, 5) for m in METRICS}})
    return pd.DataFrame(rows).assign(episodes_to_solved=np.nan)


def test_cells_and_differences_follow_the_factors():
    tasks, methods = load_tasks(), load_methods()
    t = sensitivity.factor_table(table(np.random.default_rng(0)), settings(), tasks, methods)
    ppo = t[t["method"] == "ppo"]
    assert ppo[list(sensitivity.FACTORS)].isna().all().all()  # PPO depends on none
    cells = sensitivity.cells(t)
    assert {(c["demonstrator"], c["demo_pairs"]) for c in cells} == {("ppo", 150), ("ppo", 2000), ("ppo100", 150),
                                                                     ("ppo100", 2000)}
    good = next(c for c in cells if c["demonstrator"] == "ppo" and c["demo_pairs"] == 2000
                and c["switch_threshold"] == 0.8)
    d, p, n = sensitivity.difference(t, good, "final_eval")
    assert 190 < d < 210 and p < 1e-6 and n == 6
    weak = next(c for c in cells if c["demonstrator"] == "ppo100" and c["demo_pairs"] == 150)
    assert abs(sensitivity.difference(t, weak, "final_eval")[0]) < 15


def test_section_draws_the_figures_and_names_where_the_claims_hold(tmp_path):
    tasks, methods = load_tasks(), load_methods()
    lines = sensitivity.section(table(np.random.default_rng(1)), settings(), tasks, methods, load_claims(), tmp_path)
    text = "\n".join(lines)
    for png in ("fig_sensitivity_heatmaps.png", "fig_sensitivity_lambda.png"):
        assert f"]({png})" in text
        with Image.open(tmp_path / png) as image:
            assert image.size[0] > 600
    regions = pd.read_csv(tmp_path / "sensitivity_claims.csv")
    jump = regions[regions["claim"] == "fig7-cartpole-switch-jumpstart"].set_index("cell")["verdict"]
    assert jump["ppo, 2000 pairs"] == "reproduced"
    assert jump["ppo, 2000 pairs, Lambda 0.95"] == "not reproduced"
    assert jump["ppo100, 150 pairs"] != "reproduced"
    assert "- `fig7-cartpole-switch-jumpstart`, " in text and "holds in " in text
