"""The model-file contract: what a saved flocking model says about its env, and loading it.

:class:`FlockModelSpec` is stored on a model as plain attributes, so that ``model.zip``
alone rebuilds the env it was trained on; :func:`spec_from_env` reads it from a (wrapped)
env or VecEnv, :func:`load_flock_model` loads a DDPG, TD3 or SAC model file and checks it.
This module depends on the envs and the wrappers only.
"""

from __future__ import annotations

import json
import os
import warnings
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.save_util import json_to_data
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import is_wrapped, unwrap_wrapper
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_wrapper

from ._deprecation import renamed, retire
from .envs import FlockConfig
from .envs.actions import ACTION_MODES, mode_of_size
from .envs.flock_env import action_space, observation_space
from .envs.registry import ENV_IDS, ENV_KWARGS, registered_id
from .recipes import PAPER_RECIPE
from .settings import TRAIN
from .validation import choice, integer
from .vec_wrappers import VecActionMeanReward
from .wrappers import ActionMeanReward

#: Action weight w_a of eq. 6 that a model without one is taken to have (the paper's recipe).
DEFAULT_ACTION_WEIGHT = PAPER_RECIPE.action_weight


def check_device(device: str) -> th.device:
    """``device`` as a torch device that this machine has (``"auto"``: CUDA if there is one).

    SB3 quietly falls back to the CPU when CUDA is asked for and missing; this refuses
    instead, so that a run never records a device it did not use.

    :raises ValueError: naming ``device``, if torch does not know the name or the machine
        lacks the device.
    """
    if device == "auto":
        return th.device("cuda" if th.cuda.is_available() else "cpu")
    try:
        d = th.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(
            f"device must be a torch device such as 'cpu', 'cuda', 'cuda:1' or 'auto', got "
            f"{device!r}"
        ) from None
    if d.type == "cuda" and not th.cuda.is_available():
        raise ValueError(
            f"device must be one this machine has, got {device!r}: torch {th.__version__} "
            "finds no CUDA device here (use 'cpu')"
        )
    if d.type == "cuda" and d.index is not None and d.index >= th.cuda.device_count():
        raise ValueError(
            f"device must be one this machine has, got {device!r}: it has "
            f"{th.cuda.device_count()} CUDA device(s)"
        )
    if d.type == "mps" and not th.backends.mps.is_available():
        raise ValueError(f"device must be one this machine has, got {device!r}: no MPS here")
    return d


