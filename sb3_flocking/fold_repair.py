"""Fold repair: the robots of a turned-over cell get other gains once the swarm is aligned.

v1's criterion refuses a sheet with a cell that has turned over (a unit triangle of negative
signed area, :mod:`sb3_flocking.sheet`). Such a fold is a defect that the springs hold in
place: a swarm that aligns with one keeps it, under any constant gains, for as long as the
episode lasts (docs/v1_agents.md, "Fold repair"). Most of the swarms that the local feedback
law and the agents that imitate it leave unflocked are such sheets: aligned, with one cell
folded over.

Per-robot gains can undo a fold. :class:`FoldRepair` gives each corner of a turned-over cell
the gains ``gains`` (a low k and beta, the highest alpha)
whenever the swarm's polarisation exceeds ``gate``; every other robot, and every swarm
without such a cell, keeps its policy's gains, so a swarm that never has an aligned fold runs
exactly as without the repair. The gate keeps it out of the start, where cells turn over
and back as the sheet settles.

The rule reads the positions and the headings, so it runs on the env's state
(:meth:`FoldRepair.apply`, what the local feedback law uses) and on the relative
observation, whose x and y channels are the positions about the centroid and whose theta
channel the headings about their mean (:meth:`FoldRepair.apply_observation`, what a DDPG
agent uses, in :class:`~sb3_flocking.FlockPolicy`). The paper's grid z-scores the headings,
so the polarisation cannot be read from it. numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import sheet
from .envs.actions import ACTION_HIGH
from .envs.config import FlockConfig
from .settings import TRAIN
from .validation import finite

if TYPE_CHECKING:  # a type only: the repair needs no env module at import
    from .envs.core import SwarmBatch

#: The observations that show each robot's position and heading.
REPAIR_OBSERVATIONS: tuple[str, ...] = ("relative",)


def check_fold_repair_env(config: FlockConfig) -> None:
    """``ValueError`` naming ``fold_repair`` unless ``config`` sets gains per robot and
    its observation shows the positions and headings (:data:`REPAIR_OBSERVATIONS`)."""
    if not config.actions.per_robot or config.observation not in REPAIR_OBSERVATIONS:
        raise ValueError(
            "fold_repair needs action_mode='individual' (gains per robot) and observation="
            f"{' or '.join(map(repr, REPAIR_OBSERVATIONS))} (positions and headings), as "
            f"AESFlockIndividual-v1 has; got action_mode={config.action_mode!r}, "
            f"observation={config.observation!r}")


@dataclass(frozen=True)
class FoldRepair:
    """Gains for the corners of a turned-over cell of an aligned swarm.

    :param cells: the sheet's (C, 3) unit triangles, counter-clockwise at rest
        (:func:`~sb3_flocking.sheet.triangle_cells`; :meth:`for_config` builds them).
    :param gate: the polarisation above which the repair acts
        (:data:`~sb3_flocking.settings.TRAIN`'s ``fold_repair_gate``).
    :param gains: (k, beta, alpha) of a folded cell's corners, inside the action box
        (``TRAIN.fold_repair_gains``).
    """

    cells: tuple[tuple[int, int, int], ...]
    gate: float = TRAIN.fold_repair_gate
    gains: tuple[float, float, float] = TRAIN.fold_repair_gains

    def __post_init__(self) -> None:
        cells = np.asarray(self.cells)
        if cells.size == 0 or cells.ndim != 2 or cells.shape[1] != 3 or cells.min() < 0:
            raise ValueError(f"fold repair cells must be (C, 3) robot indices, got shape "
                             f"{cells.shape}")
        gate = finite("fold_repair_gate", self.gate)
        if not 0.0 <= gate < 1.0:
            raise ValueError(f"fold_repair_gate must be in [0, 1), got {self.gate!r}")
        gains = tuple(finite("fold_repair_gains", g, non_negative=True) for g in self.gains)
        if len(gains) != 3 or any(g > h for g, h in zip(gains, ACTION_HIGH)):
            raise ValueError(f"fold_repair_gains must be (k, beta, alpha) inside the action "
                             f"box [0, {list(ACTION_HIGH)}], got {self.gains!r}")
        object.__setattr__(self, "cells", tuple((int(a), int(b), int(c)) for a, b, c in cells))
        object.__setattr__(self, "gate", gate)
        object.__setattr__(self, "gains", gains)

    @classmethod
    def for_config(cls, config: FlockConfig, **kwargs: Any) -> FoldRepair:
        """The repair of ``config``'s sheet (its lattice's unit triangles); ``kwargs``:
        ``gate``, ``gains``."""
        check_fold_repair_env(config)
        layout = sheet.cell_layout(config.neighbours)
        cells = sheet.triangle_cells(config.rows, config.cols, layout)
        if not len(cells):
            raise ValueError(f"fold_repair needs a sheet with cells, got grid_shape="
                             f"{config.grid_shape}")
        return cls(tuple(map(tuple, cells)), **kwargs)

    def robots(self, positions: np.ndarray, headings: np.ndarray) -> np.ndarray:
        """(B, n) bool: the robots that the repair takes over, from (B, n) complex positions
        and (B, n) headings: the corners of a turned-over cell, in swarms whose
        polarisation exceeds the gate."""
        z = np.asarray(positions)
        theta = np.asarray(headings, dtype=np.float64)
        cells = np.asarray(self.cells)
        # Its sheet's last robot is a corner of a cell: n is the sheet's, not more (a repair
        # of 25 robots on a sheet of 100 takes non-neighbours for cells).
        if z.ndim != 2 or theta.shape != z.shape or cells.max() + 1 != z.shape[1]:
            raise ValueError(f"fold repair needs (B, n) positions and headings of the "
                             f"{cells.max() + 1} robots of its sheet, got {z.shape} and "
                             f"{theta.shape}")
        folded = sheet.signed_triangle_areas(z, cells) < 0.0  # (B, C)
        corners = np.zeros(z.shape, dtype=bool)
        for j in range(3):  # a robot may be a corner of several folded cells
            np.logical_or.at(corners, (slice(None), cells[:, j]), folded)
        aligned = np.abs(np.exp(1j * theta).mean(axis=1)) > self.gate
        return corners & aligned[:, None]

    def robots_of(self, batch: SwarmBatch) -> np.ndarray:
        """:meth:`robots` of every swarm of ``batch`` as it stands."""
        return self.robots(*_state(batch))

    def apply(self, actions: np.ndarray, positions: np.ndarray, headings: np.ndarray
              ) -> np.ndarray:
        """``actions`` (B, 3n) gains, robot-major, with the repair's robots given
        :attr:`gains` (a copy; the same values where the repair does not act)."""
        out = np.array(actions, dtype=np.float64)
        _set(out, self.robots(positions, headings), self.gains)
        return out.astype(np.asarray(actions).dtype, copy=False)

    def apply_batch(self, actions: np.ndarray, batch: SwarmBatch) -> np.ndarray:
        """:meth:`apply` on the gains for every swarm of ``batch`` as it stands."""
        return self.apply(actions, *_state(batch))

    def apply_observation(self, actions: np.ndarray, observations: np.ndarray) -> np.ndarray:
        """:meth:`apply` on actions in the normalised action space [-1, 1] (a policy's,
        before SB3 scales them to the box) of a (B, 3, rows, cols) minibatch of relative
        observations."""
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 4 or obs.shape[1] != 3:
            raise ValueError(f"fold repair needs (B, 3, rows, cols) observations, got "
                             f"{obs.shape}")
        b = obs.shape[0]
        z = (obs[:, 0] + 1j * obs[:, 1]).reshape(b, -1)
        headings = math.pi * obs[:, 2].reshape(b, -1)  # about the mean: the same polarisation
        out = np.array(actions, copy=True)
        normalised = 2.0 * np.asarray(self.gains) / np.asarray(ACTION_HIGH) - 1.0
        _set(out, self.robots(z, headings), normalised)
        return out


def _state(batch: SwarmBatch) -> tuple[np.ndarray, np.ndarray]:
    """(B, n) positions and headings of ``batch``'s swarms."""
    shape = (batch.n_swarms, batch.n)
    return batch.z.reshape(shape), batch.headings.reshape(shape)


def _set(actions: np.ndarray, take: np.ndarray, gains: Any) -> None:
    """Set the (B, 3n) robot-major ``actions`` of the (B, n) robots ``take`` to ``gains``."""
    if actions.shape != (take.shape[0], 3 * take.shape[1]):  # checked whether a cell folded
        raise ValueError(f"fold repair needs (B, 3n) = {(take.shape[0], 3 * take.shape[1])} "
                         f"actions of the individual mode, got {actions.shape}")
    if take.any():
        actions.reshape(take.shape[0], take.shape[1], 3)[take] = gains
