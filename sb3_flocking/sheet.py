"""The sheet's geometry: its lattices, its unit cells and outer ring, and the shape metrics
that tell a flock from a collapsed or folded sheet. numpy only, like :mod:`sb3_flocking.physics`.

Robot i always keeps its grid spot ``(row, col) = divmod(i, cols)`` (the row and column of
the observation grid). Three layouts place it in the plane:

* ``lattice4`` and ``lattice8``: the square lattice, robot i at ``(col, row) * spacing``;
* ``triangular``: the hexagonal (triangular) sheet, odd rows shifted right by half a
  spacing, rows ``spacing * sqrt(3) / 2`` apart, each robot linked to its (up to) six
  nearest neighbours, every link of rest length ``spacing``.

A square cell can flatten into a rhombus while every one of its four springs sits at rest
length: ``lattice4`` has no stiffness against shear, and the mean strain cannot see such a
fold. The shape metrics below can: the signed area of every unit triangle (a square cell
is two), the area inside the outer ring of robots, and the nearest-neighbour distance.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import kernels

#: Height of a row of the triangular lattice, in spacings.
ROW_HEIGHT = math.sqrt(3.0) / 2.0


def grid_spots(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of every robot: robot i at ``divmod(i, cols)``."""
    return np.divmod(np.arange(rows * cols), cols)


def triangular_positions(rows: int, cols: int, spacing: float) -> np.ndarray:
    """(N, 2) positions of the triangular lattice: odd rows shifted half a spacing right."""
    r, c = grid_spots(rows, cols)
    return np.stack(((c + 0.5 * (r % 2)) * spacing, r * ROW_HEIGHT * spacing), axis=1)


def _grid(rows: int, cols: int) -> np.ndarray:
    return np.arange(rows * cols).reshape(rows, cols)


def cell_layout(neighbours: str) -> str:
    """The unit triangles of a sheet of ``neighbours`` (``FlockConfig.neighbours``):
    ``"triangular"`` for the triangular lattice, ``"square"`` for every square one."""
    return "triangular" if neighbours == "triangular" else "square"


def triangle_cells(rows: int, cols: int, layout: str) -> np.ndarray:
    """(C, 3) robot indices of the sheet's unit triangles, counter-clockwise at rest.

    ``layout="square"``: each square cell split along its rising diagonal into two
    triangles; ``"triangular"``: the triangles of the hexagonal sheet, two per pair of
    neighbouring robots along a row and the row above.
    """
    idx = _grid(rows, cols)
    if rows < 2 or cols < 2:
        return np.zeros((0, 3), np.int64)
    a, b = idx[:-1, :-1], idx[:-1, 1:]  # row r: columns c and c + 1
    c_, d = idx[1:, :-1], idx[1:, 1:]  # row r + 1: columns c and c + 1
    if layout == "square":
        tris = [(a, b, d), (a, d, c_)]
    elif layout == "triangular":
        even = (np.arange(rows - 1) % 2 == 0)[:, None]
        # even rows: (r,c) (r,c+1) (r+1,c) and (r+1,c) (r,c+1) (r+1,c+1);
        # odd rows:  (r,c) (r,c+1) (r+1,c+1) and (r,c) (r+1,c+1) (r+1,c)
        first = (a, b, np.where(even, c_, d))
        second = (np.where(even, c_, a), np.where(even, b, d), np.where(even, d, c_))
        tris = [first, second]
    else:
        raise ValueError(f"layout must be 'square' or 'triangular', got {layout!r}")
    cells = np.concatenate([np.stack([v.ravel() for v in t], axis=1) for t in tris])
    return cells.astype(np.int64)