@dataclass(frozen=True)
class FlockModelSpec:
    """What a saved model says about the task it was trained on.

    Stored on the model as plain attributes (``env_config``, ``action_weight``,
    ``max_episode_steps``, ``train_seeds``), which SB3 writes into ``model.zip`` and plain
    ``DDPG.load`` restores, so that the file alone rebuilds the env.

    :param config: the env configuration.
    :param action_weight: ``w_a`` of eq. 6 (the :class:`~sb3_flocking.ActionMeanReward` weight).
    :param max_episode_steps: episode length during training.
    :param train_seeds: the env seeds that training used (evaluation avoids them).
    :param inferred: True when the model carried no spec and it was guessed from its spaces.
    """

    config: FlockConfig
    action_weight: float = DEFAULT_ACTION_WEIGHT
    max_episode_steps: int = TRAIN.episode_steps
    train_seeds: tuple[int, ...] = ()
    inferred: bool = False

    def guess_note(self, name: str) -> str | None:
        """What a reader of model ``name`` should know when this spec was guessed
        (``inferred``): the env is then v0's default of the model's N and mode, which may not
        be the one it trained on; None otherwise."""
        if not self.inferred:
            return None
        return (f"{name} carries no env configuration; assuming the defaults for "
                f"N={self.config.n_robots} {self.config.action_mode} and "
                f"w_a={self.action_weight} (the paper's v0 env): a model made with plain SB3 "
                "on another env should be stepped in that env")

    @property
    def env_id(self) -> str | None:
        """The registered env id whose env this is (its arguments and no others), else None.

        A model trained on an id's env with other settings (``reward="flocking"`` on the v0
        physics, the order observation, other reward weights) has none: ``gym.make`` of its
        task's id is not its env, which only :func:`env_for` (or these arguments) gives.
        """
        return exact_registered_id(self.config)

    def attach(self, model: BaseAlgorithm) -> None:
        """Store this spec on ``model`` (plain JSON-able values, saved with it).

        ``env_id`` (the registered id, or None) is written for readers of the file that do
        not have this package; this package reads the env from ``env_config`` alone.
        ``algorithm``, the class's name (``"DDPG"``, ``"TD3"``, ``"SAC"``), tells
        :func:`load_flock_model` which ``load`` to call: DDPG and TD3 save the same data.
        """
        model.env_config = self.config.to_dict()
        model.env_id = self.env_id
        model.algorithm = type(model).__name__  # read back by load_flock_model
        model.action_weight = float(self.action_weight)
        model.max_episode_steps = int(self.max_episode_steps)
        model.train_seeds = [int(s) for s in self.train_seeds]

    @classmethod
    def from_model(cls, model: BaseAlgorithm) -> FlockModelSpec:
        """Read the spec of ``model``; infer it from the spaces if it has none.

        :raises ValueError: if the model has no spec and its spaces are not a flocking task's.
        """
        if not all(hasattr(model, a) for a in ("observation_space", "action_space")):
            raise ValueError(f"model must be a Stable-Baselines3 model (or, where a path is "
                             f"allowed, a model file's path), got {model!r}")
        config = getattr(model, "env_config", None)
        if isinstance(config, dict):
            spec = cls(
                config=FlockConfig.from_dict(config),
                action_weight=float(getattr(model, "action_weight", DEFAULT_ACTION_WEIGHT)),
                max_episode_steps=int(getattr(model, "max_episode_steps", TRAIN.episode_steps)),
                train_seeds=tuple(int(s) for s in getattr(model, "train_seeds", ()) or ()),
            )
            want_obs = observation_space(spec.config).shape
            want_act = action_space(spec.config).shape
            if model.observation_space.shape != want_obs or model.action_space.shape != want_act:
                raise ValueError(
                    f"its env configuration (N={spec.config.n_robots}, "
                    f"{spec.config.action_mode}: observation {want_obs}, action {want_act}) does "
                    f"not match its networks (observation {model.observation_space.shape}, "
                    f"action {model.action_space.shape})"
                )
            return spec
        obs, act = model.observation_space, model.action_space
        shape = getattr(obs, "shape", None)
        if (shape == (3,) and isinstance(act, gym.spaces.Box)  # the order observation: no N
                and isinstance(obs, gym.spaces.Box) and (obs.low == 0).all()
                and (obs.high == 1).all()):
            raise ValueError(
                "its observation, (3,), is the swarm's order (observation='order'), which does "
                "not say the swarm's size, and the model carries no env configuration: attach "
                "its env's before saving, sb3_flocking.modelspec.spec_from_env(env)"
                ".attach(model), or train it with paper_ddpg")
        if shape is None or len(shape) != 3 or shape[0] != 3 or not isinstance(act, gym.spaces.Box):
            raise ValueError(
                f"not a flocking model: its observation space {obs} is not (3, rows, cols)"
            )
        n = int(shape[1] * shape[2])
        mode = mode_of_size(act.shape[0], n) if len(act.shape) == 1 else None
        if mode is None:
            raise ValueError(
                f"not a flocking model: action shape {act.shape} is neither (3,) nor (3N,)={3 * n}"
            )
        seed = getattr(model, "seed", None)
        return cls(
            config=FlockConfig(n_robots=n, grid_shape=(shape[1], shape[2]), action_mode=mode.name),
            train_seeds=(int(seed),) if seed is not None else (),
            inferred=True,
        )


def exact_registered_id(config: FlockConfig) -> str | None:
    """The registered id (:data:`~sb3_flocking.envs.registry.ENV_IDS`) whose env has exactly
    ``config``, else None (:func:`~sb3_flocking.envs.registry.registered_id`, by contrast,
    gives the id of ``config``'s task, whatever its reward weights or observation)."""
    for env_id in ENV_IDS:
        if FlockConfig(**ENV_KWARGS[env_id]) == config:
            return env_id
    return None


