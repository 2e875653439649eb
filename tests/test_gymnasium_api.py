"""What a Gymnasium user relies on beyond SB3's checks: a spec's JSON round trip, the
registry's arguments kept apart from the package's, and info values that Gymnasium's vector
envs can batch without losing them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import sb3_flocking
from sb3_flocking import ENV_IDS, FlockConfig
from sb3_flocking.envs.registry import ENV_KWARGS

TIME_KEYS = ("time", "time_to_flock", "time_to_flock_shape")


def test_a_config_survives_the_specs_json_round_trip() -> None:
    """EnvSpec.to_json turns a FlockConfig into a dict (dataclasses.asdict): the env built
    from the JSON is the same task, and plays the same episode."""
    config = FlockConfig(n_robots=25, reward_weights=(20.0, 1.0), dt=0.5)
    env = gym.make("AESFlock-v0", config=config)
    again = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.config == env.unwrapped.config == config.replace(
        **ENV_KWARGS["AESFlock-v0"])
    a, b = env.reset(seed=3)[0], again.reset(seed=3)[0]
    gains = env.action_space.high / 2
    for _ in range(3):
        a, b = env.step(gains)[0], again.step(gains)[0]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_changed_spec_leaves_the_packages_arguments_alone(env_id: str) -> None:
    """gym.spec(id).kwargs is Gymnasium's copy: a user who edits it does not change the
    task that the package builds by that id (AESFlockVecEnv.make reads ENV_KWARGS)."""
    before = dict(ENV_KWARGS[env_id])
    spec = gym.spec(env_id)
    assert spec.kwargs == before and spec.kwargs is not ENV_KWARGS[env_id]
    spec.kwargs["reward_weights"] = (5.0, 1.0)
    try:
        assert ENV_KWARGS[env_id] == before
        assert sb3_flocking.AESFlockVecEnv.make(env_id, 1).config == FlockConfig(**before)
    finally:
        spec.kwargs.clear()
        spec.kwargs.update(before)


@pytest.mark.parametrize("env_id", ["AESFlock-v0", "AESFlock-v1"])
def test_times_in_info_are_floats_that_a_vector_env_keeps(env_id: str) -> None:
    """Times were ints where whole and floats elsewhere; a Gymnasium vector env types each
    info array by the first env that reports the key, so at dt = 0.5 with its envs out of
    step it stored 1.5 as 1."""
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    _, _, _, _, step_info = env.step(env.action_space.high / 2)
    for i in (info, step_info):
        for key in TIME_KEYS:
            if key in i:
                assert type(i[key]) is float, (key, i[key])
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", dt=0.5,
                        decision_interval=0.5)
    venv.reset(seed=0)
    gains = np.tile(venv.single_action_space.high / 2, (2, 1))
    venv.step(gains)
    venv.reset(options={"reset_mask": np.array([True, False])})  # env 0 starts again
    venv.step(gains)
    _, _, _, _, info = venv.step(gains)
    np.testing.assert_array_equal(info["time"], [1.0, 1.5])
    assert info["time"].dtype == np.float64
