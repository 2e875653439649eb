"""``AESFlock-v0``: a centralised agent sets the AES gains of a whole swarm."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..validation import WrongTypeError, integer
from .config import FlockConfig
from .core import StepMetrics, SwarmBatch
from .rendering import FrameRenderer, close_window, show_frame


def observation_space(config: FlockConfig) -> spaces.Box:
    """The float32 box of ``config``'s observation: the (3, rows, cols) grid, or (3,) in
    [0, 1] with ``observation="order"``."""
    if config.observation == "order":
        return spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float32)
    # A z-score over N values never exceeds sqrt(N - 1) in size; sqrt(N) leaves room for
    # float32 rounding, so every observation lies inside the box.
    bound = math.sqrt(config.n_robots)
    return spaces.Box(-bound, bound, shape=(3, config.rows, config.cols), dtype=np.float32)


def action_space(config: FlockConfig) -> spaces.Box:
    """The float32 box of ``config``'s action mode (its bounds normalise the action term)."""
    low, high = config.actions.box(config.n_robots, np.float32)
    return spaces.Box(low=low, high=high, dtype=np.float32)


def step_infos(m: StepMetrics, batch: SwarmBatch) -> list[dict[str, Any]]:
    """The ``info`` of each swarm after a step: plain Python scalars, always finite. The
    shape criterion's metrics are there under ``criterion="shape"`` (v1), its verdict in
    every env."""
    columns = zip(
        m.global_force.tolist(), m.alignment.tolist(), m.polarisation.tolist(),
        m.mean_strain.tolist(), m.flocked.tolist(), m.diverged.tolist(),
    )
    infos = [
        {
            "global_force": f_g,
            "alignment": psi,
            "polarisation": phi,
            "mean_strain": strain,
            "flocked": flocked,
            "diverged": diverged,
            # Floats always: Gymnasium's vector envs type an info array by its first env.
            "time_to_flock": float(batch.time_to_flock(b)),
            "time": float(batch.time(b)),
        }
        for b, (f_g, psi, phi, strain, flocked, diverged) in enumerate(columns)
    ]
    if batch.track_shape:
        for b, (info, shape) in enumerate(zip(infos, m.shape_flocked.tolist())):
            info["flocked_shape"] = shape
            info["time_to_flock_shape"] = float(batch.time_to_flock(b, shape=True))
    if m.sheet_area is not None:
        for info, *values in zip(infos, m.sheet_area.tolist(), m.min_cell_area.tolist(),
                                 m.nearest_neighbour.tolist(), m.speed.tolist()):
            info.update(zip(SHAPE_KEYS, values))
    return infos


#: The largest frame ``render_size`` draws, in pixels a side.
MAX_RENDER_SIZE = 4096

#: The shape criterion's metrics in a v1 env's ``info``.
SHAPE_KEYS = ("sheet_area", "min_cell_area", "nearest_neighbour", "speed")


def reset_info(
    polarisation: np.ndarray, mean_strain: np.ndarray, b: int, track_shape: bool = False
) -> dict[str, Any]:
    """The ``info`` of swarm b at reset, from :meth:`SwarmBatch.order_and_strain`: what can
    be said of a state without gains (with the shape criterion's verdict where tracked)."""
    info: dict[str, Any] = {
        "polarisation": float(polarisation[b]),
        "mean_strain": float(mean_strain[b]),
        "flocked": False,
        "diverged": False,
        "time_to_flock": -1.0,
        "time": 0.0,
    }
    if track_shape:
        info.update(flocked_shape=False, time_to_flock_shape=-1.0)
    return info


