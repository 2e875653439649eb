"""What every trial of a sweep shares, and the search space: :class:`SweepSettings`.

Torch-free and Optuna-free (Optuna is imported only for type hints), so that the command
line builds ``sb3-flocking sweep``'s options from these fields without loading either. Layer 3,
beside :mod:`~sb3_flocking.train_config`, outside the (layer 5) :mod:`sb3_flocking.sweep`
package, whose former ``sweep.space`` module is now this one's deprecated alias.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Any

from .settings import SWEEP
from .train_config import NOISE_TYPES, TrainConfig, setting
from .validation import boolean, integer

if TYPE_CHECKING:
    import optuna

#: First seed of the sweep's evaluation episodes (:data:`~sb3_flocking.settings.SWEEP`).
SWEEP_SEED_BASE = SWEEP.eval_seed
#: The search space (paper IV-D, section V: w_F in [10, 20], w_a in [1, 3]; w_psi as w_a).
W_FORCE_RANGE = (10.0, 20.0)
W_ALIGN_RANGE = (1.0, 3.0)
W_ACTION_RANGE = (1.0, 3.0)
#: w_a with ``reward="flocking"``, the only reward weight that acts there: from off (the
#: recipe's 0) to a term as large as the flocking score's lower half.
FLOCKING_W_ACTION_RANGE = (0.0, 1.0)
#: The pruners a sweep offers: the median of earlier trials at the same step, or none.
PRUNERS: tuple[str, ...] = ("median", "none")
#: Log-uniform ranges of the optional parameters.
NOISE_SIGMA_RANGE = (0.05, 0.5)
LEARNING_RATE_RANGE = (1e-5, 1e-3)
#: The TrainConfig field that each Optuna parameter sets (the parameters keep the names that
#: stored studies hold); w_F and w_psi set the env's ``reward_weights``.
PARAM_FIELDS: dict[str, str] = {
    "w_force": "reward_weights[0]", "w_align": "reward_weights[1]", "w_action": "action_weight",
    "noise_sigma": "noise_sigma", "learning_rate": "learning_rate",
}
#: The TrainConfig fields that the search sets or that a trial does not use: not options of
#: a sweep (``checkpoint_every``: a trial keeps no checkpoints).
SEARCHED_FIELDS: frozenset[str] = frozenset({"action_weight", "reward_weights",
                                             "checkpoint_every"})
#: Names of the flat settings of versions up to 0.1 that belong to the trial's TrainConfig.
_LEGACY_TRAIN = ("robots", "mode", "steps", "episode_steps", "learning_starts", "buffer_size",
                 "noise", "noise_sigma", "learning_rate", "seed", "reward")


class SweepError(ValueError):
    """A sweep that cannot start (a one-line reason naming the field)."""


def sweep_integer(name: str, value: Any, low: int) -> int:
    """:func:`~sb3_flocking.validation.integer`'s check, failing as a :class:`SweepError`."""
    try:
        return integer(name, value, low)
    except ValueError as e:
        raise SweepError(str(e)) from None


def default_trial() -> TrainConfig:
    """The training run of a trial by default: :data:`~sb3_flocking.settings.SWEEP`'s steps,
    no checkpoints (a trial is scored, not resumed)."""
    return TrainConfig(total_steps=SWEEP.total_steps, checkpoint_every=0)


def range_text(r: tuple[float, float]) -> str:
    """``[1e-5, 1e-3]``: a range of the settings as help text shows it (the sweep's options
    and the command line's)."""
    return "[" + ", ".join(f"{x:g}".replace("e-0", "e-") for x in r) + "]"


