"""The agent's action: the gain box, the action modes and eq. 6's action term. numpy only.

An :class:`ActionMode` says how an action maps to the gains ``(k, beta, alpha)`` of the
robots: ``"collective"`` is one triple shared by every robot, ``"individual"`` one triple per
robot, robot-major. The box of both is ``[0, ACTION_HIGH]`` per triple. The env, the vectorised
env, the batched rollouts and the model files all read the mode from here, so that a mode is
one object rather than a string compared in many places.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import DTypeLike

#: Upper bounds of (k, beta, alpha): the paper's action scaling vector <2.0, 3.0, 0.07>.
ACTION_HIGH = (2.0, 3.0, 0.07)
#: The middle of the action box: the constant-gain baseline.
MID_GAINS = tuple(h / 2.0 for h in ACTION_HIGH)


@dataclass(frozen=True)
class ActionMode:
    """How an action sets the gains of a swarm's robots.

    :param name: the mode as ``FlockConfig.action_mode``, config files and model files store it.
    :param per_robot: one ``(k, beta, alpha)`` per robot (robot-major) rather than one shared.
    """

    name: str
    per_robot: bool

    def size(self, n_robots: int) -> int:
        """Length of an action for a swarm of ``n_robots``."""
        return 3 * n_robots if self.per_robot else 3

    @property
    def order(self) -> str:
        """The order of an action's components, as error messages state it."""
        return "(k, beta, alpha) per robot" if self.per_robot else "(k, beta, alpha)"

    def box(self, n_robots: int, dtype: DTypeLike = np.float64) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` of the action box, each ``(size,)`` of ``dtype``.

        The env clips to the float64 box of the decimal bounds; its Gymnasium space, and so
        the action term's normalisation, is the float32 box (pass ``np.float32``).
        """
        high = np.asarray(ACTION_HIGH, dtype=dtype)
        if self.per_robot:
            high = np.tile(high, n_robots)
        return np.zeros_like(high), high

    def action(self, gains: Any, n_robots: int) -> np.ndarray:
        """The action that gives every robot the triple ``gains``: ``(..., 3)`` to
        ``(..., size)``, in the dtype of ``gains`` (tiled over the robots when per robot)."""
        g = np.asarray(gains)
        if not self.per_robot:
            return g
        return np.tile(g, (1,) * (g.ndim - 1) + (n_robots,))

    def robot_gains(
        self, actions: np.ndarray, n_robots: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clipped actions ``(B, size)`` as per-robot ``(k, beta, alpha)``, each ``(B * n,)``.

        A shared triple of a single swarm stays of shape ``(1,)``, which broadcasts over the
        robots without copies.
        """
        if not self.per_robot:
            if len(actions) == 1:
                return actions[:, 0], actions[:, 1], actions[:, 2]
            k, beta, alpha = (np.repeat(actions[:, g], n_robots) for g in range(3))
            return k, beta, alpha
        per_robot = actions.reshape(-1, 3)
        k, beta, alpha = (np.ascontiguousarray(per_robot[:, g]) for g in range(3))
        return k, beta, alpha


COLLECTIVE = ActionMode("collective", per_robot=False)
INDIVIDUAL = ActionMode("individual", per_robot=True)
#: Every action mode by name.
MODES: dict[str, ActionMode] = {m.name: m for m in (COLLECTIVE, INDIVIDUAL)}
#: The names that ``FlockConfig.action_mode`` accepts.
ACTION_MODES: tuple[str, ...] = tuple(MODES)


def law_weights(weights: Any, features: tuple[str, ...],
                name: str = "weights") -> tuple[tuple[float, ...], ...]:
    """``weights`` as W of a law of :func:`sigmoid_gains`: 3 rows (k, beta, alpha) of one
    finite number per name of ``features``, as tuples of floats; ``ValueError`` naming
    ``name`` otherwise."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (3, len(features)) or not np.isfinite(w).all():
        raise ValueError(f"{name} must be 3 rows of {len(features)} finite numbers "
                         f"({', '.join(features)}), got shape {w.shape}")
    return tuple(tuple(float(x) for x in row) for row in w)


def sigmoid_gains(features: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(R, 3) gains (k, beta, alpha) inside the box ``[0, ACTION_HIGH]``: high * sigmoid(W f)
    of each row f of the (R, F) ``features``, W the (3, F) ``weights`` (the form of both
    feedback laws, :mod:`sb3_flocking.feedback`)."""
    z = np.asarray(features, dtype=np.float64) @ np.asarray(weights, dtype=np.float64).T
    return np.asarray(ACTION_HIGH) / (1.0 + np.exp(-z))


def mode_of_size(size: int, n_robots: int) -> ActionMode | None:
    """The mode whose actions for ``n_robots`` have ``size`` components; None if none has."""
    return next((m for m in MODES.values() if m.size(n_robots) == size), None)


def action_term(action: Any, low: np.ndarray, high: np.ndarray, weight: float) -> np.ndarray:
    """Eq. 6's action term: ``weight * mean(a_norm)`` over the last axis, with
    ``a_norm = (clip(a, low, high) - low) / (high - low)`` in [0, 1] whatever the scale.

    One action ``(A,)`` gives a scalar array, a batch ``(..., A)`` one term per action. The
    reward wrappers and the baselines' returns both call this, so that they add one number.

    :param action: the action(s), before or after the env's clipping to the box.
    :param low: the box's lower bounds, ``(A,)``.
    :param high: the box's upper bounds, ``(A,)``, each above its ``low``.
    :param weight: ``w_a``.
    """
    a = np.clip(np.asarray(action, dtype=np.float64), low, high)
    return weight * np.mean((a - low) / (high - low), axis=-1)
