"""``python -m suites watch``: the saved policy replays its final checkpoint's episodes as a GIF (one
frame per decision and one per episode end), RLBNK-switch's frames say who decided; the frames
follow gymnasium's CartPole picture and the PLE games' state; bad arguments are one line."""

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from policy_runs import run_folder
from suites.analysis.watch import watch
from suites.cli import main
from suites.envs.ple import Catcher
from suites.render.frames import cartpole_frame
from suites.render.gif import GifWriter
from suites.render.overlay import KNOWLEDGE, LINE, REFINE
from suites.store import phases

EPISODES = 6


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    run_folder("normal", run_dir, [("cartpole", "rlbnk_switch"), ("cartpole", "expert")], EPISODES)
    run_folder("normal", run_dir, [("catcher", "ppo")], 2)
    return run_dir


def final_checkpoint(run_dir, setting, method):
    records = pd.read_parquet(run_dir / "records.parquet")
    rows = phases.checkpoint_rows(records, setting)
    rows = rows[(rows["method"] == method) & (rows["seed"] == 0)]
    return rows[rows["after_episode"] == rows["after_episode"].max()].sort_values("episode")


def gif_frames(path):
    with Image.open(path) as image:
        frames = []
        for k in range(image.n_frames):
            image.seek(k)
            frames.append(np.asarray(image.convert("RGB")))
    return frames


def test_rlbnk_switch_on_cartpole_replays_its_checkpoint_and_shows_who_decided(run_dir, tmp_path):
    lines = []
    out = watch(run_dir, "cartpole", "rlbnk_switch", 0, episodes=2, out=tmp_path / "switch.gif", log=lines.append)
    expected = final_checkpoint(run_dir, "cartpole", "rlbnk_switch").head(2)
    frames = gif_frames(out)
    lengths = expected["length"].tolist()
    assert len(frames) == sum(n + 1 for n in lengths)  # one per decision, one per episode end
    assert frames[0].shape == (400 + 6 + 3 * LINE + 14, 600, 3)  # gymnasium's 600 x 400 and the band
    for k, row in enumerate(expected.itertuples()):
        assert f"return {row.true_return:g} in {row.length} steps" in lines[k]
    # the decision box, top right of the band: K (knowledge module) or R (refine module) per decision
    probe = (400 + 4 + LINE + 2, 600 - 6)
    start = 0
    for row in expected.itertuples():
        colours = [tuple(f[probe]) for f in frames[start: start + row.length + 1]]
        assert set(colours[:-1]) <= {KNOWLEDGE, REFINE} and colours[-1] not in (KNOWLEDGE, REFINE)
        assert colours.count(KNOWLEDGE) == round(row.knowledge_share * row.length)  # the records' share
        start += row.length + 1
    assert KNOWLEDGE in map(tuple, frames[-1][400 + 4 + 3 * LINE + 4])  # the share bar, on the last frame


def test_ppo_on_catcher_draws_the_game_and_no_switch_overlay(run_dir):
    lines = []
    out = watch(run_dir, "catcher", "ppo", 0, log=lines.append)
    assert out == run_dir / "watch" / "catcher__ppo__seed0.gif"  # the default place
    expected = final_checkpoint(run_dir, "catcher", "ppo").iloc[0]
    frames = gif_frames(out)
    assert len(frames) == expected["length"] + 1
    assert f"return {expected['true_return']:g} in {expected['length']} steps" in lines[0]
    game = frames[0][:320]  # 64 x 64 enlarged 5x
    assert frames[0].shape[1] == 320 and (game == 255).all(axis=2)[250:320].any()  # the paddle, at the bottom
    for frame in frames:
        colours = set(map(tuple, frame[320:].reshape(-1, 3)))
        assert KNOWLEDGE not in colours and REFINE not in colours