def triangular_links(rows: int, cols: int, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Links of the triangular lattice: every edge of its unit triangles, rest ``spacing``.

    Returns ``links`` (M, 2) int64 with i < j, sorted, and ``rest_lengths`` (M,). Each inner
    robot has six links; a sheet of one row is a chain.
    """
    if rows == 1 or cols == 1:  # a single row or column: a chain
        i = np.arange(rows * cols - 1)
        links = np.stack((i, i + 1), axis=1)
    else:
        cells = triangle_cells(rows, cols, "triangular")
        edges = np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]])
        links = np.unique(np.sort(edges, axis=1), axis=0)  # sorted rows, as lexsort would
    links = links.astype(np.int64)
    return links, np.full(len(links), float(spacing))


def outer_ring(rows: int, cols: int) -> np.ndarray:
    """Robot indices of the sheet's outer ring, counter-clockwise at rest: the first row
    left to right, the last column up, the last row right to left, the first column down."""
    idx = _grid(rows, cols)
    if rows < 2 or cols < 2:
        return idx.ravel()
    return np.concatenate((idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0]))


def signed_triangle_areas(z: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Signed area of each triangle (..., 3) of complex positions ``z``: positive when its
    corners run counter-clockwise, negative when the triangle has turned over."""
    a, b, c = z[..., cells[:, 0]], z[..., cells[:, 1]], z[..., cells[:, 2]]
    return 0.5 * ((b - a).conj() * (c - a)).imag


def ring_area(z: np.ndarray, ring: np.ndarray, successor: np.ndarray | None = None) -> np.ndarray:
    """Signed (shoelace) area inside the polygon ``z[..., ring]``, per leading index.

    :param successor: ``np.roll(ring, -1)``, the next robot of each, where the caller keeps it.
    """
    successor = np.roll(ring, -1) if successor is None else successor
    # A contiguous product, so that every row sums in the same order whatever the batch
    # size: a swarm of a batch gets a lone swarm's area to the bit.
    terms = (z[..., ring].conj() * z[..., successor]).imag.copy()
    return 0.5 * np.add.reduce(terms, axis=-1)


class SheetShape:
    """The shape metrics of B swarms of one lattice, each relative to the sheet at rest.

    :param rest: (n,) complex rest positions of one swarm (the lattice without jitter).
    :param layout: ``"square"`` or ``"triangular"`` (its unit triangles).
    :param rows, cols: the grid.
    :param spacing: the lattice spacing (the unit of the nearest-neighbour distance).
    """

    def __init__(self, rest: np.ndarray, layout: str, rows: int, cols: int, spacing: float):
        self.n = rows * cols
        self.spacing = float(spacing)
        self.cells = triangle_cells(rows, cols, layout)
        self.ring = outer_ring(rows, cols)
        self.cell_rest = signed_triangle_areas(rest, self.cells)
        self.ring_rest = float(ring_area(rest, self.ring)) if len(self.ring) > 2 else 0.0
        self._ring_next = np.roll(self.ring, -1)

    @functools.cached_property
    def _pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Every pair (i < j) of robots: numpy's nearest neighbour, built only where the
        compiled kernel is missing (its n (n - 1) / 2 pairs are 96 MB at n = 2500)."""
        return np.triu_indices(self.n, k=1)

    def metrics(self, z: np.ndarray, n_swarms: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sheet_area, min_cell_area, nearest_neighbour) per swarm, each (B,):

        * the signed area inside the outer ring over its rest area (negative: turned over;
          1 for a sheet of fewer than three robots on its ring);
        * the smallest signed unit-triangle area over its rest area (1 for a sheet without
          cells, a single row or column);
        * the smallest distance between any two robots of the swarm, in spacings.
        """
        zs = z.reshape(n_swarms, self.n)
        if self.ring_rest > 0.0:
            area = ring_area(zs, self.ring, self._ring_next) / self.ring_rest
        else:
            area = np.ones(n_swarms)
        if len(self.cells):
            cell = (signed_triangle_areas(zs, self.cells) / self.cell_rest).min(axis=1)
        else:
            cell = np.ones(n_swarms)
        pairs = kernels.nearest(zs)  # all pairs, compiled where numba is there
        if pairs is None:
            i, j = self._pairs
            pairs = np.abs(zs[:, i] - zs[:, j]).min(axis=1)
        nearest = pairs / self.spacing
        return area, cell, nearest
