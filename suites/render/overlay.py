"""A status band under a frame: text lines, and for RLBNK-switch the knowledge module's share of the
decisions so far (a bar) and who decided this step (a box: K = knowledge module, R = refine module)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

BAND = (236, 236, 236)
TEXT = (0, 0, 0)
KNOWLEDGE = (230, 120, 0)  # the knowledge module decided (bar fill, box K)
REFINE = (40, 100, 200)  # the refine module (PPO) decided (box R)
TRACK = (190, 190, 190)  # the bar's empty part
COLOURS = (BAND, TEXT, KNOWLEDGE, REFINE, TRACK, (255, 255, 255))
LINE = 16  # px per text line
FONT_SIZE = 12


@lru_cache(maxsize=None)
def _font(size: int = FONT_SIZE):
    """Pillow's own font; the basic layout engine (plain Latin text) is ~5x faster than raqm."""
    return ImageFont.load_default(size=size).font_variant(layout_engine=ImageFont.Layout.BASIC)


def annotate(frame: np.ndarray, lines: list[str], share: float | None = None,
             by_knowledge: bool | None = None) -> Image.Image:
    """``frame`` (H, W, 3) above a band with ``lines``; with ``share`` also a bar filled to it, and
    with ``by_knowledge`` a box saying which module took this step's decision."""
    height, width = frame.shape[:2]
    bar = share is not None
    band = 6 + LINE * len(lines) + (14 if bar else 0)
    image = Image.new("RGB", (width, height + band), BAND)
    image.paste(Image.fromarray(frame), (0, 0))
    draw = ImageDraw.Draw(image)
    font = _font()
    box = 2 * LINE - 4  # the decision box spans the last two text lines, at the right
    for k, text in enumerate(lines):
        draw.text((4, height + 3 + LINE * k), text, fill=TEXT, font=font)
    if by_knowledge is not None:
        left, top = width - box - 4, height + 4 + LINE * max(len(lines) - 2, 0)
        colour, letter = (KNOWLEDGE, "K") if by_knowledge else (REFINE, "R")
        draw.rectangle((left, top, left + box, top + box), fill=colour)
        draw.text((left + box / 2, top + box / 2), letter, fill=(255, 255, 255), font=_font(18),
                  anchor="mm")
    if bar:
        top, right = height + 4 + LINE * len(lines), width - 5
        draw.rectangle((4, top, right, top + 8), fill=TRACK)
        filled = 4 + round(share * (right - 4))
        if filled > 4:
            draw.rectangle((4, top, filled, top + 8), fill=KNOWLEDGE)
    return image
