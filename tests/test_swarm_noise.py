"""``noise="swarm"``: Gaussian exploration that the robots share, with a per-robot part."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

from sb3_flocking.ddpg import paper_ddpg
from sb3_flocking.noise import SwarmActionNoise, make_action_noise
from sb3_flocking.train_config import TrainConfig


def _draws(noise: SwarmActionNoise, n: int, seed: int = 0) -> np.ndarray:
    np.random.seed(seed)
    return np.array([noise() for _ in range(n)])


def test_the_robots_share_one_draw_and_differ_by_their_own() -> None:
    x = _draws(SwarmActionNoise(3 * 25, sigma=0.3, robot_sigma=0.1), 4000).reshape(4000, 25, 3)
    assert x.dtype == np.float32
    swarm = x.mean(axis=1)  # the swarm's mean gains move as the shared draw does
    np.testing.assert_allclose(swarm.std(axis=0), np.hypot(0.3, 0.1 / 5), rtol=0.05)
    own = x - swarm[:, None, :]
    np.testing.assert_allclose(own.std(), 0.1 * np.sqrt(24 / 25), rtol=0.05)
    # k, beta and alpha are drawn apart: no correlation between them
    assert abs(np.corrcoef(swarm[:, 0], swarm[:, 2])[0, 1]) < 0.05
    # zero mean: 4 standard errors of the swarm's mean draw, 0.3 / sqrt(4000) each
    assert np.abs(swarm.mean(axis=0)).max() < 4 * np.hypot(0.3, 0.1 / 5) / np.sqrt(4000)


def test_without_a_robot_part_every_robot_gets_the_same_noise() -> None:
    x = _draws(SwarmActionNoise(3 * 4, sigma=0.2), 10).reshape(10, 4, 3)
    assert np.array_equal(x, np.repeat(x[:, :1], 4, axis=1))
    assert x.std() > 0.1


def test_the_shared_draw_is_added_as_drawn() -> None:
    """The first draw of a swarm without a robot part is normal noise's first triple, on every
    robot (its sign kept)."""
    a = _draws(SwarmActionNoise(3 * 4, sigma=0.3), 1, seed=3)
    np.random.seed(3)
    b = NormalActionNoise(np.zeros(3), np.full(3, 0.3))()
    assert np.array_equal(a[0], np.tile(b, 4))


def test_make_action_noise_checks_sigma_and_vectorises_from_two_envs() -> None:
    with pytest.raises(ValueError, match="noise_sigma must be >= 0"):
        make_action_noise("normal", 3, sigma=-0.1)
    assert isinstance(make_action_noise("normal", 3, n_envs=2), VectorizedActionNoise)
    assert isinstance(make_action_noise("normal", 3, n_envs=1), NormalActionNoise)
    pink = make_action_noise("pink", 6, robot_sigma=0.1, horizon=2)  # the shortest series
    assert pink().shape == (6,)


def test_one_triple_is_normal_noise_draw_for_draw() -> None:
    a = _draws(SwarmActionNoise(3, sigma=0.3, robot_sigma=0.5), 20, seed=7)
    np.random.seed(7)
    b = np.array([NormalActionNoise(np.zeros(3), np.full(3, 0.3))() for _ in range(20)])
    assert np.array_equal(a, b)


def test_the_noise_is_seeded_by_the_model() -> None:
    def first(seed: int) -> np.ndarray:
        model = paper_ddpg("AESFlockIndividual-v1", noise="swarm", noise_sigma=0.3,
                           noise_robot_sigma=0.1, seed=seed, buffer_size=10, imitation=False)
        assert isinstance(model.action_noise, VectorizedActionNoise)  # four swarms
        return np.array(model.action_noise())

    assert first(0).shape == (4, 75)
    assert np.array_equal(first(0), first(0))
    assert not np.array_equal(first(0), first(1))


@pytest.mark.parametrize("kwargs, message", [
    (dict(action_dim=7, sigma=0.1), "action_dim must be 3 per robot, got 7"),
    (dict(action_dim=6, sigma=-0.1), "noise_sigma must be >= 0"),
    (dict(action_dim=6, sigma=0.1, robot_sigma=float("nan")), "noise_robot_sigma"),
])
def test_bad_arguments_are_refused_by_name(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SwarmActionNoise(**kwargs)


def test_a_robot_part_needs_the_swarm_noise() -> None:
    refused = r"noise_robot_sigma must be 0 unless noise is one of \('swarm', 'pink'\)"
    with pytest.raises(ValueError, match=refused):
        make_action_noise("normal", 6, 0.2, robot_sigma=0.1)
    with pytest.raises(ValueError, match=refused):
        TrainConfig.for_env("AESFlockIndividual-v1", noise="ou", noise_robot_sigma=0.1)
    config = TrainConfig.for_env("AESFlockIndividual-v1", noise="swarm", noise_robot_sigma=0.1)
    assert TrainConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize("env_id, noise, sigma, robot_sigma", [
    ("AESFlock-v0", "ou", 0.2, 0.0),  # the paper's OU process
    ("AESFlockIndividual-v0", "ou", 0.2, 0.0),
    ("AESFlock-v1", "swarm", 0.3, 0.0),  # one triple: Gaussian noise of 0.3
    ("AESFlockIndividual-v1", "swarm", 0.3, 0.1),
    ("AESFlock100Individual-v1", "swarm", 0.3, 0.1),
])
def test_the_noise_follows_the_reward_recipe(env_id: str, noise: str, sigma: float,
                                             robot_sigma: float) -> None:
    config = TrainConfig.for_env(env_id)
    assert (config.noise, config.noise_sigma, config.noise_robot_sigma) == (
        noise, sigma, robot_sigma)
    config = config.replace(imitation=False)  # the noise alone: no cloning
    model = paper_ddpg(env_id, buffer_size=10, imitation=False)  # explores as the CLI does
    from sb3_flocking.ddpg import build_model

    assert repr(build_model(config.replace(buffer_size=10)).action_noise) == repr(
        model.action_noise)


def test_another_noise_brings_its_own_scales() -> None:
    individual = TrainConfig.for_env("AESFlockIndividual-v1")
    ou = individual.replace(noise="ou")
    assert (ou.noise, ou.noise_sigma, ou.noise_robot_sigma) == ("ou", 0.2, 0.0)
    normal = individual.replace(noise="normal", noise_sigma=0.3)
    assert (normal.noise_sigma, normal.noise_robot_sigma) == (0.3, 0.0)
    collective = individual.replace(action_mode="collective")
    assert (collective.noise, collective.noise_robot_sigma) == ("swarm", 0.0)
    assert collective.replace(action_mode="individual").noise_robot_sigma == 0.1
    # a config.json written before the field: its run had no per-robot part
    saved = individual.replace(noise="ou").to_dict()
    del saved["noise_robot_sigma"]
    assert TrainConfig.from_dict(saved).noise_robot_sigma == 0.0
    assert paper_ddpg("AESFlockIndividual-v1", noise="ou", buffer_size=10,
                      imitation=False).action_noise \
        .base_noise._sigma.tolist() == [0.2] * 75


def test_pink_noise_holds_a_change_for_a_while_and_is_new_each_episode() -> None:
    noise = SwarmActionNoise(3 * 4, sigma=0.3, robot_sigma=0.0, colour=1.0, horizon=100)
    np.random.seed(3)
    episodes = []
    for _ in range(200):
        episodes.append([noise() for _ in range(100)])
        noise.reset()  # SB3 resets a swarm's noise at the end of its episode
    x = np.array(episodes).reshape(200, 100, 4, 3)
    assert x.dtype == np.float32
    assert np.array_equal(x, np.repeat(x[:, :, :1], 4, axis=2))  # shared by the robots
    k = x[:, :, 0, 0]
    np.testing.assert_allclose(k.std(), 0.3, rtol=0.1)  # unit variance times sigma

    def lag(d: int) -> float:
        return float(np.mean([np.corrcoef(e[:-d], e[d:])[0, 1] for e in k]))

    # pink: correlated over a few decisions (white noise: 0), fading over the episode
    assert 0.4 < lag(1) < 0.8 and 0.1 < lag(10) < lag(1) and lag(50) < lag(10)
    assert abs(np.corrcoef(k[:-1, -1], k[1:, 0])[0, 1]) < 0.15  # a new series per episode


def test_pink_noise_is_seeded_by_the_model_and_refills_past_its_horizon() -> None:
    def draws(seed: int) -> np.ndarray:
        model = paper_ddpg("AESFlock-v1", noise="pink", noise_sigma=0.3, seed=seed,
                           buffer_size=10, imitation=False)
        return np.array([model.action_noise() for _ in range(150)])  # past 100 decisions

    assert draws(0).shape == (150, 4, 3)
    assert np.array_equal(draws(0), draws(0))
    assert not np.array_equal(draws(0), draws(1))
    assert not np.array_equal(draws(0)[:, 0], draws(0)[:, 1])  # a series per swarm


def test_pink_noise_on_one_step_episodes_names_episode_steps() -> None:
    import numpy as np

    from sb3_flocking.noise import SwarmActionNoise, make_action_noise

    with pytest.raises(ValueError, match=r"pink noise needs a horizon of at least 2 steps \(the "
                                         r"episode length, episode_steps\), got horizon=1"):
        make_action_noise("pink", 3, horizon=1)
    assert make_action_noise("swarm", 3, horizon=1) is not None  # white: no horizon needed
    assert SwarmActionNoise(3, 0.2, horizon=np.int64(100)).horizon == 100