def make_env(spec: FlockModelSpec, action_term: bool = True, **kwargs: Any) -> gym.Env:
    """The Gymnasium env of ``spec``: ``gym.make`` of its registered id with its episode
    length (``TimeLimit``), wrapped in :class:`~sb3_flocking.ActionMeanReward` when it trained
    with an action term (``action_term=False`` leaves it out).

    Where no id stands for the config (``reward="flocking"``, another N), it is the
    registered id of its N and action mode (else ``AESFlock-v0``) made with every argument
    of the config, so ``env.spec.kwargs`` holds them all.

    :param spec: the model's env: its config, episode length and action weight.
    :param action_term: wrap the env in the action term of the model's training.
    :param kwargs: more env arguments, such as ``render_mode="rgb_array"``.
    """
    env_id = spec.env_id  # registered: importing this module ran the package's __init__
    env_kwargs = dict(kwargs)
    if env_id is None:
        c = spec.config
        # The id of its task (a v1 config of another observation: the v1 id), else one of
        # its N and mode; its config's arguments make the env the config's either way.
        env_id = registered_id(c) or next(
            (i for i in ENV_IDS if ENV_KWARGS[i].get("n_robots") == c.n_robots
             and ENV_KWARGS[i].get("action_mode") == c.action_mode), ENV_IDS[0])
        env_kwargs = {**c.to_dict(), **kwargs}
    env = gym.make(env_id, max_episode_steps=spec.max_episode_steps, **env_kwargs)
    if action_term and spec.action_weight:
        env = ActionMeanReward(env, spec.action_weight)
    return env


def env_for(model: BaseAlgorithm | str | os.PathLike[str], action_term: bool = True,
            **kwargs: Any) -> gym.Env:
    """The env that ``model`` was trained on, rebuilt from the model or its ``model.zip``.

    A model's networks fit every env of the same N and action mode, so SB3 cannot tell a
    wrong one: ``DDPG.load(path)`` stepped in ``gym.make("AESFlock-v0")`` runs a
    ``reward="flocking"`` model on the paper's observation, where it never flocks. This
    reads the env from the file (:class:`FlockModelSpec`) and makes it with Gymnasium
    (``env = sb3_flocking.env_for("model.zip")`` beside ``DDPG.load("model.zip")``).

    :param model: a loaded model, or the path of a model file (DDPG, TD3 or SAC).
    :param action_term: wrap :class:`~sb3_flocking.ActionMeanReward` with the model's w_a,
        as in training (where w_a is not 0).
    :param kwargs: more env arguments, such as ``render_mode="rgb_array"``.
    :raises ModelFileError: if the path is not a flocking model file.
    :raises ValueError: if the model is not a flocking model.

    A model that carries no env configuration (made with plain SB3) gets v0's default env of
    its N and mode, with a :class:`GuessedEnvWarning`.
    """
    name = str(model) if isinstance(model, (str, os.PathLike)) else "the model"
    if isinstance(model, (str, os.PathLike)):
        model = load_flock_model(model)
    spec = FlockModelSpec.from_model(model)
    warn_if_guessed(spec, name)
    return make_env(spec, action_term=action_term, **kwargs)


class GuessedEnvWarning(UserWarning):
    """A model carried no env configuration (made with plain SB3), and its env was guessed
    from its spaces: :meth:`FlockModelSpec.guess_note`."""


def warn_if_guessed(spec: FlockModelSpec, name: str = "the model") -> None:
    """Warn (:class:`GuessedEnvWarning`) where ``spec`` was guessed from the model's spaces."""
    note = spec.guess_note(name)
    if note is not None:
        warnings.warn(note, GuessedEnvWarning, stacklevel=3)


