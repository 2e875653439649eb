"""The paper's DDPG set-up in one call, and the resumable training run behind ``sb3-flocking train``.

:func:`paper_ddpg` returns SB3's :class:`~stable_baselines3.DDPG` configured as in Bezcioglu
et al. (2021), section IV-D: :class:`~sb3_flocking.FlockPolicy`, learning rate 1e-4, minibatch
32, SGD with momentum 0.3, Ornstein-Uhlenbeck or Gaussian action noise, and the env wrapped as
``Monitor(ActionMeanReward(env))`` so that logged returns include eq. 6's action term.

:func:`run_training` is a whole run in a folder: TensorBoard logs, per-episode metrics,
periodic atomic checkpoints (model and replay buffer), a checkpoint on SIGINT/SIGTERM,
``resume`` to the same total step count, the full config beside the model and the final
model at ``DIR/model.zip``. The model file carries its env configuration
(:class:`FlockModelSpec`), so it alone is enough to evaluate it.
"""

from __future__ import annotations

import copy
import json
import os
import random
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import FrameType
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import (
    ActionNoise,
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
    VectorizedActionNoise,
)
from stable_baselines3.common.vec_env import (
    VecEnv,
    VecEnvWrapper,
    VecMonitor,
    is_vecenv_wrapped,
    unwrap_vec_wrapper,
)

from .envs import AESFlockEnv, FlockConfig
from .envs.config import ACTION_MODES, OBSERVATIONS
from .modelspec import DEFAULT_ACTION_WEIGHT as _DEFAULT_ACTION_WEIGHT
from .modelspec import (  # re-exported: the model-file contract lived here before
    FlockModelSpec,
    _find_time_limit,
    _has_wrapper,
    check_device,
    spec_from_env,
)
from .policies import FlockPolicy
from .recipes import recipe
from .settings import TRAIN
from .validation import choice as _choice
from .validation import SQUARE_SWARM_RULE, is_square_swarm, only_fields
from .validation import finite as _finite
from .version import __version__
from .wrappers import ActionMeanReward

# The paper's constants and the defaults, under the names this module has always exported
# (the values live in sb3_flocking.settings).
#: Learning rate of both networks (paper IV-D).
PAPER_LEARNING_RATE = TRAIN.learning_rate
#: Minibatch size (paper IV-D).
PAPER_BATCH_SIZE = TRAIN.batch_size
#: Training length (paper IV-D): 100 episodes of 1000 steps.
PAPER_TOTAL_STEPS = TRAIN.total_steps
#: Episode length (paper IV-D and the registered envs).
PAPER_EPISODE_STEPS = TRAIN.episode_steps
#: Replay buffer size (see :class:`~sb3_flocking.settings.TrainDefaults`).
DEFAULT_BUFFER_SIZE = TRAIN.buffer_size
#: Steps of uniformly random actions before learning starts.
DEFAULT_LEARNING_STARTS = TRAIN.learning_starts
#: Action-noise scale in SB3's normalised action space [-1, 1].
DEFAULT_NOISE_SIGMA = TRAIN.noise_sigma
#: Mean reversion of the Ornstein-Uhlenbeck noise.
OU_THETA = TRAIN.ou_theta
#: Time step of the OU process.
OU_DT = TRAIN.ou_dt
#: Action weight w_a of eq. 6 (paper: best in [1, 3]).
DEFAULT_ACTION_WEIGHT = _DEFAULT_ACTION_WEIGHT

#: Optimisers of ``TrainConfig.optimizer``: the paper's SGD (momentum 0.3) or Adam.
OPTIMIZERS: tuple[str, ...] = ("sgd", "adam")

NoiseType = Literal["ou", "normal", "none"]
NOISE_TYPES: tuple[str, ...] = ("ou", "normal", "none")


class RunError(RuntimeError):
    """A training run cannot start or continue (a clear, one-line reason)."""


# ---------------------------------------------------------------------------- env and noise


def env_kwargs_for(env_id: str) -> tuple[dict[str, Any], int]:
    """Constructor kwargs and episode length of a registered flocking env ID."""
    try:
        spec = gym.spec(env_id)
    except Exception:
        from . import ENV_IDS

        raise ValueError(f"unknown env ID {env_id!r}; flocking envs: {', '.join(ENV_IDS)}") from None
    if spec.entry_point not in ("sb3_flocking.envs:AESFlockEnv",) and spec.entry_point is not AESFlockEnv:
        raise ValueError(f"env ID {env_id!r} is not a flocking env (entry point {spec.entry_point})")
    return dict(spec.kwargs), int(spec.max_episode_steps or PAPER_EPISODE_STEPS)


