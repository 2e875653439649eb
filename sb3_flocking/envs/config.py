"""One validated, frozen description of a flocking task, shared by every env of the package.

It is what a saved model carries (``FlockConfig.to_dict``) so that the model file alone is
enough to rebuild the env it was trained on.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import operator
from collections.abc import Mapping, Set
from dataclasses import asdict, dataclass
from typing import Any

from ..criterion import CRITERIA
from ..integrators import INTEGRATORS
from ..physics import FLOCK_HOLD, FORCE_METRICS, NEIGHBOURS, AESParams
from ..settings import TRAIN
from ..validation import choice as _choice
from ..validation import finite as _finite
from ..validation import WrongTypeError, only_fields
from .._deprecation import retire
from .actions import ACTION_MODES, MODES, ActionMode

#: ``reward="paper"``: eq. 6, -w_F F_g + w_psi psi; ``"flocking"``: the flocked criterion as a
#: dense score (physics.flocking_reward), chosen by the study in docs/environment.md.
REWARDS = ("paper", "flocking")
#: ``observation="paper"``: the z-scored x, y, theta grid; ``"relative"``: the same grid with
#: the scale kept (physics.relative_observation), so that alignment and strain are visible;
#: ``"order"``: the swarm's order alone, (phi, capped strain, psi) (physics.order_observation).
OBSERVATIONS = ("paper", "relative", "order")
#: The observation of each reward when none is given: the paper's with its reward, and with
#: ``"flocking"`` the one that shows what it scores (docs/environment.md).
OBSERVATION_OF_REWARD: dict[str, str] = {"paper": "paper", "flocking": "relative"}
MAX_REWARD_WEIGHT = 1e6


def checked_action_weight(name: str, value: Any) -> float:
    """``value`` as eq. 6's w_a, or an error naming ``name``: finite, and at most
    :data:`MAX_REWARD_WEIGHT` in size (reward_weights' bound), which keeps every reward
    finite in float32."""
    return _finite(name, value, at_least=-MAX_REWARD_WEIGHT, at_most=MAX_REWARD_WEIGHT)


#: The largest swarm: 10,000 times the paper's largest. An env of a million robots holds
#: about 1.1 GB and steps in seconds; 10**8, asked for, was killed for its memory.
MAX_ROBOTS = 1_000_000
#: Bound of lengths, speeds, noise and dt: far beyond any physics, well inside float64 (a
#: 10,000-robot lattice of spacing 1e6 squared is still finite).
MAX_SCALE = 1e6
#: Least lattice spacing and sensing radius: far below any physics, well above float64's
#: underflow (a spacing of 1e-308 squared is 0, and a sheet's rest area with it).
MIN_LENGTH = 1e-6
#: Least time step dt: far below any physics, and large enough that a hold of up to
#: MAX_SCALE time units is a whole number of steps (a dt of 1e-313 made it infinite).
MIN_DT = 1e-6
# Defaults of the constants the paper does not give, chosen by the parameter study in
# docs/physics.md (examples/parameter_study.py): at the middle of the action box a 25-robot
# swarm flocks within an episode on most seeds, while at N=100 it depends on the gains.
DEFAULT_V0 = 0.004
DEFAULT_DT = 1.0
DEFAULT_D_R = 0.0  # the paper's random force; off by default, see docs/physics.md
DEFAULT_D_THETA = 0.005
DEFAULT_POSITION_NOISE = 0.05  # a quarter of the spacing
#: How per-robot k act on the springs: ``"robot"``, robot i feels k_i times its springs'
#: force (eq. 3; the paper's); ``"link"``, each link pulls both its robots with the mean of
#: their k, so that f_ij = -f_ji for any per-robot gains. The same with a shared k.
SPRING_GAINS = ("robot", "link")
#: Time a swarm must stay flocked for the start of that run to count as its time to flock:
#: the model's hold of 100 steps at the default dt.
DEFAULT_FLOCK_HOLD = FLOCK_HOLD * DEFAULT_DT
#: A decision interval must be a whole number of physics steps, to this relative tolerance.
STEP_TOLERANCE = 1e-9
#: At most this many physics steps per decision.
MAX_SUBSTEPS = 10_000
#: The fields whose None means "derived from others" (grid_shape from n_robots,
#: sensing_radius from spacing, observation from reward: FlockConfig.derived), which
#: FlockConfig.replace derives again where they hold that value.
DERIVED = ("grid_shape", "sensing_radius", "observation")


@dataclass(frozen=True)
class FlockConfig:
    """Every constructor argument of :class:`~sb3_flocking.AESFlockEnv`, validated.

    A bad value raises ``ValueError`` (or ``TypeError`` for a wrong type) naming the
    argument, the value and what is allowed.

    ``grid_shape``, ``sensing_radius`` and ``observation`` left to None take values derived
    from ``n_robots``, ``spacing`` and ``reward`` (:meth:`derived`). :meth:`replace` derives
    again each one that holds its derived value; ``dataclasses.replace`` copies them as they
    are (a radius of 1.5 times the old spacing, say).
    """

    n_robots: int = 25
    grid_shape: tuple[int, int] | None = None
    neighbours: str = "lattice4"
    spacing: float = 0.2
    sensing_radius: float | None = None
    position_noise: float = DEFAULT_POSITION_NOISE
    v0: float = DEFAULT_V0
    dt: float = DEFAULT_DT
    d_r: float = DEFAULT_D_R
    d_theta: float = DEFAULT_D_THETA
    action_mode: str = "collective"
    reward_weights: tuple[float, float] = TRAIN.reward_weights
    force_metric: str = "mean_norm"
    reward: str = "paper"
    observation: str | None = None
    integrator: str = "euler"
    decision_interval: float | None = None
    criterion: str = "order"
    flock_hold: float = DEFAULT_FLOCK_HOLD
    spring_gain: str = "robot"

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        try:
            if isinstance(self.n_robots, (bool, float)):
                raise TypeError
            n = operator.index(self.n_robots)
        except TypeError:
            raise WrongTypeError(f"n_robots must be an int, got {self.n_robots!r}") from None
        if not 2 <= n <= MAX_ROBOTS:
            raise ValueError(f"n_robots must be an int from 2 to {MAX_ROBOTS:,}, got {n}")
        set_("n_robots", n)
        if self.grid_shape is None:
            square = self.derived("grid_shape")
            if square is None:
                raise ValueError(
                    f"n_robots={n} is not a perfect square: pass grid_shape=(rows, cols) "
                    f"with rows * cols == {n}"
                )
            set_("grid_shape", square)
        else:
            pair = self.grid_shape
            if isinstance(pair, (str, bytes, Set, Mapping)) or not (
                    hasattr(pair, "__len__") and len(pair) == 2
                    and all(isinstance(v, numbers.Integral) and not isinstance(v, bool)
                            for v in pair)):
                raise ValueError(f"grid_shape must be a pair of ints (rows, cols), got {pair!r}")
            rows, cols = (int(v) for v in pair)
            if rows < 1 or cols < 1 or rows * cols != n:
                raise ValueError(
                    f"grid_shape must be (rows, cols) with rows, cols >= 1 and rows * cols == "
                    f"n_robots={n}, got {self.grid_shape!r}"
                )
            set_("grid_shape", (rows, cols))
        _choice("neighbours", self.neighbours, NEIGHBOURS)
        _choice("action_mode", self.action_mode, ACTION_MODES)
        _choice("force_metric", self.force_metric, FORCE_METRICS)
        _choice("reward", self.reward, REWARDS)
        if self.observation is None:
            set_("observation", self.derived("observation"))
        _choice("observation", self.observation, OBSERVATIONS)
        set_("spacing", _finite("spacing", self.spacing, positive=True, at_most=MAX_SCALE,
                                at_least=MIN_LENGTH))
        radius = self.sensing_radius
        set_(
            "sensing_radius",
            self.derived("sensing_radius") if radius is None
            else _finite("sensing_radius", radius, positive=True, at_most=MAX_SCALE,
                         at_least=MIN_LENGTH),
        )
        for name in ("position_noise", "d_r", "d_theta", "v0"):
            set_(name, _finite(name, getattr(self, name), non_negative=True, at_most=MAX_SCALE))
        set_("dt", _finite("dt", self.dt, positive=True, at_most=MAX_SCALE, at_least=MIN_DT))
        _choice("integrator", self.integrator, INTEGRATORS)
        _choice("criterion", self.criterion, CRITERIA)
        _choice("spring_gain", self.spring_gain, SPRING_GAINS)
        interval = self.dt if self.decision_interval is None else _finite(
            "decision_interval", self.decision_interval, positive=True, at_most=MAX_SCALE)
        steps = round(interval / self.dt)
        if steps < 1 or abs(steps * self.dt - interval) > STEP_TOLERANCE * interval:
            raise ValueError(
                f"decision_interval must be a whole number of physics steps dt={self.dt!r}, "
                f"got {self.decision_interval!r}"
            )
        if steps > MAX_SUBSTEPS:
            raise ValueError(
                f"decision_interval must be at most {MAX_SUBSTEPS} physics steps dt={self.dt!r}, "
                f"got {self.decision_interval!r} ({steps} steps)"
            )
        # None stays None (one physics step, whatever dt a later replace() gives)
        set_("decision_interval", None if self.decision_interval is None else float(interval))
        set_("flock_hold", _finite("flock_hold", self.flock_hold, non_negative=True,
                                   at_most=MAX_SCALE))
        try:
            # a set or a dict has no order: its weights could come out swapped
            if isinstance(self.reward_weights, (str, bytes, Set, Mapping)):
                raise TypeError
            w_f, w_psi = self.reward_weights
        except (TypeError, ValueError):
            raise ValueError(
                f"reward_weights must be a pair (w_F, w_psi), got {self.reward_weights!r}"
            ) from None
        weights = (_finite("reward_weights[0] (w_F)", w_f), _finite("reward_weights[1] (w_psi)", w_psi))
        if max(map(abs, weights)) > MAX_REWARD_WEIGHT:  # keeps every reward finite in float32
            raise ValueError(
                f"reward_weights must lie in [-{MAX_REWARD_WEIGHT:g}, {MAX_REWARD_WEIGHT:g}], "
                f"got {self.reward_weights!r}"
            )
        set_("reward_weights", weights)

    def derived(self, name: str) -> Any:
        """The value that ``name``, one of :data:`DERIVED`, takes when left to None, from
        this config's other fields (None for the grid of a swarm that is no square)."""
        if name == "grid_shape":
            side = math.isqrt(self.n_robots)
            return (side, side) if side * side == self.n_robots else None
        if name == "sensing_radius":
            return 1.5 * self.spacing
        if name == "observation":
            return OBSERVATION_OF_REWARD[self.reward]
        raise ValueError(f"name must be one of {DERIVED}, got {name!r}")

    def replace(self, **changes: Any) -> FlockConfig:
        """A copy with ``changes``, in which a field of :data:`DERIVED` that holds its
        derived value (:meth:`derived`) is derived again from the new values, unless the
        same call gives it: ``FlockConfig(neighbours="radius").replace(spacing=0.4)`` has
        the radius of 0.4, 0.6. A value of its own stays. The rule reads the values alone,
        so a config read from a model file (:meth:`from_dict`) follows it as the one made.
        """
        unknown = sorted(set(changes) - set(self.__dataclass_fields__))
        if unknown:  # as FlockConfig(...) and dataclasses.replace say it: a TypeError
            raise TypeError(f"unknown FlockConfig arguments {unknown}; allowed: "
                            f"{sorted(self.__dataclass_fields__)}")
        for name in DERIVED:
            if name not in changes and getattr(self, name) == self.derived(name):
                changes[name] = None
        return dataclasses.replace(self, **changes)

    @property
    def params(self) -> AESParams:
        return AESParams(v0=self.v0, dt=self.dt, d_r=self.d_r, d_theta=self.d_theta)

    @property
    def substeps(self) -> int:
        """Physics steps of ``dt`` per decision (per ``env.step()``)."""
        return round(self.time_per_step / self.dt)

    @property
    def hold_steps(self) -> int:
        """Decisions a swarm must stay flocked: ``flock_hold`` in decision intervals, rounded
        up (at least 1)."""
        return max(1, math.ceil(self.flock_hold / self.time_per_step - STEP_TOLERANCE))

    @property
    def time_per_step(self) -> float:
        """Simulated time of one ``env.step()``: ``decision_interval``, or ``dt`` where that
        is None (the paper's one physics step per decision)."""
        return self.dt if self.decision_interval is None else self.decision_interval

    @property
    def rows(self) -> int:
        return self.grid_shape[0]

    @property
    def cols(self) -> int:
        return self.grid_shape[1]

    @property
    def actions(self) -> ActionMode:
        """The :class:`~sb3_flocking.envs.actions.ActionMode` of ``action_mode``."""
        return MODES[self.action_mode]

    @property
    def action_size(self) -> int:
        return self.actions.size(self.n_robots)

    def to_dict(self) -> dict[str, Any]:
        """Plain Python values only, so that it pickles and JSON-serialises anywhere."""
        d = asdict(self)
        d["grid_shape"] = list(d["grid_shape"])
        d["reward_weights"] = list(d["reward_weights"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FlockConfig:
        only_fields(cls, d, "env arguments")
        return cls(**d)  # the checks read JSON's lists as pairs, and refuse what is not one


# Names that lived here before envs/actions.py.
retire(__name__, {name: f"sb3_flocking.envs.actions:{name}" for name in (
    "ACTION_HIGH", "MID_GAINS")})