def spec_from_env(env: gym.Env | VecEnv, max_episode_steps: int | None = None) -> FlockModelSpec:
    """The :class:`FlockModelSpec` of a (possibly wrapped) flocking env or VecEnv.

    :param max_episode_steps: the episode length, for an env that states none; an env with a
        limit of its own (a ``TimeLimit``, its registered spec, an ``AESFlockVecEnv``'s) keeps
        it, and another length given here is refused (the model file would say one length
        and the training run another).
    """
    if isinstance(env, VecEnv):
        config = env.get_attr("config", [0])[0]
        weight = _vec_action_weight(env)
        own = _vec_max_steps(env)
    else:
        config = env.unwrapped.config
        weight = _find_wrapper_attr(env, ActionMeanReward, "weight", 0.0)
        own = _find_time_limit(env)
    if not isinstance(config, FlockConfig):
        raise ValueError(f"not a flocking env: its config is {config!r}")
    if own is not None and max_episode_steps is not None and int(own) != max_episode_steps:
        raise ValueError(
            f"episode_steps={max_episode_steps} differs from the given env's own episode "
            f"length, {own} steps: leave episode_steps out with an env that has a limit, or "
            "pass an env ID or a FlockConfig with episode_steps")
    max_episode_steps = own if own is not None else max_episode_steps
    return FlockModelSpec(
        config=config, action_weight=weight,
        max_episode_steps=int(max_episode_steps or TRAIN.episode_steps),
    )


def _vec_action_weight(venv: VecEnv) -> float:
    """w_a of a VecEnv: its VecActionMeanReward, else the ActionMeanReward inside its first
    sub-env, asked through the VecEnv API so that it works in any VecEnv (a SubprocVecEnv's
    sub-envs live in other processes); 0 without either."""
    term = unwrap_vec_wrapper(venv, VecActionMeanReward)
    if term is not None:
        return float(term.weight)
    if venv.env_is_wrapped(ActionMeanReward, indices=[0])[0]:
        return float(venv.get_attr("weight", indices=[0])[0])
    return 0.0


def _vec_max_steps(venv: VecEnv) -> int | None:
    """The episode length of a VecEnv: the one it states as an int (an SB3 VecEnvWrapper hands
    an attribute it lacks down to the VecEnv it wraps, so this finds an ``AESFlockVecEnv``'s
    under any wrappers), else its first sub-env's TimeLimit, else that sub-env's registered
    spec; None if none does."""
    for name in ("max_episode_steps", "_max_episode_steps"):
        steps = getattr(venv, name, None)  # None also where two layers state it (SB3 refuses)
        if isinstance(steps, int):
            return steps
    try:  # a sub-env's TimeLimit, which an env made without gym.make has without a spec
        return int(venv.get_attr("_max_episode_steps", [0])[0])
    except Exception:
        pass
    try:
        return int(venv.get_attr("spec", [0])[0].max_episode_steps)
    except Exception:
        return None


def _find_wrapper_attr(env: gym.Env, cls: type, attr: str, default: Any) -> Any:
    wrapper = unwrap_wrapper(env, cls)
    return default if wrapper is None else getattr(wrapper, attr)


def _find_time_limit(env: gym.Env) -> int | None:
    limit = unwrap_wrapper(env, gym.wrappers.TimeLimit)
    if limit is not None:
        return int(limit._max_episode_steps)
    spec = getattr(env, "spec", None)
    return getattr(spec, "max_episode_steps", None)


def _has_wrapper(env: gym.Env, cls: type) -> bool:
    return is_wrapped(env, cls)


# ---------------------------------------------------------------------------- model files


class ModelFileError(ValueError):
    """A model file that is missing, unreadable or not a flocking model."""


_ALGOS: dict[str, type[BaseAlgorithm]] = {"DDPG": DDPG, "TD3": TD3, "SAC": SAC}


#: SB3's warning when a model saved with n-step returns is loaded. It is meant for a user
#: who passes ``NStepReplayBuffer`` by hand; a loaded model has the class with its
#: ``n_steps`` and ``gamma`` in ``replay_buffer_kwargs`` already (tested), so it is wrong there.
_NSTEP_RELOAD_WARNING = r"`n_steps=\d+` is ignored because a custom `replay_buffer_class` \(`NStepReplayBuffer`\)"


