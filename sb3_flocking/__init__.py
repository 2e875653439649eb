"""sb3-flocking: Active Elastic Sheet flocking with deep RL, as a Stable-Baselines3 plugin.

``import sb3_flocking`` registers the environments and stays light: the SB3 and torch parts
(:class:`FlockCNN`, :class:`FlockPolicy`, :func:`paper_ddpg`, ...) load on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from .envs import ACTION_HIGH, MID_GAINS, AESFlockEnv, FlockConfig
from .envs.registry import ENTRY_POINT, ENV_IDS, ENV_KWARGS, EPISODE_STEPS
from .version import __version__
from .wrappers import ActionMeanReward


def register_envs() -> None:
    """Register :data:`ENV_IDS`; calling it again does nothing."""
    for env_id in ENV_IDS:
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=ENTRY_POINT,
                max_episode_steps=EPISODE_STEPS[env_id],
                kwargs=ENV_KWARGS[env_id],
            )


register_envs()

# name -> module that defines it; imported on first access (they need torch or SB3).
_LAZY = {
    "FlockCNN": "policies",
    "FlockPolicy": "policies",
    "FlockMetricsCallback": "callbacks",
    "paper_ddpg": "ddpg",
    "AESFlockVecEnv": "envs.vec_env",
    "env_for": "modelspec",
}

if TYPE_CHECKING:
    from .callbacks import FlockMetricsCallback
    from .envs.vec_env import AESFlockVecEnv
    from .policies import FlockCNN, FlockPolicy
    from .ddpg import paper_ddpg
    from .modelspec import env_for


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sb3_flocking' has no attribute {name!r}")


__all__ = [
    "ACTION_HIGH",
    "ENV_IDS",
    "MID_GAINS",
    "ActionMeanReward",
    "AESFlockEnv",
    "AESFlockVecEnv",
    "FlockCNN",
    "FlockConfig",
    "FlockMetricsCallback",
    "FlockPolicy",
    "__version__",
    "env_for",
    "paper_ddpg",
    "register_envs",
]
