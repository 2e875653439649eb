"""When a swarm counts as flocked: the order criterion of v0 and the shape criterion of v1.

``criterion="order"`` (the ``-v0`` envs, the paper's set-up): aligned (polarisation >= 0.95)
and every spring near rest (mean strain <= 0.05). A sheet folded flat or collapsed onto
itself passes it: ``lattice4`` folds at no cost, so every spring can sit at rest length
while the robots pile up.

``criterion="shape"`` (the ``-v1`` envs): the same, and the sheet keeps its shape and flies:

* the area inside the outer ring is at least 0.8 of its rest area (a folded or turned-over
  sheet has little or negative area);
* every unit triangle keeps at least half its rest area (no cell flattened or turned over);
* no two robots closer than half a spacing (none on top of another);
* the centre of the swarm moves at >= 0.9 v0 over the last decision interval.

The thresholds come from the study in docs/v1.md ("A flock, not a collapsed sheet").
A swarm counts as flocked once the criterion has held for ``hold`` time units. numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .physics import FLOCK_POLARISATION, FLOCK_STRAIN

CRITERIA = ("order", "shape")


class Order(NamedTuple):
    """The metrics the criteria read, per swarm (each (B,))."""

    polarisation: np.ndarray
    mean_strain: np.ndarray
    sheet_area: np.ndarray  # area inside the outer ring / its rest area
    min_cell_area: np.ndarray  # smallest unit-triangle area / its rest area
    nearest_neighbour: np.ndarray  # smallest robot distance, in spacings
    speed: np.ndarray  # centre speed over the last decision interval / v0


@dataclass(frozen=True)
class FlockCriterion:
    """Thresholds of the flocked criterion (docs/v1.md).

    :param polarisation: least polarisation phi.
    :param strain: most mean strain.
    :param sheet_area: least area inside the outer ring, relative to rest (``shape`` only).
    :param cell_area: least unit-triangle area, relative to rest (``shape`` only).
    :param nearest: least nearest-neighbour distance in spacings (``shape`` only).
    :param speed: least centre speed in units of v0 (``shape`` only).
    """

    polarisation: float = FLOCK_POLARISATION  # the order criterion's, as v0's
    strain: float = FLOCK_STRAIN
    sheet_area: float = 0.8
    cell_area: float = 0.5
    nearest: float = 0.5
    speed: float = 0.9

    def terms(self, m: Order, shape: bool) -> list[np.ndarray]:
        """Each condition as the fraction of its threshold reached (>= 1: met); call it
        inside ``np.errstate(divide="ignore")`` (a strain of 0 gives inf: met)."""
        out = [m.polarisation / self.polarisation, self.strain / m.mean_strain]
        if shape:
            out += [m.sheet_area / self.sheet_area, m.min_cell_area / self.cell_area,
                    m.nearest_neighbour / self.nearest, m.speed / self.speed]
        return out

    def flocked(self, m: Order, shape: bool) -> np.ndarray:
        """Whether each swarm meets every condition now (bool, (B,); False where a metric
        is NaN)."""
        ok = (m.polarisation >= self.polarisation) & (m.mean_strain <= self.strain)
        if shape:
            ok &= (m.sheet_area >= self.sheet_area) & (m.min_cell_area >= self.cell_area)
            ok &= (m.nearest_neighbour >= self.nearest) & (m.speed >= self.speed)
        return ok

    def progress(self, m: Order, shape: bool) -> np.ndarray:
        """The worst condition's fraction of its threshold, clipped to [0, 1]: exactly 1 when
        flocked. The dense part of ``reward="flocking"``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            worst = np.minimum.reduce(self.terms(m, shape))
        return np.clip(worst, 0.0, 1.0)


#: The thresholds every env uses.
CRITERION = FlockCriterion()
