"""The claims' forest plot: one panel per (figure, center), verdict colours, same bytes every time."""

import math

import matplotlib.pyplot as plt
import pytest

from suites.analysis.claims import forest
from suites.analysis.claims.forest import VERDICT_COLORS, forest_figure, panels, x_limits
from suites.analysis.claims.results import ClaimResult, ElementResult
from suites.definition.claims import Claim

PNG = b"\x89PNG\r\n\x1a\n"


def claim(cid: str, figure: str, **kw) -> Claim:
    base = dict(id=cid, text="synthetic", section="-", figure=figure, kind="compare", hypothesis="superiority",
                metric="final", direction="greater", settings=("s",), methods=("m",), baselines=("b",), margin=25.0)
    return Claim(**{**base, **kw})


def result(cid, figure, center, difference, ci, verdict, bounds=(), null_value=0.0) -> ClaimResult:
    c = claim(cid, figure)
    # `main` of a "not reproduced" claim is its test that failed, so the test carries that verdict too
    t = ElementResult(c.elements()[0], difference=difference, ci=ci, center=center,
                      verdict="not reproduced" if verdict == "not reproduced" else "reproduced")
    t.bounds, t.null_value = bounds, null_value
    return ClaimResult(c, [t], verdict=verdict)


def results() -> list[ClaimResult]:
    return [
        result("7a-sup", "7a", "mean", 40.0, (20.0, 60.0), "reproduced", (25.0,)),
        result("7a-slope", "7a", "slope", 0.004, (0.001, 0.007), "not reproduced"),
        result("7a-eq", "7a", "mean", 3.0, (-10.0, 16.0), "tied at the cap", (-25.0, 25.0)),
        result("8-poi", "8", "poi", 0.7, (math.nan, math.nan), "inconclusive", (0.5,), 0.5),
        result("8-nan", "8", "mean", math.nan, (math.nan, math.nan), "inconclusive"),
        ClaimResult(claim("9a-not-run", "9a"), [], verdict="not run"),
        result("9a-skipped", "9a", "mean", 5.0, (1.0, 9.0), "not run"),
    ]


def test_a_claim_its_family_cannot_decide_is_drawn_hollow_and_counted_apart(tmp_path, monkeypatch):
    too_few = result("7a-few", "7a", "mean", 30.0, (5.0, 55.0), "inconclusive", (25.0,))
    too_few.seeds_reason, too_few.seeds_floor = "family", 6
    near = result("7a-near", "7a", "mean", 24.0, (10.0, 38.0), "inconclusive", (25.0,))
    near.seeds_reason = "within"
    drawn = []
    real_save = forest.save_figure

    def spy(fig, out, stem):
        ax = fig.axes[0]
        points = [line for line in ax.get_lines() if line.get_marker() == "o"]
        drawn.append(([line.get_markerfacecolor() for line in points],
                      [t.get_text() for t in fig.legends[0].get_texts()]))
        real_save(fig, out, stem)

    monkeypatch.setattr(forest, "save_figure", spy)
    forest_figure([too_few, near], tmp_path)
    faces, legend = drawn[0]
    assert faces[0] == "white" and faces[1] != "white"  # the first row on top: the hollow one
    assert legend[:2] == ["inconclusive: could decide, undecided (1)", "inconclusive: too few seeds to decide (its family, or the cap) (1)"]


def test_panels_group_by_figure_and_center_in_order():
    groups = panels(results())
    assert [key for key, _ in groups] == [("7a", "mean"), ("7a", "slope"), ("8", "poi")]
    assert [[r.claim.id for r in rows] for _, rows in groups] == [["7a-sup", "7a-eq"], ["7a-slope"], ["8-poi"]]
    assert forest.without_estimate(results()) == 1


def test_figure_written_with_one_axes_per_group(tmp_path, monkeypatch):
    figures = []
    real_save = forest.save_figure

    def spy(fig, out, stem):
        figures.append((fig, [(ax.get_title(loc="left"), ax.get_xlim(), [t.get_text() for t in ax.get_yticklabels()])
                              for ax in fig.axes], [t.get_text() for t in fig.legends[0].get_texts()]))
        real_save(fig, out, stem)

    monkeypatch.setattr(forest, "save_figure", spy)
    assert forest_figure(results(), tmp_path) == "claims_forest.png"
    assert (tmp_path / "claims_forest.png").read_bytes()[:8] == PNG
    assert (tmp_path / "claims_forest.pdf").exists()
    ((fig, axes, legend),) = figures
    assert len(fig.axes) == len(panels(results())) == 3
    titles = [title for title, _, _ in axes]
    assert titles == ["Figure 7a: mean (Δ mean)", "Figure 7a: slope (slope per step)",
                      "Figure 8: poi (P(method better))"]
    assert axes[0][2] == ["7a-sup", "7a-eq"]  # the first result on top
    assert legend[:4] == ["reproduced (1)", "not reproduced (1)", "tied at the cap (1)",
                          "inconclusive: could decide, undecided (1)"]
    # x ranges hold every point, CI and bound
    (lo, hi), (plo, phi) = axes[0][1], axes[2][1]
    assert lo < -25.0 and hi > 60.0
    assert plo < 0.5 < 0.7 < phi


def test_verdict_colours_are_distinct_and_drawn(tmp_path, monkeypatch):
    assert len(set(VERDICT_COLORS.values())) == 4
    seen = []
    monkeypatch.setattr(forest, "save_figure", lambda fig, out, stem: (seen.append(fig), plt.close(fig)))
    forest_figure(results(), tmp_path)
    colors = {line.get_color() for ax in seen[0].axes for line in ax.get_lines() if line.get_marker() == "o"}
    assert colors == set(VERDICT_COLORS.values())


def test_nothing_to_draw(tmp_path):
    only_skipped = [r for r in results() if r.verdict == "not run"]
    assert forest_figure(only_skipped, tmp_path) is None
    assert forest_figure([], tmp_path) is None
    assert list(tmp_path.iterdir()) == []


def test_same_input_same_bytes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    assert forest_figure(results(), a, stem="f") == forest_figure(results(), b, stem="f") == "f.png"
    assert (a / "f.png").read_bytes() == (b / "f.png").read_bytes()


def test_x_limits_never_zero_width():
    flat = [result("x", "1", "mean", 0.0, (math.nan, math.nan), "reproduced")]
    low, high = x_limits(flat)
    assert low < 0.0 < high
    ratio = [result("y", "1", "sd ratio", 1.0, (1.0, 1.0), "reproduced", (1.0,), 1.0)]
    low, high = x_limits(ratio)
    assert low < 1.0 < high


def test_works_without_bounds_attributes(tmp_path):
    """Before ElementResult has `bounds` / `null_value`, the figure still draws (no bounds, null 0)."""
    r = result("7a-plain", "7a", "mean", 2.0, (-1.0, 5.0), "reproduced")
    for name in ("bounds", "null_value"):
        if name in vars(r.main):
            delattr(r.main, name)
    assert forest_figure([r], tmp_path) == "claims_forest.png"


def test_long_ids_are_truncated():
    assert forest.row_label("x" * 45) == "x" * 45
    label = forest.row_label("x" * 80)
    assert len(label) == 45 and label.endswith("…")


@pytest.mark.parametrize("figure,title", [("7a", "Figure 7a"), ("-", "No figure"), ("Fig. 3", "Fig. 3")])
def test_panel_title(figure, title):
    assert forest.panel_title(figure, "median") == f"{title}: median (median − level)"
    assert forest.panel_title(figure, "odd").endswith(": odd (odd)")
