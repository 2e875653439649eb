"""B swarms stepped together: the state and bookkeeping that the single env and the
vectorised env share. numpy only; it knows the model, not Gymnasium or SB3.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import model
from .config import FlockConfig
from .rendering import caption

#: Values reported for a swarm whose state stopped being finite, or whose mean spring force
#: |f_i| passed DIVERGED_FORCE (its episode then ends).
DIVERGED_FORCE = 100.0
DIVERGED_STRAIN = 100.0
FLOAT32_MAX = float(np.finfo(np.float32).max)


def diverged_reward(config: FlockConfig) -> float:
    """The reward of a step whose swarm diverged (not finite, or its mean spring force past
    DIVERGED_FORCE): the paper's for a force of 100, or the lowest flocking score, 0."""
    return -config.reward_weights[0] * DIVERGED_FORCE if config.reward == "paper" else 0.0


class Gains(NamedTuple):
    """Per-robot gains, each (B * n,)."""

    k: np.ndarray
    beta: np.ndarray
    alpha: np.ndarray


class StepMetrics(NamedTuple):
    """Per-swarm metrics of the state after a step, each of shape (B,), and the observation."""

    global_force: np.ndarray
    alignment: np.ndarray
    polarisation: np.ndarray
    mean_strain: np.ndarray
    flocked: np.ndarray
    diverged: np.ndarray
    reward: np.ndarray
    observation: np.ndarray  # (B, *observation shape) float32


def step_noise(rngs: list[np.random.Generator], n: int) -> tuple[np.ndarray, np.ndarray]:
    """One step's noise of len(rngs) swarms of n robots, each from its own generator: the
    e_i angles uniform in [-pi, pi), then xi_i standard normal, each (len(rngs) * n,).

    ``random(out=)`` into the batch's rows, then -pi + 2 pi u, are the very draws of
    ``uniform(-pi, pi)``, without the copies.
    """
    u, xi = np.empty((len(rngs), n)), np.empty((len(rngs), n))
    for b, rng in enumerate(rngs):
        rng.random(out=u[b])
        rng.standard_normal(out=xi[b])
    return u.reshape(-1) * model.TWO_PI - math.pi, xi.reshape(-1)


