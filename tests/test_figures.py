"""The report's figures: what the bands, bars, styles and legends of suites.analysis.figures and the
probability-of-improvement panel of suites.analysis.improvement show."""

import itertools
import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from suites.analysis import figures, improvement, stats
from suites.analysis.figures import STYLES, draw_learning_curves, draw_noise, group_figure, mean_ci, method_style
from suites.analysis.improvement import poi_figure, poi_table
from suites.definition.registry import load_methods, noise_setting_name

METHODS = load_methods()
CAP = 500.0


def training(method, returns, setting="cartpole"):
    """Training rows of one method: ``returns`` is (n_seeds, n_episodes)."""
    return pd.DataFrame([{"setting": setting, "method": method, "seed": s, "phase": "train", "episode": e + 1,
                          "true_return": float(r)}
                         for s, row in enumerate(np.asarray(returns)) for e, r in enumerate(row)])


def evaluation(method, returns, after_episode=None, setting="cartpole", seed=0):
    rows = pd.DataFrame({"setting": setting, "method": method, "seed": seed, "phase": "eval",
                         "episode": np.arange(1, len(returns) + 1), "true_return": np.asarray(returns, float)})
    if after_episode is not None:
        rows["after_episode"] = after_episode
    return rows


def capped_runs(n_seeds=5, episodes=60, seed=0):
    """CartPole-like returns: some seeds sit at the 500 cap, others far below it."""
    rng = np.random.default_rng(seed)
    level = np.linspace(50, 700, n_seeds)[:, None] + rng.normal(0, 40, (n_seeds, episodes))
    return np.clip(level, 0, CAP)


def styles_for(*names):
    return figures.method_colors(names, METHODS)


def captured(monkeypatch, module):
    """Figures that ``module`` would save, kept open for inspection instead."""
    figs = []
    monkeypatch.setattr(module, "save_figure", lambda fig, out, stem: figs.append(fig))
    return figs


# ------------------------------------------------------------------------------------------ bands
def test_the_band_is_the_bootstrap_ci_of_the_mean_and_stays_within_the_seeds():
    runs = capped_runs()
    stack = np.stack([figures.metrics.moving_average(r, figures.SMOOTH) for r in runs])
    assert (stack.mean(0) + stack.std(0)).max() > CAP  # what a mean +- std band did on this data
    low, high = mean_ci(stack)
    assert np.all(low >= stack.min(0) - 1e-9) and np.all(high <= stack.max(0) + 1e-9)
    assert high.max() <= CAP
    assert np.all(high - low < stack.max(0) - stack.min(0))  # narrower than the seeds' range
    assert np.all((low <= stack.mean(0)) & (stack.mean(0) <= high))
    for k in (0, 17, stack.shape[1] - 1):  # each point's interval is stats.bootstrap_ci on its column
        np.testing.assert_allclose((low[k], high[k]), stats.bootstrap_ci(stack[:, k]), rtol=1e-12)


def test_the_drawn_band_and_line_are_the_ci_and_the_mean():
    runs = capped_runs()
    fig, ax = plt.subplots()
    entries = draw_learning_curves(ax, training("ppo", runs), evaluation("expert", [CAP] * 3).iloc[:0],
                                   styles_for("ppo"), "t")
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    line = entries["ppo"].handle.get_ydata()
    plt.close(fig)
    stack = np.stack([figures.metrics.moving_average(r, figures.SMOOTH) for r in runs])
    low, high = mean_ci(stack)
    np.testing.assert_allclose(line, stack.mean(0))
    assert band.max() == pytest.approx(high.max()) and band.min() == pytest.approx(low.min())
    assert band.max() <= CAP


def test_the_same_records_give_the_same_png_and_pdf_bytes(tmp_path):
    records = pd.concat([training("ppo", capped_runs()), training("dqfd", capped_runs(episodes=30, seed=1)),
                         evaluation("expert", [CAP] * 10, after_episode=0)])
    setting = {"name": "cartpole", "figure": "Figure 7(a)"}
    out = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        png = group_figure("normal", [setting], records, METHODS, styles_for("ppo", "dqfd", "expert"), tmp_path / name)
        out.append([(tmp_path / name / png).read_bytes(), (tmp_path / name / "fig_normal.pdf").read_bytes()])
    assert out[0] == out[1]


