"""The rasteriser's frames, pixel by pixel: a robot's triangle as its docstring draws it (tip
r pixels ahead, base r/2 behind, 1.2 r wide, the nose ahead of 0.45 r), the scale (the
lattice's diagonal spans 60 % of the frame), links as unbroken lines, a caption cut only
between glyphs; and a GIF that holds every frame, loops and times its frames by fps."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.rendering import BACKGROUND, LINK, NOSE, ROBOT, TEXT, FrameRenderer, save_gif

CONFIG = FlockConfig(n_robots=9)  # a 3 x 3 lattice
NO_LINKS = np.zeros((0, 2), np.int64)


def _ink(img: np.ndarray, colour: np.ndarray) -> set[tuple[int, int]]:
    """The (x, y) pixels of ``colour``."""
    ys, xs = np.nonzero((img == colour).all(axis=2))
    return set(zip(xs.tolist(), ys.tolist()))


def test_a_robot_is_a_triangle_along_its_heading_with_its_nose_ahead():
    frame = FrameRenderer(120, CONFIG)  # a marker of r = 3 pixels
    cx, cy = 60, 59  # the centroid: the frame's centre, y pointing up
    img = frame.draw(np.zeros((1, 2)), np.array([0.0]), NO_LINKS)
    # Heading 0 (+x): from u = -1 (r/2 behind, rounded in) to the tip at u = 3; half-width
    # 0.4 (3 - u): three pixels wide at u = -1 and 0, one from u = 1; nose from u = 2.
    body = {(cx + u, cy + v) for u in (-1, 0) for v in (-1, 0, 1)} | {(cx + 1, cy)}
    nose = {(cx + 2, cy), (cx + 3, cy)}
    assert _ink(img, ROBOT) == body and _ink(img, NOSE) == nose
    assert len(_ink(img, BACKGROUND)) == 120 * 120 - len(body | nose)
    # A quarter turn turns the triangle on the screen (y up): pointing up, left and down,
    # the same pixels turned, tip included (rounding once lost the tip of all three).
    for k in (1, 2, 3):
        c, s = round(np.cos(k * np.pi / 2)), round(np.sin(k * np.pi / 2))
        turned = frame.draw(np.zeros((1, 2)), np.array([k * np.pi / 2]), NO_LINKS)
        for colour, pixels in ((ROBOT, body), (NOSE, nose)):
            assert _ink(turned, colour) == {
                (cx + c * (x - cx) + s * (y - cy), cy - s * (x - cx) + c * (y - cy))
                for x, y in pixels}, (k, colour)


@pytest.mark.parametrize("size, r", [(120, 3), (360, 6), (400, 6)])
def test_the_marker_is_a_sixtieth_of_the_frame_and_at_least_3_pixels(size, r):
    img = FrameRenderer(size, CONFIG).draw(np.zeros((1, 2)), np.array([0.0]), NO_LINKS)
    assert max(x for x, _ in _ink(img, NOSE)) == size // 2 + r  # the tip, r ahead
    assert min(x for x, _ in _ink(img, ROBOT)) == size // 2 - r // 2  # the base, r/2 behind


def test_a_swarm_wider_than_the_frame_is_cut_at_its_edges():
    """A link across the whole frame and beyond, corner to corner: drawn up to the last
    pixel row and column, and no further (nor an error)."""
    frame = FrameRenderer(100, CONFIG)
    far = 10 * CONFIG.spacing  # some 250 pixels from the centroid, each way
    img = frame.draw(np.array([[-far, -far], [far, far]]), np.zeros(2), np.array([[0, 1]]))
    link = _ink(img, LINK)
    assert (0, 99) in link and (99, 0) in link  # bottom left and top right, both drawn
    assert not _ink(img, ROBOT)  # both robots outside
    # Across the middle, left to right and bottom to top: every pixel of its row or column.
    cross = np.array([[-far, 0.0], [far, 0.0], [0.0, -far], [0.0, far]])
    img = frame.draw(cross, np.zeros(4), np.array([[0, 1], [2, 3]]))
    row, col = round(frame.to_pixels(cross)[0, 1]), round(frame.to_pixels(cross)[2, 0])
    assert {(x, row) for x in range(100)} | {(col, y) for y in range(100)} == _ink(img, LINK)


def test_the_lattices_diagonal_spans_60_percent_of_the_frame_about_the_centroid():
    frame = FrameRenderer(200, CONFIG)
    corners = np.array([[0.0, 0.0], [2 * CONFIG.spacing, 2 * CONFIG.spacing]])
    px = frame.to_pixels(corners + 5.0)  # wherever the swarm is
    assert np.hypot(*(px[1] - px[0])) == pytest.approx(0.6 * 200)
    np.testing.assert_allclose(px.mean(axis=0), [100.0, 99.0])
    assert px[1, 0] > px[0, 0] and px[1, 1] < px[0, 1]  # up and right is up and right


def test_a_link_is_an_unbroken_line_between_its_robots():
    frame = FrameRenderer(200, CONFIG)
    positions = np.array([[0.0, 0.0], [4 * CONFIG.spacing, 1 * CONFIG.spacing]])
    img = frame.draw(positions, np.zeros(2), np.array([[0, 1]]))
    (ax, ay), (bx, by) = frame.to_pixels(positions)
    drawn = _ink(img, LINK) | _ink(img, ROBOT) | _ink(img, NOSE)
    line = lambda x: ay + (x - ax) * (by - ay) / (bx - ax)  # noqa: E731
    for x in range(round(ax), round(bx) + 1):  # every column along the link has its pixel
        assert any((x, y) in drawn for y in range(round(line(x)) - 1, round(line(x)) + 2)), x
    assert _ink(img, LINK) and all(abs(y - line(x)) <= 1 and ax - 1 <= x <= bx + 1
                                   for x, y in _ink(img, LINK))


def test_a_long_caption_stops_before_a_glyph_the_frame_would_cut():
    frame = FrameRenderer(400, CONFIG)  # font pixels of 2: glyphs 6 wide, 8 apart, from x = 4
    img = frame.draw(np.full((1, 2), np.nan), np.array([np.nan]), NO_LINKS, text="8" * 100)
    xs = {x for x, _ in _ink(img, TEXT)}
    assert max(xs) == 4 + 8 * 48 + 5  # the 49th glyph, whole; the 50th would cross x = 400
    assert min(xs) == 4


def test_a_gif_holds_every_frame_loops_and_times_them_by_fps(tmp_path):
    frames = [np.full((8, 8, 3), c, np.uint8) for c in ((255, 0, 0), (0, 255, 0), (0, 0, 255))]
    path = save_gif(frames, tmp_path / "a.GIF", fps=25)
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 3 and gif.info["loop"] == 0
        for i, frame in enumerate(frames):
            gif.seek(i)
            assert gif.info["duration"] == 40  # 1000 / 25 milliseconds
            assert np.array_equal(np.asarray(gif.convert("RGB")), frame)
    save_gif(frames[:1], tmp_path / "slow.gif", fps=1)
    with Image.open(tmp_path / "slow.gif") as gif:
        assert gif.info["duration"] == 1000
