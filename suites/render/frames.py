"""The rgb frame of one row of a suite vector environment, drawn from its state.

CartPole: gymnasium's ``rgb_array`` picture (600 x 400, its geometry and colours: the cart on a track
100 px above the bottom, the pole 10 px wide and as long as the setting's pole, 125 px per metre) drawn
here from the state, because gymnasium draws it with pygame, which the suite does not install. The
PLE games draw themselves from their state (``PLEGame.frame``); Catcher's 64 x 64 screen is enlarged
(nearest neighbour, 5x) so the status band's text fits under it.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

CARTPOLE_SIZE = (600, 400)  # gymnasium's screen_width, screen_height
MIN_WIDTH = 288  # narrower game screens (Catcher's 64 px) are enlarged by a whole factor to at least this


def cartpole_frame(state, half_length: float, x_threshold: float, size: tuple[int, int] = CARTPOLE_SIZE) -> np.ndarray:
    """gymnasium ``CartPoleEnv.render()`` for ``state`` = (x, x_dot, theta, theta_dot), as (H, W, 3) uint8.

    ``half_length`` is gymnasium's ``length`` (half the pole), ``x_threshold`` the track's half-width."""
    width, height = size
    scale = width / (2 * x_threshold)
    pole_width, pole_len = 10.0, scale * 2 * half_length
    cart_w, cart_h = 50.0, 30.0
    x, theta = float(state[0]), float(state[2])
    cart_x, cart_y = x * scale + width / 2.0, 100.0  # the top of the cart, y up from the bottom
    axle_y = cart_y + cart_h / 4.0
    image = Image.new("RGB", size, (255, 255, 255))
    draw = ImageDraw.Draw(image)

    def screen(points):  # gymnasium draws with y up, then flips the surface
        return [(px, height - py) for px, py in points]

    draw.line(screen([(0, cart_y), (width, cart_y)]), fill=(0, 0, 0))
    cart = [(-cart_w / 2, -cart_h / 2), (-cart_w / 2, cart_h / 2), (cart_w / 2, cart_h / 2), (cart_w / 2, -cart_h / 2)]
    draw.polygon(screen([(cart_x + px, cart_y + py) for px, py in cart]), fill=(0, 0, 0))
    left, right, top, bottom = -pole_width / 2, pole_width / 2, pole_len - pole_width / 2, -pole_width / 2
    c, s = math.cos(-theta), math.sin(-theta)  # pygame's Vector2.rotate_rad(-theta)
    pole = [(px * c - py * s + cart_x, px * s + py * c + axle_y)
            for px, py in ((left, bottom), (left, top), (right, top), (right, bottom))]
    draw.polygon(screen(pole), fill=(202, 152, 101))
    r = pole_width / 2
    ax, ay = cart_x, height - axle_y
    draw.ellipse((ax - r, ay - r, ax + r, ay + r), fill=(129, 132, 203))
    return np.asarray(image)


def enlarge(frame: np.ndarray, min_width: int = MIN_WIDTH) -> np.ndarray:
    """A small frame repeated pixel by pixel (a whole factor) to at least ``min_width`` wide."""
    factor = max(1, math.ceil(min_width / frame.shape[1]))
    return frame if factor == 1 else frame.repeat(factor, axis=0).repeat(factor, axis=1)


def env_frame(venv, row: int) -> np.ndarray:
    """Row ``row`` of a vector environment from ``suites.envs.vector.make_vector_env`` (its sparse
    wrapper included) as (H, W, 3) uint8."""
    core = getattr(venv, "venv", venv)  # VectorSparseReward wraps the environments
    if hasattr(core, "state"):  # VectorCartPole
        return cartpole_frame(core.state[row], core.length, core.x_threshold)
    return enlarge(core.envs[row].frame())
