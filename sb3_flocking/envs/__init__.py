"""Environments: the Gymnasium env, the shared swarm-batch core, rendering."""

from .actions import ACTION_HIGH, ACTION_MODES, MID_GAINS
from .config import FlockConfig
from .flock_env import AESFlockEnv

__all__ = ["ACTION_HIGH", "ACTION_MODES", "MID_GAINS", "AESFlockEnv", "FlockConfig"]
