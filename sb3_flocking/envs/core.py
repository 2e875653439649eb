"""B swarms stepped together: the state and bookkeeping that the single env and the
vectorised env share. numpy only; it knows the model, not Gymnasium or SB3.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import integrators, physics, sheet
from ..criterion import CRITERION, Order
from ..validation import boolean
from .config import FlockConfig
from .episodes import as_time
from .rendering import caption

#: Values reported for a swarm whose state stopped being finite, or whose mean spring force
#: |f_i| passed DIVERGED_FORCE (its episode then ends): F_g and the strain are reported as
#: DIVERGED_FORCE and DIVERGED_STRAIN (under the v1 physics both as DIVERGED_FORCE_V1).
DIVERGED_FORCE = 100.0
#: The same threshold under any other physics than the paper's step (the v1 envs). A sheet
#: whose springs cannot steer it (beta = alpha = 0) drifts apart on its random headings and
#: reaches mean forces of a few hundred within an episode; a blow-up grows exponentially
#: past any bound. Only the latter is a divergence (docs/v1.md, "Stability over the action box").
DIVERGED_FORCE_V1 = 1e6
DIVERGED_STRAIN = 100.0
FLOAT32_MAX = float(np.finfo(np.float32).max)


def diverged_reward(config: FlockConfig, force_limit: float = DIVERGED_FORCE) -> float:
    """The reward of a step whose swarm diverged (not finite, or its mean spring force past
    ``force_limit``): the paper's for a force of 100 on v0's step (as the paper's reproduction
    has it, whatever the sign of w_F); on any other step, whose limit is DIVERGED_FORCE_V1,
    below every reward of a swarm that did not diverge: the paper's at that force with the
    worst alignment term, for either sign of the weights; the lowest flocking score, 0."""
    if config.reward != "paper":
        return 0.0
    w_f, w_psi = config.reward_weights
    if force_limit == DIVERGED_FORCE:  # v0's step, to the bit (the paper's -w_F * 100)
        return -w_f * DIVERGED_FORCE
    return -(abs(w_f) * force_limit + abs(w_psi))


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
    sheet_area: np.ndarray | None  # the shape metrics of criterion.Order (None: v0's
    min_cell_area: np.ndarray | None  # order criterion, which does not report them)
    nearest_neighbour: np.ndarray | None
    speed: np.ndarray | None
    shape_flocked: np.ndarray  # the shape criterion (v1's), whatever the env's criterion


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
    return u.reshape(-1) * physics.TWO_PI - math.pi, xi.reshape(-1)


class SwarmBatch:
    """``n_swarms`` independent swarms of one :class:`FlockConfig`, as one flat graph.

    Each swarm draws its noise from its own generator, in a fixed order (initial jitter,
    initial headings at reset; e_i angles, then xi_i at each step), so swarm b of a batch
    follows exactly the trajectory of a lone swarm given the same generator.

    :param track_shape: follow the shape criterion (v1's) at every step, its verdict and
        time to flock; None: only where it is the env's criterion. Under the order
        criterion (v0) it costs as much as the rest of a step, so v0 envs track it only when
        asked (evaluation and the batched rollouts do).
    """

    def __init__(self, config: FlockConfig, n_swarms: int = 1,
                 track_shape: bool | None = None) -> None:
        self.config = config
        self.n_swarms = n_swarms
        self.n = config.n_robots
        self.params = config.params
        c = config
        triangular = c.neighbours == "triangular"
        if triangular:
            self._base = sheet.triangular_positions(c.rows, c.cols, c.spacing)
            self._lattice = sheet.triangular_links(c.rows, c.cols, c.spacing)
        else:
            self._base = physics.lattice_positions(c.rows, c.cols, c.spacing)
            self._lattice = None if c.neighbours == "radius" else physics.lattice_links(
                c.rows, c.cols, c.spacing, diagonals=c.neighbours == "lattice8"
            )
        self.shape = sheet.SheetShape(physics.to_complex(self._base),
                                      sheet.cell_layout(c.neighbours), c.rows, c.cols, c.spacing)
        # The paper's step (one Euler step per decision) keeps its own code path, so that
        # the v0 envs stay the same to the bit; any other scheme runs integrators.advance.
        self._fused = c.integrator != "euler" or c.substeps != 1 or c.spring_gain != "robot"
        self.diverged_force = DIVERGED_FORCE_V1 if self._fused else DIVERGED_FORCE
        # Reported for a diverged swarm: the limit itself, as on v0 (where both are 100), so
        # that a diverged v1 swarm never reports less force than a live one (which may pass 100).
        self.diverged_strain = DIVERGED_FORCE_V1 if self._fused else DIVERGED_STRAIN
        self.track_shape = (c.criterion == "shape" if track_shape is None
                            else boolean("track_shape", track_shape))
        # Each swarm's (links, rest lengths); radius links are only known after its reset.
        self._per_swarm = [self._lattice] * n_swarms
        total = n_swarms * self.n
        self.z = np.zeros(total, np.complex128)  # positions as x + iy (see physics.py)
        self.headings = np.zeros(total)
        self.gains = Gains(np.zeros(total), np.zeros(total), np.zeros(total))
        self._n: np.ndarray | None = None  # heading vectors exp(i theta), cached per state
        self.topology: physics.Topology | None = None
        self._springs: physics.Springs | None = None
        self.clocks = [physics.FlockClock(c.hold_steps) for _ in range(n_swarms)]
        # The shape criterion's clocks (the same as ``clocks`` under criterion="shape").
        self.shape_clocks = (self.clocks if c.criterion == "shape"
                             else [physics.FlockClock(c.hold_steps) for _ in range(n_swarms)])
        self._centre = np.zeros(n_swarms, np.complex128)  # each swarm's centroid
        self._speed = np.zeros(n_swarms)  # its speed over the last step, in units of v0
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
        self.z[sl] = physics.to_complex(xy)
        self.headings[sl] = theta if headings is None else physics.wrap_angle(headings)
        if self._lattice is None:  # radius links depend on where the robots start
            self._per_swarm[b] = physics.radius_links(np.asarray(xy, float), c.sensing_radius)
            self.topology = None
        if self.topology is None and all(p is not None for p in self._per_swarm):
            self.topology = physics.Topology.stack(self._per_swarm, n)
        self.clocks[b].reset()
        self.shape_clocks[b].reset()
        self._centre[b] = self.z[sl].mean()
        self.last_alignment[b] = 0.0
        self._springs = self._n = None

    def load_states(self, z: np.ndarray, headings: np.ndarray) -> None:
        """Put every swarm in the given state at once: positions ``z`` (as x + iy) and
        ``headings`` (in [-pi, pi), as a batch holds them), each (n_swarms * n,), swarm by
        swarm. The clocks restart and the next step's speed is measured from here, as after a
        reset (a branch of a lookahead starts from another batch's state this way). Needs a
        fixed topology (not radius links)."""
        total = self.n_swarms * self.n
        z = np.asarray(z, dtype=np.complex128)
        headings = np.asarray(headings, dtype=np.float64)
        if z.shape != (total,) or headings.shape != (total,):
            raise ValueError(f"z and headings must have shape ({total},), got {z.shape} and "
                             f"{headings.shape}")
        if self._lattice is None:
            raise ValueError("load_states needs lattice links (neighbours other than 'radius')")
        self.z = z.copy()
        self.headings = headings.copy()  # as given: a wrap would move the last bit
        if self.topology is None:
            self.topology = physics.Topology.stack(self._per_swarm, self.n)
        for clock, shape_clock in zip(self.clocks, self.shape_clocks):
            clock.reset()
            shape_clock.reset()
        self._centre = np.add.reduce(self.z.reshape(self.n_swarms, -1), axis=1) / self.n
        self.last_alignment[:] = 0.0
        self._springs = self._n = None

    @property
    def positions(self) -> np.ndarray:
        """(B * n, 2) float64 view of the positions."""
        return physics.to_xy(self.z)

    def swarm_links(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Links (local indices, i < j) and rest lengths of swarm b."""
        return self._per_swarm[b]

    # ------------------------------------------------------------------ step

    def check_action(self, action: object, shape: tuple[int, ...]) -> np.ndarray:
        """Validate ``action`` of ``shape`` and clip it to the box: (B, action_size) float64.

        A wrong shape, anything but real numbers (text, complex numbers: numpy would keep
        their real part with a mere warning) or a non-finite value raises ``ValueError``
        saying what was expected.
        """
        a = np.asarray(action)
        if a.dtype.kind not in "biuf":
            raise ValueError(f"action must be real numbers of shape {shape}, got {action!r}")
        a = a.astype(np.float64, copy=False)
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
        """Advance every swarm one decision interval (``config.substeps`` physics steps) with
        per-robot gains."""
        if self.topology is None:  # a raw env has no OrderEnforcing wrapper to say it
            raise RuntimeError("step() called before reset(): reset the env first")
        if self._fused:
            return self._fused_step(gains, rngs)
        n = self.n
        if self._springs is None:
            self._springs = physics.springs(self.z, self.topology)
        angle, xi = step_noise(rngs, n)
        k = gains.k
        with np.errstate(all="ignore"):  # a diverging swarm is detected below, not warned about
            self.z, self.headings = physics.euler_step(
                self.z, self.headings, self._springs.forces(k), gains.beta, gains.alpha,
                self.params, angle, xi, n=self._n,
            )
            self._springs = physics.springs(self.z, self.topology)
            self._n = np.exp(1j * self.headings)
            self.gains = gains
            return self._metrics(self._springs.forces(k))

    def _fused_step(self, gains: Gains, rngs: list[np.random.Generator]) -> StepMetrics:
        """The decision interval's physics steps in one call of integrators.advance; each
        swarm draws all of its noise for the interval at once (e_i angles only if d_r > 0,
        then xi)."""
        c, m, n = self.config, self.config.substeps, self.n
        xi = np.empty((len(rngs), m, n))
        u = np.empty((len(rngs), m, n)) if c.d_r else None
        for b, rng in enumerate(rngs):
            if u is not None:
                rng.random(out=u[b])
            rng.standard_normal(out=xi[b])
        if u is not None:  # the uniform draws as angles in [-pi, pi), one row per physics step
            u = (u * physics.TWO_PI - math.pi).transpose(1, 0, 2).reshape(m, -1)
        with np.errstate(all="ignore"):
            self.z, self.headings, forces, lengths = integrators.advance(
                self.z, self.headings, gains, self.topology, self.params, c.integrator,
                u, xi.transpose(1, 0, 2).reshape(m, -1),
                symmetric=c.spring_gain == "link" and c.actions.per_robot,
            )
            self._springs = physics.Springs(unit_forces=forces, lengths=lengths)  # lengths only
            self._n = np.exp(1j * self.headings)
            self.gains = gains
            return self._metrics(forces)

    def _move_centre(self) -> np.ndarray:
        """Each swarm's centroid speed since the last call, in units of v0 per decision
        interval (1 where v0 = 0: nothing to meet); the centroids are kept for the next."""
        c = self.config
        centre = np.add.reduce(self.z.reshape(self.n_swarms, -1), axis=1) / self.n
        moved = np.abs(centre - self._centre)
        self._centre = centre
        self._speed = moved / (c.time_per_step * c.v0) if c.v0 > 0 else np.ones(self.n_swarms)
        return self._speed

    @property
    def speed(self) -> np.ndarray:
        """Each swarm's centroid speed over its last step, in units of v0."""
        return self._speed.copy()

    def shape_order(self, phi: np.ndarray, strain: np.ndarray, speed: np.ndarray) -> Order:
        """The shape criterion's metrics of the current state (:class:`criterion.Order`)."""
        return Order(phi, strain, *self.shape.metrics(self.z, self.n_swarms), speed)

    def _metrics(self, forces: np.ndarray) -> StepMetrics:
        """The state's metrics, reward and observation; called inside ``np.errstate``."""
        B, c, n = self.n_swarms, self.config, self._n
        norm = np.abs(forces)
        f_g = physics.global_force(forces, B, c.force_metric, norm=norm)
        psi = physics.alignment(forces, n, B, norm=norm)
        phi = physics.polarisation(n, B)
        strain = physics.mean_strain(self._springs.lengths, self.topology)
        obs = self._observation((phi, strain, psi))
        speed = self._move_centre()
        order_met = physics.is_flocked(phi, strain)
        shape = c.criterion == "shape"
        # The shape metrics cost as much as the rest of a v0 step: a v0 env (the order
        # criterion) computes them only when it tracks the shape criterion, and then only
        # where the order criterion holds (the shape criterion needs it too).
        track = shape or (self.track_shape and order_met.any())
        order = self.shape_order(phi, strain, speed) if track else None
        shape_flocked = np.zeros(B, bool) if order is None else CRITERION.flocked(order, True)
        w_f, w_psi = c.reward_weights
        if c.reward == "paper":
            reward = -w_f * f_g + w_psi * psi
        elif not shape:
            reward = physics.flocking_reward(phi, strain)
        else:  # the shape criterion as a dense score, plus 1 while it is met
            reward = CRITERION.progress(order, shape=True) + shape_flocked
        # Usable while the metrics, the reward and the observation are finite, the reward
        # even in float32 (SB3's buffers): lengths, z-scores and w_F * F_g overflow long
        # before the positions do. A swarm whose mean spring force passes DIVERGED_FORCE has
        # blown up (unequal per-robot k break Newton's third law and can feed themselves):
        # it ends there too, so that no reward is ever below the diverged one and a learner
        # never sees the astronomically large finite forces on the way to overflow
        # (docs/training.md, "A stable individual mode").
        mean_norm = f_g if c.force_metric == "mean_norm" else physics.per_swarm_mean(norm, B)
        ok = (
            np.isfinite(strain + psi + phi) & (mean_norm <= self.diverged_force)
            & (np.abs(reward) < FLOAT32_MAX)
        )
        shape_metrics = None if not shape else order[2:]
        if not ok.all() or not np.isfinite(obs).all():
            ok &= np.isfinite(obs).reshape(B, -1).all(axis=1)
            obs[~ok] = 0.0
            f_g = np.where(ok, f_g, self.diverged_force)
            psi = np.where(ok, psi, 0.0)
            phi = np.where(ok, phi, 0.0)
            strain = np.where(ok, strain, self.diverged_strain)
            reward = np.where(ok, reward, diverged_reward(c, self.diverged_force))
            order_met &= ok
            shape_flocked &= ok
            if shape_metrics is not None:
                shape_metrics = tuple(np.where(ok, np.nan_to_num(x), 0.0) for x in shape_metrics)
        self.last_alignment = psi.copy()
        flocked = shape_flocked if shape else order_met
        for clock, f in zip(self.clocks, flocked.tolist()):
            clock.update(f)
        if self.track_shape and self.shape_clocks is not self.clocks:
            for clock, f in zip(self.shape_clocks, shape_flocked.tolist()):
                clock.update(f)
        return StepMetrics(f_g, psi, phi, strain, flocked, ~ok, reward, obs,
                           *(shape_metrics or (None,) * 4), shape_flocked)

    def order_and_strain(self) -> tuple[np.ndarray, np.ndarray]:
        """Polarisation and mean strain of the current state, per swarm (no gains needed)."""
        with np.errstate(all="ignore"):  # extreme but valid sizes may overflow: reported as inf
            if self._springs is None:
                self._springs = physics.springs(self.z, self.topology)
            return (
                physics.polarisation(np.exp(1j * self.headings), self.n_swarms),
                physics.mean_strain(self._springs.lengths, self.topology),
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
            return physics.order_observation(*order).astype(np.float32)
        if c.observation == "relative":
            return physics.relative_observation(
                self.z, self.headings, self.n_swarms, c.rows, c.cols, c.spacing,
                bound=math.sqrt(c.n_robots),
            ).astype(np.float32)
        return physics.grid_observation(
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
        """Swarm b's frame caption: its time, polarisation and whether it meets the shape
        criterion (a real flock) at its last step."""
        phi, strain = self.order_and_strain()
        if self.track_shape:
            flocked = self.shape_clocks[b].run_start is not None
        elif self.clocks[b].step == 0:
            flocked = False  # no step yet: its speed is unknown
        else:
            sl = slice(b, b + 1)
            z = self.z.reshape(self.n_swarms, -1)[b]
            order = Order(phi[sl], strain[sl], *self.shape.metrics(z, 1), self._speed[sl])
            flocked = bool(CRITERION.flocked(order, True)[0])
        return caption(self.time(b), float(phi[b]), flocked)

    def time(self, b: int) -> float | int:
        """Simulated time since swarm b's reset (an int where it is whole, as at dt = 1)."""
        return as_time(self.clocks[b].step * self.config.time_per_step)

    def time_to_flock(self, b: int, shape: bool = False) -> float | int:
        """Swarm b's time to flock so far, in time units, -1 for "not (yet)": the start of
        its first run of ``flock_hold`` flocked time (by the env's criterion, or by the
        shape criterion with ``shape=True``). The run starts at the end of its first
        flocked decision interval."""
        t = (self.shape_clocks if shape else self.clocks)[b].time
        return -1 if t is None else as_time(t * self.config.time_per_step)

