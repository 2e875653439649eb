"""The pieces that ``sb3_flocking/hyperparams/ddpg.yml`` names for the RL Baselines3 Zoo.

rl-zoo3 builds each training env as ``wrapper(Monitor(gym.make(env_id)))``: its ``env_wrapper``
goes *outside* the Monitor. With :class:`~sb3_flocking.ActionMeanReward` there, the logged
returns (``monitor.csv``, ``rollout/ep_rew_mean``, the evaluation callback's mean reward)
would miss eq. 6's action term, which the agent trains on. :func:`action_mean_reward` puts
the wrapper *inside* the Monitor instead, so the env is ``Monitor(ActionMeanReward(TimeLimit
(AESFlockEnv)))``, exactly what :func:`~sb3_flocking.paper_ddpg` builds.

:class:`FlockSpecCallback` stores the env's :class:`~sb3_flocking.modelspec.FlockModelSpec` on
the model when training starts, so that the ``.zip`` that rl-zoo3 saves is enough for
``sb3-flocking evaluate`` (reward weights, action weight, episode length, training seeds).

Under rl-zoo3 (``python -m rl_zoo3.train`` or ``rl_zoo3.enjoy``), importing this module sets
torch to one thread unless the user chose a count (rl-zoo3's ``--num-threads``, or
``OMP_NUM_THREADS``), and says so on stderr (:func:`one_thread_under_zoo`): rl-zoo3 leaves
torch at one thread per core by default, and these small networks train some 20 times slower
so (777 s against 34 s for 2000 steps on two cores).

This module imports Stable-Baselines3 (and so torch); ``import sb3_flocking`` does not load it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor

from ._deprecation import retire
from .hyperparams import DDPG_FILE
from .modelspec import DEFAULT_ACTION_WEIGHT, spec_from_env
from .wrappers import ActionMeanReward

#: The shipped rl-zoo3 hyperparameter file (``-conf`` of ``python -m rl_zoo3.train``).
HYPERPARAMS_FILE: Path = DDPG_FILE
#: The rl-zoo3 programs that train or run a policy, and take ``--num-threads``.
ZOO_PROGRAMS = ("rl_zoo3.train", "rl_zoo3.enjoy", "rl_zoo3.cli")


def _zoo_program(modules: Mapping[str, ModuleType]) -> str | None:
    """The rl-zoo3 program that runs in this process, if one does."""
    main = modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    names = [getattr(spec, "name", None), *(m for m in ZOO_PROGRAMS if m in modules)]
    return next((n for n in names if n in ZOO_PROGRAMS), None)


def one_thread_under_zoo(
    argv: Sequence[str] | None = None,
    environ: Mapping[str, str] | None = None,
    modules: Mapping[str, ModuleType] | None = None,
) -> bool:
    """Under rl-zoo3, set torch to one thread unless the user chose a count; say so on stderr.

    :param argv: the command line (default ``sys.argv``): ``--num-threads`` there is a choice.
    :param environ: the environment (default ``os.environ``): ``OMP_NUM_THREADS`` is a choice.
    :param modules: the loaded modules (default ``sys.modules``), where rl-zoo3's program is
        found.
    :return: whether it set the thread count.
    """
    argv = sys.argv if argv is None else argv
    environ = os.environ if environ is None else environ
    program = _zoo_program(sys.modules if modules is None else modules)
    if program is None or "OMP_NUM_THREADS" in environ:
        return False
    if any(a == "--num-threads" or a.startswith("--num-threads=") for a in argv):
        return False
    import torch as th

    th.set_num_threads(1)
    import multiprocessing

    if multiprocessing.parent_process() is None:  # said once, not by each --vec-env subproc env
        print(f"sb3_flocking.zoo: torch set to 1 thread for {program} (the flocking networks "
              "train fastest on one; pass --num-threads N to choose)", file=sys.stderr)
    return True



def action_mean_reward(env: gym.Env, weight: float = DEFAULT_ACTION_WEIGHT) -> gym.Env:
    """Add :class:`~sb3_flocking.ActionMeanReward` beneath the outermost Monitor of ``env``.

    Given ``Monitor(inner)`` (what rl-zoo3 hands an ``env_wrapper``), it re-points that same
    Monitor at ``ActionMeanReward(inner, weight)`` and returns the Monitor, whose log file,
    ``info_keywords`` and clock are untouched. Given an env without a Monitor outside, it
    returns ``ActionMeanReward(env, weight)``.

    :param env: a flocking env, possibly wrapped in a Monitor.
    :param weight: ``w_a`` of eq. 6 (default 1.0).
    """
    if is_wrapped(env, ActionMeanReward):
        raise ValueError("this env already adds the action term (ActionMeanReward)")
    if isinstance(env, Monitor):
        env.env = ActionMeanReward(env.env, weight)
        return env
    return ActionMeanReward(env, weight)


class FlockSpecCallback(BaseCallback):
    """Attach the training env's :class:`~sb3_flocking.modelspec.FlockModelSpec` to the model.

    The spec (env configuration, ``w_a``, episode length, and the env seeds ``seed`` to
    ``seed + n_envs - 1`` that rl-zoo3's ``make_vec_env`` used) is saved with the model, so
    ``sb3-flocking evaluate MODEL.zip`` rebuilds the env and avoids the training seeds.
    """

    def _on_training_start(self) -> None:
        from dataclasses import replace

        venv = self.training_env
        spec = spec_from_env(venv)  # w_a found in any VecEnv, SubprocVecEnv included
        seed = getattr(self.model, "seed", None)
        seeds = () if seed is None else tuple(range(int(seed), int(seed) + venv.num_envs))
        replace(spec, train_seeds=seeds).attach(self.model)

    def _on_step(self) -> bool:
        return True


class ExplorationNoise(BaseCallback):
    """Give the model the recipe's exploration noise as :func:`~sb3_flocking.paper_ddpg`
    builds it (:func:`~sb3_flocking.noise.make_action_noise`: one process per swarm), for a
    noise that rl-zoo3's ``noise_type`` cannot name (``"swarm"``, the v1 ids' recipe, or
    ``"pink"``).

    :param noise: the noise's name (:data:`~sb3_flocking.train_config.NOISE_TYPES`).
    :param sigma: its scale in the normalised action space [-1, 1].
    :param robot_sigma: the per-robot part of ``"swarm"`` and ``"pink"`` noise.
    """

    def __init__(self, noise: str, sigma: float, robot_sigma: float = 0.0) -> None:
        from .noise import make_action_noise

        super().__init__()
        make_action_noise(noise, 3, sigma, robot_sigma=robot_sigma)  # bad arguments fail here
        self.noise, self.sigma, self.robot_sigma = noise, sigma, robot_sigma

    def _on_training_start(self) -> None:
        from .noise import make_action_noise

        dim = int(np.prod(self.model.action_space.shape))
        horizon = spec_from_env(self.training_env).max_episode_steps  # a pink series' length
        self.model.action_noise = make_action_noise(
            self.noise, dim, self.sigma, n_envs=self.training_env.num_envs,
            robot_sigma=self.robot_sigma, horizon=horizon)

    def _on_step(self) -> bool:
        return True


class Imitate(BaseCallback):
    """Give the model the recipe's imitation of the package's law of its mode
    (:func:`~sb3_flocking.local_feedback.package_law`), and the fold repair, as
    :func:`~sb3_flocking.paper_ddpg` builds them for the v1 ids: at the start of
    training the actor is cloned from the law's episodes and the imitation term attached
    (:func:`~sb3_flocking.ddpg.clone_from_law`), the repair set on the policy. Both are then
    the policy's arguments, saved in the model; a model that has them (a resumed one) is
    left as it is.

    :param weight: W of the imitation term.
    :param clone_epochs: epochs of the cloning (0: none).
    :param clone_swarms: swarms of the law's episodes.
    :param fold_repair: whether the fold repair acts on the actor's gains.
    """

    def __init__(self, weight: float, clone_epochs: int, clone_swarms: int,
                 fold_repair: bool) -> None:
        super().__init__()
        self.weight, self.clone_epochs, self.clone_swarms = weight, clone_epochs, clone_swarms
        self.fold_repair = fold_repair

    def _on_training_start(self) -> None:
        from .ddpg import clone_from_law, imitation_of
        from .fold_repair import FoldRepair
        from .imitation import attach
        from .local_feedback import package_law

        config = spec_from_env(self.training_env).config
        policy = self.model.policy
        if policy.imitation is None:
            law = package_law(config.actions.per_robot)
            policy.imitation = imitation_of(config, law, self.weight)
            attach(policy.actor, policy.imitation)
            if self.clone_epochs:
                seed = getattr(self.model, "seed", None)
                clone_from_law(self.model, config, law, self.clone_epochs,
                               self.clone_swarms, 0 if seed is None else int(seed))
        if self.fold_repair and policy.fold_repair is None:
            policy.fold_repair = FoldRepair.for_config(config)
        # the model's policy_kwargs rebuild the policy when it is loaded: there both must be
        self.model.policy_kwargs["imitation"] = policy.imitation
        if policy.fold_repair is not None:
            self.model.policy_kwargs["fold_repair"] = policy.fold_repair

    def _on_step(self) -> bool:
        return True


def zoo_train_command(env_id: str = "AESFlock-v0", *extra: str) -> list[str]:
    """The ``python -m rl_zoo3.train`` command line for ``env_id`` with the shipped file."""
    import sys

    return [sys.executable, "-m", "rl_zoo3.train", "--algo", "ddpg", "--env", env_id,
            "--gym-packages", "sb3_flocking", "-conf", str(HYPERPARAMS_FILE), *extra]


one_thread_under_zoo()

if __name__ == "__main__":  # ``python -m sb3_flocking.zoo``: the path for ``-conf``
    print(HYPERPARAMS_FILE)


# Named here before hyperparams/ held them.
retire(__name__, {name: f"sb3_flocking.hyperparams:{name}" for name in (
    "DDPG_FILE", "MONITOR_INFO_KEYWORDS")})
