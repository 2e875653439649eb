"""The model-file contract read from envs and models (sb3_flocking/modelspec.py)."""

import re
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import sb3_flocking  # noqa: F401 (registers the env IDs)
from sb3_flocking.envs import FlockConfig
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


# ---------------------------------------------------------------------------- env_for (issue 21 item 5)

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "flocking" / "n25_collective_s0" / "model.zip"


def test_env_for_a_committed_model_is_the_env_it_trained_on():
    """``DDPG.load`` stepped in ``gym.make("AESFlock-v0")`` ran this reward="flocking" model
    on the paper's reward and observation, and SB3 could not notice (the spaces agree)."""
    from stable_baselines3 import DDPG

    from sb3_flocking import ActionMeanReward, env_for

    env = env_for(COMMITTED)
    config = env.unwrapped.config
    assert (config.reward, config.observation, config.n_robots) == ("flocking", "relative", 25)
    assert env.spec.max_episode_steps == 1000 and isinstance(env, gym.wrappers.TimeLimit)
    assert not isinstance(env, ActionMeanReward)  # it trained with w_a = 0
    model = DDPG.load(COMMITTED)
    assert env_for(model).unwrapped.config == config
    assert env.observation_space == model.observation_space
    assert FlockModelSpec.from_model(model).env_id is None  # no registered id stands for it


def test_env_for_round_trips_a_fresh_model(tmp_path):
    from stable_baselines3 import DDPG

    from sb3_flocking import ActionMeanReward, env_for, paper_ddpg
    from sb3_flocking.envs import FlockConfig

    registered = paper_ddpg("AESFlockIndividual-v0", episode_steps=30, buffer_size=10)
    registered.save(tmp_path / "registered.zip")
    loaded = DDPG.load(tmp_path / "registered.zip")
    assert loaded.env_id == "AESFlockIndividual-v0"  # the file says which env it needs
    env = env_for(tmp_path / "registered.zip")
    assert env.spec.id == "AESFlockIndividual-v0" and env.spec.max_episode_steps == 30
    assert isinstance(env, ActionMeanReward) and env.weight == 1.0
    assert env_for(loaded, action_term=False).spec.max_episode_steps == 30

    config = FlockConfig(n_robots=9, reward="flocking", d_theta=0.01)
    custom = paper_ddpg(config, episode_steps=20, action_weight=2.5, buffer_size=10)
    custom.save(tmp_path / "custom.zip")
    env = env_for(tmp_path / "custom.zip", render_mode="rgb_array")
    assert env.unwrapped.config == config and env.spec.max_episode_steps == 20
    assert env.weight == 2.5 and env.unwrapped.render_mode == "rgb_array"
    assert DDPG.load(tmp_path / "custom.zip").env_id is None
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for _ in range(20):
        *_, terminated, truncated, _ = env.step(custom.predict(obs, deterministic=True)[0])
    assert truncated or terminated


def test_env_for_refuses_what_is_not_a_flocking_model(tmp_path):
    from sb3_flocking import env_for
    from sb3_flocking.modelspec import ModelFileError

    with pytest.raises(ModelFileError, match="model file not found"):
        env_for(tmp_path / "missing.zip")
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(ModelFileError, match="is a folder, not a model file; give the model's"):
        env_for(run)
    (run / "model.zip").write_bytes(b"")
    (run / "best_model.zip").write_bytes(b"")
    with pytest.raises(ModelFileError, match=f"give {run / 'best_model.zip'} or "
                                             f"{run / 'model.zip'}$"):
        env_for(run)


def test_the_file_records_its_algorithm_which_the_loader_reads(tmp_path) -> None:
    """Issue 20: the algorithm was guessed from the data's text, and a DDPG with TD3's
    policy delay (issue 19's option) read as a TD3."""
    import warnings

    from stable_baselines3 import DDPG, TD3

    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.modelspec import _algorithm_of, load_flock_model

    model = paper_ddpg("AESFlock-v0", policy_delay=2, learning_starts=10, buffer_size=100,
                       batch_size=8, episode_steps=20)
    assert model.algorithm == "DDPG"
    model.save(tmp_path / "m.zip")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        loaded = load_flock_model(tmp_path / "m.zip")
    assert type(loaded) is DDPG and loaded.policy_delay == 2
    # A file without the record (saved before, or by plain SB3) falls back to its data.
    assert _algorithm_of({"policy_delay": 2}) is TD3
    assert _algorithm_of({"policy_delay": 1, "target_noise_clip": 0.0}) is DDPG


