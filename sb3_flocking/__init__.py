"""sb3-flocking: Active Elastic Sheet flocking with deep RL, as a Stable-Baselines3 plugin.

``import sb3_flocking`` registers the environments and stays light: the SB3 and torch parts
(:class:`FlockCNN`, :class:`FlockPolicy`, :func:`paper_ddpg`, ...) load on first use. It also
holds oneDNN, torch's CPU conv kernels, to AVX2 where you did not choose (``ONEDNN_MAX_CPU_ISA``;
:mod:`sb3_flocking.portable_kernels`), so that runs give the same bits on CPUs with AVX-512.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym

from ._deprecation import lazy_dir, lazy_exports
from .envs import ACTION_HIGH, MID_GAINS, AESFlockEnv, FlockConfig
from .envs.registry import ENTRY_POINT, ENV_IDS, ENV_KWARGS, EPISODE_STEPS
from .portable_kernels import hold_onednn_to_avx2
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
                kwargs=dict(ENV_KWARGS[env_id]),  # a spec's changes stay the spec's
            )


register_envs()
hold_onednn_to_avx2()  # none of the imports above runs torch

# name -> its home; imported on first access (they need torch or SB3).
_LAZY = {
    "FlockCNN": "sb3_flocking.policies:FlockCNN",
    "FlockPolicy": "sb3_flocking.policies:FlockPolicy",
    "FlockMetricsCallback": "sb3_flocking.callbacks:FlockMetricsCallback",
    "paper_ddpg": "sb3_flocking.ddpg:paper_ddpg",
    "AESFlockVecEnv": "sb3_flocking.envs.vec_env:AESFlockVecEnv",
    "env_for": "sb3_flocking.modelspec:env_for",
}
__getattr__ = lazy_exports(__name__, _LAZY)
__dir__ = lazy_dir(__name__, _LAZY)

if TYPE_CHECKING:
    from .callbacks import FlockMetricsCallback
    from .envs.vec_env import AESFlockVecEnv
    from .policies import FlockCNN, FlockPolicy
    from .ddpg import paper_ddpg
    from .modelspec import env_for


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