def make_flock_env(
    env: str | gym.Env | VecEnv | FlockConfig,
    *,
    n_envs: int = 1,
    action_weight: float = DEFAULT_ACTION_WEIGHT,
    max_episode_steps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> tuple[gym.Env | VecEnv, FlockModelSpec]:
    """The training env of the paper: ``Monitor(ActionMeanReward(TimeLimit(AESFlockEnv)))``.

    With ``n_envs > 1``, ``VecMonitor(VecActionMeanReward(AESFlockVecEnv(n_envs, ...)))``.

    :param env: a registered ID (``"AESFlock-v0"``, ...), a :class:`FlockConfig`, or an env
        instance. An instance is wrapped in ``TimeLimit`` (if it has none), ``ActionMeanReward``
        (if it has none) and ``Monitor`` (if it has none); a VecEnv in ``VecActionMeanReward``
        and ``VecMonitor`` (each if it has none, in its sub-envs or around it). An env or
        VecEnv that has a monitor but no action term inside it is refused: the monitor's
        returns would leave the term out.
    :param n_envs: number of parallel swarms (only with an ID or a config; with a VecEnv it
        must be left out or match its ``num_envs``).
    :param action_weight: ``w_a`` of eq. 6 (default 1.0; the paper found 1 to 3 best).
    :param max_episode_steps: episode length (default: the ID's, else 1000 as in the paper).
    :param env_kwargs: extra :class:`~sb3_flocking.AESFlockEnv` arguments (with an ID or config).
    :return: the wrapped env and the :class:`FlockModelSpec` that describes it.
    """
    n_envs = _positive_int("n_envs", n_envs)
    if max_episode_steps is not None:
        max_episode_steps = _positive_int("max_episode_steps", max_episode_steps)
    if isinstance(env, (str, FlockConfig)):
        if isinstance(env, str):
            kwargs, spec_steps = env_kwargs_for(env)
        else:
            kwargs, spec_steps = env.to_dict(), PAPER_EPISODE_STEPS
        kwargs.update(env_kwargs or {})
        steps = max_episode_steps or spec_steps
        config = FlockConfig.from_dict(kwargs)
        if n_envs == 1:
            inner = gym.wrappers.TimeLimit(AESFlockEnv(**kwargs), max_episode_steps=steps)
            wrapped: gym.Env | VecEnv = Monitor(ActionMeanReward(inner, action_weight))
        else:
            from .envs.vec_env import AESFlockVecEnv
            from .vec_wrappers import VecActionMeanReward

            venv = AESFlockVecEnv(n_envs, max_episode_steps=steps, **kwargs)
            wrapped = VecMonitor(VecActionMeanReward(venv, action_weight))
        spec = FlockModelSpec(config=config, action_weight=float(action_weight),
                              max_episode_steps=steps)
        return wrapped, spec
    if env_kwargs:
        raise ValueError("env_kwargs can only be used with an env ID or a FlockConfig")
    if isinstance(env, VecEnv):
        if n_envs not in (1, env.num_envs):
            raise ValueError(
                f"n_envs={n_envs}, but the given VecEnv has {env.num_envs} envs: n_envs "
                "applies to an env ID or a FlockConfig; leave it out with a VecEnv"
            )
        from .vec_wrappers import VecActionMeanReward

        vec_term = unwrap_vec_wrapper(env, VecActionMeanReward)
        has_term = vec_term is not None or any(env.env_is_wrapped(ActionMeanReward))
        has_monitor = is_vecenv_wrapped(env, VecMonitor) or any(env.env_is_wrapped(Monitor))
        if vec_term is not None and is_vecenv_wrapped(vec_term.venv, VecMonitor):
            raise ValueError(
                "the VecEnv has VecActionMeanReward outside its VecMonitor: the logged returns "
                "miss the action term; wrap it as VecMonitor(VecActionMeanReward(venv, w_a))"
            )
        if has_monitor and not has_term:
            raise ValueError(
                "the VecEnv is wrapped in VecMonitor (or its envs in Monitor) without the "
                "action term inside: its logged returns would miss w_a * mean(a_norm); pass "
                "it without the monitor, or as VecMonitor(VecActionMeanReward(venv, w_a))"
            )
        if not has_term:
            env = VecActionMeanReward(env, action_weight)
        if not has_monitor:
            env = VecMonitor(env)
        return env, spec_from_env(env, max_episode_steps)
    if n_envs != 1:
        raise ValueError("n_envs > 1 needs an env ID or a FlockConfig, not an env instance")
    if not isinstance(env, gym.Env) or not isinstance(getattr(env.unwrapped, "config", None), FlockConfig):
        raise ValueError(f"env must be a flocking env ID, FlockConfig or env instance, got {env!r}")
    if _has_wrapper(env, Monitor) and not _has_wrapper(env, ActionMeanReward):
        raise ValueError(
            "the env is wrapped in Monitor without ActionMeanReward inside it: pass it unwrapped"
        )
    if _find_time_limit(env) is None:
        env = gym.wrappers.TimeLimit(env, max_episode_steps or PAPER_EPISODE_STEPS)
    if not _has_wrapper(env, ActionMeanReward):
        env = ActionMeanReward(env, action_weight)
    if not _has_wrapper(env, Monitor):
        env = Monitor(env)
    return env, spec_from_env(env, max_episode_steps)


def make_action_noise(
    noise: NoiseType,
    action_dim: int,
    sigma: float = DEFAULT_NOISE_SIGMA,
    n_envs: int = 1,
    theta: float = OU_THETA,
) -> ActionNoise | None:
    """Exploration noise in SB3's normalised action space [-1, 1].

    :param noise: ``"ou"`` (Ornstein-Uhlenbeck, theta 0.15, dt 1e-2), ``"normal"`` (Gaussian)
        or ``"none"``.
    :param action_dim: size of the action.
    :param sigma: noise scale (default 0.2, i.e. 10 % of each gain's range).
    :param n_envs: wraps the noise in ``VectorizedActionNoise`` when > 1.
    :param theta: OU mean reversion.
    """
    if noise not in NOISE_TYPES:
        raise ValueError(f"noise must be one of {', '.join(map(repr, NOISE_TYPES))}, got {noise!r}")
    sigma = _finite("noise_sigma", sigma, non_negative=True)
    if noise == "none":
        return None
    mean, scale = np.zeros(action_dim), np.full(action_dim, sigma)
    base: ActionNoise
    if noise == "ou":
        base = OrnsteinUhlenbeckActionNoise(mean, scale, theta=_finite("theta", theta), dt=OU_DT)
    else:
        base = NormalActionNoise(mean, scale)
    return VectorizedActionNoise(base, n_envs) if n_envs > 1 else base


def paper_ddpg(
    env: str | gym.Env | VecEnv | FlockConfig,
    noise: NoiseType = "ou",
    seed: int | None = 0,
    *,
    action_weight: float = DEFAULT_ACTION_WEIGHT,
    noise_sigma: float = DEFAULT_NOISE_SIGMA,
    n_envs: int = 1,
    max_episode_steps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    threads: int | None = 1,
    **overrides: Any,
) -> DDPG:
    """SB3's DDPG with the paper's network, optimiser and hyper-parameters (section IV).

    ``DDPG(FlockPolicy, Monitor(ActionMeanReward(env)), learning_rate=1e-4, batch_size=32,
    buffer_size=100_000, learning_starts=1000, action_noise=OU(theta=0.15, sigma=0.2))``.
    The env's :class:`FlockModelSpec` is stored on the model, so the saved file alone
    rebuilds the env. Hyper-parameters the paper does not give (``tau=0.005``,
    ``gamma=0.99``, one gradient step per env step) are SB3's DDPG defaults.

    :param env: a registered ID (``"AESFlock-v0"``, ``"AESFlock100Individual-v0"``, ...), a
        :class:`FlockConfig`, or an env instance (see :func:`make_flock_env`).
    :param noise: ``"ou"`` (Ornstein-Uhlenbeck, theta 0.15), ``"normal"`` (Gaussian) or
        ``"none"``.
    :param seed: seed of torch, numpy, the env (sub-env i gets ``seed + i``) and the noise.
    :param action_weight: ``w_a`` of eq. 6 (default 1.0; the paper found 1 to 3 best).
    :param noise_sigma: noise scale in the normalised action space [-1, 1] (default 0.2).
    :param n_envs: number of parallel swarms.
    :param max_episode_steps: episode length (default: the ID's, 1000 as in the paper).
    :param env_kwargs: extra :class:`~sb3_flocking.AESFlockEnv` arguments, e.g.
        ``{"reward_weights": (20.0, 1.0)}``.
    :param threads: sets torch's CPU threads (``torch.set_num_threads``, process-wide) to this
        many; ``None`` leaves them alone. The default, 1, is the fastest for these small
        networks: with torch's default of one thread per core, the threads spend longer
        coordinating than computing (the README's 300-step one-liner takes about 40 s on two
        cores instead of 2 s).
    :param overrides: any other :class:`~stable_baselines3.DDPG` argument, overriding the
        paper's (``learning_rate``, ``batch_size``, ``learning_starts``, ``policy_kwargs``,
        ``tensorboard_log``, ``device``, ``verbose``, ...).
    """
    if threads is not None:
        th.set_num_threads(_positive_int("threads", threads))
    wrapped, spec = make_flock_env(
        env, n_envs=n_envs, action_weight=action_weight,
        max_episode_steps=max_episode_steps, env_kwargs=env_kwargs,
    )
    num_envs = wrapped.num_envs if isinstance(wrapped, VecEnv) else 1
    kwargs: dict[str, Any] = dict(
        learning_rate=PAPER_LEARNING_RATE,
        batch_size=PAPER_BATCH_SIZE,
        buffer_size=DEFAULT_BUFFER_SIZE,
        learning_starts=DEFAULT_LEARNING_STARTS,
        action_noise=make_action_noise(
            noise, spec.config.action_size, noise_sigma, n_envs=num_envs
        ),
        seed=seed,
    )
    kwargs.update(overrides)
    model = DDPG(FlockPolicy, wrapped, **kwargs)
    seeds = () if seed is None else tuple(range(int(seed), int(seed) + num_envs))
    replace(spec, train_seeds=seeds).attach(model)
    return model


# ---------------------------------------------------------------------------- atomic files


def atomic_save_model(model: BaseAlgorithm, path: str | os.PathLike[str]) -> Path:
    """``model.save`` to a temporary file beside ``path``, then ``os.replace`` it into place."""
    path = Path(path)
    with _atomic_file(path) as f:
        model.save(f)
    return path


#: What :func:`save_small_model` leaves out of the model's data: the state of the training
#: loop, which only continuing the training in the same process would use.
SMALL_MODEL_EXCLUDES: tuple[str, ...] = (
    "_last_obs", "_last_original_obs", "_last_episode_starts", "ep_info_buffer",
    "ep_success_buffer", "action_noise",
)


def save_small_model(model: BaseAlgorithm, path: str | os.PathLike[str]) -> Path:
    """Save ``model`` for evaluation and sharing, in a third of the space.

    The file is an ordinary SB3 zip that ``DDPG.load``,
    :func:`~sb3_flocking.modelspec.load_flock_model` and ``sb3-flocking evaluate`` read as
    they read any other, with the same actor and critic and the same :class:`FlockModelSpec`, so it acts exactly as the full
    model. It leaves out what only more training would use:

    * the optimisers' state (SGD's momentum: one more copy of the actor and the critic);
    * the target networks' own weights: the file stores the actor and critic once, and the
      targets load as copies of them (as SB3 initialises them);
    * the training loop's last observation, episode statistics and action noise
      (:data:`SMALL_MODEL_EXCLUDES`).

    At N = 100, individual mode, that is 4.7 MB instead of 14 MB. Training such a model
    further starts from zero momentum and from targets equal to the networks, so it does not
    continue the original run; resume runs from their checkpoints. The replay buffer is never
    in a model file. Written atomically, as :func:`atomic_save_model`.
    """
    params = model.get_parameters()
    for name, state in params.items():
        if name.endswith("optimizer"):
            params[name] = {"state": {}, "param_groups": state["param_groups"]}
    policy = params.get("policy", {})
    for key in list(policy):  # e.g. "actor_target.mu.0.weight" -> "actor.mu.0.weight"
        head, _, rest = key.partition(".")
        online = f"{head[: -len('_target')]}.{rest}"
        if head.endswith("_target") and online in policy and policy[online].shape == policy[key].shape:
            policy[key] = policy[online]  # one storage: torch.save writes it once
    path = Path(path)
    model.get_parameters = lambda: params  # type: ignore[method-assign] # read by model.save
    try:
        with _atomic_file(path) as f:
            model.save(f, exclude=[*SMALL_MODEL_EXCLUDES, "get_parameters"])
    finally:
        del model.get_parameters
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    with _atomic_file(Path(path)) as f:
        f.write(text.encode())


@contextmanager
def _atomic_file(path: Path) -> Iterator[Any]:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; give it the usual mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ---------------------------------------------------------------------------- run config


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run of ``sb3-flocking train`` (saved as config.json).

    :param robots: swarm size N, a perfect square (paper: 25 or 100).
    :param mode: ``"collective"`` (3 actions) or ``"individual"`` (3N actions).
    :param steps: total env steps (paper: 100,000), over all parallel envs.
    :param seed: seed of everything; sub-env i uses ``seed + i``.
    :param w_force: w_F of eq. 6 (paper: 10 to 20).
    :param w_align: w_psi of eq. 6 (paper: 1).
    :param w_action: w_a of eq. 6 (paper: 1 to 3); default: the reward's
        :class:`~sb3_flocking.recipes.Recipe` (1 with ``reward="paper"``, 0 with ``"flocking"``).
    :param reward: ``"paper"`` (eq. 6) or ``"flocking"`` (docs/environment.md); it sets the
        defaults of ``w_action``, ``observation``, ``max_grad_norm`` and ``n_envs``
        (:mod:`sb3_flocking.recipes`).
    :param observation: ``"paper"`` (z-scored grid) or ``"relative"`` (scale kept); default:
        the reward's recipe.
    :param noise: ``"ou"``, ``"normal"`` or ``"none"``.
    :param noise_sigma: noise scale in the normalised action space (default 0.2).
    :param n_envs: parallel swarms (default: the reward's recipe, 1 for the paper).
    :param episode_steps: episode length (paper and registered envs: 1000).
    :param learning_starts: random-action steps before learning.
    :param learning_rate: both networks (paper: 1e-4).
    :param batch_size: minibatch (paper: 32).
    :param buffer_size: replay buffer size.
    :param checkpoint_every: env steps between checkpoints (0: only at the end and on a signal).
    :param device: torch device (``"cpu"``, ``"cuda"``, ``"auto"``).
    :param threads: torch CPU threads (small networks train fastest on 1).
    :param optimizer: ``"sgd"`` (the paper's: SGD with momentum 0.3) or ``"adam"`` (torch's
        defaults).
    :param max_grad_norm: clip each network's gradient to this norm, 0 for no clipping
        (default: the reward's recipe: 0 for the paper, 10 for flocking); see
        :class:`~sb3_flocking.FlockPolicy`.
    """

    robots: int = TRAIN.robots
    mode: str = TRAIN.mode
    steps: int = TRAIN.total_steps
    seed: int = TRAIN.seed
    w_force: float = TRAIN.reward_weights[0]
    w_align: float = TRAIN.reward_weights[1]
    w_action: float | None = None
    reward: str = TRAIN.reward
    observation: str | None = None
    noise: str = TRAIN.noise
    noise_sigma: float = TRAIN.noise_sigma
    n_envs: int | None = None
    episode_steps: int = TRAIN.episode_steps
    learning_starts: int = TRAIN.learning_starts
    learning_rate: float = TRAIN.learning_rate
    batch_size: int = TRAIN.batch_size
    buffer_size: int = TRAIN.buffer_size
    checkpoint_every: int = TRAIN.checkpoint_every
    device: str = TRAIN.device
    threads: int = TRAIN.threads
    optimizer: str = TRAIN.optimizer
    max_grad_norm: float | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        robots = _int("robots", self.robots)
        if not is_square_swarm(robots):
            raise ValueError(f"robots must be {SQUARE_SWARM_RULE}, got {robots}")
        set_("robots", robots)
        if self.mode not in ACTION_MODES:
            raise ValueError(f"mode must be one of {', '.join(ACTION_MODES)}, got {self.mode!r}")
        if self.noise not in NOISE_TYPES:
            raise ValueError(f"noise must be one of {', '.join(NOISE_TYPES)}, got {self.noise!r}")
        defaults = recipe(self.reward)  # what the reward implies where nothing is given
        for name, value in (("w_action", defaults.action_weight),
                            ("observation", defaults.observation),
                            ("max_grad_norm", defaults.max_grad_norm), ("n_envs", defaults.n_envs)):
            if getattr(self, name) is None:
                set_(name, value)
        for name in ("steps", "n_envs", "episode_steps", "batch_size", "buffer_size", "threads"):
            set_(name, _positive_int(name, getattr(self, name)))
        for name in ("seed", "learning_starts", "checkpoint_every"):
            set_(name, _non_negative_int(name, getattr(self, name)))
        _choice("observation", self.observation, OBSERVATIONS)
        for name in ("w_force", "w_align", "w_action"):
            set_(name, _finite(name, getattr(self, name)))
        set_("noise_sigma", _finite("noise_sigma", self.noise_sigma, non_negative=True))
        set_("learning_rate", _finite("learning_rate", self.learning_rate, positive=True))
        _choice("optimizer", self.optimizer, OPTIMIZERS)
        set_("max_grad_norm", _finite("max_grad_norm", self.max_grad_norm, non_negative=True))
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(f"device must be a torch device name, got {self.device!r}")

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(
            n_robots=self.robots, action_mode=self.mode,
            reward_weights=(self.w_force, self.w_align), reward=self.reward,
            observation=self.observation,
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        only_fields(cls, d, "train options")
        return cls(**d)

    def build_model(self) -> DDPG:
        """The :func:`paper_ddpg` model of this run."""
        return paper_ddpg(
            FlockConfig(**self.env_kwargs),
            noise=self.noise,  # type: ignore[arg-type]
            seed=self.seed,
            action_weight=self.w_action,
            noise_sigma=self.noise_sigma,
            n_envs=self.n_envs,
            max_episode_steps=self.episode_steps,
            learning_rate=self.learning_rate,
            batch_size=self.batch_size,
            buffer_size=self.buffer_size,
            learning_starts=self.learning_starts,
            device=self.device,
            policy_kwargs=self.policy_kwargs,
            threads=self.threads,
        )

    @property
    def policy_kwargs(self) -> dict[str, Any]:
        """:class:`~sb3_flocking.FlockPolicy` arguments that differ from the paper's."""
        kwargs: dict[str, Any] = {}
        if self.optimizer == "adam":
            kwargs["optimizer_class"] = th.optim.Adam
        if self.max_grad_norm:
            kwargs["max_grad_norm"] = self.max_grad_norm
        return kwargs


def _positive_int(name: str, value: Any) -> int:
    v = _int(name, value)
    if v < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    return v


def _non_negative_int(name: str, value: Any) -> int:
    v = _int(name, value)
    if v < 0:
        raise ValueError(f"{name} must be an int >= 0, got {value!r}")
    return v


def _int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an int, got {value!r}")
    return int(value)


# ---------------------------------------------------------------------------- checkpoints

CHECKPOINT_DIR = "checkpoints"
CONFIG_FILE = "config.json"
MODEL_FILE = "model.zip"
EPISODES_FILE = "episodes.csv"
TENSORBOARD_DIR = "tensorboard"
#: A checkpoint's replay buffer: only the transitions it holds (:func:`save_replay_buffer`).
REPLAY_BUFFER_FILE = "replay_buffer.npz"
#: What else an exact resume needs: the training env and every random generator.
RESUME_STATE_FILE = "resume_state.pkl"
#: The whole preallocated buffer, as SB3 pickles it (checkpoints of sb3-flocking <= 0.x).
OLD_REPLAY_BUFFER_FILE = "replay_buffer.pkl"


def save_replay_buffer(buffer: Any, path: str | os.PathLike[str]) -> Path:
    """Write the transitions that an SB3 ``ReplayBuffer`` holds, not its capacity.

    SB3's ``save_replay_buffer`` pickles the whole preallocated buffer: 100,000 transitions
    (about 60 MB at N = 25) however few are filled. This writes an uncompressed ``.npz`` of
    the filled rows of each array (all of them once the buffer has wrapped around) and its
    write position; :func:`load_replay_buffer` puts them back, so the buffer's contents are
    the same to the last bit.
    """
    size = int(buffer.buffer_size)
    n = size if buffer.full else int(buffer.pos)
    arrays = {name: a[:n] for name, a in vars(buffer).items()
              if isinstance(a, np.ndarray) and a.ndim >= 1 and a.shape[0] == size}
    meta = {"buffer_size": size, "pos": int(buffer.pos), "full": bool(buffer.full),
            "n_envs": int(buffer.n_envs), "class": type(buffer).__name__}
    path = Path(path)
    with open(path, "wb") as f:
        np.savez(f, __meta__=np.array(json.dumps(meta)), **arrays)
    return path


def load_replay_buffer(model: BaseAlgorithm, path: str | os.PathLike[str]) -> None:
    """Fill ``model.replay_buffer`` from :func:`save_replay_buffer`'s file.

    :raises ValueError: if the file's buffer does not fit the model's (size, shapes, dtypes).
    """
    buffer = model.replay_buffer
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["__meta__"]))
        if meta["buffer_size"] != buffer.buffer_size or meta["n_envs"] != buffer.n_envs:
            raise ValueError(
                f"{path}: a replay buffer of {meta['buffer_size']} x {meta['n_envs']} envs, but "
                f"the model's holds {buffer.buffer_size} x {buffer.n_envs}"
            )
        for name in data.files:
            if name == "__meta__":
                continue
            target, saved = getattr(buffer, name, None), data[name]
            if (not isinstance(target, np.ndarray) or target.shape[1:] != saved.shape[1:]
                    or target.dtype != saved.dtype):
                raise ValueError(f"{path}: its {name!r} does not fit the model's replay buffer")
            target[: len(saved)] = saved
    buffer.pos, buffer.full = int(meta["pos"]), bool(meta["full"])


def resume_state(model: BaseAlgorithm, episodes_in_progress: Any = None) -> dict[str, Any]:
    """What a checkpoint needs beside the model and the buffer to continue exactly.

    The training env as it is (swarm states, step counts, monitors, each env's generator) and
    the generators of numpy, torch, Python and the model's action space, which draw the
    minibatches, the exploration noise, the random actions of the first steps and TD3's
    target noise; ``episodes_in_progress`` is :class:`~sb3_flocking.FlockMetricsCallback`'s
    running sums, so that ``episodes.csv`` continues as if uninterrupted.
    """
    return {
        "env": _vec_env_state(model.get_env()),
        "numpy": np.random.get_state(),
        "torch": th.get_rng_state(),
        "random": random.getstate(),
        "action_space": model.action_space.np_random.bit_generator.state,
        "episodes_in_progress": episodes_in_progress,
    }


def _vec_env_state(venv: VecEnv) -> dict[str, Any]:
    """A VecEnv in picklable parts: SB3's VecEnvWrappers keep their class's members (ABC
    internals, which do not pickle), so each wrapper is stored as its class and its own
    attributes, around the base VecEnv."""
    wrappers, v = [], venv
    while isinstance(v, VecEnvWrapper):
        attrs = {k: x for k, x in vars(v).items() if k not in ("venv", "class_attributes")}
        wrappers.append((type(v), attrs))
        v = v.venv
    return {"base": v, "wrappers": wrappers}


def _vec_env_from_state(state: dict[str, Any]) -> VecEnv:
    import inspect

    v = state["base"]
    for cls, attrs in reversed(state["wrappers"]):
        w = cls.__new__(cls)
        w.__dict__.update(attrs, venv=v, class_attributes=dict(inspect.getmembers(cls)))
        v = w
    return v


def write_checkpoint(
    model: BaseAlgorithm, run_dir: Path, keep: int = 2, state: dict[str, Any] | None = None,
) -> Path:
    """Model, replay buffer (its filled part) and ``state`` in ``run_dir/checkpoints/step-<t>/``.

    The files go to a temporary folder that is renamed into place, so a checkpoint folder is
    complete or absent; older checkpoints beyond the ``keep`` newest are removed.

    :param state: :func:`resume_state` (written to ``resume_state.pkl``), for an exact resume.
    """
    import cloudpickle

    root = run_dir / CHECKPOINT_DIR
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step-{model.num_timesteps:012d}"
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=root))
    try:
        model.save(tmp / MODEL_FILE)
        if getattr(model, "replay_buffer", None) is not None:
            save_replay_buffer(model.replay_buffer, tmp / REPLAY_BUFFER_FILE)
        if state is not None:
            (tmp / RESUME_STATE_FILE).write_bytes(cloudpickle.dumps(state))
        (tmp / "state.json").write_text(json.dumps({"num_timesteps": int(model.num_timesteps)}))
        for p in tmp.iterdir():
            with open(p, "rb") as f:
                os.fsync(f.fileno())
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for old in list_checkpoints(run_dir)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def list_checkpoints(run_dir: Path) -> list[Path]:
    """Complete checkpoint folders of a run, oldest first."""
    root = Path(run_dir) / CHECKPOINT_DIR
    if not root.is_dir():
        return []
    return sorted(p for p in root.glob("step-*") if p.is_dir() and (p / MODEL_FILE).is_file())