class SwarmBatch:
    """``n_swarms`` independent swarms of one :class:`FlockConfig`, as one flat graph.

    Each swarm draws its noise from its own generator, in a fixed order (initial jitter,
    initial headings at reset; e_i angles, then xi_i at each step), so swarm b of a batch
    follows exactly the trajectory of a lone swarm given the same generator.
    """

    def __init__(self, config: FlockConfig, n_swarms: int = 1) -> None:
        self.config = config
        self.n_swarms = n_swarms
        self.n = config.n_robots
        self.params = config.params
        c = config
        self._base = model.lattice_positions(c.rows, c.cols, c.spacing)
        if c.neighbours == "radius":
            self._lattice = None
        else:
            self._lattice = model.lattice_links(
                c.rows, c.cols, c.spacing, diagonals=c.neighbours == "lattice8"
            )
        # Each swarm's (links, rest lengths); radius links are only known after its reset.
        self._per_swarm = [self._lattice] * n_swarms
        total = n_swarms * self.n
        self.z = np.zeros(total, np.complex128)  # positions as x + iy (see model.py)
        self.headings = np.zeros(total)
        self.gains = Gains(np.zeros(total), np.zeros(total), np.zeros(total))
        self._n: np.ndarray | None = None  # heading vectors exp(i theta), cached per state
        self.topology: model.Topology | None = None
        self._springs: model.Springs | None = None
        self.clocks = [model.FlockClock() for _ in range(n_swarms)]
        # Each swarm's alignment psi after its last step (0 from reset: no gains yet), which
        # observation="order" shows.
        self.last_alignment = np.zeros(n_swarms)
        self.action_low, self.action_high = c.actions.box(self.n)  # the decimal bounds

    # ------------------------------------------------------------------ reset

    def reset_swarm(
        self,
        b: int,
        rng: np.random.Generator,
        positions: np.ndarray | None = None,
        headings: np.ndarray | None = None,
    ) -> None:
        """Lattice plus Gaussian jitter, uniform headings; explicit state overrides them."""
        c, n, sl = self.config, self.n, slice(b * self.n, (b + 1) * self.n)
        jitter = rng.normal(0.0, c.position_noise, size=(n, 2))
        theta = rng.uniform(-math.pi, math.pi, size=n)
        xy = self._base + jitter if positions is None else positions
        self.z[sl] = model.to_complex(xy)
        self.headings[sl] = theta if headings is None else model.wrap_angle(headings)
        if self._lattice is None:  # radius links depend on where the robots start
            self._per_swarm[b] = model.radius_links(np.asarray(xy, float), c.sensing_radius)
            self.topology = None
        if self.topology is None and all(p is not None for p in self._per_swarm):
            self.topology = model.Topology.stack(self._per_swarm, n)
        self.clocks[b].reset()
        self.last_alignment[b] = 0.0
        self._springs = self._n = None

    @property
    def positions(self) -> np.ndarray:
        """(B * n, 2) float64 view of the positions."""
        return model.to_xy(self.z)

    def swarm_links(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Links (local indices, i < j) and rest lengths of swarm b."""
        return self._per_swarm[b]

    # ------------------------------------------------------------------ step

    def check_action(self, action: object, shape: tuple[int, ...]) -> np.ndarray:
        """Validate ``action`` of ``shape`` and clip it to the box: (B, action_size) float64.

        A wrong shape or a non-finite value raises ``ValueError`` saying what was expected.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != shape:
            mode = self.config.actions
            raise ValueError(
                f"action must have shape {shape} ({mode.name} mode, order {mode.order}), "
                f"got shape {a.shape}"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite (no NaN or inf), got {action!r}")
        return np.minimum(np.maximum(a.reshape(self.n_swarms, -1), self.action_low), self.action_high)

    def robot_gains(self, actions: np.ndarray) -> Gains:
        """Clipped actions (B, action_size) -> per-robot gains (k, beta, alpha), each (B * n,)
        (a single swarm's shared gains of shape (1,), which broadcast over its robots)."""
        return Gains(*self.config.actions.robot_gains(actions, self.n))

    def step(self, gains: Gains, rngs: list[np.random.Generator]) -> StepMetrics:
        """Advance every swarm one Euler step with per-robot gains."""
        assert self.topology is not None, "reset every swarm before stepping"
        n = self.n
        if self._springs is None:
            self._springs = model.springs(self.z, self.topology)
        angle, xi = step_noise(rngs, n)
        k = gains.k
        with np.errstate(all="ignore"):  # a diverging swarm is detected below, not warned about
            self.z, self.headings = model.euler_step(
                self.z, self.headings, self._springs.forces(k), gains.beta, gains.alpha,
                self.params, angle, xi, n=self._n,
            )
            self._springs = model.springs(self.z, self.topology)
            self._n = np.exp(1j * self.headings)
            self.gains = gains
            return self._metrics(self._springs.forces(k))

    def _metrics(self, forces: np.ndarray) -> StepMetrics:
        B, c, n = self.n_swarms, self.config, self._n
        norm = np.abs(forces)
        f_g = model.global_force(forces, B, c.force_metric, norm=norm)
        psi = model.alignment(forces, n, B, norm=norm)
        phi = model.polarisation(n, B)
        strain = model.mean_strain(self._springs.lengths, self.topology)
        obs = self._observation((phi, strain, psi))
        w_f, w_psi = c.reward_weights
        if c.reward == "paper":
            reward = -w_f * f_g + w_psi * psi
        else:
            reward = model.flocking_reward(phi, strain)
        # Usable while the metrics, the reward and the observation are finite, the reward
        # even in float32 (SB3's buffers): lengths, z-scores and w_F * F_g overflow long
        # before the positions do. A swarm whose mean spring force passes DIVERGED_FORCE has
        # blown up (unequal per-robot k break Newton's third law and can feed themselves):
        # it ends there too, so that no reward is ever below the diverged one and a learner
        # never sees the astronomically large finite forces on the way to overflow
        # (docs/training.md, "A stable individual mode").
        mean_norm = f_g if c.force_metric == "mean_norm" else model.per_swarm_mean(norm, B)
        ok = (
            np.isfinite(strain + psi + phi) & (mean_norm <= DIVERGED_FORCE)
            & (np.abs(reward) < FLOAT32_MAX)
        )
        if not ok.all() or not np.isfinite(obs).all():
            ok &= np.isfinite(obs).reshape(B, -1).all(axis=1)
            obs[~ok] = 0.0
            f_g = np.where(ok, f_g, DIVERGED_FORCE)
            psi = np.where(ok, psi, 0.0)
            phi = np.where(ok, phi, 0.0)
            strain = np.where(ok, strain, DIVERGED_STRAIN)
            reward = np.where(ok, reward, diverged_reward(c))
        self.last_alignment = psi.copy()
        flocked = model.is_flocked(phi, strain) & ok
        for clock, f in zip(self.clocks, flocked):
            clock.update(bool(f))
        return StepMetrics(f_g, psi, phi, strain, flocked, ~ok, reward, obs)

    def order_and_strain(self) -> tuple[np.ndarray, np.ndarray]:
        """Polarisation and mean strain of the current state, per swarm (no gains needed)."""
        with np.errstate(all="ignore"):  # extreme but valid sizes may overflow: reported as inf
            if self._springs is None:
                self._springs = model.springs(self.z, self.topology)
            return (
                model.polarisation(np.exp(1j * self.headings), self.n_swarms),
                model.mean_strain(self._springs.lengths, self.topology),
            )

    # ------------------------------------------------------------------ observation

    def _observation(
        self, order: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    ) -> np.ndarray:
        """The observation of every swarm; ``order``, (phi, strain, psi) of the state when the
        caller has them (``observation="order"`` reads them, else its psi is the last step's)."""
        c = self.config
        if c.observation == "order":
            if order is None:
                order = (*self.order_and_strain(), self.last_alignment)
            return model.order_observation(*order).astype(np.float32)
        if c.observation == "relative":
            return model.relative_observation(
                self.z, self.headings, self.n_swarms, c.rows, c.cols, c.spacing,
                bound=math.sqrt(c.n_robots),
            ).astype(np.float32)
        return model.grid_observation(
            self.z, self.headings, self.n_swarms, c.rows, c.cols
        ).astype(np.float32)

    def observation(self) -> np.ndarray:
        """(B, 3, rows, cols) float32 of the current state, (B, 3) with
        ``observation="order"``; a non-finite swarm observes zeros. (``step`` returns the
        same in its metrics.)"""
        with np.errstate(all="ignore"):
            obs = self._observation()
        if not np.isfinite(obs).all():
            obs[~np.isfinite(obs).reshape(self.n_swarms, -1).all(axis=1)] = 0.0
        return obs

    def caption(self, b: int) -> str:
        """Swarm b's frame caption: its step, polarisation and whether it is flocked now."""
        phi, strain = self.order_and_strain()
        return caption(self.clocks[b].step, float(phi[b]),
                       bool(model.is_flocked(phi[b : b + 1], strain[b : b + 1])[0]))

    def time_to_flock(self, b: int) -> int:
        """Swarm b's time to flock so far, -1 for "not (yet)"."""
        t = self.clocks[b].time
        return -1 if t is None else t
