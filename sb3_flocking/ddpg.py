"""The paper's DDPG set-up in one call: the training env, the exploration noise, the agent.

:func:`paper_ddpg` returns SB3's :class:`~stable_baselines3.DDPG` configured as in Bezcioglu
et al. (2021), section IV-D: :class:`~sb3_flocking.FlockPolicy`, learning rate 1e-4, minibatch
32, SGD with momentum 0.3, Ornstein-Uhlenbeck or Gaussian action noise, and the env wrapped as
``Monitor(ActionMeanReward(env))`` so that logged returns include eq. 6's action term
(:func:`make_flock_env`). The values come from :mod:`sb3_flocking.settings`.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import (
    VecEnv,
    VecMonitor,
    is_vecenv_wrapped,
    unwrap_vec_normalize,
    unwrap_vec_wrapper,
)

from .envs import AESFlockEnv, FlockConfig
from .envs.registry import ENTRY_POINT, default_episode_steps
from ._deprecation import REMOVAL, retire
from .noise import NoiseType, make_action_noise
from .modelspec import (
    DEFAULT_ACTION_WEIGHT,
    FlockModelSpec,
    check_device,
    _find_time_limit,
    _has_wrapper,
    spec_from_env,
)
from .fold_repair import FoldRepair
from .imitation import Imitation, clone_actor
from .local_feedback import LocalFeedbackLaw, package_law
from .policies import FlockMlpPolicy, FlockPolicy
from .recipes import with_recipe
from .settings import TRAIN
from .train_config import (NOISE_TYPES, OPTIMIZERS, TrainConfig, check_imitation, checked_seed,
                           check_imitation_env)
from .validation import choice as _choice
from .validation import finite as _finite
from .validation import WrongTypeError, boolean, integer
from .envs.config import checked_action_weight
from .wrappers import ActionMeanReward


# ---------------------------------------------------------------------------- env and noise


def env_kwargs_for(env_id: str) -> tuple[dict[str, Any], int]:
    """Constructor kwargs and episode length of a registered flocking env ID."""
    try:
        spec = gym.spec(env_id)
    except Exception:
        ids = [i for i, s in gym.registry.items() if s.entry_point == ENTRY_POINT]
        raise ValueError(f"unknown env ID {env_id!r}; flocking envs: {', '.join(ids)}") from None
    if spec.entry_point not in (ENTRY_POINT,) and spec.entry_point is not AESFlockEnv:
        raise ValueError(f"env ID {env_id!r} is not a flocking env (entry point {spec.entry_point})")
    return dict(spec.kwargs), int(spec.max_episode_steps or TRAIN.episode_steps)


def _term_and_monitor(venv: VecEnv) -> tuple[bool, bool]:
    """Whether ``venv`` holds eq. 6's action term, and a monitor: around it or in its
    sub-envs."""
    from .vec_wrappers import VecActionMeanReward

    return (unwrap_vec_wrapper(venv, VecActionMeanReward) is not None
            or any(venv.env_is_wrapped(ActionMeanReward)),
            is_vecenv_wrapped(venv, VecMonitor) or any(venv.env_is_wrapped(Monitor)))


def make_flock_env(
    env: str | gym.Env | VecEnv | FlockConfig,
    *,
    n_envs: int = 1,
    action_weight: float = DEFAULT_ACTION_WEIGHT,
    episode_steps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    max_episode_steps: int | None = None,
) -> tuple[gym.Env | VecEnv, FlockModelSpec]:
    """The training env of the paper: ``Monitor(ActionMeanReward(TimeLimit(AESFlockEnv)))``.

    With ``n_envs > 1``, ``VecMonitor(VecActionMeanReward(AESFlockVecEnv(n_envs, ...)))``.

    :param env: a registered ID (``"AESFlock-v0"``, ...), a :class:`FlockConfig`, or an env
        instance. An instance is wrapped in ``TimeLimit`` (if it has none), ``ActionMeanReward``
        (if it has none) and ``Monitor`` (if it has none); a VecEnv in ``VecActionMeanReward``
        and ``VecMonitor`` (each if it has none, in its sub-envs or around it). An env or
        VecEnv that has a monitor but no action term inside it is refused where ``w_a`` is not
        0 (the monitor's returns would leave the term out); with ``w_a = 0`` (every v1 id's
        recipe) it is taken as it is, so SB3's ``make_vec_env`` works. A VecEnv with a
        ``VecNormalize`` needs its monitor, and the action term where ``w_a`` is not 0, inside
        it (SB3 trains on the reward beneath it): ``VecNormalize(VecMonitor(
        VecActionMeanReward(venv, w_a)))``; else it is refused.
    :param n_envs: number of parallel swarms (only with an ID or a config; with a VecEnv it
        must be left out or match its ``num_envs``).
    :param action_weight: ``w_a`` of eq. 6 (default 1.0; the paper found 1 to 3 best).
    :param episode_steps: episode length (default: the task's, 1000 on v0 and 100 on v1:
        :func:`~sb3_flocking.envs.registry.default_episode_steps`); an env instance or VecEnv
        with a limit of its own keeps it, and another length is refused.
    :param env_kwargs: extra :class:`~sb3_flocking.AESFlockEnv` arguments (with an ID or config).
    :param max_episode_steps: the former name of ``episode_steps``, still accepted.
    :return: the wrapped env and the :class:`FlockModelSpec` that describes it.
    """
    n_envs = integer("n_envs", n_envs, 1)
    action_weight = checked_action_weight("action_weight", action_weight)  # by its own name
    _check_env_kwargs(env_kwargs)
    max_episode_steps = _episode_steps(episode_steps, max_episode_steps)
    if isinstance(env, (str, FlockConfig)):
        if isinstance(env, str):
            kwargs, spec_steps = env_kwargs_for(env)
        else:
            kwargs, spec_steps = env.to_dict(), None
        # The env, its spec and the model file hold one FlockConfig: the caller's, or the
        # one made here from an ID or from overrides.
        if isinstance(env, FlockConfig) and not env_kwargs:
            config = env
        else:
            config = FlockConfig.from_dict({**kwargs, **(env_kwargs or {})})
        # An ID's own length, unless overrides make another task; else the task's.
        steps = max_episode_steps or (spec_steps if spec_steps and not env_kwargs
                                      else default_episode_steps(config))
        if n_envs == 1:
            inner = gym.wrappers.TimeLimit(AESFlockEnv(config), max_episode_steps=steps)
            wrapped: gym.Env | VecEnv = Monitor(ActionMeanReward(inner, action_weight))
        else:
            from .envs.vec_env import AESFlockVecEnv
            from .vec_wrappers import VecActionMeanReward

            venv = AESFlockVecEnv(n_envs, max_episode_steps=steps, config=config)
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
        has_term, has_monitor = _term_and_monitor(env)
        if vec_term is not None and is_vecenv_wrapped(vec_term.venv, VecMonitor):
            raise ValueError(
                "the VecEnv has VecActionMeanReward outside its VecMonitor: the logged returns "
                "miss the action term; wrap it as VecMonitor(VecActionMeanReward(venv, w_a))"
            )
        if has_monitor and not has_term and action_weight != 0:
            raise ValueError(
                f"the VecEnv is wrapped in VecMonitor (or its envs in Monitor) without the "
                f"action term inside: with action_weight={action_weight!r} its logged returns "
                "would miss w_a * mean(a_norm); pass it without the monitor, or as VecMonitor("
                "sb3_flocking.vec_wrappers.VecActionMeanReward(venv, w_a))"
            )
        norm = unwrap_vec_normalize(env)
        if norm is not None:  # SB3 stores its original reward: what lies beneath it
            term_inside, monitor_inside = _term_and_monitor(norm.venv)
            missing = ([f"eq. 6's action term (action_weight={action_weight!r})"]
                       if action_weight and not term_inside else []) + (
                           [] if monitor_inside else ["the monitor"])
            if missing:
                inner = ("VecMonitor(sb3_flocking.vec_wrappers.VecActionMeanReward(venv, w_a))"
                         if action_weight else "VecMonitor(venv)")
                raise ValueError(
                    f"the VecEnv has a VecNormalize: {' and '.join(missing)} must be inside "
                    "it, as SB3 trains on the reward beneath it (outside, the agent never "
                    "learns the action term and the monitor logs normalised returns); wrap it "
                    f"as VecNormalize({inner})")
        if not has_term and not has_monitor:  # with w_a = 0 a monitor's returns are whole
            env = VecActionMeanReward(env, action_weight)
        if not has_monitor:
            env = VecMonitor(env)
        return env, spec_from_env(env, max_episode_steps)
    if n_envs != 1:
        raise ValueError("n_envs > 1 needs an env ID or a FlockConfig, not an env instance")
    if not isinstance(env, gym.Env) or not isinstance(getattr(env.unwrapped, "config", None), FlockConfig):
        raise ValueError(f"env must be a flocking env ID, FlockConfig or env instance, got {env!r}")
    monitored, has_term = _has_wrapper(env, Monitor), _has_wrapper(env, ActionMeanReward)
    if monitored and not has_term and action_weight != 0:
        raise ValueError(
            f"the env is wrapped in Monitor without ActionMeanReward inside it: with "
            f"action_weight={action_weight!r} its logged returns would miss w_a * mean(a_norm); "
            "pass it unwrapped, or as Monitor(sb3_flocking.ActionMeanReward(env, w_a))"
        )
    if _find_time_limit(env) is None:
        if monitored:  # a TimeLimit outside the Monitor: it would never see an episode end
            raise ValueError(
                "the env is wrapped in Monitor without a TimeLimit inside it: the monitor "
                "would record no episode; pass it unwrapped, or as Monitor(TimeLimit(env, "
                "steps)) (gym.make adds the TimeLimit)")
        env = gym.wrappers.TimeLimit(
            env, max_episode_steps or default_episode_steps(env.unwrapped.config))
    if not has_term and not monitored:  # with w_a = 0 a monitor's returns are whole
        env = ActionMeanReward(env, action_weight)
    if not monitored:
        env = Monitor(env)
    return env, spec_from_env(env, max_episode_steps)


def paper_ddpg(
    env: str | gym.Env | VecEnv | FlockConfig,
    noise: NoiseType | None = None,
    seed: int | None = 0,
    *,
    action_weight: float | None = None,
    noise_sigma: float | None = None,
    noise_robot_sigma: float | None = None,
    n_envs: int | None = None,
    episode_steps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    threads: int | None = 1,
    max_episode_steps: int | None = None,
    optimizer: str | None = None,
    max_grad_norm: float | None = None,
    learning_rate: float | None = None,
    actor_learning_rate: float | None = None,
    n_steps: int = TRAIN.n_steps,
    policy_delay: int = TRAIN.policy_delay,
    target_policy_noise: float = TRAIN.target_policy_noise,
    target_noise_clip: float = TRAIN.target_noise_clip,
    n_critics: int = TRAIN.n_critics,
    actor_saturation_penalty: float | None = None,
    robot_head: int | None = None,
    imitation: bool | None = None,
    imitation_law: str | os.PathLike[str] | LocalFeedbackLaw | None = TRAIN.imitation_law,
    imitation_weight: float = TRAIN.imitation_weight,
    clone_epochs: int = TRAIN.clone_epochs,
    clone_swarms: int = TRAIN.clone_swarms,
    fold_repair: bool | None = None,
    **overrides: Any,
) -> DDPG:
    """SB3's DDPG with the paper's network, optimiser and hyper-parameters (section IV), and
    the env's reward's recipe (:mod:`sb3_flocking.recipes`).

    ``DDPG(FlockPolicy, Monitor(ActionMeanReward(env)), learning_rate=1e-4, batch_size=32,
    buffer_size=100_000, learning_starts=1000, action_noise=OU(theta=0.15, sigma=0.2),
    device="cpu")``;
    with a 1-D observation (``observation="order"``) the policy is
    :class:`~sb3_flocking.policies.FlockMlpPolicy`, the same optimiser and gradient clipping
    on an MLP (:func:`policy_for`).
    The env's :class:`FlockModelSpec` is stored on the model, so the saved file alone
    rebuilds the env. Hyper-parameters the paper does not give (``tau=0.005``,
    ``gamma=0.99``, one gradient step per env step) are SB3's DDPG defaults. Without
    ``tensorboard_log`` the model logs as SB3's would (to stdout at ``verbose`` >= 1), by
    :func:`stdout_logger`, which leaves no empty ``SB3-<date>`` folder in the temp dir.
    That logger is the model's own, set once here (only without ``tensorboard_log``; with
    one, SB3 makes its logger at each ``learn``): a ``tensorboard_log`` (or ``verbose``)
    set on the model after ``paper_ddpg`` goes unused, so give it here. A model loaded from
    a file (``DDPG.load``) has SB3's logger again, since a model file holds no logger: it
    follows the model's ``tensorboard_log`` (the one given to ``load``, else the one saved)
    and, without one, makes SB3's ``SB3-<date>`` folder at each ``learn``.

    This is the one builder of the package's agent: :func:`build_model` (and so
    ``sb3-flocking train``) calls it with a :class:`~sb3_flocking.train_config.TrainConfig`'s
    fields (:func:`paper_ddpg_kwargs`), so that the same settings give the same agent. The
    settings that follow the reward (``action_weight``, ``max_grad_norm``, ``n_envs``,
    ``optimizer``, ``learning_rate``, ``actor_learning_rate``, ``actor_saturation_penalty``,
    ``robot_head``, ``noise``, ``noise_sigma``, ``noise_robot_sigma``, ``imitation``,
    ``fold_repair``: :data:`~sb3_flocking.recipes.BY_REWARD`) take the recipe of the env's
    reward where they are None (:mod:`sb3_flocking.recipes`):
    with ``reward="paper"`` w_a = 1, no clipping, one swarm, SGD at 1e-4 (the paper's); with
    ``reward="flocking"`` (the v1 envs) w_a = 0, clipping at 10, four swarms, Adam at 1e-3
    for the critic and 1e-4 for the actor, and the saturation penalty at 1. ``n_envs``
    follows the recipe only for an ID or a FlockConfig; an env instance is one swarm, a
    VecEnv its own ``num_envs``. The run's length and the model selection
    (``total_steps``, ``select_every``) belong to :func:`~sb3_flocking.training.run_training`.

    :param env: a registered ID (``"AESFlock-v0"``, ``"AESFlock100Individual-v0"``, ...), a
        :class:`FlockConfig`, or an env instance (see :func:`make_flock_env`).
    :param noise: ``"ou"`` (Ornstein-Uhlenbeck, theta 0.15), ``"normal"`` (Gaussian),
        ``"swarm"`` (Gaussian, shared by the robots:
        :class:`~sb3_flocking.noise.SwarmActionNoise`), ``"pink"`` (the same with a pink
        shared draw over each episode) or ``"none"``; None: the reward's recipe (the paper's
        OU; ``"swarm"`` for ``"flocking"``).
    :param seed: seed of torch, numpy, the env (sub-env i gets ``seed + i``) and the noise.
    :param action_weight: ``w_a`` of eq. 6; None: the reward's recipe (1 for the paper's,
        who found 1 to 3 best; 0 for ``"flocking"``).
    :param noise_sigma: noise scale in the normalised action space [-1, 1]; None: the
        recipe's with the recipe's noise (0.2 for the paper's, 0.3 for ``"flocking"``), else
        0.2.
    :param noise_robot_sigma: ``"swarm"`` noise's per-robot part
        (:class:`~sb3_flocking.noise.SwarmActionNoise`); None: the recipe's in the individual
        mode with the recipe's noise (0.1 for ``"flocking"``), else 0.
    :param n_envs: number of parallel swarms; None: the reward's recipe (1 for the paper's).
    :param episode_steps: episode length (default: the ID's; for a FlockConfig its task's,
        1000 on v0 and 100 on v1); an env instance or VecEnv with a limit of its own keeps
        it, and another length is refused (:func:`make_flock_env`).
    :param env_kwargs: extra :class:`~sb3_flocking.AESFlockEnv` arguments, e.g.
        ``{"reward_weights": (20.0, 1.0)}``.
    :param threads: sets torch's CPU threads (``torch.set_num_threads``, process-wide) to this
        many; ``None`` leaves them alone. The default, 1, is the fastest for these small
        networks: with torch's default of one thread per core, the threads spend longer
        coordinating than computing (the README's 300-step one-liner takes about 40 s on two
        cores instead of 2 s).
    :param max_episode_steps: the former name of ``episode_steps``, still accepted.
    :param optimizer: ``"sgd"`` (the paper's, momentum 0.3) or ``"adam"`` (torch's defaults);
        None: the reward's recipe.
    :param max_grad_norm: clip each network's gradient norm (:class:`FlockPolicy`); 0: no
        clipping; None: the reward's recipe.
    :param learning_rate: both networks' learning rate, or the critic's when
        ``actor_learning_rate`` differs; None: the reward's recipe.
    :param actor_learning_rate: the actor's own learning rate; the same as
        ``learning_rate``: one rate for both networks (the paper's); None: the reward's
        recipe.
    :param n_steps: n-step returns: the critic's target sums this many rewards (discounted)
        before it bootstraps, from SB3's ``NStepReplayBuffer``; 1, the default, is DDPG's
        one-step target.
    :param policy_delay: critic updates per update of the actor and the target networks
        (TD3's delayed actor updates: 2); 1, the default, is DDPG's.
    :param target_policy_noise: TD3's target policy smoothing: the std of the Gaussian
        noise added to the target actor's actions in the critic's target, in the normalised
        action space [-1, 1]; 0, the default, is DDPG's none.
    :param target_noise_clip: that noise is clipped to +-this (TD3: 0.5).
    :param n_critics: TD3's clipped double Q-learning: this many critics, each trained on
        the lowest of their target values, the actor following the first; 1, the default, is
        DDPG's one critic (TD3: 2).
    :param actor_saturation_penalty: weight of a penalty on the actor's pre-tanh outputs
        beyond +-3 (:class:`~sb3_flocking.policies.SaturationPenalty`); 0: none; None: the
        reward's recipe.
    :param robot_head: hidden units of the individual mode's per-robot head, which every
        robot shares (:class:`~sb3_flocking.policies.RobotHeadActor`); 0: the paper's
        Linear layer to the 3N gains; None: the reward's recipe in the individual mode on a
        grid observation, else 0.
    :param imitation: whether the actor imitates a local feedback law
        (:mod:`sb3_flocking.imitation`): it is first cloned from the law's episodes
        (``clone_swarms`` swarms from seed ``TRAIN.clone_seed``, their first
        ``TRAIN.clone_decisions`` decisions, ``clone_epochs`` epochs; the target actor
        starts as the clone), then every actor step adds ``imitation_weight`` times the mean
        squared distance of its actions to the law's on the minibatch (in the collective
        mode, the law's mean gains over the robots). The relative observation only. None:
        the reward's recipe (on with ``reward="flocking"`` on the relative observation of a
        triangular sheet, :func:`~sb3_flocking.recipes.imitates_by_default`, and wherever
        ``imitation_law`` is given; off for the paper's).
    :param imitation_law: the law to imitate, or its file (``LocalFeedbackLaw.save``'s, or a
        search's results file with it under ``"law"``); None: the package's of the action
        mode (:func:`~sb3_flocking.local_feedback.package_law`: the local feedback law for
        gains per robot, the best constant gains for shared ones).
    :param imitation_weight: W of the imitation term (the probes of docs/v1_agents.md: 10
        held the law, 1 drifted); 0: the cloning only.
    :param clone_epochs: epochs of the cloning (0: none, the term only).
    :param clone_swarms: swarms of the law's episodes that the actor is cloned on.
    :param fold_repair: the corners of a turned-over cell of an aligned swarm get
        ``TRAIN.fold_repair_gains`` in place of the actor's gains whenever the policy acts
        (its ``predict``; while collecting, SB3's exploration noise comes on top)
        (:mod:`sb3_flocking.fold_repair`); the individual mode on the relative observation
        only. None: the reward's recipe (on with ``reward="flocking"`` where the actor
        imitates gains per robot; off for the paper's).
    :param overrides: any other :class:`~stable_baselines3.DDPG` argument, overriding the
        paper's (``batch_size``, ``learning_starts``, ``policy_kwargs``,
        which are added to those of ``optimizer``, ``max_grad_norm`` and
        ``actor_learning_rate``, ``tensorboard_log``, ``device``, ``verbose``, ...).
    """
    env_fields = sorted(set(overrides) & set(FlockConfig.__dataclass_fields__))
    if env_fields:  # else DDPG's own "unexpected keyword argument", which says no more
        raise WrongTypeError(
            f"{env_fields} are env arguments, not DDPG's: pass them as env_kwargs="
            f"{{{', '.join(f'{k!r}: ...' for k in env_fields)}}} (or use an id of that task)")
    if threads is not None:
        th.set_num_threads(integer("threads", threads, 1))
    if seed is not None:
        seed = integer("seed", seed, 0)  # against the sub-envs' seeds once they are known
    for name, flag in (("imitation", imitation), ("fold_repair", fold_repair)):
        boolean(name, flag, none=True)
    own = with_recipe(_env_config(env, env_kwargs), dict(
        imitation=imitation, fold_repair=fold_repair, imitation_law=imitation_law,
        action_weight=action_weight, max_grad_norm=max_grad_norm, n_envs=n_envs,
        optimizer=optimizer, learning_rate=learning_rate,
        actor_learning_rate=actor_learning_rate,
        actor_saturation_penalty=actor_saturation_penalty, robot_head=robot_head,
        noise=noise, noise_sigma=noise_sigma, noise_robot_sigma=noise_robot_sigma))
    noise = _choice("noise", own["noise"], NOISE_TYPES)
    optimizer = _choice("optimizer", own["optimizer"], OPTIMIZERS)
    learning_rate = own["learning_rate"]  # a float, or SB3's schedule (a callable)
    if not callable(learning_rate):
        learning_rate = _finite("learning_rate", learning_rate, positive=True)
    actor_learning_rate, actor_saturation_penalty = (own["actor_learning_rate"],
                                                     own["actor_saturation_penalty"])
    if n_envs is None and not isinstance(env, (str, FlockConfig)):
        own["n_envs"] = env.num_envs if isinstance(env, VecEnv) else 1
    max_grad_norm = _finite("max_grad_norm", own["max_grad_norm"], non_negative=True)
    n_steps = integer("n_steps", n_steps, 1)
    policy_delay = integer("policy_delay", policy_delay, 1)
    target_policy_noise = _finite("target_policy_noise", target_policy_noise, non_negative=True)
    target_noise_clip = _finite("target_noise_clip", target_noise_clip, non_negative=True)
    n_critics = integer("n_critics", n_critics, 1)
    wrapped, spec = make_flock_env(
        env, n_envs=own["n_envs"], action_weight=own["action_weight"],  # checked there
        episode_steps=_episode_steps(episode_steps, max_episode_steps), env_kwargs=env_kwargs,
    )
    num_envs = wrapped.num_envs if isinstance(wrapped, VecEnv) else 1
    if seed is not None:
        seed = checked_seed(seed, num_envs)
    kwargs: dict[str, Any] = dict(
        learning_rate=learning_rate,
        batch_size=TRAIN.batch_size,
        buffer_size=TRAIN.buffer_size,
        learning_starts=TRAIN.learning_starts,
        tau=TRAIN.tau,
        gamma=TRAIN.gamma,
        n_steps=n_steps,
        action_noise=make_action_noise(
            noise, spec.config.action_size, own["noise_sigma"], n_envs=num_envs,
            robot_sigma=own["noise_robot_sigma"], horizon=spec.max_episode_steps),
        device=TRAIN.device,
        seed=seed,
    )
    given_policy_kwargs = overrides.pop("policy_kwargs", None) or {}
    kwargs.update(overrides)
    _check_sb3_arguments(kwargs)
    if actor_learning_rate is not None and actor_learning_rate == kwargs["learning_rate"]:
        actor_learning_rate = None  # one rate for both, SB3's own (a schedule too)
    policy_kwargs = flock_policy_kwargs(optimizer, max_grad_norm, actor_learning_rate,
                                        actor_saturation_penalty, own["robot_head"])
    if n_critics != 1:  # else SB3's DDPG sets its one critic itself, as in every saved file
        policy_kwargs["n_critics"] = n_critics
    law = None
    if own["imitation"]:
        law = load_imitation_law(spec.config, imitation_law)
        policy_kwargs["imitation"] = imitation_of(spec.config, law, imitation_weight)
    if own["fold_repair"]:
        policy_kwargs["fold_repair"] = FoldRepair.for_config(spec.config)
    clone_epochs, clone_swarms = integer("clone_epochs", clone_epochs, 0), integer(
        "clone_swarms", clone_swarms, 1)
    kwargs["policy_kwargs"] = {**policy_kwargs, **given_policy_kwargs}
    model = DDPG(policy_for(wrapped.observation_space), wrapped, **kwargs)
    if law is not None and clone_epochs:
        clone_from_law(model, spec.config, law, clone_epochs, clone_swarms,
                       0 if seed is None else int(seed))
    _td3_options(model, policy_delay, target_policy_noise, target_noise_clip)
    if model.tensorboard_log is None:
        model.set_logger(stdout_logger(model.verbose))
    seeds = () if seed is None else tuple(range(int(seed), int(seed) + num_envs))
    replace(spec, train_seeds=seeds).attach(model)
    return model


class _Stdout:
    """``sys.stdout`` as it is at each write, as SB3's own logger, made at ``learn``, finds it
    (a ``redirect_stdout`` around ``learn`` holds)."""

    def write(self, text: str) -> int:
        return sys.stdout.write(text)

    def flush(self) -> None:
        sys.stdout.flush()


def stdout_logger(verbose: int) -> Logger:
    """The logger SB3 gives a model without ``tensorboard_log`` (stdout at ``verbose`` >= 1,
    else none), without the empty ``SB3-<date>`` folder that SB3 makes for it in the temp
    dir at every ``learn`` call. It is the model's own until ``model.set_logger`` replaces
    it: SB3 then no longer makes one at ``learn``, so a ``tensorboard_log`` or ``verbose``
    set on the model afterwards goes unused. A model loaded from a file has SB3's again
    (a model file holds no logger), which follows its ``tensorboard_log``."""
    return Logger(None, [HumanOutputFormat(_Stdout())] if verbose >= 1 else [])


def _check_sb3_arguments(kwargs: dict[str, Any]) -> None:
    """Check the DDPG arguments that SB3 takes as they come (a minibatch of 0 or a discount
    of 5 trains without a word), in place; ``ValueError`` naming the argument."""
    for name, low in (("batch_size", 1), ("buffer_size", 1), ("learning_starts", 0)):
        kwargs[name] = integer(name, kwargs[name], low)
    for name in ("gamma", "tau"):
        value = _finite(name, kwargs[name], non_negative=True)
        if value > 1:
            raise ValueError(f"{name} must be in [0, 1], got {kwargs[name]!r}")
        kwargs[name] = value
    if isinstance(kwargs["device"], str):
        check_device(kwargs["device"])


def load_imitation_law(config: FlockConfig, law: Any) -> LocalFeedbackLaw:
    """``imitation_law`` as a :class:`LocalFeedbackLaw` for an actor on ``config``: the law
    itself, read from its file, or None: the package's of its mode (:func:`package_law`);
    errors name ``imitation_law`` (``imitation`` for the package's)."""
    if law is None:
        check_imitation_env(config, "imitation")
        return package_law(config.actions.per_robot)
    if isinstance(law, LocalFeedbackLaw):
        check_imitation_env(config)
        return law
    path = check_imitation(config, law)
    try:
        return LocalFeedbackLaw.load(path)
    except FileNotFoundError:  # a bad argument, as a folder is (the command line's exit 2)
        raise ValueError(f"imitation_law: no law file {path}") from None
    except OSError as e:  # a folder, say
        raise ValueError(f"imitation_law: cannot read {path} ({e.strerror or e})") from None
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"imitation_law: {path} is not a local feedback law's file ({e})") from None


def imitation_of(config: FlockConfig, law: LocalFeedbackLaw, weight: float) -> Imitation:
    """The :class:`~sb3_flocking.imitation.Imitation` of ``law`` by an actor on ``config``
    (the law reads the sheet's fixed links), with the term's weight W."""
    return Imitation(law.weights, tuple(map(tuple, _links(config))), weight,
                     shared=not config.actions.per_robot)


def clone_from_law(model: DDPG, config: FlockConfig, law: LocalFeedbackLaw, epochs: int,
                   swarms: int, seed: int) -> None:
    """Clone ``model``'s actor, and its target, from ``law``'s episodes on ``config``:
    ``swarms`` swarms from ``TRAIN.clone_seed``, their first ``TRAIN.clone_decisions``
    decisions, ``epochs`` epochs (:func:`~sb3_flocking.imitation.clone_actor`); the targets
    are those of the policy's imitation. The episodes are the law's own, each robot with its
    gains: for a shared actor and a law of constant gains (the recipe's) the very episodes of
    those gains; for a shared actor and a reactive law, states that the robots' mean gains
    would not all reach."""
    seeds = range(TRAIN.clone_seed, TRAIN.clone_seed + swarms)
    obs = law.demonstrations(config, seeds, TRAIN.clone_decisions)
    clone_actor(model.actor, obs, model.policy.imitation.targets(obs), epochs, seed=seed)
    model.actor_target.load_state_dict(model.actor.state_dict())


def _links(config: FlockConfig) -> np.ndarray:
    """The sheet's (M, 2) links of ``config`` (fixed: lattice links)."""
    return AESFlockEnv(config).links


def _td3_options(model: DDPG, policy_delay: int, target_policy_noise: float,
                 target_noise_clip: float) -> None:
    """TD3's delayed actor updates and target policy smoothing on SB3's DDPG (a TD3 with
    both off: ``policy_delay=1``, its noise clipped to 0). They are the model's attributes,
    saved in its file, so a loaded or resumed model keeps them (:func:`load_flock_model`
    loads it as the DDPG it is, these restored from the file)."""
    if policy_delay != 1:
        model.policy_delay = policy_delay
    if target_policy_noise > 0:  # else DDPG's: 0.1 clipped to 0 (the same random numbers)
        model.target_policy_noise, model.target_noise_clip = target_policy_noise, target_noise_clip


def flock_policy_kwargs(optimizer: str, max_grad_norm: float,
                        actor_learning_rate: float | None,
                        actor_saturation_penalty: float = 0.0,
                        robot_head: int = 0) -> dict[str, Any]:
    """:class:`~sb3_flocking.FlockPolicy` arguments that differ from the paper's."""
    kwargs: dict[str, Any] = {}
    if optimizer == "adam":
        kwargs["optimizer_class"] = th.optim.Adam
    if max_grad_norm:
        kwargs["max_grad_norm"] = float(max_grad_norm)
    if actor_learning_rate is not None:
        kwargs["actor_learning_rate"] = _finite("actor_learning_rate", actor_learning_rate,
                                                positive=True)
    if _finite("actor_saturation_penalty", actor_saturation_penalty, non_negative=True):
        kwargs["actor_saturation_penalty"] = float(actor_saturation_penalty)
    if integer("robot_head", robot_head, 0):
        kwargs["robot_head"] = int(robot_head)
    return kwargs


def paper_ddpg_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The :func:`paper_ddpg` keywords of a run: every field of ``config`` that builds the
    agent (the env is ``config.env``; ``total_steps`` and ``checkpoint_every`` belong to
    the run)."""
    return dict(
        noise=config.noise, seed=config.seed, action_weight=config.action_weight,
        noise_sigma=config.noise_sigma, noise_robot_sigma=config.noise_robot_sigma,
        n_envs=config.n_envs,
        episode_steps=config.episode_steps, threads=config.threads,
        optimizer=config.optimizer, max_grad_norm=config.max_grad_norm,
        actor_learning_rate=config.actor_learning_rate,
        learning_rate=config.learning_rate, batch_size=config.batch_size,
        buffer_size=config.buffer_size, learning_starts=config.learning_starts,
        device=config.device, gamma=config.gamma, n_steps=config.n_steps,
        policy_delay=config.policy_delay,
        target_policy_noise=config.target_policy_noise,
        target_noise_clip=config.target_noise_clip, n_critics=config.n_critics,
        actor_saturation_penalty=config.actor_saturation_penalty,
        robot_head=config.robot_head, imitation=config.imitation,
        imitation_law=config.imitation_law,
        imitation_weight=config.imitation_weight, clone_epochs=config.clone_epochs,
        clone_swarms=config.clone_swarms, fold_repair=config.fold_repair,
    )


def build_model(config: TrainConfig) -> DDPG:
    """The agent of a run: :func:`paper_ddpg` of its env with its fields."""
    return paper_ddpg(config.env, **paper_ddpg_kwargs(config))


def _check_env_kwargs(env_kwargs: Any) -> None:
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise TypeError("env_kwargs must be a dict of AESFlockEnv arguments (names to values) "
                        f"or None, got {type(env_kwargs).__name__} {env_kwargs!r}")


def _env_config(env: Any, env_kwargs: dict[str, Any] | None) -> FlockConfig:
    """The :class:`FlockConfig` that :func:`make_flock_env` will build or find (for the
    reward's recipe); the errors for a bad env are its."""
    _check_env_kwargs(env_kwargs)
    if isinstance(env, str):
        return FlockConfig.from_dict({**env_kwargs_for(env)[0], **(env_kwargs or {})})
    if isinstance(env, FlockConfig):
        return FlockConfig.from_dict({**env.to_dict(), **(env_kwargs or {})}) if env_kwargs else env
    if isinstance(env, VecEnv):
        config = env.get_attr("config", [0])[0]
    else:
        config = getattr(getattr(env, "unwrapped", None), "config", None)
    if not isinstance(config, FlockConfig):
        raise ValueError(f"env must be a flocking env ID, FlockConfig or env instance, got {env!r}")
    return config


def policy_for(observation_space: gym.spaces.Space) -> type[FlockPolicy]:
    """The policy of :func:`paper_ddpg` for an observation space: the paper's
    :class:`~sb3_flocking.FlockPolicy` (CNN) for the ``(3, rows, cols)`` grid, its MLP
    version :class:`~sb3_flocking.policies.FlockMlpPolicy` for a 1-D observation
    (``observation="order"``). Both take the same optimiser and ``max_grad_norm``."""
    return FlockMlpPolicy if len(observation_space.shape or ()) == 1 else FlockPolicy


def _episode_steps(episode_steps: int | None, max_episode_steps: int | None) -> int | None:
    """``episode_steps``, or its former name ``max_episode_steps`` (with SB3's warning before
    a name goes); not both."""
    if max_episode_steps is not None:
        if episode_steps is not None:
            raise ValueError("episode_steps and max_episode_steps (its former name) are both "
                             "given; give episode_steps only")
        warnings.warn(f"max_episode_steps=... is deprecated and will be removed in {REMOVAL}: "
                      "use episode_steps=...", DeprecationWarning, stacklevel=3)
        episode_steps = max_episode_steps
    return None if episode_steps is None else integer("episode_steps", episode_steps, 1)


#: The paper's constants and the defaults under the names this module exported before
#: ``TRAIN`` held them: one name per setting, its field of
#: :data:`~sb3_flocking.settings.TRAIN`.
_PAPER_CONSTANTS: dict[str, str] = {
    old: f"sb3_flocking.settings:TRAIN.{field}" for old, field in (
        ("PAPER_LEARNING_RATE", "learning_rate"), ("PAPER_BATCH_SIZE", "batch_size"),
        ("PAPER_TOTAL_STEPS", "total_steps"), ("PAPER_EPISODE_STEPS", "episode_steps"),
        ("DEFAULT_BUFFER_SIZE", "buffer_size"), ("DEFAULT_LEARNING_STARTS", "learning_starts"),
        ("DEFAULT_NOISE_SIGMA", "noise_sigma"), ("OU_THETA", "ou_theta"), ("OU_DT", "ou_dt"))}
# Named here before; modelspec owns the default of what a model file records.
retire(__name__, {"DEFAULT_ACTION_WEIGHT": "sb3_flocking.modelspec:DEFAULT_ACTION_WEIGHT",
                  "make_action_noise": "sb3_flocking.noise:make_action_noise",
                  "NoiseType": "sb3_flocking.noise:NoiseType",
                  **_PAPER_CONSTANTS})
