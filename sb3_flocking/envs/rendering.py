"""A small numpy rasteriser: links as lines, robots as oriented triangles.

Matplotlib draws a frame in tens of milliseconds; this draws N=100 at 400x400 in well under
two, which is what lets a GIF or a "human" window keep up with the simulation.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_file
from ..validation import finite
from .config import FlockConfig

BACKGROUND = np.array([250, 250, 247], np.uint8)
LINK = np.array([170, 180, 195], np.uint8)
ROBOT = np.array([31, 90, 160], np.uint8)
NOSE = np.array([220, 80, 40], np.uint8)


HEADING_BINS = 72  # marker orientations, 5 degrees apart
TEXT = np.array([40, 40, 40], np.uint8)
FLOCKED_TEXT = np.array([20, 130, 60], np.uint8)

#: A 3x5 pixel font for the caption: rows top to bottom, "#" for ink.
GLYPHS: dict[str, tuple[str, ...]] = {
    "0": ("###", "#.#", "#.#", "#.#", "###"), "1": (".#.", "##.", ".#.", ".#.", "###"),
    "2": ("###", "..#", "###", "#..", "###"), "3": ("###", "..#", ".##", "..#", "###"),
    "4": ("#.#", "#.#", "###", "..#", "..#"), "5": ("###", "#..", "###", "..#", "###"),
    "6": ("###", "#..", "###", "#.#", "###"), "7": ("###", "..#", ".#.", ".#.", ".#."),
    "8": ("###", "#.#", "###", "#.#", "###"), "9": ("###", "#.#", "###", "..#", "###"),
    ".": ("...", "...", "...", "...", ".#."), " ": ("...", "...", "...", "...", "..."),
    "S": ("###", "#..", "###", "..#", "###"), "T": ("###", ".#.", ".#.", ".#.", ".#."),
    "E": ("###", "#..", "##.", "#..", "###"), "P": ("###", "#.#", "###", "#..", "#.."),
    "O": ("###", "#.#", "#.#", "#.#", "###"), "L": ("#..", "#..", "#..", "#..", "###"),
    "F": ("###", "#..", "##.", "#..", "#.."), "C": ("###", "#..", "#..", "#..", "###"),
    "K": ("#.#", "#.#", "##.", "#.#", "#.#"), "D": ("##.", "#.#", "#.#", "#.#", "##."),
    "I": ("###", ".#.", ".#.", ".#.", "###"), "M": ("#.#", "###", "###", "#.#", "#.#"),
}


def caption(time: float, polarisation: float, flocked: bool) -> str:
    """The text a frame carries: ``"TIME 250  POL 0.97  FLOCKED"``, the simulated time,
    the polarisation and FLOCKED while the swarm meets the shape criterion (a real flock:
    aligned, at rest length, its shape kept and moving; :mod:`sb3_flocking.criterion`)."""
    return f"TIME {time:g}  POL {polarisation:.2f}" + ("  FLOCKED" if flocked else "")


def _triangle_stamps(
    offsets: np.ndarray, r: int, bins: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel offsets of an oriented triangle for each heading bin, padded to one length.

    The tip is r pixels ahead along the heading, the base r/2 behind and 1.2 r wide; the
    front part (the nose) is drawn in another colour. Returns (bins, P, 2) offsets and two
    (bins, P) masks: inside the triangle, and inside its nose.
    """
    theta = np.arange(bins) * (2 * np.pi / bins)
    c, s = np.cos(theta)[:, None], -np.sin(theta)[:, None]
    u = offsets[None, :, 0] * c + offsets[None, :, 1] * s  # along the heading
    v = -offsets[None, :, 0] * s + offsets[None, :, 1] * c  # across
    # A pixel on an edge is inside at every heading: a quarter turn's cosine is not exactly
    # 0, and without the margin the tip pointing up, left or down was lost (not right).
    eps = 1e-9
    inside = (u <= r + eps) & (u >= -0.5 * r - eps) & (np.abs(v) <= 0.6 * (r - u) / 1.5 + eps)
    stamps = np.broadcast_to(offsets, (bins,) + offsets.shape).copy()
    return stamps, inside, inside & (u > 0.45 * r)


