"""Frames to an animated GIF, one frame at a time, with Pillow's GIF encoder on one fixed palette.

The frames hold a few known colours (the games', the band's) plus the greys of anti-aliased text, so
each is mapped to one palette of those, without dithering: a colour means the same on every frame.
Frames are encoded as they come (Pillow's ``getheader``/``getdata``), each as the rectangle that
changed since the previous one, its unchanged pixels transparent, so a 10-episode Catcher GIF
(10,000 frames) never sits in memory uncompressed; every frame is kept, also one equal to the one
before.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import GifImagePlugin, Image

from suites.render.overlay import COLOURS
from suites.store.runs import atomic_write_bytes

GAME_COLOURS = (
    (255, 255, 255), (0, 0, 0), (202, 152, 101), (129, 132, 203),  # CartPole (gymnasium's)
    (255, 120, 120),  # Catcher's fruit (suites.envs.ple.catcher)
    (78, 192, 202), (84, 168, 46), (222, 216, 149), (250, 200, 40),  # FlappyBird's sky, pipes, ground, bird
)


CLEAR = 255  # the palette index of "as the frame before" (transparent); the colours use fewer
UNUSED = (255, 0, 255)  # the colour of the palette's unused entries: far from every drawn colour


def _palette() -> Image.Image:
    colours = list(dict.fromkeys(GAME_COLOURS + COLOURS))
    colours += [(g, g, g) for g in range(0, 256, 8)]  # text anti-aliasing on the light band
    flat = [c for colour in colours for c in colour]
    image = Image.new("P", (1, 1))
    image.putpalette(flat + list(UNUSED) * (256 - len(colours)))  # CLEAR among them: no frame pixel maps to it
    return image


class GifWriter:
    """``add`` RGB frames of one size, then ``save``: a looping GIF at ``fps``, written atomically."""

    def __init__(self, fps: float):
        self.duration = round(1000 / fps)
        self.palette = _palette()
        self.buffer = io.BytesIO()
        self.previous: np.ndarray | None = None
        self.frames = 0

    def add(self, frame: Image.Image) -> None:
        image = frame.quantize(palette=self.palette, dither=Image.Dither.NONE)
        pixels = np.asarray(image)
        if self.previous is None:
            header, _ = GifImagePlugin.getheader(image, info={"loop": 0, "duration": self.duration})
            self.buffer.write(b"".join(header))
            box = (0, 0, image.width, image.height)
        else:
            if pixels.shape != self.previous.shape:
                raise ValueError(f"frame {self.frames + 1} is {pixels.shape[1]} x {pixels.shape[0]}, the first "
                                 f"{self.previous.shape[1]} x {self.previous.shape[0]}")
            rows, cols = np.nonzero(pixels != self.previous)
            if len(rows):
                box = (int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1)
            else:
                box = (0, 0, 1, 1)  # nothing changed: one unchanged pixel keeps the frame and its time
        left, top, right, bottom = box
        part = pixels[top:bottom, left:right].copy()
        extra = {}
        if self.previous is not None:  # unchanged pixels see through to the previous frame: they compress best
            part[part == self.previous[top:bottom, left:right]] = CLEAR
            extra["transparency"] = CLEAR
        image = Image.fromarray(part, mode="P")
        image.putpalette(self.palette.getpalette())
        for chunk in GifImagePlugin.getdata(image, offset=(left, top), duration=self.duration, disposal=1, **extra):
            self.buffer.write(chunk)
        self.previous = pixels
        self.frames += 1

    def save(self, path: Path) -> int:
        """Write the GIF; returns its number of frames."""
        if not self.frames:
            raise ValueError("no frames to write")
        atomic_write_bytes(Path(path), self.buffer.getvalue() + b";")
        return self.frames