def test_a_model_with_n_step_returns_loads_with_them_and_without_sb3s_warning():
    """SB3 warns on load that a model's ``n_steps`` is ignored beside its own
    ``NStepReplayBuffer``; it is not: the loaded model keeps the class and its kwargs."""
    import warnings
    from pathlib import Path

    from stable_baselines3.common.buffers import NStepReplayBuffer

    from sb3_flocking.modelspec import load_flock_model

    path = (Path(__file__).resolve().parents[1] / "results" / "agents"
            / "n25_collective_nstep10_s0" / "model.zip")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = load_flock_model(path)
    assert not [w for w in caught if "is ignored because a custom" in str(w.message)]
    assert model.n_steps == 10
    assert model.replay_buffer_class is NStepReplayBuffer
    assert model.replay_buffer_kwargs == {"n_steps": 10, "gamma": model.gamma}


def test_an_env_with_a_limit_keeps_it_and_another_length_is_refused():
    """The model file says the length that the training run has, never another one."""
    from sb3_flocking import AESFlockEnv, paper_ddpg

    for env in (gym.make("AESFlock-v0", n_robots=4), AESFlockVecEnv(2, n_robots=4),
                DummyVecEnv([lambda: gym.make("AESFlock-v0", n_robots=4)]),
                # a TimeLimit without gym.make: no spec to say the length
                DummyVecEnv([lambda: gym.wrappers.TimeLimit(AESFlockEnv(n_robots=4), 1000)])):
        with pytest.raises(ValueError, match=r"episode_steps=30 differs from the given env's "
                           r"own episode length, 1000 steps: leave episode_steps out"):
            paper_ddpg(env, episode_steps=30)
        assert spec_from_env(env).max_episode_steps == 1000
    made = paper_ddpg(gym.make("AESFlock-v0", n_robots=4, max_episode_steps=30),
                      episode_steps=30, learning_starts=5)
    assert FlockModelSpec.from_model(made).max_episode_steps == 30
    made.learn(35)  # the env's own limit: one episode of 30 has ended
    assert made.env.envs[0].get_episode_lengths() == [30]
    bare = paper_ddpg(gym.make("AESFlock-v0", n_robots=4).unwrapped, episode_steps=20)
    assert FlockModelSpec.from_model(bare).max_episode_steps == 20  # no limit: the one given