class AESFlockEnv(gym.Env):
    """A swarm of robots flocking by the Active Elastic Sheet model; the agent sets its gains.

    Bezcioglu, Lennox and Arvin (ICARA 2021). Robots are linked to their lattice neighbours
    by springs of rest length ``spacing``; the spring force f_i (eq. 3) pushes robot i along
    its heading with gain ``alpha`` (eq. 1) and turns it with gain ``beta`` (eq. 2); ``k``
    scales the springs. One step is one decision: the gains are held for
    ``decision_interval`` time units (default: one physics step), integrated by
    ``integrator`` in physics steps of ``dt``. The registered ids fix these
    (:mod:`sb3_flocking.envs.registry`): ``-v0`` is the paper's set-up (the 4-neighbour
    lattice, one explicit Euler step of dt = 1, the order criterion, 1000 steps);
    ``-v1`` a flock that keeps its shape (the triangular lattice, Heun's method at dt = 0.25,
    a decision every 10 time units, the shape criterion, ``reward="flocking"``, 100 steps).

    ## Action space

    ``action_mode="collective"``: ``Box(0, [2.0, 3.0, 0.07], (3,), float32)``, the gains
    ``(k, beta, alpha)`` shared by all robots (the paper's action scaling <2.0, 3.0, 0.07>).
    ``action_mode="individual"``: ``Box`` of shape ``(3N,)``, robot-major
    ``(k_1, beta_1, alpha_1, k_2, ...)`` with the same bounds tiled. Actions outside the box
    are clipped; a non-finite action or a wrong shape raises ``ValueError``.

    ## Observation space

    ``Box(-sqrt(N), sqrt(N), (3, rows, cols), float32)``: channels x, y and theta of robot i
    at its grid cell ``(i // cols, i % cols)``, each channel normalised over the robots to
    zero mean and unit population variance (std floored at 1e-8), as in the paper.
    ``observation="relative"`` (the default with ``reward="flocking"``, so on v1): the same
    box and grid, but x and y are measured from the swarm's centroid in units of ``spacing``
    (clipped to +-sqrt(N)) and theta from the mean heading, divided by pi; unlike z-scores
    these show how aligned and how stretched the swarm is (docs/environment.md).
    ``observation="order"``: ``Box(0, 1, (3,), float32)``, the swarm's order alone:
    ``[phi, min(mean_strain / 0.05, 4) / 4, psi]``, the polarisation and mean strain of the
    state and the alignment psi of the last step (``info``'s; 0 after reset, before any
    gains). A 1-D observation: :func:`~sb3_flocking.paper_ddpg` gives it an MLP.

    ## Reward

    ``reward="paper"`` (the default): ``-w_F * F_g + w_psi * psi`` (paper eq. 6 without its
    action term, which the :class:`~sb3_flocking.ActionMeanReward` wrapper adds), with
    ``reward_weights=(w_F, w_psi)``, F_g the global force (``force_metric``) and psi the
    alignment (eq. 4, 5), both of the state after the step. Its optimum switches the springs
    off, a swarm that never flocks (docs/results.md).

    ``reward="flocking"``: the flocked criterion as a dense score, plus 1 on each flocked
    step, in [0, 2]. With ``criterion="order"``: ``min(1, phi / 0.95, 0.05 / strain) +
    flocked``. With ``criterion="shape"`` (v1): the worst of the shape criterion's
    conditions as a fraction of its threshold, clipped to [0, 1]
    (:meth:`~sb3_flocking.criterion.FlockCriterion.progress`), plus ``flocked_shape``.
    ``reward_weights`` and ``force_metric`` then only affect ``info``.

    ## Starting state

    Robot i at its lattice cell times ``spacing`` plus Gaussian jitter of std
    ``position_noise``; headings uniform in [-pi, pi). ``reset(options={"positions": (N, 2),
    "headings": (N,)})`` sets either explicitly (links stay the lattice's unless
    ``neighbours="radius"``, whose links are the pairs closer than ``sensing_radius`` then).

    ## Episode end

    Truncated by the registered ``TimeLimit``: 1000 steps on v0, 100 decisions (1000 time
    units) on v1. Terminated, with ``info["diverged"] = True``, a zero observation and a
    finite reward (the paper's ``-w_F * 100`` on v0's step; on any other step one below every
    reward of a swarm that did not diverge; 0 with ``reward="flocking"``), if the state stops
    being finite or its mean spring force passes the divergence limit (100 on v0's step, 1e6
    on any other).

    ## Info

    ``global_force``, ``alignment``, ``polarisation`` (|mean_i n_i|), ``mean_strain`` (mean
    relative spring extension), ``flocked`` (by the env's ``criterion``: ``"order"``,
    polarisation >= 0.95 and mean strain <= 0.05; ``"shape"``, that and the sheet's shape:
    its area, its smallest cell, the nearest neighbour and the centre's speed,
    docs/v1.md), ``diverged``, ``time`` (simulated time units so far, a float) and
    ``time_to_flock``: in time units, the start of the first run of ``flock_hold`` flocked
    time, -1.0 until there is one. Where the shape is tracked (``criterion="shape"``, or
    ``track_shape=True``) also ``flocked_shape`` and ``time_to_flock_shape``; under
    ``criterion="shape"`` also the shape's metrics ``sheet_area``, ``min_cell_area``,
    ``nearest_neighbour`` and ``speed``.

    ## Arguments

    Either a :class:`~sb3_flocking.FlockConfig` as ``config`` or its fields as keyword
    arguments, not both. Lengths, speeds, noise strengths and ``dt`` must be finite and at
    most 1e6 (far beyond any physics; it keeps the float64 state from overflowing). A bad
    value raises ``ValueError`` (``TypeError`` for a wrong type) that names the argument.

    :param config: every argument below at once, validated; a mapping of them is read with
        :meth:`FlockConfig.from_dict` (as ``EnvSpec.to_json`` writes a config).
    :param n_robots: swarm size N (paper: 25 or 100), from 2 to 1,000,000.
    :param grid_shape: ``(rows, cols)`` of the lattice and the observation; square by default.
    :param neighbours: ``"lattice4"``, ``"lattice8"``, ``"triangular"`` (v1) or ``"radius"``
        (their links and rest lengths: docs/physics.md, "Links").
    :param spacing: lattice spacing and spring rest length l_ij (paper: 0.2).
    :param sensing_radius: link radius for ``neighbours="radius"`` (default 1.5 * spacing).
    :param position_noise: std of the initial jitter.
    :param v0: self-propulsion speed (eq. 1).
    :param dt: the physics step.
    :param d_r: D_r, strength of the random force added to f_i (eq. 1, 2).
    :param d_theta: D_theta, heading noise (eq. 2).
    :param action_mode: ``"collective"`` (3 actions) or ``"individual"`` (3N actions).
    :param reward_weights: ``(w_F, w_psi)`` of eq. 6 (default ``(10.0, 1.0)``, in the paper's
        range); each within +-1e6, so that every reward fits in float32.
    :param force_metric: ``"mean_norm"`` (default) or ``"norm_of_sum"`` (eq. 7 read literally;
        identically zero with shared gains, see ``docs/physics.md``).
    :param reward: ``"paper"`` (eq. 6, the default) or ``"flocking"`` (scores flocking).
    :param observation: ``"paper"`` (z-scored grid), ``"relative"`` (the grid with its
        scale kept: positions from the centroid in spacings, headings from the mean heading
        over pi) or ``"order"`` (phi, strain, psi; see the observation space above).
        Default: the reward's, ``"paper"`` with ``reward="paper"`` and ``"relative"`` with
        ``"flocking"``.
    :param integrator: ``"euler"`` (the paper's), ``"semi_implicit"`` or ``"heun"`` (v1).
    :param decision_interval: time units the gains are held for, a whole number of physics
        steps (default: one step of ``dt``; v1: 10).
    :param criterion: ``"order"`` (the paper's) or ``"shape"`` (v1: a flock keeps its shape).
    :param flock_hold: time a swarm must stay flocked for its run's start to be its
        ``time_to_flock`` (default 100 time units).
    :param spring_gain: how per-robot k act on the springs: ``"robot"`` (eq. 3, the paper's)
        or ``"link"`` (v1: each link the mean of its robots' k, so that f_ij = -f_ji).
    :param render_mode: ``"rgb_array"`` (an HxWx3 uint8 frame) or ``"human"`` (a matplotlib
        window; without a display it warns that nothing is shown).
    :param render_size: frame width and height in pixels, 16 to :data:`MAX_RENDER_SIZE`.
    :param track_shape: also track the shape criterion under ``criterion="order"`` (its
        verdict in ``info``); default: only under ``criterion="shape"``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        config: FlockConfig | None = None,
        *,
        render_mode: str | None = None,
        render_size: int = 400,
        track_shape: bool | None = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(config, Mapping):  # as EnvSpec.to_json writes one (dataclasses.asdict)
            config = FlockConfig.from_dict(dict(config))
        elif config is not None and not isinstance(config, FlockConfig):
            raise TypeError(f"config must be a FlockConfig or a mapping of its fields, got "
                            f"{config!r}")
        unknown = sorted(set(kwargs) - set(FlockConfig.__dataclass_fields__))
        if unknown:  # named with the allowed ones (Python's own error names only the first)
            raise TypeError(f"unknown AESFlockEnv arguments {unknown}; allowed: config, "
                            "render_mode, render_size, track_shape and FlockConfig's fields "
                            f"{sorted(FlockConfig.__dataclass_fields__)}")
        if config is not None and kwargs:  # gym.make adds an id's arguments to a config
            try:
                merged = config.replace(**kwargs)
            except (TypeError, ValueError) as e:  # a bad argument, or none that fits config
                raise type(e)(f"config and the FlockConfig arguments {sorted(kwargs)} make no "
                              f"task together: {e}") from None
            differ = {k: getattr(merged, k) for k in config.__dataclass_fields__
                      if getattr(merged, k) != getattr(config, k)}
            if differ:
                raise ValueError(
                    f"config and the FlockConfig arguments {sorted(kwargs)} disagree on "
                    + ", ".join(f"{k} (config: {getattr(config, k)!r}, with the arguments: "
                                f"{v!r})" for k, v in sorted(differ.items()))
                    + "; give one of them (gym.make passes an id's registered arguments, "
                    "sb3_flocking.envs.registry.env_kwargs(id), with the config)")
        self.config = FlockConfig(**kwargs) if config is None else config
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}"
            )
        if integer("render_size", render_size, 16) > MAX_RENDER_SIZE:
            raise ValueError(f"render_size must be an int from 16 to {MAX_RENDER_SIZE} pixels, "
                             f"got {render_size}")
        self.render_mode = render_mode
        self.observation_space = observation_space(self.config)
        self.action_space = action_space(self.config)
        self._swarm = SwarmBatch(self.config, n_swarms=1, track_shape=track_shape)
        # Drawn only with a render mode (its canvas and stamps grow with render_size).
        self._renderer = (None if render_mode is None
                          else FrameRenderer(render_size, self.config))
        self._window = None

    # ------------------------------------------------------------------ state (docs/environment.md)

    # Copies, as a sub-env of AESFlockVecEnv gives: the model writes its state in place, so a
    # view kept of one step would become the next reset's, and a write to it would bypass the
    # model (set the state with reset(options=...)).
    @property
    def positions(self) -> np.ndarray:
        """(N, 2) float64 robot positions (a copy)."""
        return self._swarm.positions.copy()

    @property
    def headings(self) -> np.ndarray:
        """(N,) float64 headings in [-pi, pi) (a copy)."""
        return self._swarm.headings.copy()

    @property
    def links(self) -> np.ndarray:
        """(M, 2) int links (i, j), i < j."""
        return self._swarm.swarm_links(0)[0]

    @property
    def rest_lengths(self) -> np.ndarray:
        """(M,) float64 rest lengths l_ij."""
        return self._swarm.swarm_links(0)[1]

    @property
    def gains(self) -> np.ndarray:
        """(N, 3) float64 (k, beta, alpha) applied at the last step, after clipping."""
        n = self.config.n_robots
        return np.stack([np.broadcast_to(g, n) for g in self._swarm.gains], axis=1)

    # ------------------------------------------------------------------ gym API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        positions, headings = _state_options(options, self.config.n_robots)
        self._swarm.reset_swarm(0, self.np_random, positions, headings)
        info = self._state_info()
        if self.render_mode == "human":
            self.render()
        return self._swarm.observation()[0], info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        actions = self._swarm.check_action(action, self.action_space.shape)
        m = self._swarm.step(self._swarm.robot_gains(actions), [self.np_random])
        info = step_infos(m, self._swarm)[0]
        if self.render_mode == "human":
            self.render()
        return m.observation[0], float(m.reward[0]), bool(m.diverged[0]), False, info

    def _state_info(self) -> dict[str, Any]:
        """What can be said of the state at reset without gains: order and strain."""
        return reset_info(*self._swarm.order_and_strain(), 0, self._swarm.track_shape)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if self._swarm.topology is None:  # a raw env has no OrderEnforcing wrapper to say it
            raise RuntimeError("render() called before reset(): reset the env first")
        assert self._renderer is not None
        frame = self._renderer.draw(self.positions, self.headings, self.links,
                                    self._swarm.caption(0))
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        self._window = show_frame(self._window, frame, self.metadata["render_fps"])

    def close(self) -> None:
        if self._window is not None:
            close_window(self._window)
            self._window = None


def _state_options(
    options: dict[str, Any] | None, n: int
) -> tuple[np.ndarray | None, np.ndarray | None]:
    if options is None:
        return None, None
    if not isinstance(options, Mapping):
        raise WrongTypeError("reset options must be a dict (with 'positions' and/or "
                             f"'headings'), got {options!r}")
    unknown = set(options) - {"positions", "headings"}
    if unknown:
        raise ValueError(
            f"reset options may contain 'positions' and 'headings', got unknown {sorted(unknown)}"
        )
    out = []
    for key, shape in (("positions", (n, 2)), ("headings", (n,))):
        value = options.get(key)
        if value is not None:
            value = np.asarray(value)
            if value.dtype.kind not in "iuf":  # numpy would drop an imaginary part, read text
                raise ValueError(f"options[{key!r}] must be real numbers of shape {shape}, "
                                 f"got dtype {value.dtype}")
            value = value.astype(np.float64)  # a copy: the caller's array stays theirs
            if value.shape != shape:
                raise ValueError(f"options[{key!r}] must have shape {shape}, got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"options[{key!r}] must be finite")
        out.append(value)
    return out[0], out[1]
