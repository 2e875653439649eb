"""SB3 VecEnv wrappers: the vectorised twins of :mod:`sb3_flocking.wrappers`."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

from .envs.actions import action_term
from .recipes import PAPER_RECIPE
from .wrappers import action_term_setup


class VecActionMeanReward(VecEnvWrapper):
    """Adds eq. 6's action term ``w_a * mean(a_norm)`` to each sub-env's reward.

    The same term as :class:`~sb3_flocking.ActionMeanReward` (both call
    :func:`~sb3_flocking.envs.actions.action_term`): ``a_norm = (clip(a) - low) / (high - low)``,
    reported as ``info["action_reward"]``. Rewards stay float32, as SB3's VecEnvs return them.
    Wrap :class:`~stable_baselines3.common.vec_env.VecMonitor` outside this wrapper so that
    logged returns include every term that trained the agent.

    :param venv: a VecEnv with a bounded ``Box`` action space, e.g. :class:`AESFlockVecEnv`.
    :param weight: ``w_a`` (default 1.0).
    """

    def __init__(self, venv: VecEnv, weight: float = PAPER_RECIPE.action_weight) -> None:
        self.weight, self._low, self._high = action_term_setup(
            "VecActionMeanReward", venv.action_space, weight
        )
        super().__init__(venv)
        self._actions: np.ndarray | None = None

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        # The env has validated the actions (it raises on NaN or a wrong shape) before this.
        terms = action_term(self._actions, self._low, self._high, self.weight)
        for info, term in zip(infos, terms.tolist()):
            info["action_reward"] = term
        return obs, (rewards + terms).astype(np.float32), dones, infos

    def reset(self) -> VecEnvObs:
        return self.venv.reset()