class FrameRenderer:
    """Draws frames of ``size`` x ``size`` pixels centred on the swarm's centroid.

    The scale is fixed by the lattice (its diagonal spans 60 % of the frame), so a swarm that
    spreads out is seen to spread.
    """

    def __init__(self, size: int, config: FlockConfig) -> None:
        self.size = size
        extent = config.spacing * max(np.hypot(config.rows - 1, config.cols - 1), 1.0)
        self.scale = 0.6 * size / extent  # pixels per unit length
        self.marker = max(3, size // 60)  # half-size of a robot marker, pixels
        r = self.marker
        oy, ox = np.mgrid[-r : r + 1, -r : r + 1]
        offsets = np.stack((ox.ravel(), oy.ravel()), axis=1).astype(np.float64)
        self._stamps, self._stamp_ok, self._nose = _triangle_stamps(offsets, r, HEADING_BINS)
        self._canvas = np.empty((size, size, 3), np.uint8)

    def to_pixels(self, positions: np.ndarray) -> np.ndarray:
        centre = positions.mean(axis=0)
        px = (positions - centre) * self.scale + self.size / 2.0
        px[:, 1] = self.size - 1 - px[:, 1]  # y up
        return px

    def draw(
        self, positions: np.ndarray, headings: np.ndarray, links: np.ndarray,
        text: str | None = None,
    ) -> np.ndarray:
        """One frame; ``text`` (see :func:`caption`) is written in its top-left corner."""
        img = self._canvas
        img[:] = BACKGROUND
        ok = np.isfinite(positions).all(axis=1) & np.isfinite(headings)
        if text:
            self._write(img, text)
        if not ok.any():
            return img.copy()
        px = self.to_pixels(np.where(ok[:, None], positions, positions[ok].mean(axis=0)))
        if len(links):
            a = px[links[:, 0]]
            d = px[links[:, 1]] - a
            t0, t1 = self._inside(a, d)
            seen = t0 <= t1
            if seen.any():
                a, d, t0, t1 = a[seen], d[seen], t0[seen, None], t1[seen, None]
                # About one sample per pixel of the part in the frame: a link that leaves it
                # (a swarm wider than the frame) is drawn whole up to the edge, not dotted.
                steps = int((np.abs(d) * (t1 - t0)).max()) + 2
                t = t0 + (t1 - t0) * np.linspace(0.0, 1.0, steps)[None, :]  # (links, steps)
                self._plot(img, (a[:, None, :] + d[:, None, :] * t[:, :, None]).reshape(-1, 2),
                           LINK)
        # One precomputed triangle stamp per heading bin; image y points down.
        bins = np.rint(headings[ok] * (HEADING_BINS / (2 * np.pi))).astype(np.int64) % HEADING_BINS
        pts = px[ok][:, None, :] + self._stamps[bins]  # (N, P, 2)
        self._plot(img, pts[self._stamp_ok[bins]], ROBOT)
        self._plot(img, pts[self._nose[bins]], NOSE)
        return img.copy()

    def _inside(self, a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The parameters ``t0 <= t <= t1`` of the part of each segment ``a + t d`` (t in
        [0, 1]) within a pixel of the frame (Liang and Barsky's clipping); ``t0 > t1`` where
        none is. A segment inside keeps exactly 0 and 1."""
        t0, t1 = np.zeros(len(a)), np.ones(len(a))
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in (0, 1):
                lo, hi = (-1.0 - a[:, k]) / d[:, k], (self.size - a[:, k]) / d[:, k]
                flat = d[:, k] == 0  # parallel to the edge: inside or not, whole
                out = flat & ((a[:, k] < -1.0) | (a[:, k] > self.size))
                t0 = np.where(flat, t0, np.maximum(t0, np.minimum(lo, hi)))
                t1 = np.where(flat, np.where(out, -1.0, t1), np.minimum(t1, np.maximum(lo, hi)))
        return t0, t1

    def _write(self, img: np.ndarray, text: str) -> None:
        """``text`` in the 3x5 font, each font pixel a square of ``size // 160`` (>= 1)."""
        px = max(1, self.size // 160)
        colour = FLOCKED_TEXT if text.endswith("FLOCKED") else TEXT
        x0 = y0 = 2 * px
        for ch in text.upper():
            glyph = GLYPHS.get(ch, GLYPHS[" "])
            for r, row in enumerate(glyph):
                for c, ink in enumerate(row):
                    if ink == "#":
                        y, x = y0 + r * px, x0 + c * px
                        img[y : y + px, x : x + px] = colour
            x0 += 4 * px
            if x0 + 3 * px > self.size:
                break

    def _plot(self, img: np.ndarray, pts: np.ndarray, colour: np.ndarray) -> None:
        ij = np.rint(pts).astype(np.int64)
        keep = (ij[:, 0] >= 0) & (ij[:, 0] < self.size) & (ij[:, 1] >= 0) & (ij[:, 1] < self.size)
        ij = ij[keep]
        img[ij[:, 1], ij[:, 0]] = colour


#: matplotlib's backends that draw into files or memory and never open a window.
NON_INTERACTIVE_BACKENDS = ("agg", "cairo", "pdf", "pgf", "ps", "svg", "template")


def show_frame(window: Any, frame: np.ndarray, fps: float) -> Any:
    """Show ``frame`` in a matplotlib window: ``render_mode="human"`` of the envs.

    :param window: what the previous call returned (``None`` the first time: a new window).
    :return: the window, for the next call: the figure, its image and whether matplotlib's
        interactive mode was on before it (:func:`close_window` leaves it as it was).

    Where matplotlib cannot open a window (a non-interactive backend such as Agg, which it
    picks on a machine without a display), the first call warns that nothing will be shown.
    """
    import matplotlib
    import matplotlib.pyplot as plt  # only for a window: keeps gym.make light

    backend = str(matplotlib.get_backend()).lower()
    interactive = backend not in NON_INTERACTIVE_BACKENDS
    if window is None:
        if not interactive:
            warnings.warn(
                f"render_mode='human' shows nothing here: matplotlib's backend is {backend!r}, "
                "which opens no window (is there a display?); set MPLBACKEND to an interactive "
                "backend such as TkAgg or QtAgg, or use render_mode='rgb_array' and save the "
                "frames (sb3_flocking.envs.rendering.save_gif)",
                UserWarning,
                stacklevel=4,
            )
        was_interactive = plt.isinteractive()
        if interactive:  # a window that does not block; under Agg there is none
            plt.ion()
        fig, ax = plt.subplots(figsize=(5, 5 * frame.shape[0] / frame.shape[1]))
        ax.set_axis_off()
        window = (fig, ax.imshow(frame), was_interactive)
    else:
        window[1].set_data(frame)
    if interactive:
        window[0].canvas.draw_idle()
        plt.pause(1.0 / fps)
    return window


def close_window(window: Any) -> None:
    """Close a window of :func:`show_frame`, and leave matplotlib's interactive mode as it
    was before the window (a user's own plots stay as they were)."""
    import matplotlib.pyplot as plt

    plt.close(window[0])
    if not window[2]:
        plt.ioff()


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike[str], fps: int = 20) -> Path:
    """Write frames (HxWx3 uint8) as a looping GIF.

    :param fps: frames per second, from 1 to 1000 (a GIF times its frames in milliseconds).
    :raises ValueError: if there are no frames, ``fps`` is outside 1 to 1000, or ``path``
        does not end in ``.gif`` (Pillow would pick the format from the name and write, say,
        an animated PNG).
    """
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    finite("fps", fps, at_least=1, at_most=1000)  # each frame's duration: whole milliseconds
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"a GIF's file name must end in .gif, got {str(path)!r}")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    with atomic_file(path) as f:  # a GIF there before is replaced whole, never torn
        images[0].save(
            f, format="GIF", save_all=True, append_images=images[1:],
            duration=max(1, round(1000 / fps)), loop=0, optimize=False,
        )
    return path