@contextmanager
def quiet_nstep_reload() -> Iterator[None]:
    """Load a model without SB3's misleading n-step warning (:data:`_NSTEP_RELOAD_WARNING`)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_NSTEP_RELOAD_WARNING, category=UserWarning)
        yield


def load_flock_model(path: str | os.PathLike[str], device: str = TRAIN.device) -> BaseAlgorithm:
    """Load a DDPG, TD3 or SAC flocking model from its file alone, with clear errors.

    The algorithm is the one the file records (``algorithm``, written with the spec); a file
    saved without it is read by SB3's own deserialisation of its data (SAC by its policy
    class, TD3 by a policy delay or target-noise clip DDPG does not have, else DDPG). Then it
    is loaded with plain ``<Algorithm>.load`` and no custom objects.

    :raises ModelFileError: if the file is missing, not an SB3 model, or not a flocking model.
    :raises ValueError: if ``device`` is not one this machine has (SB3 would quietly use the
        CPU instead).
    """
    check_device(device)
    path = Path(path)
    if path.is_dir():  # a run folder: say which of its files to give
        inside = [n for n in ("best_model.zip", "model.zip") if (path / n).is_file()]
        raise ModelFileError(
            f"{path} is a folder, not a model file; give "
            + (" or ".join(str(path / n) for n in inside) if inside else "the model's .zip file"))
    if not path.is_file():
        raise ModelFileError(f"model file not found: {path}")
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as e:
        raise ModelFileError(
            f"{path} is not a Stable-Baselines3 model file ({error_reason(e)})") from None
    try:
        algo = _algorithm_of(data)
    except ValueError as e:
        raise ModelFileError(f"{path}: {e}") from None
    try:
        with quiet_nstep_reload():
            model = algo.load(path, device=device)
    except Exception as e:
        raise ModelFileError(f"cannot load model {path}: {error_reason(e)}") from None
    try:
        FlockModelSpec.from_model(model)
    except ValueError as e:
        raise ModelFileError(f"{path}: {e}") from None
    return model


def error_reason(e: BaseException) -> str:
    """An exception in one line for a message: its type and the first line it says."""
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def _algorithm_of(data: dict[str, Any]) -> type[BaseAlgorithm]:
    """The algorithm of a model file's ``data`` (its JSON, as read from the zip)."""
    recorded = data.get("algorithm")
    if recorded in _ALGOS:
        return _ALGOS[recorded]
    policy = json_to_data(json.dumps({"policy_class": data.get("policy_class")}))
    policy_class = policy.get("policy_class")
    if isinstance(policy_class, type) and issubclass(policy_class, SACPolicy):
        return SAC
    if isinstance(policy_class, type) and not issubclass(policy_class, TD3Policy):
        raise ValueError(f"its policy class is {policy_class.__name__} (PPO's or A2C's, say); a "
                         "flocking model is DDPG's, TD3's or SAC's")
    if data.get("policy_delay", 1) not in (1, None) or data.get("target_noise_clip", 0.0) != 0.0:
        return TD3
    return DDPG


@renamed(robots="n_robots", mode="action_mode")
def check_model_matches(
    spec: FlockModelSpec, n_robots: int | None = None, action_mode: str | None = None,
    model_name: str = "the model",
) -> None:
    """Raise ``ValueError`` naming both sides if ``n_robots`` or ``action_mode`` contradict
    the model.

    :param spec: the model's spec.
    :param n_robots: the swarm size asked for (None: any); formerly ``robots``.
    :param action_mode: the action mode asked for (None: any); formerly ``mode``.
    :param model_name: how the message names the model.
    :raises WrongTypeError: for an ``n_robots`` that is not an int; ``ValueError`` for one
        below 1 or an unknown ``action_mode``, before either is compared.
    """
    if n_robots is not None:
        n_robots = integer("n_robots", n_robots, low=1)
    if action_mode is not None:
        choice("action_mode", action_mode, ACTION_MODES)
    if n_robots is not None and n_robots != spec.config.n_robots:
        raise ValueError(
            f"{model_name} was trained with N={spec.config.n_robots} robots, "
            f"but n_robots {n_robots} was asked for"
        )
    if action_mode is not None and action_mode != spec.config.action_mode:
        raise ValueError(
            f"{model_name} was trained with action mode {spec.config.action_mode!r}, "
            f"but action_mode {action_mode} was asked for"
        )


# The former name, which the envs' registry gives another meaning (the id of a task).
retire(__name__, {"registered_id": "sb3_flocking.modelspec:exact_registered_id"})