def test_the_cartpole_frame_follows_gymnasiums_geometry():
    """gymnasium's render: 125 px per metre of track, a 50 x 30 cart centred 100 px above the bottom,
    the pole (its full length at that scale) from an axle 7.5 px above the cart's centre, leaning right
    for a positive angle."""
    def pole_pixels(frame):
        ys, xs = np.nonzero((frame == (202, 152, 101)).all(axis=2))
        return ys, xs

    upright = cartpole_frame([0.0, 0.0, 0.0, 0.0], half_length=0.5, x_threshold=2.4)
    ys, xs = pole_pixels(upright)
    assert abs(xs.mean() - 300) < 1 and 120 <= ys.max() - ys.min() + 1 <= 130  # 1 m of pole = 125 px
    cart_rows = np.nonzero((upright[:, 280] == 0).all(axis=1))[0]  # beside the pole: the cart, black
    assert abs(cart_rows.min() - 285) <= 1 and abs(cart_rows.max() - 315) <= 1
    moved = cartpole_frame([1.0, 0.0, 0.0, 0.0], half_length=0.5, x_threshold=2.4)
    assert abs(pole_pixels(moved)[1].mean() - 425) < 1
    ys, xs = pole_pixels(cartpole_frame([0.0, 0.0, 0.2, 0.0], half_length=0.5, x_threshold=2.4))
    top_left_corner = 120 * np.sin(0.2) - 5 * np.cos(0.2)  # (-5, 125 - 5) turned clockwise by 0.2 rad
    assert xs[ys == ys.min()].mean() - 300 == pytest.approx(top_left_corner, abs=2)  # tilted right
    ys, xs = pole_pixels(cartpole_frame([0.0, 0.0, 0.2, 0.0], half_length=1.5, x_threshold=2.4))
    axle_row = 400 - 107.5  # a 3 m pole (375 px) leaves the picture at the top, as in gymnasium
    assert ys.min() == 0 and xs[ys == 0].mean() - 300 == pytest.approx(axle_row * np.tan(0.2), abs=2)


def test_the_gif_keeps_every_frame_and_its_colours(tmp_path):
    """Frames are stored as the rectangle that changed, unchanged pixels transparent: read back, each
    frame is the one given, pixel for pixel, a repeated frame included."""
    rng = np.random.default_rng(0)
    colours = np.array([(0, 0, 0), (255, 255, 255), KNOWLEDGE, REFINE, (255, 120, 120)], dtype=np.uint8)
    given = [colours[rng.integers(0, len(colours), size=(30, 40))]]
    for k in range(5):
        frame = given[-1].copy()
        frame[k: k + 3, 2 * k: 2 * k + 5] = colours[k]
        given.append(frame)
    given.append(given[-1])  # nothing changed
    writer = GifWriter(fps=50)
    for frame in given:
        writer.add(Image.fromarray(frame))
    assert writer.save(tmp_path / "x.gif") == len(given)
    got = gif_frames(tmp_path / "x.gif")
    assert len(got) == len(given) and all((a == b).all() for a, b in zip(got, given))
    with Image.open(tmp_path / "x.gif") as image:
        assert image.info["duration"] == 20 and image.info["loop"] == 0


def test_the_ple_games_draw_their_state_whatever_the_render_mode():
    plain, rendering = Catcher(), Catcher(render_mode="rgb_array")
    plain.reset(seed=3)
    rendering.reset(seed=3)
    for action in [0, 0, 2, 1] * 10:
        plain.step(action)
        rendering.step(action)
    np.testing.assert_array_equal(plain.frame(), rendering.render())
    assert plain.render() is None
    fruit = (plain.frame() == (255, 120, 120)).all(axis=2)
    ys, xs = np.nonzero(fruit)
    state = plain.get_state()
    assert abs(xs.mean() + 0.5 - state["fruit_x"]) <= 1 and abs(ys.mean() + 0.5 - state["fruit_y"]) <= 1


def run_cli(*args):
    """``python -m suites ...`` in this process: its exit status (argparse exits on its own errors)."""
    try:
        return main(list(args))
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("args,needle", [
    (["--setting", "nosuch", "--method", "ppo", "--seed", "0"],
     "no setting 'nosuch' with saved policies in {run}; available: cartpole, catcher"),
    (["--setting", "cartpole", "--method", "expert", "--seed", "0"],
     "method 'expert' is a fixed policy (expert) and saves no policy; methods with saved policies in cartpole: "
     "rlbnk_switch"),
    (["--setting", "cartpole", "--method", "dqfd", "--seed", "0"], "no saved policy of method 'dqfd'"),
    (["--setting", "cartpole", "--method", "rlbnk_switch", "--seed", "4"],
     "no seed 4 of cartpole/rlbnk_switch in {run}; available: 0"),
    (["--setting", "cartpole", "--method", "rlbnk_switch", "--seed", "0", "--episodes", "11"],
     "--episodes 11: must be 1 to 10"),
    (["--setting", "cartpole", "--method", "rlbnk_switch", "--seed", "0", "--episodes", "0"],
     "must be a positive integer"),
])
def test_bad_arguments_are_one_line_and_exit_2(run_dir, args, needle, capsys):
    assert run_cli("watch", str(run_dir), *args) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and needle.format(run=run_dir) in lines[0], err
    assert not (run_dir / "watch" / "cartpole__rlbnk_switch__seed0.gif").exists()
