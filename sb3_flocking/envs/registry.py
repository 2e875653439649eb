"""The registered environment ids: the paper's four cases (N in {25, 100} x action mode).

Declared here, below everything that names them (the package's ``__init__`` registers them,
the rl-zoo3 file lists them), with the episode length of :data:`~sb3_flocking.settings.TRAIN`.
"""

from __future__ import annotations

from typing import Any

from ..settings import TRAIN

#: id -> the :class:`~sb3_flocking.AESFlockEnv` arguments it stands for.
ENV_KWARGS: dict[str, dict[str, Any]] = {
    "AESFlock-v0": dict(n_robots=25, action_mode="collective"),
    "AESFlockIndividual-v0": dict(n_robots=25, action_mode="individual"),
    "AESFlock100-v0": dict(n_robots=100, action_mode="collective"),
    "AESFlock100Individual-v0": dict(n_robots=100, action_mode="individual"),
}
#: The registered environment ids.
ENV_IDS: tuple[str, ...] = tuple(ENV_KWARGS)
#: Episode length of the registered envs.
MAX_EPISODE_STEPS: int = TRAIN.episode_steps
#: Where Gymnasium finds the env class.
ENTRY_POINT = "sb3_flocking.envs:AESFlockEnv"
