"""What defines a training run, torch-free: :class:`TrainConfig`, saved as ``config.json``.

A run holds the env it trains on, a :class:`~sb3_flocking.FlockConfig`, and the settings of
the agent and of the run around it. Each field is declared once, here, with its default
read from :mod:`sb3_flocking.settings` (or, for the fields that follow from the reward,
from :mod:`sb3_flocking.recipes`) and a one-line ``help`` that ``sb3-flocking train`` and
``sb3-flocking sweep`` show: the command line builds its options from these fields.

Numpy and the envs' config only, so that the command line's parser can read it without
loading torch. The agent is built from it by :func:`sb3_flocking.ddpg.build_model`.
"""

from __future__ import annotations

import os
from dataclasses import Field, asdict, dataclass, field, fields, replace
from typing import Any

from .envs.actions import ACTION_MODES
from .envs.config import OBSERVATIONS, REWARDS, FlockConfig, checked_action_weight
from .envs.registry import default_episode_steps, env_kwargs
from .fold_repair import check_fold_repair_env
from ._deprecation import retire
from .recipes import BY_REWARD, NOISE_SETTINGS, SWARM_NOISES, has_robot_head, with_recipe
from .settings import TRAIN
from .validation import (SQUARE_SWARM_RULE, boolean, integer, is_square_swarm, only_fields,
                         square_swarm)
from .validation import choice as _choice
from .validation import finite as _finite

#: Exploration noises of ``TrainConfig.noise``.
NOISE_TYPES: tuple[str, ...] = ("ou", "normal", "swarm", "pink", "none")


def check_noise_robot_sigma(noise: str, value: Any) -> float:
    """``value`` as the per-robot part of ``noise``: finite, >= 0, and 0 unless the noise is
    one of :data:`SWARM_NOISES` (the noises with a part per robot); ``ValueError`` naming it
    otherwise."""
    value = _finite("noise_robot_sigma", value, non_negative=True)
    if value and noise not in SWARM_NOISES:
        raise ValueError(f"noise_robot_sigma must be 0 unless noise is one of {SWARM_NOISES}, "
                         f"got {value!r} with noise={noise!r}")
    return value


def check_imitation_env(config: FlockConfig, name: str = "imitation_law") -> None:
    """That an actor on ``config`` can imitate a local feedback law: the law reads each
    robot's heading from the relative observation and the sheet's fixed links, so only
    ``observation="relative"`` with lattice links can (in the collective mode the actor
    imitates the robots' mean gains); ``ValueError`` naming ``name`` (the setting that asked
    for it) otherwise."""
    if config.observation != "relative" or config.neighbours == "radius":
        raise ValueError(
            f"{name} needs observation='relative' and lattice links (not 'radius'), as every "
            f"-v1 id has; got observation={config.observation!r}, "
            f"neighbours={config.neighbours!r}")


def check_imitation(config: FlockConfig, law: Any) -> str:
    """``law``, a file name, as the law that an actor on ``config`` imitates
    (:func:`check_imitation_env`); ``TypeError`` naming ``imitation_law`` for a law that is
    not a file name."""
    if isinstance(law, os.PathLike):
        law = os.fspath(law)
    if not isinstance(law, str):
        raise TypeError(f"imitation_law must be a law's file name, got {law!r}")
    if not law.strip():
        raise ValueError(f"imitation_law must be a law's file name, got {law!r}")
    check_imitation_env(config)
    return law


#: Optimisers of ``TrainConfig.optimizer``: the paper's SGD (with momentum) or Adam.
OPTIMIZERS: tuple[str, ...] = ("sgd", "adam")
#: Fields that may change when a run is resumed (the rest define the run).
RESUMABLE: frozenset[str] = frozenset({"total_steps", "checkpoint_every", "device", "threads"})

#: The env fields that a run's settings expose (the rest keep FlockConfig's defaults).
ENV_FIELDS: tuple[str, ...] = ("n_robots", "action_mode", "reward_weights", "reward",
                               "observation")