@dataclass(frozen=True)
class SweepSettings:
    """What every trial of a study shares (stored in the study; see :mod:`sb3_flocking.sweep`).

    :param train: the training run of every trial, before the drawn parameters replace its
        ``action_weight`` (and, with ``reward="paper"``, its ``reward_weights``; optionally
        its ``noise_sigma`` and ``learning_rate``). With ``reward="flocking"`` only w_a is
        searched, in :data:`FLOCKING_W_ACTION_RANGE`, and the rest is the flocking recipe
        (:mod:`sb3_flocking.recipes`). Its seed is every trial's: trials differ by their
        parameters only.
    :param tune_noise: also search the noise sigma in :data:`NOISE_SIGMA_RANGE`.
    :param tune_lr: also search the learning rate in :data:`LEARNING_RATE_RANGE`.
    :param evals: evaluations per trial; all but the last are pruning checkpoints, evenly
        spaced in training.
    :param prune_episodes: episodes of each intermediate evaluation.
    :param eval_episodes: episodes of the final evaluation (E in the score).
    :param eval_episode_steps: length of evaluation episodes (T in the score); None: the
        trial's ``train.episode_steps``, the episode it trains on (100 decisions on v1).
    :param eval_seed: first evaluation seed.
    """

    train: TrainConfig = field(default_factory=default_trial)
    tune_noise: bool = setting(False, f"also search sigma in {range_text(NOISE_SIGMA_RANGE)}")
    tune_lr: bool = setting(False, f"also search lr in {range_text(LEARNING_RATE_RANGE)}")
    evals: int = setting(SWEEP.evals, "evaluations per trial; all but the last feed the pruner",
                      low=1)
    prune_episodes: int = setting(SWEEP.prune_episodes, "episodes of each intermediate evaluation",
                               low=1)
    eval_episodes: int = setting(SWEEP.eval_episodes, "episodes of the final evaluation", low=1)
    eval_episode_steps: int | None = setting(
        None, "length of evaluation episodes (default: the trial's --episode-steps)", low=1)
    eval_seed: int = setting(SWEEP_SEED_BASE, "first evaluation seed", low=0)

    def __post_init__(self) -> None:
        if not isinstance(self.train, TrainConfig):
            raise SweepError(f"train must be a TrainConfig, got {self.train!r}")
        if self.eval_episode_steps is None:  # the trial's own episode, on v1 as on v0
            object.__setattr__(self, "eval_episode_steps", self.train.episode_steps)
        for name in ("tune_noise", "tune_lr"):
            try:
                object.__setattr__(self, name, boolean(name, getattr(self, name)))
            except TypeError as e:
                raise SweepError(str(e)) from None
        for f in fields(self):
            low = f.metadata.get("low")
            v = getattr(self, f.name)
            if low is not None:
                sweep_integer(f.name, v, low)
        if self.evals > self.train.total_steps:
            raise SweepError(f"evals={self.evals} cannot exceed total_steps="
                             f"{self.train.total_steps}")
        if self.tune_noise and self.train.noise == "none":
            noises = ", ".join(repr(n) for n in NOISE_TYPES if n != "none")
            raise SweepError(f"tune_noise needs a noise ({noises}), not 'none'")
        last = self.eval_seed + max(self.eval_episodes, self.prune_episodes) - 1
        first_train, last_train = self.train.seed, self.train.seed + self.train.n_envs - 1
        if first_train <= last and self.eval_seed <= last_train:  # sub-env i: seed + i
            raise SweepError(f"evaluation seeds {self.eval_seed}..{last} include the training "
                             f"seed={self.train.seed} or a sub-env's ({first_train}.."
                             f"{last_train}); choose another seed")

    @property
    def reward(self) -> str:
        """The reward of every trial (``train.env.reward``)."""
        return self.train.env.reward

    def train_config(self, params: dict[str, float]) -> TrainConfig:
        """The :class:`~sb3_flocking.train_config.TrainConfig` of one trial with ``params``
        (Optuna's names, :data:`PARAM_FIELDS`)."""
        unknown = set(params) - set(PARAM_FIELDS)
        if unknown:
            raise SweepError(f"unknown parameters {sorted(unknown)}; allowed: "
                             f"{sorted(PARAM_FIELDS)}")
        w_f, w_psi = self.train.env.reward_weights
        changes: dict[str, Any] = {PARAM_FIELDS[k]: v for k, v in params.items()
                                   if not k.startswith(("w_force", "w_align"))}
        if "w_force" in params or "w_align" in params:
            changes["reward_weights"] = (params.get("w_force", w_f), params.get("w_align", w_psi))
        try:
            return self.train.replace(**changes)
        except ValueError as e:
            raise SweepError(str(e)) from None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["train"] = self.train.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SweepSettings:
        """The settings of :meth:`to_dict`, or the flat ones of an earlier version's study."""
        d = dict(d)
        legacy = {k: d.pop(k) for k in _LEGACY_TRAIN if k in d}
        train = d.pop("train", None)
        if legacy:
            train = TrainConfig.from_dict({**legacy, "checkpoint_every": 0})
        elif isinstance(train, dict):
            train = TrainConfig.from_dict(train)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:  # a newer version's field, say: never dropped unread
            raise SweepError(f"unknown sweep settings {unknown}; allowed: {sorted(known)}")
        return cls(train=train, **d) if train is not None else cls(**d)


def suggest_params(trial: optuna.Trial, settings: SweepSettings) -> dict[str, float]:
    """Draw one trial's parameters from the search space."""
    if settings.reward == "flocking":  # w_F and w_psi do not enter the flocking reward
        params = {"w_action": trial.suggest_float("w_action", *FLOCKING_W_ACTION_RANGE)}
    else:
        params = {
            "w_force": trial.suggest_float("w_force", *W_FORCE_RANGE),
            "w_align": trial.suggest_float("w_align", *W_ALIGN_RANGE),
            "w_action": trial.suggest_float("w_action", *W_ACTION_RANGE),
        }
    if settings.tune_noise:
        params["noise_sigma"] = trial.suggest_float("noise_sigma", *NOISE_SIGMA_RANGE, log=True)
    if settings.tune_lr:
        params["learning_rate"] = trial.suggest_float(
            "learning_rate", *LEARNING_RATE_RANGE, log=True)
    return params
