"""Gymnasium wrappers. The reward's action term lives here, outside the env, as in the paper's
eq. 6 it rewards the agent's output rather than the swarm."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from ._deprecation import retire
from .envs.actions import action_term
from .envs.config import checked_action_weight
from .recipes import PAPER_RECIPE


def action_term_setup(
    owner: str, space: gym.Space, weight: Any
) -> tuple[float, np.ndarray, np.ndarray]:
    """Check the action space and ``weight`` of an action-term wrapper; (weight, low, high)."""
    if not isinstance(space, gym.spaces.Box) or not space.is_bounded():
        raise ValueError(f"{owner} needs a bounded Box action space, got {space}")
    w = checked_action_weight("weight", weight)
    return w, space.low.astype(np.float64), space.high.astype(np.float64)


class ActionMeanReward(gym.Wrapper):
    """Adds eq. 6's action term ``w_a * mean(a_norm)`` to the reward.

    ``a_norm`` is the action (after the env's clipping to its box) divided by the action
    scale, so each component lies in [0, 1] whatever its scale: ``(a - low) / (high - low)``.
    The paper added this term so that the actor is not stuck at zero output, and found
    ``w_a`` in [1, 3] best. The term is reported as ``info["action_reward"]``.

    Wrap :class:`~stable_baselines3.common.monitor.Monitor` outside this wrapper so that the
    logged episode return includes every term that trained the agent.

    :param env: an env with a bounded ``Box`` action space.
    :param weight: ``w_a`` (default 1.0).
    """

    def __init__(self, env: gym.Env, weight: float = PAPER_RECIPE.action_weight) -> None:
        super().__init__(env)
        self.weight, self._low, self._high = action_term_setup("ActionMeanReward", env.action_space, weight)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        # The env has validated the action (it raises on NaN or a wrong shape) before this.
        term = float(action_term(action, self._low, self._high, self.weight))
        info = dict(info, action_reward=term)
        return obs, float(reward) + term, terminated, truncated, info


# Eq. 6's action term by its former name.
retire(__name__, {"action_mean_term": "sb3_flocking.envs.actions:action_term"})