#: Help of the env fields, for the command line (FlockConfig documents them in full).
ENV_HELP: dict[str, str] = {
    "n_robots": f"swarm size N, {SQUARE_SWARM_RULE}",
    "action_mode": "action mode: collective (3 gains) or individual (3 per robot)",
    "reward_weights": "(w_F, w_psi) of eq. 6",
    "reward": "paper: eq. 6; flocking: a dense score of the flocked criterion",
    "observation": "paper: z-scored grid; relative: the grid with its scale kept; order: "
                   "polarisation, strain and alignment (an MLP policy)",
}
#: Allowed values of the env fields that take a name.
ENV_CHOICES: dict[str, tuple[str, ...]] = {
    "action_mode": ACTION_MODES, "reward": REWARDS, "observation": OBSERVATIONS,
}


#: The most torch CPU threads a run may ask for (torch crashes the process far above).
MAX_THREADS = 1024
#: The largest seed numpy and SB3 take (a sub-env's seed + i included).
MAX_SEED = 2**32 - 1


def checked_seed(seed: Any, n_envs: int) -> int:
    """``seed`` as a run's seed: an int from 0 such that every sub-env's, ``seed + i`` for i
    below ``n_envs``, is at most :data:`MAX_SEED`; else an error naming ``seed``."""
    seed = integer("seed", seed, 0)
    if seed + n_envs - 1 > MAX_SEED:  # sub-env i is seeded with seed + i
        raise ValueError(f"seed must be an int from 0 to {MAX_SEED} - (n_envs - 1) = "
                         f"{MAX_SEED - n_envs + 1} with n_envs={n_envs}, got {seed}")
    return seed