# ----------------------------------------------------------------------------------------- styles
def _lab(hex_color: str, cvd=None) -> np.ndarray:
    """CIE L*a*b* (D65) of an sRGB colour, optionally as seen with a colour-vision deficiency."""
    rgb = np.array([int(hex_color[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    if cvd is not None:
        lin = np.clip(cvd @ lin, 0, 1)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]) @ lin
    f = [v ** (1 / 3) if v > 0.008856 else 7.787 * v + 16 / 116 for v in xyz / [0.95047, 1.0, 1.08883]]
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def _ciede2000(lab1, lab2) -> float:
    """CIEDE2000 colour difference (Sharma, Wu & Dalal 2005)."""
    (l1, a1, b1), (l2, a2, b2) = lab1, lab2
    c_bar = (math.hypot(a1, b1) + math.hypot(a2, b2)) / 2
    g = 0.5 * (1 - math.sqrt(c_bar ** 7 / (c_bar ** 7 + 25 ** 7)))
    a1, a2 = a1 * (1 + g), a2 * (1 + g)
    c1, c2 = math.hypot(a1, b1), math.hypot(a2, b2)
    h1, h2 = math.degrees(math.atan2(b1, a1)) % 360, math.degrees(math.atan2(b2, a2)) % 360
    dh = 0.0 if c1 * c2 == 0 else (h2 - h1 + 180) % 360 - 180
    d_hue = 2 * math.sqrt(c1 * c2) * math.sin(math.radians(dh / 2))
    l_bar, c_bar = (l1 + l2) / 2, (c1 + c2) / 2
    h_bar = h1 + h2 if c1 * c2 == 0 else ((h1 + h2) / 2 + (180 if abs(h1 - h2) > 180 else 0)) % 360
    t = (1 - 0.17 * math.cos(math.radians(h_bar - 30)) + 0.24 * math.cos(math.radians(2 * h_bar))
         + 0.32 * math.cos(math.radians(3 * h_bar + 6)) - 0.20 * math.cos(math.radians(4 * h_bar - 63)))
    s_l = 1 + 0.015 * (l_bar - 50) ** 2 / math.sqrt(20 + (l_bar - 50) ** 2)
    s_c, s_h = 1 + 0.045 * c_bar, 1 + 0.015 * c_bar * t
    r_t = (-2 * math.sqrt(c_bar ** 7 / (c_bar ** 7 + 25 ** 7))
           * math.sin(math.radians(60 * math.exp(-(((h_bar - 275) / 25) ** 2)))))
    dl, dc, dhh = (l2 - l1) / s_l, (c2 - c1) / s_c, d_hue / s_h
    return math.sqrt(dl ** 2 + dc ** 2 + dhh ** 2 + r_t * dc * dhh)


# Machado, Oliveira & Fernandes (2009), severity 1.0, on linear RGB
CVD = {"deutan": np.array([[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413],
                           [-0.011820, 0.042940, 0.968881]]),
       "protan": np.array([[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216],
                           [-0.003882, -0.048116, 1.051998]])}


def test_the_colour_difference_is_ciede2000():
    assert _ciede2000((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485)) == pytest.approx(2.0425, abs=1e-4)
    assert _ciede2000((50.0, 2.5, 0.0), (73.0, 25.0, -18.0)) == pytest.approx(27.1492, abs=1e-4)
    # the three oranges the generalization figure used to draw are below the bar the table meets
    assert min(_ciede2000(_lab(a), _lab(b))
               for a, b in itertools.combinations(["#de8f05", "#d55e00", "#ca9161"], 2)) < 20


def test_every_shipped_method_has_its_own_colour_and_line_style():
    looks = {name: method_style(name) for name in METHODS}
    assert set(METHODS) <= set(STYLES)  # no shipped method falls back to a hashed style
    assert len(set(looks.values())) == len(looks)
    for (m1, s1), (m2, s2) in itertools.combinations(looks.items(), 2):
        assert _ciede2000(_lab(s1.color), _lab(s2.color)) >= 20, (m1, m2)
        # colours that a colour-blind reader may confuse are told apart by their dashes
        if any(_ciede2000(_lab(s1.color, cvd), _lab(s2.color, cvd)) < 12 for cvd in CVD.values()):
            assert s1.ls != s2.ls, (m1, m2)


def test_a_method_looks_the_same_whatever_shares_the_figure():
    assert styles_for("ppo", "ppo_finetune")["ppo_finetune"] == styles_for("ppo_finetune")["ppo_finetune"]
    # an unknown method: a style of its own, from its name alone (sha256, not the salted hash())
    assert method_style("my_new_method") == method_style("my_new_method") == ("#CC6677", (0, (1.5, 1)))
    shipped = set(STYLES.values())
    assert all(method_style(f"m{i}") not in shipped for i in range(30))


# ---------------------------------------------------------------------------------------- legends
def legend_texts(fig) -> list[str]:
    return [t.get_text() for t in fig.legends[0].get_texts()]


def test_a_curve_that_ends_early_says_so_in_the_legend(monkeypatch, tmp_path):
    figs = captured(monkeypatch, figures)
    records = pd.concat([training("ppo", capped_runs(3, 300)), training("dqfd", capped_runs(5, 100))])
    group_figure("normal", [{"name": "cartpole"}], records, METHODS, styles_for("ppo", "dqfd"), tmp_path)
    assert legend_texts(figs[0]) == ["PPO (n=3)", "DQfD (n=5, ends at episode 100)"]


def test_the_shared_legend_names_the_panels_a_curve_ends_early_in(monkeypatch, tmp_path):
    figs = captured(monkeypatch, figures)
    records = pd.concat([training("ppo", capped_runs(3, 300), "a"), training("dqfd", capped_runs(3, 100), "a"),
                         training("ppo", capped_runs(3, 100), "b"), training("dqfd", capped_runs(3, 100), "b"),
                         training("ppo", capped_runs(3, 300), "c"), training("dqfd", capped_runs(3, 80), "c")])
    settings = [{"name": n} for n in "abc"]
    group_figure("g", settings, records, METHODS, styles_for("ppo", "dqfd"), tmp_path)
    assert legend_texts(figs[0]) == ["PPO (n=3)", "DQfD (n=3, ends at episode 100 in a, 80 in c)"]


def test_the_shared_legend_gives_each_panels_seed_count_when_they_differ(monkeypatch, tmp_path):
    figs = captured(monkeypatch, figures)
    records = pd.concat([training("ppo", capped_runs(10, 100), "a"), training("ppo", capped_runs(5, 100), "b"),
                         training("dqfd", capped_runs(5, 100), "a"), training("dqfd", capped_runs(5, 100), "b")])
    group_figure("g", [{"name": "a"}, {"name": "b"}], records, METHODS, styles_for("ppo", "dqfd"), tmp_path)
    assert legend_texts(figs[0]) == ["PPO (n=10 in a, n=5 in b)", "DQfD (n=5)"]


# ------------------------------------------------------------------------------------ flat lines
def flat_lines(ax) -> dict[str, float]:
    return {line.get_color(): line.get_ydata()[0] for line in ax.lines if len(line.get_xdata()) == 2
            and line.get_xdata()[0] == 0 and line.get_xdata()[1] == 1}


@pytest.mark.parametrize("column", ["absent", "zero", "nan"])
def test_fixed_policy_lines_ignore_checkpoint_rows(column):
    train = training("ppo", capped_runs(3, 120))
    fixed = evaluation("expert", [CAP, CAP - 10], after_episode=None if column == "absent" else
                       (0 if column == "zero" else math.nan))
    if column == "absent":
        evals = fixed
    else:  # a stray expert row after training and a learner's checkpoints, neither a flat line
        evals = pd.concat([fixed, evaluation("expert", [0.0], after_episode=50),
                           evaluation("ppo", [100.0, 120.0], after_episode=50),
                           evaluation("ppo", [300.0], after_episode=100),
                           evaluation("ppo", [200.0], after_episode=100, seed=1)])
    fig, ax = plt.subplots()
    entries = draw_learning_curves(ax, train, evals, styles_for("ppo", "expert"), "t")
    assert flat_lines(ax) == {STYLES["expert"].color: CAP - 5}
    assert entries["expert"].detail == "mean of 2 evaluation episodes"
    if column != "absent":
        (markers,) = [ln for ln in ax.lines if ln.get_marker() == "o"]
        assert list(markers.get_xdata()) == [50, 100]
        assert list(markers.get_ydata()) == [110.0, 250.0]  # per seed first: (300 + 200) / 2 at 100
        assert "__checkpoints__" in entries
    else:
        assert "__checkpoints__" not in entries
    plt.close(fig)


# ----------------------------------------------------------------------------------------- noise
def test_noise_bars_are_the_ci_of_the_mean_over_seeds():
    setting = {"name": "noise", "noise": [0.1, 0.3]}
    rng = np.random.default_rng(3)
    rows = []
    for seed, phi in itertools.product(range(4), setting["noise"]):
        returns = np.clip(rng.normal(450 - 600 * phi + 40 * seed, 150, 50), 0, CAP)
        rows.append(evaluation("ppo", returns, setting=noise_setting_name("noise", phi), seed=seed).assign(noise_phi=phi))
    evals = pd.concat(rows)
    fig, ax = plt.subplots()
    entries = draw_noise(ax, evals, setting, styles_for("ppo"))
    (bars,) = ax.collections  # the error bars, one segment per Phi
    plt.close(fig)
    assert entries["ppo"].detail == "4 seeds x 50 rollouts"
    for phi, segment in zip(setting["noise"], bars.get_segments()):
        per_seed = evals[evals["setting"] == noise_setting_name("noise", phi)].groupby("seed")["true_return"].mean()
        np.testing.assert_allclose(sorted(segment[:, 1]), stats.bootstrap_ci(per_seed.to_numpy()))
        assert per_seed.min() <= segment[:, 1].min() and segment[:, 1].max() <= per_seed.max() <= CAP


# ----------------------------------------------------------------------- probability of improvement
def per_seed_table():
    rows = [("a", "ppo", [1.0, 2.0, 3.0]), ("a", "rlbnk_switch", [2.0, 3.0, 4.0]), ("a", "expert", [3.0, 3.0, 3.0]),
            ("b", "ppo", [10.0, 20.0, 30.0, 40.0]), ("b", "dqfd", [5.0, 6.0]),
            ("c", "rlbnk_switch", [1.0, 2.0])]  # no PPO: no panel
    frame = pd.DataFrame([{"setting": s, "method": m, "seed": i, "final": v, "episodes": 100.0}
                          for s, m, values in rows for i, v in enumerate(values)])
    frame.loc[frame["method"] == "expert", "episodes"] = math.nan  # a fixed policy's evaluation row
    return frame


def test_poi_matches_stats_on_a_known_table():
    table = per_seed_table()
    poi = poi_table(table).set_index(["setting", "method"])
    assert list(poi.index) == [("a", "rlbnk_switch"), ("a", "expert"), ("b", "dqfd")]
    assert poi.loc[("a", "rlbnk_switch"), "poi"] == pytest.approx(7 / 9)  # 1.5 + 2.5 + 3 wins of 9 pairs
    assert poi.loc[("a", "expert"), "poi"] == pytest.approx(5 / 6)
    assert poi.loc[("b", "dqfd"), "poi"] == 0.0
    for (setting, method), row in poi.iterrows():
        x = table[(table["setting"] == setting) & (table["method"] == method)]["final"].to_numpy()
        y = table[(table["setting"] == setting) & (table["method"] == "ppo")]["final"].to_numpy()
        assert row["poi"] == stats.probability_of_improvement(x, y)
        ci = stats.stratified_bootstrap_ci({setting: (x, y)}, statistic=lambda r, s=setting: stats._poi_matrix(*r[s]))
        assert (row["low"], row["high"]) == ci
        assert 0 <= row["low"] <= row["high"] <= 1
        assert (row["n"], row["n_baseline"], row["metric"]) == (len(x), len(y), "final")


def test_poi_prefers_the_final_evaluation_and_counts_each_seed_once():
    table = per_seed_table()
    table["final_eval"] = -table["final"]  # greedy evaluations ranking the other way round
    checkpoints = table[table["method"] == "rlbnk_switch"].assign(episodes=math.nan, final=99.0, final_eval=99.0)
    poi = poi_table(pd.concat([table, checkpoints]), settings=["a"]).set_index("method")
    assert poi.loc["rlbnk_switch", "metric"] == "final_eval"
    assert poi.loc["rlbnk_switch", "n"] == 3  # its evaluation rows are not extra seeds
    assert poi.loc["rlbnk_switch", "poi"] == pytest.approx(2 / 9)
    table.loc[0, "final_eval"] = math.nan  # one seed without it: the whole setting uses final
    assert set(poi_table(table, settings=["a"])["metric"]) == {"final"}


def test_the_poi_panel_draws_the_table(monkeypatch, tmp_path):
    figs = captured(monkeypatch, improvement)
    table = per_seed_table()
    assert poi_figure(table, tmp_path, METHODS) == "fig_poi.png"
    axes = figs[0].axes
    assert [ax.get_title() for ax in axes[:2]] == ["a, PPO n=3", "b, PPO n=4"]  # seed counts differ
    expected = poi_table(table)
    for ax, (_, g) in zip(axes, expected.groupby("setting", sort=False)):
        points = sorted(ln.get_xdata()[0] for ln in ax.lines if ln.get_marker() == "o")
        assert points == sorted(g["poi"])
        assert any(list(ln.get_xdata()) == [0.5, 0.5] for ln in ax.lines)  # the no-tendency line
    labels = [t.get_text() for t in axes[0].get_yticklabels()]
    assert labels == ["RLBNK-switch", "DQfD", "Expert"]  # registry order, top to bottom
    assert poi_figure(table[table["setting"] == "c"], tmp_path, METHODS) is None


def test_the_poi_files_are_byte_stable(tmp_path):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        poi_figure(per_seed_table(), tmp_path / name, METHODS)
    for name in ("fig_poi.png", "fig_poi.pdf"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