# Both callbacks act in ``on_rollout_start``: SB3 calls ``on_step`` after the env has stepped
# but before it stores that step's transition, while at the start of a rollout the previous
# step is stored and trained on, so a checkpoint taken there is an exact point to resume from.


class _CheckpointEvery(BaseCallback):
    def __init__(self, every: int, save: Callable[[], Path]) -> None:
        super().__init__()
        self.every, self.save, self._next = every, save, 0

    def _on_training_start(self) -> None:
        self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps >= self._next:
            self.save()
            self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True


class _StopOnSignal(BaseCallback):
    """Once SIGINT or SIGTERM has arrived: a checkpoint at the next rollout start, then stop."""

    def __init__(self, save: Callable[[], Path]) -> None:
        super().__init__()
        self.save = save
        self.signum: int | None = None
        self.stopped_at: int | None = None  # the step of the checkpoint that the stop wrote

    def handler(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:  # a second signal: stop now
            raise KeyboardInterrupt
        self.signum = signum

    def _on_rollout_start(self) -> None:
        if self.signum is not None and self.stopped_at is None:
            self.save()
            self.stopped_at = int(self.model.num_timesteps)

    def _on_step(self) -> bool:
        return self.stopped_at is None


# ---------------------------------------------------------------------------- the run


@dataclass
class RunResult:
    """Outcome of :func:`run_training`.

    :param run_dir: the run folder.
    :param num_timesteps: env steps done so far.
    :param model_path: ``run_dir/model.zip`` if the run finished, else None.
    :param checkpoint: the last checkpoint written.
    :param signal: the signal number that stopped the run, if any.
    """

    run_dir: Path
    num_timesteps: int
    model_path: Path | None = None
    checkpoint: Path | None = None
    signal: int | None = None
    messages: list[str] = field(default_factory=list)


def prepare_run_dir(out: str | os.PathLike[str]) -> Path:
    """Create ``out`` and check that it is writable, before anything is trained.

    :raises RunError: if it cannot be created or written.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=out)
        try:  # real bytes, flushed: an empty file can be created on a full disk
            with os.fdopen(fd, "wb") as f:
                f.write(b"\0" * 65536)
                f.flush()
                os.fsync(f.fileno())
        finally:
            os.unlink(probe)
    except OSError as e:
        raise RunError(f"--out {out}: cannot write there ({e.strerror or e})") from None
    return out


def check_free_space(
    run_dir: Path, model: BaseAlgorithm, keep: int = 2, steps: int | None = None,
) -> None:
    """Refuse to start when ``run_dir`` cannot hold the run's checkpoints.

    A checkpoint holds the filled part of the replay buffer, at most ``steps`` transitions;
    ``keep`` checkpoints are kept and one more is written before the oldest goes, so
    ``keep + 1`` buffers must fit, with the model files.

    :raises RunError: naming the folder, the free space and the need.
    """
    buffer = getattr(model, "replay_buffer", None)
    arrays = [v for v in vars(buffer).values() if isinstance(v, np.ndarray)] if buffer else []
    size = int(getattr(buffer, "buffer_size", 0) or 0)
    filled = size if steps is None else min(size, int(steps))
    data = sum(a.nbytes for a in arrays) * filled // max(size, 1)
    params = sum(p.numel() * p.element_size() for p in model.policy.parameters())
    need = (keep + 1) * (data + 4 * params)  # model.zip: weights, targets and optimiser state
    free = shutil.disk_usage(run_dir).free
    if free < need:
        raise RunError(
            f"--out {run_dir}: {free / 2**20:.1f} MiB free, but this run's checkpoints need "
            f"about {need / 2**20:.0f} MiB ({keep + 1} copies of a replay buffer of "
            f"{filled:,} transitions); free space or lower --buffer-size"
        )


def load_run_config(run_dir: Path) -> TrainConfig:
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        raise RunError(f"--resume {run_dir}: no {CONFIG_FILE} there, so no run to resume")
    try:
        data = json.loads(path.read_text())
        return TrainConfig.from_dict(data["train"])
    except (ValueError, KeyError, TypeError) as e:
        raise RunError(f"--resume {run_dir}: {CONFIG_FILE} is not a valid run config ({e})") from None


def run_training(
    config: TrainConfig,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    progress_bar: bool = True,
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr),
    handle_signals: bool = True,
) -> RunResult:
    """Train (or continue) a run in ``out``; see the module docstring for what it writes.

    :param config: the run's settings (on ``resume``, those of the run, with ``steps`` possibly
        raised to continue further).
    :param out: the run folder.
    :param resume: continue from the newest checkpoint in ``out`` to ``config.steps`` in total.
    :param progress_bar: show SB3's progress bar.
    :param log: where one-line notes go.
    :param handle_signals: stop cleanly, with a checkpoint, on SIGINT and SIGTERM (only
        possible in the main thread; elsewhere signals keep their handlers).
    :raises RunError: on an unusable folder or checkpoint.
    """
    from .callbacks import FlockMetricsCallback, truncate_csv_after

    check_device(config.device)
    run_dir = prepare_run_dir(out)
    th.set_num_threads(config.threads)
    if config.episode_steps != PAPER_EPISODE_STEPS:
        log(
            f"note: episodes are truncated at {config.episode_steps} steps "
            f"(the paper and the registered envs use {PAPER_EPISODE_STEPS})"
        )
    if config.steps <= config.learning_starts:
        log(
            f"warning: steps={config.steps} is not more than learning_starts="
            f"{config.learning_starts}, so this run takes only random actions and never "
            "trains the networks"
        )
    result = RunResult(run_dir=run_dir, num_timesteps=0)
    model: DDPG | None = None
    episodes_in_progress = None
    if resume:
        ckpts = list_checkpoints(run_dir)
        if ckpts:
            model, episodes_in_progress = _load_checkpoint(config, ckpts[-1])
            log(f"resuming from {ckpts[-1]} at step {model.num_timesteps} of {config.steps}")
        else:
            log(f"no checkpoint in {run_dir}: starting the run from step 0")
    else:
        for name in (CONFIG_FILE, MODEL_FILE, CHECKPOINT_DIR):
            if (run_dir / name).exists():
                raise RunError(
                    f"--out {run_dir} already holds a run ({name}); pass --resume {run_dir} "
                    "to continue it or choose another --out"
                )
    if model is None:
        model = config.build_model()
    check_free_space(run_dir, model, steps=config.steps)
    env_config = FlockModelSpec.from_model(model).config.to_dict()
    atomic_write_text(
        run_dir / CONFIG_FILE,
        json.dumps({"train": config.to_dict(), "env": env_config, "version": __version__,
                    "paper_defaults": _paper_defaults()}, indent=2) + "\n",
    )
    result.num_timesteps = model.num_timesteps
    if model.num_timesteps >= config.steps:
        result.model_path = atomic_save_model(model, run_dir / MODEL_FILE)
        log(f"the run already has {model.num_timesteps} >= {config.steps} steps; nothing to do")
        return result

    model.set_logger(configure(str(run_dir / TENSORBOARD_DIR), ["tensorboard", "csv"]))
    csv_path = run_dir / EPISODES_FILE
    if model.num_timesteps == 0 and csv_path.exists():
        csv_path.unlink()  # a run restarted from step 0
    # Rows of episodes after the checkpoint (a run killed without one) are dropped.
    start_episode = truncate_csv_after(csv_path, model.num_timesteps)
    metrics = FlockMetricsCallback(csv_path=csv_path, start_episode=start_episode)
    if episodes_in_progress is not None:
        metrics._running = episodes_in_progress

    def save() -> Path:
        state = resume_state(model, copy.deepcopy(metrics._running))
        result.checkpoint = write_checkpoint(model, run_dir, state=state)
        return result.checkpoint

    stop = _StopOnSignal(save)

    callbacks: list[BaseCallback] = [metrics, stop]
    if config.checkpoint_every > 0:
        callbacks.append(_CheckpointEvery(config.checkpoint_every, save))
    previous = {}
    handle_signals = handle_signals and threading.current_thread() is threading.main_thread()
    if handle_signals:
        for s in (signal.SIGINT, signal.SIGTERM):
            previous[s] = signal.signal(s, stop.handler)
    try:
        try:
            model.learn(
                total_timesteps=config.steps - model.num_timesteps,
                callback=callbacks,
                reset_num_timesteps=not resume or model.num_timesteps == 0,
                progress_bar=progress_bar,
                log_interval=1,
            )
        except ValueError:
            # The env refuses non-finite actions; say why they happened if the networks did.
            if all(th.isfinite(p).all() for p in model.policy.parameters()):
                raise
            last = list_checkpoints(run_dir)
            raise RunError(
                f"training diverged at step {model.num_timesteps}: the networks' weights are no "
                f"longer finite; the last complete checkpoint is "
                f"{last[-1] if last else 'none'} (try a lower --lr)"
            ) from None
        with _signals_ignored(handle_signals):
            if stop.stopped_at is not None:  # stopped by a signal, with its checkpoint
                result.num_timesteps = stop.stopped_at
            else:
                save()
                result.num_timesteps = model.num_timesteps
            if stop.signum is None:
                result.model_path = atomic_save_model(model, run_dir / MODEL_FILE)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        model.logger.close()
    result.signal = stop.signum
    return result


@contextmanager
def _signals_ignored(enabled: bool) -> Iterator[None]:
    if not enabled:
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _load_checkpoint(config: TrainConfig, ckpt: Path) -> tuple[DDPG, Any]:
    """The model of a checkpoint, ready to continue, and the episodes in progress (if saved).

    With ``resume_state.pkl`` the run continues exactly: the same env, generators and buffer
    as at the checkpoint. An older checkpoint (without it) resets the env with seeds
    ``seed + t + i`` (t: the checkpoint's step, i: the sub-env), added to the model's
    ``train_seeds``.
    """
    import cloudpickle

    fresh = config.build_model()  # the env, wrappers and noise of this run
    try:
        state_file = ckpt / RESUME_STATE_FILE
        state = cloudpickle.loads(state_file.read_bytes()) if state_file.is_file() else None
        env = _vec_env_from_state(state["env"]) if state is not None else fresh.get_env()
        model = DDPG.load(ckpt / MODEL_FILE, env=env, device=config.device,
                          force_reset=state is None)
        if (ckpt / REPLAY_BUFFER_FILE).is_file():
            load_replay_buffer(model, ckpt / REPLAY_BUFFER_FILE)
        elif (ckpt / OLD_REPLAY_BUFFER_FILE).is_file():
            model.load_replay_buffer(ckpt / OLD_REPLAY_BUFFER_FILE)
    except Exception as e:  # a checkpoint is written atomically; this is a foreign one
        raise RunError(f"cannot load checkpoint {ckpt}: {e}") from None
    seeds = tuple(int(s) for s in getattr(model, "train_seeds", ()) or ())
    if state is None:
        # Continue the env and noise streams deterministically from where the run stopped.
        seed = config.seed + model.num_timesteps
        model.set_random_seed(seed)
        seeds += tuple(range(seed, seed + model.get_env().num_envs))
    spec = FlockModelSpec.from_model(fresh)
    replace(spec, train_seeds=tuple(dict.fromkeys(spec.train_seeds + seeds))).attach(model)
    if state is not None:
        base = model.get_env()
        while isinstance(base, VecEnvWrapper):
            base = base.venv
        base._reset_seeds()  # DDPG.load seeded it for a reset that will not happen
        np.random.set_state(state["numpy"])
        th.set_rng_state(state["torch"])
        random.setstate(state["random"])
        model.action_space.np_random.bit_generator.state = state["action_space"]
        if model.action_noise is not None:
            _keep_through_next_reset(model.action_noise)
    return model, (state or {}).get("episodes_in_progress")


def _keep_through_next_reset(noise: ActionNoise) -> None:
    """Make the noise's next ``reset()`` do nothing: ``learn`` resets the action noise when
    it starts, which would cut an OU process in the middle of an episode on resume."""

    def skip(*args: Any, **kwargs: Any) -> None:
        del noise.reset  # back to the class's reset from the next call on

    noise.reset = skip  # type: ignore[method-assign]


def _paper_defaults() -> dict[str, Any]:
    return {
        "optimizer": "SGD", "momentum": 0.3, "ou_theta": OU_THETA, "ou_dt": OU_DT, "tau": 0.005, "gamma": 0.99,
    }