def setting(default: Any, help: str, *, low: int | None = None,
            choices: tuple[str, ...] | None = None) -> Any:
    """A settings field with the metadata the command line reads (:mod:`sb3_flocking.cli.options`):
    its help, the lowest int, the allowed names."""
    return field(default=default, metadata={"help": help, "low": low, "choices": choices})


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run of ``sb3-flocking train`` (saved as config.json).

    :param env: the task, a :class:`~sb3_flocking.FlockConfig` of a square swarm; a run
        sets its ``n_robots``, ``action_mode``, ``reward_weights``, ``reward`` and
        ``observation`` (the observation defaults to the reward's).
    :param total_steps: total env steps over all parallel envs (paper: 100,000); None: the
        reward's recipe (100,000 for the paper, 60,000 for flocking).
    :param seed: seed of everything; sub-env i uses ``seed + i``, at most :data:`MAX_SEED`.
    :param action_weight: w_a of eq. 6's action term (paper: 1 to 3); None: the reward's
        :class:`~sb3_flocking.recipes.Recipe` (1 with ``reward="paper"``, 0 with
        ``"flocking"``).
    :param noise: ``"ou"``, ``"normal"``, ``"swarm"``, ``"pink"`` or ``"none"``
        (:func:`~sb3_flocking.noise.make_action_noise`); None: the reward's recipe.
    :param noise_sigma: noise scale in the normalised action space; None: the recipe's with
        the recipe's noise, else 0.2.
    :param noise_robot_sigma: the per-robot part of ``"swarm"`` (and ``"pink"``) noise in the
        individual mode; None: the recipe's there, with the recipe's noise, else 0.
    :param n_envs: parallel swarms; None: the reward's recipe (1 for the paper).
    :param episode_steps: episode length in env steps; None: the task's
        (:func:`~sb3_flocking.envs.registry.default_episode_steps`: 1000 on v0, as in the
        paper, and 100 on v1).
    :param learning_starts: random-action steps before learning.
    :param learning_rate: both networks (paper: 1e-4); the critic's alone when
        ``actor_learning_rate`` is given; None: the reward's recipe (1e-4 for the paper,
        1e-3 for flocking).
    :param batch_size: minibatch (paper: 32).
    :param buffer_size: replay buffer size.
    :param checkpoint_every: env steps between checkpoints (0: only at the end and on a
        signal).
    :param device: torch device (``"cpu"``, ``"cuda"``, ``"auto"``).
    :param threads: torch CPU threads (small networks train fastest on 1), at most
        :data:`MAX_THREADS`.
    :param optimizer: ``"sgd"`` (the paper's: SGD with momentum 0.3) or ``"adam"`` (torch's
        defaults); None: the reward's recipe (SGD for the paper, Adam for flocking).
    :param max_grad_norm: clip each network's gradient to this norm, 0 for no clipping;
        None: the reward's recipe (0 for the paper, 10 for flocking); see
        :class:`~sb3_flocking.FlockPolicy`.
    :param gamma: the discount factor (the paper gives none; SB3's DDPG default).
    :param actor_learning_rate: the actor's learning rate, apart from the critic's
        ``learning_rate`` (Lillicrap et al.: 1e-4 against 1e-3); None (the default): the
        reward's recipe: the same as ``learning_rate`` for the paper, 1e-4 for flocking
        (:class:`~sb3_flocking.FlockPolicy`).
        It follows ``learning_rate`` while the two are equal: :meth:`replace` with a new
        ``learning_rate`` moves an equal actor's rate with it. A ``config.json`` written
        before the field existed loads with the two equal.
    :param n_steps: n-step returns, the rewards summed before the critic's target bootstraps
        (1: DDPG's one-step target).
    :param policy_delay: critic updates per actor and target update (1: DDPG; TD3: 2).
    :param target_policy_noise: TD3's target policy smoothing: std of the noise on the
        target actor's actions (normalised action space); 0: none, DDPG's.
    :param target_noise_clip: that noise's clip.
    :param n_critics: TD3's clipped double Q-learning: this many critics, the target the
        lowest of their values and the actor following the first (1: DDPG; TD3: 2).
    :param actor_saturation_penalty: weight of a penalty on the actor's pre-tanh outputs
        beyond +-3, against a saturated actor (:class:`~sb3_flocking.policies.SaturationPenalty`);
        0: none; None: the reward's recipe (0 for the paper, 1 for flocking).
    :param select_every: env steps between judgements of the deterministic policy on
        ``select_episodes`` validation swarms, the best kept as ``best_model.zip``
        (:class:`~sb3_flocking.selection.SelectBest`); 0: none; None: the reward's recipe
        (0 for the paper, 5,000 for flocking).
    :param select_episodes: validation swarms per judgement.
    :param robot_head: hidden units of the individual mode's per-robot head, which every
        robot shares (:class:`~sb3_flocking.policies.RobotHeadActor`); 0: the paper's Linear
        layer to the 3N gains; None: the reward's recipe (0 for the paper, 64 for flocking)
        in the individual mode on a grid observation, else 0.
    :param imitation: whether the actor imitates a local feedback law: cloned from the
        law's episodes before training, then W times the distance to the law's actions added
        to every actor loss (:mod:`sb3_flocking.imitation`; in the collective mode the law's
        mean gains over the robots); the relative observation only. None: the reward's
        recipe (on with ``reward="flocking"`` on the relative observation of a triangular
        sheet, :func:`~sb3_flocking.recipes.imitates_by_default`; on wherever an
        ``imitation_law`` is given; else off).
    :param imitation_law: the file of the law that the actor imitates
        (:class:`~sb3_flocking.local_feedback.LocalFeedbackLaw`, or a search's results file
        that holds one under ``"law"``); None (the default): the package's of the action
        mode (:func:`~sb3_flocking.local_feedback.package_law`:
        :data:`~sb3_flocking.local_feedback.V1_LOCAL_LAW` for gains per robot,
        :data:`~sb3_flocking.local_feedback.V1_CONSTANT_LAW`, the best constant gains, for
        shared ones).
    :param imitation_weight: W of the imitation term (0: the cloning only).
    :param clone_epochs: epochs of cloning the actor from the law's episodes (0: none).
    :param clone_swarms: swarms of those episodes (each its first
        :data:`~sb3_flocking.settings.TRAIN`'s ``clone_decisions`` decisions).
    :param fold_repair: the corners of a turned-over cell of an aligned swarm get other
        gains whenever the policy acts (:mod:`sb3_flocking.fold_repair`); the individual
        mode on the relative observation only. None: the reward's recipe (on with
        ``reward="flocking"`` where the actor imitates gains per robot, else off).

    A bad value raises ``ValueError`` naming the field. :meth:`from_dict` also reads the
    flat ``config.json`` of earlier versions (``robots``, ``mode``, ``steps``, ``w_force``,
    ``w_align``, ``w_action``).
    """

    env: FlockConfig = field(default_factory=FlockConfig)
    total_steps: int | None = setting(None, "total env steps", low=1)
    seed: int = setting(TRAIN.seed, "seed of everything", low=0)
    action_weight: float | None = setting(None, "w_a of eq. 6's action term")
    noise: str | None = setting(None, "exploration noise", choices=NOISE_TYPES)
    noise_sigma: float | None = setting(None, "noise scale in the normalised action space [-1, 1]")
    noise_robot_sigma: float | None = setting(
        None, "per-robot part of the swarm noise in the individual mode")
    n_envs: int | None = setting(None, "parallel swarms", low=1)
    episode_steps: int | None = setting(None, "episode length", low=1)
    learning_starts: int = setting(TRAIN.learning_starts, "random steps first", low=0)
    learning_rate: float | None = setting(None, "learning rate")
    batch_size: int = setting(TRAIN.batch_size, "minibatch", low=1)
    buffer_size: int = setting(TRAIN.buffer_size, "replay buffer", low=1)
    checkpoint_every: int = setting(TRAIN.checkpoint_every,
                                 "env steps between checkpoints; 0: end only", low=0)
    device: str = setting(TRAIN.device, "torch device")
    threads: int = setting(TRAIN.threads, "torch CPU threads", low=1)
    optimizer: str | None = setting(None, "sgd: the paper's, with momentum; adam: torch's Adam",
                                    choices=OPTIMIZERS)
    max_grad_norm: float | None = setting(None, "clip each network's gradient norm; 0: no clipping")
    gamma: float = setting(TRAIN.gamma, "discount factor")
    actor_learning_rate: float | None = setting(
        None, "the actor's own learning rate, the learning rate then the critic's")
    n_steps: int = setting(TRAIN.n_steps, "n-step returns: rewards summed before the critic's "
                           "target bootstraps (1: DDPG's one step)", low=1)
    policy_delay: int = setting(TRAIN.policy_delay,
                                "critic updates per actor and target update (TD3: 2)", low=1)
    target_policy_noise: float = setting(
        TRAIN.target_policy_noise, "std of the noise on the target's actions (TD3: 0.2; 0: none)")
    target_noise_clip: float = setting(TRAIN.target_noise_clip,
                                       "clip of the target's action noise (TD3: 0.5)")
    n_critics: int = setting(TRAIN.n_critics, "critics, the target the lowest of their "
                             "values (TD3: 2)", low=1)
    actor_saturation_penalty: float | None = setting(
        None, "weight of a penalty on the actor's pre-tanh beyond +-3 (0: none)")
    select_every: int | None = setting(
        None, "env steps between judgements on validation swarms, the best kept as "
              "best_model.zip (0: none)", low=0)
    select_episodes: int = setting(TRAIN.select_episodes, "validation swarms per judgement",
                                   low=1)
    robot_head: int | None = setting(
        None, "hidden units of the individual mode's per-robot head, shared by the robots "
              "(0: the paper's 3N outputs)", low=0)
    imitation: bool | None = setting(
        None, "the actor imitates a law of the gains (the local feedback law, or in the "
              "collective mode the best constant gains): cloned from it, then held near it by "
              "an imitation term")
    imitation_law: str | None = setting(
        TRAIN.imitation_law, "the file of the local feedback law that the actor imitates")
    imitation_weight: float = setting(TRAIN.imitation_weight,
                                      "W of the imitation term in the actor's loss")
    clone_epochs: int = setting(TRAIN.clone_epochs, "epochs of cloning the actor from the "
                                "law's episodes before training (0: none)", low=0)
    clone_swarms: int = setting(TRAIN.clone_swarms, "swarms of the law's episodes that the "
                                "actor is cloned on", low=1)
    fold_repair: bool | None = setting(None, "give the corners of a turned-over cell other "
                                       "gains once the swarm is aligned (individual mode)")

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        if not isinstance(self.env, FlockConfig):
            raise TypeError(f"env must be a FlockConfig, got {self.env!r}")
        if not is_square_swarm(self.env.n_robots):
            raise ValueError(f"n_robots must be {SQUARE_SWARM_RULE}, got {self.env.n_robots}")
        if self.env.grid_shape[0] != self.env.grid_shape[1]:
            raise ValueError("grid_shape must be square (rows == cols) for a training run (the "
                             f"observation grid of the paper's CNN), got {self.env.grid_shape}")
        if self.noise is not None:  # before the recipe reads it
            _choice("noise", self.noise, NOISE_TYPES)
        # What the reward implies where nothing is given.
        for name in ("imitation", "fold_repair"):  # before the recipe reads them
            if getattr(self, name) is not None:
                set_(name, boolean(name, getattr(self, name)))
        filled = with_recipe(self.env, {"imitation_law": self.imitation_law,
                                        **{n: getattr(self, n) for n in BY_REWARD}})
        for name in BY_REWARD:
            set_(name, filled[name])
        if self.episode_steps is None:
            set_("episode_steps", default_episode_steps(self.env))
        for name in ("total_steps", "n_envs", "episode_steps", "batch_size", "buffer_size",
                     "threads", "seed", "learning_starts", "checkpoint_every", "n_steps",
                     "policy_delay", "n_critics",
                     "select_every", "select_episodes", "robot_head", "clone_epochs",
                     "clone_swarms"):
            set_(name, integer(name, getattr(self, name), self.field(name).metadata["low"]))
        if self.threads > MAX_THREADS:  # torch's thread pool crashes the process far above
            raise ValueError(f"threads must be an int from 1 to {MAX_THREADS}, got {self.threads}")
        set_("seed", checked_seed(self.seed, self.n_envs))
        set_("action_weight", checked_action_weight("action_weight", self.action_weight))
        set_("noise_sigma", _finite("noise_sigma", self.noise_sigma, non_negative=True))
        set_("noise_robot_sigma", check_noise_robot_sigma(self.noise, self.noise_robot_sigma))
        set_("learning_rate", _finite("learning_rate", self.learning_rate, positive=True))
        set_("actor_learning_rate", self.learning_rate if self.actor_learning_rate is None
             else _finite("actor_learning_rate", self.actor_learning_rate, positive=True))
        _choice("optimizer", self.optimizer, OPTIMIZERS)
        set_("max_grad_norm", _finite("max_grad_norm", self.max_grad_norm, non_negative=True))
        set_("gamma", _finite("gamma", self.gamma, non_negative=True))
        for name in ("target_policy_noise", "target_noise_clip", "actor_saturation_penalty"):
            set_(name, _finite(name, getattr(self, name), non_negative=True))
        if self.robot_head and not has_robot_head(self.env):
            raise ValueError(
                f"robot_head must be 0 for action_mode={self.env.action_mode!r} with "
                f"observation={self.env.observation!r}, got {self.robot_head!r}: a per-robot "
                "head needs action_mode='individual' and a grid observation")
        set_("imitation_weight", _finite("imitation_weight", self.imitation_weight,
                                         non_negative=True))
        if self.imitation_law is not None:  # imitated: with_recipe refused it with imitation off
            set_("imitation_law", check_imitation(self.env, self.imitation_law))
        elif self.imitation:
            check_imitation_env(self.env, "imitation")
        if self.fold_repair:
            check_fold_repair_env(self.env)
        if self.gamma > 1:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma!r}")
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(f"device must be a torch device name, got {self.device!r}")

    @classmethod
    def for_env(cls, env_id: str, **changes: Any) -> TrainConfig:
        """The run of a registered env id (its :class:`FlockConfig` and episode length), with
        ``changes`` as in :meth:`replace`: ``TrainConfig.for_env("AESFlock-v1")`` trains on the
        v1 task, with its reward's recipe.

        :param env_id: one of :data:`~sb3_flocking.ENV_IDS`.
        :param changes: fields of the run, or of :data:`ENV_FIELDS`, to change.
        :raises ValueError: for an id that is not registered (the message lists them).
        """
        config = cls(env=FlockConfig(**env_kwargs(env_id)))  # and the id's episode length
        return config.replace(**changes) if changes else config

    @classmethod
    def field(cls, name: str) -> Field[Any]:
        """The dataclass field ``name`` (its metadata holds the command line's help)."""
        return {f.name: f for f in fields(cls)}[name]

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes``; names of :data:`ENV_FIELDS` change the env.

        A new reward also brings its recipe's :data:`BY_REWARD` fields and its observation,
        unless the same call gives them: ``TrainConfig().replace(reward="flocking")`` is
        ``TrainConfig(env=FlockConfig(reward="flocking"))``. A new action mode, observation or
        env, or a new ``imitation_law``, brings the recipe's ``imitation``, and a new
        ``imitation`` the recipe's ``fold_repair``, unless the same call gives them; a new
        action mode or observation also the recipe's ``robot_head``, and a new action mode
        its ``noise_robot_sigma``; an env of another episode length (v0 to v1) brings its
        ``episode_steps``. An env field given again with its own value is no change.
        A new ``learning_rate`` also sets an actor's rate equal to the old one, unless the
        same call gives it.
        """
        if "learning_rate" in changes and self.actor_learning_rate == self.learning_rate:
            changes.setdefault("actor_learning_rate", None)  # None: the learning rate
        env = {k: changes.pop(k) for k in ENV_FIELDS if k in changes}
        if "n_robots" in env:  # a run's rule, before the env's (which offers grid_shape)
            square_swarm("n_robots", env["n_robots"])
        if env.get("reward", self.env.reward) != self.env.reward:
            for name in BY_REWARD:
                changes.setdefault(name, None)  # None: the reward's recipe
            env.setdefault("observation", None)  # None: the reward's observation
        # What really changes, in the env this call makes (an ``env=`` given too, and None
        # resolved): a field given again with its own value changes nothing that follows it.
        base = changes.get("env", self.env)
        new_env = base.replace(**env) if env else base  # derived fields follow
        changed = {k for k in ("action_mode", "observation")
                   if getattr(new_env, k) != getattr(self.env, k)}
        if changed:  # whether there is a head changes
            changes.setdefault("robot_head", None)
        if changed or base != self.env:
            changes.setdefault("imitation", None)  # whether the actor can imitate changes
        if "imitation_law" in changes:  # a law given: imitated, unless the call says not
            changes.setdefault("imitation", None)
        if "imitation" in changes:  # the repair follows the imitation
            changes.setdefault("fold_repair", None)
        if default_episode_steps(new_env) != default_episode_steps(self.env):
            changes.setdefault("episode_steps", None)  # another task: its episode length
        if "action_mode" in changed:  # whether the robots have a noise of their own changes
            changes.setdefault("noise_robot_sigma", None)
        if "noise" in changes:  # a noise brings its own scales, unless given
            for name in NOISE_SETTINGS:
                changes.setdefault(name, None)
        if env:
            changes["env"] = new_env
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain values, the env as its :meth:`FlockConfig.to_dict`."""
        d = asdict(self)
        d["env"] = self.env.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """The config of :meth:`to_dict`, or of an earlier version's flat ``config.json``.

        :param d: the dict (``config.json``'s ``"train"``).
        :raises ValueError: naming an unknown key or a bad value.
        """
        d = dict(d)
        env = d.pop("env", None)
        legacy = {k: d.pop(k) for k in list(d) if k in _LEGACY}
        if legacy:
            env = dict(env or {})
            for old, new in _LEGACY.items():
                if old not in legacy or new == "reward_weights":
                    continue
                if new in ENV_FIELDS:
                    env[new] = legacy[old]
                else:
                    d[new] = legacy[old]
            if "w_force" in legacy or "w_align" in legacy:
                w_f, w_psi = env.get("reward_weights", TRAIN.reward_weights)
                env["reward_weights"] = (legacy.get("w_force", w_f), legacy.get("w_align", w_psi))
        # A field that a config.json lacks was not there when it was written: the run had
        # what the field's absence meant then, not today's recipe.
        for name, absent in _ABSENT.items():
            d.setdefault(name, absent)
        d.setdefault("imitation", d.get("imitation_law") is not None)  # a law: imitated
        d.setdefault("actor_learning_rate", d["learning_rate"])  # one rate for both
        only_fields(cls, {**d, "env": env}, "train options")
        if isinstance(env, dict):
            env = FlockConfig.from_dict(env)
        return cls(env=env, **d) if env is not None else cls(**d)


#: What a field's absence from a ``config.json`` means: the run's setting before the field
#: (or the recipe's value of it) existed. ``actor_learning_rate``: ``learning_rate``'s.
_ABSENT: dict[str, Any] = {
    "optimizer": TRAIN.optimizer, "learning_rate": TRAIN.learning_rate,
    "total_steps": TRAIN.total_steps, "actor_saturation_penalty": 0.0, "select_every": 0,
    "robot_head": 0, "noise": TRAIN.noise, "noise_sigma": TRAIN.noise_sigma,
    "noise_robot_sigma": 0.0, "fold_repair": False,
}

#: Names of the flat ``config.json`` of versions up to 0.1 -> today's (env fields included).
_LEGACY: dict[str, str] = {
    "robots": "n_robots", "mode": "action_mode", "reward": "reward",
    "observation": "observation", "steps": "total_steps", "w_action": "action_weight",
    "w_force": "reward_weights", "w_align": "reward_weights",
}


# Named here before sb3_flocking.recipes held it.
retire(__name__, {"BY_REWARD": "sb3_flocking.recipes:BY_REWARD"})