def test_the_env_of_a_config_of_no_id_is_made_by_the_id_of_its_task() -> None:
    """A v1 task on the order observation has no id of its own: its env is made by the v1
    id (it was the first id of its N and mode, a v0 one, which Gymnasium warned was out of
    date), and is the config's."""
    import warnings

    from sb3_flocking import FlockConfig
    from sb3_flocking.envs.registry import ENV_KWARGS
    from sb3_flocking.modelspec import make_env

    cfg = FlockConfig(**{**ENV_KWARGS["AESFlockIndividual-v1"], "observation": "order"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "out of date" warning
        env = make_env(FlockModelSpec(cfg, action_weight=0.0, max_episode_steps=100))
    assert env.spec.id == "AESFlockIndividual-v1" and env.unwrapped.config == cfg



@pytest.mark.parametrize("kwargs, error, message", [
    ({"n_robots": "25"}, TypeError, "n_robots must be an int, got '25'"),
    ({"n_robots": 25.0}, TypeError, "n_robots must be an int, got 25.0"),
    ({"n_robots": True}, TypeError, "n_robots must be an int, got True"),
    ({"n_robots": 0}, ValueError, "n_robots must be an int >= 1, got 0"),
    ({"action_mode": ""}, ValueError, "action_mode must be one of 'collective', 'individual', "
                                      "got ''"),
])
def test_check_model_matches_checks_what_is_asked_before_comparing(kwargs, error, message) -> None:
    """'25' said "trained with N=25 robots, but n_robots 25 was asked for", 25.0 passed, and
    an empty mode printed as nothing."""
    from sb3_flocking.modelspec import check_model_matches

    with pytest.raises(error, match=f"^{re.escape(message)}$"):
        check_model_matches(FlockModelSpec(FlockConfig()), **kwargs)
    check_model_matches(FlockModelSpec(FlockConfig()), n_robots=25, action_mode="collective")


def test_exact_registered_id_needs_every_field_equal() -> None:
    """registered_id names a config's task; exact_registered_id only an id whose env is that
    very config (gym.make of it rebuilds the same env), else None."""
    from sb3_flocking import ENV_IDS
    from sb3_flocking.envs.registry import ENV_KWARGS
    from sb3_flocking.modelspec import exact_registered_id

    for env_id in ENV_IDS:
        assert exact_registered_id(FlockConfig(**ENV_KWARGS[env_id])) == env_id
    v1 = FlockConfig(**ENV_KWARGS["AESFlock-v1"])
    assert exact_registered_id(v1.replace(observation="order")) is None
    assert exact_registered_id(FlockConfig(reward_weights=(20.0, 1.0))) is None


def test_evaluation_seeds_never_include_a_training_seed() -> None:
    from sb3_flocking.evaluation import EVAL_SEED_BASE, evaluation_seeds

    spec = FlockModelSpec(FlockConfig(), train_seeds=(0, 1, 2, 3))
    assert evaluation_seeds(spec, 3) == (EVAL_SEED_BASE, EVAL_SEED_BASE + 1, EVAL_SEED_BASE + 2)
    assert evaluation_seeds(spec, 2, seed=4) == (4, 5)
    with pytest.raises(ValueError, match=r"^seed=2: evaluation seeds 2\.\.6 include training "
                                         r"seed\(s\) \[2, 3\]; choose another$"):
        evaluation_seeds(spec, 5, seed=2)
    with pytest.raises(ValueError, match="episodes must be an int >= 1, got 0"):
        evaluation_seeds(spec, 0)


def test_a_plain_model_on_the_order_observation_is_told_what_it_lacks() -> None:
    """Its (3,) observation does not say the swarm's size: it was called "not a flocking
    model"; the message says what it is and how to attach the env's configuration."""
    from stable_baselines3 import DDPG

    plain = DDPG("MlpPolicy", gym.make("AESFlockIndividual-v1", observation="order"),
                 buffer_size=10)
    with pytest.raises(ValueError, match=r"^its observation, \(3,\), is the swarm's order "
                       r"\(observation='order'\), .*spec_from_env\(env\)\.attach\(model\)"):
        FlockModelSpec.from_model(plain)


def test_a_plain_envs_spec_has_no_action_term_and_a_spec_is_frozen():
    import dataclasses

    spec = spec_from_env(gym.make("AESFlock-v1"))
    assert spec.action_weight == 0.0 and spec.max_episode_steps == 100
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.action_weight = 1.0


def test_the_env_made_from_a_spec_has_its_action_term_unless_asked_not_to():
    from sb3_flocking import ActionMeanReward
    from sb3_flocking.modelspec import _has_wrapper, make_env

    spec = FlockModelSpec(config=FlockConfig(n_robots=9), action_weight=2.0,
                          max_episode_steps=7)
    assert _has_wrapper(make_env(spec), ActionMeanReward)
    assert not _has_wrapper(make_env(spec, action_term=False), ActionMeanReward)


@pytest.mark.parametrize("data, algorithm", [
    ({"policy_delay": 1, "target_noise_clip": 0.0}, "DDPG"),  # DDPG's own values
    ({}, "DDPG"),
    ({"policy_delay": None}, "DDPG"),
    ({"policy_delay": 2}, "TD3"),
    ({"policy_delay": 1, "target_noise_clip": 0.5}, "TD3"),
    ({"algorithm": "SAC", "policy_delay": 2}, "SAC"),  # what the file says comes first
])
def test_a_files_algorithm_is_read_from_what_it_records(data, algorithm):
    from sb3_flocking.modelspec import _algorithm_of

    assert _algorithm_of(data).__name__ == algorithm
