"""The model-file contract read from envs and models (sb3_flocking/modelspec.py)."""

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import sb3_flocking  # noqa: F401 (registers the env IDs)
from sb3_flocking.envs.vec_env import AESFlockVecEnv
from sb3_flocking.modelspec import FlockModelSpec, spec_from_env
from sb3_flocking.vec_wrappers import VecActionMeanReward


def test_a_vec_envs_length_and_weight_are_found_under_its_wrappers():
    venv = VecMonitor(VecActionMeanReward(AESFlockVecEnv(2, max_episode_steps=40, n_robots=9), 2.5))
    spec = spec_from_env(venv)
    assert (spec.max_episode_steps, spec.action_weight, spec.config.n_robots) == (40, 2.5, 9)


def test_a_dummy_vec_envs_length_is_its_sub_envs_time_limit():
    venv = DummyVecEnv([lambda: gym.make("AESFlock-v0", max_episode_steps=30)])
    spec = spec_from_env(venv)
    assert (spec.max_episode_steps, spec.action_weight) == (30, 0.0)


def test_a_vec_env_that_never_truncates_records_the_default_length():
    assert spec_from_env(AESFlockVecEnv(1, max_episode_steps=None, n_robots=4)).max_episode_steps == 1000


def _bare_model(action_size: int) -> SimpleNamespace:
    """What ``FlockModelSpec.from_model`` reads of a model that carries no spec."""
    return SimpleNamespace(
        observation_space=gym.spaces.Box(-5.0, 5.0, (3, 5, 5), np.float32),
        action_space=gym.spaces.Box(0.0, 1.0, (action_size,), np.float32), seed=3,
    )


@pytest.mark.parametrize("size,mode", [(3, "collective"), (75, "individual")])
def test_the_mode_of_a_bare_model_follows_from_its_action_size(size, mode):
    spec = FlockModelSpec.from_model(_bare_model(size))
    assert (spec.config.action_mode, spec.config.n_robots, spec.inferred) == (mode, 25, True)
    assert spec.config.action_size == size and spec.train_seeds == (3,)


def test_a_bare_model_of_another_action_size_is_refused():
    with pytest.raises(ValueError) as e:
        FlockModelSpec.from_model(_bare_model(4))
    assert str(e.value) == (
        "not a flocking model: action shape (4,) is neither (3,) nor (3N,)=75"
    )
