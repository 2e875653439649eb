"""TrainConfig: one name per concept, the env as a FlockConfig, and the config.json of earlier
versions still loads."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from sb3_flocking.envs import FlockConfig
from sb3_flocking.recipes import FLOCKING_RECIPE, PAPER_RECIPE
from sb3_flocking.settings import TRAIN
from sb3_flocking.train_config import ENV_FIELDS, TrainConfig

RESULTS = Path(__file__).resolve().parent.parent / "results"


def test_the_env_is_a_flock_config_and_the_reward_sets_the_rest() -> None:
    paper = TrainConfig()
    assert paper.env == FlockConfig()
    assert (paper.action_weight, paper.max_grad_norm, paper.n_envs, paper.env.observation) == (
        PAPER_RECIPE.action_weight, PAPER_RECIPE.max_grad_norm, PAPER_RECIPE.n_envs,
        PAPER_RECIPE.observation)
    flocking = TrainConfig(env=FlockConfig(reward="flocking"))
    assert (flocking.action_weight, flocking.max_grad_norm, flocking.n_envs,
            flocking.env.observation) == (
        FLOCKING_RECIPE.action_weight, FLOCKING_RECIPE.max_grad_norm, FLOCKING_RECIPE.n_envs,
        FLOCKING_RECIPE.observation)
    # What is given is kept.
    given = TrainConfig(env=FlockConfig(reward="flocking", observation="paper"), n_envs=2,
                        action_weight=0.5)
    assert (given.env.observation, given.n_envs, given.action_weight) == ("paper", 2, 0.5)


def test_a_new_reward_brings_its_recipe_unless_given() -> None:
    assert TrainConfig().replace(reward="flocking") == TrainConfig(env=FlockConfig(reward="flocking"))
    given = TrainConfig().replace(reward="flocking", n_envs=2, observation="order")
    assert (given.n_envs, given.env.observation, given.action_weight) == (2, "order", 0.0)
    back = TrainConfig(env=FlockConfig(reward="flocking")).replace(reward="paper")
    assert back == TrainConfig()
    # The same reward again changes nothing else.
    kept = TrainConfig(n_envs=3).replace(reward="paper")
    assert kept.n_envs == 3


def test_replace_changes_env_fields_and_run_fields_by_their_names() -> None:
    c = TrainConfig().replace(n_robots=100, action_mode="individual", total_steps=50,
                              reward_weights=(20.0, 1.0))
    assert (c.env.n_robots, c.env.grid_shape, c.env.action_mode, c.env.reward_weights,
            c.total_steps) == (100, (10, 10), "individual", (20.0, 1.0), 50)
    assert set(ENV_FIELDS) <= {f for f in FlockConfig.__dataclass_fields__}


@pytest.mark.parametrize(("changes", "message"), [
    # the run's rule, not FlockConfig's, which offers a grid_shape that a run does not take
    (dict(n_robots=24), r"^n_robots must be a perfect square >= 4 \(e\.g\. 25, 100\), got 24$"),
    (dict(total_steps=0), "total_steps must be an int >= 1, got 0"),
    (dict(seed=-1), "seed must be an int >= 0, got -1"),
    (dict(total_steps=2.5), "total_steps must be an int, got 2.5"),
    (dict(noise="brown"), "noise must be one of 'ou', 'normal', 'swarm', 'pink', 'none', got 'brown'"),
    (dict(optimizer="rmsprop"), "optimizer must be one of 'sgd', 'adam'"),
    (dict(learning_rate=0.0), "learning_rate must be > 0"),
    (dict(action_weight=float("nan")), "action_weight must be a finite number"),
    (dict(device=""), "device must be a torch device name"),
    (dict(gamma=1.5), r"gamma must be in \[0, 1\], got 1.5"),
    (dict(threads=100_000), "threads must be an int from 1 to 1024, got 100000"),
    (dict(seed=2**32), "seed must be an int from 0 to 4294967295 .* = 4294967295 with "
     "n_envs=1, got 4294967296"),
    (dict(seed=2**32 - 2, n_envs=4), "= 4294967292 with n_envs=4, got 4294967294"),
])
def test_errors_name_the_field(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TrainConfig().replace(**changes)


def test_round_trip_and_unknown_keys() -> None:
    c = TrainConfig(env=FlockConfig(n_robots=100, reward="flocking"), seed=4, n_envs=2)
    assert TrainConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    with pytest.raises(ValueError, match=r"unknown train options \['lr'\]"):
        TrainConfig.from_dict({**c.to_dict(), "lr": 1e-3})


def test_the_flat_config_of_earlier_versions_loads() -> None:
    old = {"robots": 100, "mode": "individual", "steps": 5000, "seed": 2, "w_force": 15.0,
           "w_align": 2.0, "w_action": 1.5, "reward": "paper", "noise": "normal",
           "learning_rate": 3e-4}
    c = TrainConfig.from_dict(old)
    assert (c.env.n_robots, c.env.action_mode, c.total_steps, c.seed, c.env.reward_weights,
            c.action_weight, c.env.reward, c.noise, c.learning_rate) == (
        100, "individual", 5000, 2, (15.0, 2.0), 1.5, "paper", "normal", 3e-4)
    # Only one of the weights given: the other is the default's.
    assert TrainConfig.from_dict({"w_force": 12.0}).env.reward_weights == (
        12.0, TRAIN.reward_weights[1])


def test_every_committed_config_json_loads_as_it_was_trained() -> None:
    paths = sorted(RESULTS.rglob("config.json"))
    assert len(paths) >= 20, paths
    for path in paths:
        data = json.loads(path.read_text())
        if "train" not in data:
            continue
        c = TrainConfig.from_dict(data["train"])
        old = data["train"]
        assert c.env.n_robots == old.get("robots", old.get("env", {}).get("n_robots")), path
        if "env" in data:  # the env the run was built with
            now = c.env.to_dict()  # an earlier version's holds fewer fields, at their defaults
            assert {k: now[k] for k in data["env"]} == data["env"], path
        assert TrainConfig.from_dict(c.to_dict()) == c, path


def test_the_episode_length_follows_the_task() -> None:
    """A FlockConfig of v1 physics trains on v1's 100 decisions, by every way in, as its id
    does; v0's stay 1000; another task given to replace brings its length, a length given
    stays."""
    from sb3_flocking.ddpg import make_flock_env
    from sb3_flocking.envs.registry import ENV_KWARGS, default_episode_steps

    v1 = FlockConfig(**ENV_KWARGS["AESFlock-v1"])
    assert TrainConfig(env=v1).episode_steps == TrainConfig.for_env("AESFlock-v1").episode_steps == 100
    assert make_flock_env(v1)[1].max_episode_steps == 100
    assert make_flock_env(FlockConfig())[1].max_episode_steps == TrainConfig().episode_steps == 1000
    assert TrainConfig().replace(env=v1).episode_steps == 100
    assert TrainConfig.for_env("AESFlock-v1").replace(n_robots=100).episode_steps == 100
    assert TrainConfig(episode_steps=300).replace(n_robots=100).episode_steps == 300
    assert TrainConfig(env=v1, episode_steps=30).episode_steps == 30
    # A task of no id: as many steps as last the paper's 1000 time units.
    assert default_episode_steps(FlockConfig(dt=0.5)) == 2000
    assert default_episode_steps(replace(v1, n_robots=36, grid_shape=None)) == 100


def test_a_grid_shape_is_a_pair_of_ints_and_a_training_grid_is_square() -> None:
    for bad in ("55", (2.7, 10), (True, 25), (5, 5, 1)):
        with pytest.raises(ValueError, match=r"grid_shape must be a pair of ints \(rows, cols\)"):
            FlockConfig(grid_shape=bad)
    with pytest.raises(ValueError, match=r"grid_shape must be square \(rows == cols\) for a "
                                         r"training run .*got \(4, 25\)"):
        TrainConfig(env=FlockConfig(n_robots=100, grid_shape=(4, 25)))



def test_a_config_json_without_a_field_gets_what_its_absence_meant() -> None:
    """Each field added since 0.1 reads, where a config.json lacks it, as the run had it
    then (not as today's recipe): the v1 recipe's run, with every such field dropped."""
    from sb3_flocking.settings import TRAIN

    d = TrainConfig.for_env("AESFlock-v1").to_dict()
    absent = {"optimizer": TRAIN.optimizer, "learning_rate": TRAIN.learning_rate,
              "total_steps": TRAIN.total_steps, "actor_saturation_penalty": 0.0,
              "select_every": 0, "robot_head": 0, "noise": TRAIN.noise,
              "noise_sigma": TRAIN.noise_sigma, "noise_robot_sigma": 0.0,
              "fold_repair": False}
    for name, value in absent.items():
        assert d[name] != value or name in ("robot_head", "noise_robot_sigma", "fold_repair"), name
        old = TrainConfig.from_dict({k: v for k, v in d.items() if k != name})
        assert getattr(old, name) == value, name
    lacking = {k: v for k, v in d.items() if k not in ("imitation", "imitation_law",
                                                         "actor_learning_rate")}
    old = TrainConfig.from_dict(lacking)
    assert (old.imitation, old.actor_learning_rate) == (False, d["learning_rate"])


def test_a_change_of_action_mode_brings_its_robot_noise_and_threads_go_to_their_limit() -> None:
    from sb3_flocking.train_config import MAX_THREADS

    shared = TrainConfig.for_env("AESFlock-v1")
    per_robot = TrainConfig.for_env("AESFlockIndividual-v1")
    assert (shared.noise_robot_sigma, per_robot.noise_robot_sigma) == (0.0, 0.1)
    assert shared.replace(action_mode="individual").noise_robot_sigma == 0.1
    assert per_robot.replace(action_mode="collective").noise_robot_sigma == 0.0
    assert per_robot.replace(action_mode="individual", noise_robot_sigma=0.3) \
        .noise_robot_sigma == 0.3  # given: kept
    assert TrainConfig(threads=MAX_THREADS).threads == MAX_THREADS
    with pytest.raises(ValueError, match=f"threads must be an int from 1 to {MAX_THREADS}, "
                                         f"got {MAX_THREADS + 1}"):
        TrainConfig(threads=MAX_THREADS + 1)


def test_a_noise_brings_its_own_scale_and_a_config_is_frozen() -> None:
    import dataclasses

    v1 = TrainConfig.for_env("AESFlock-v1")
    assert (v1.noise, v1.noise_sigma) == ("swarm", 0.3)
    assert v1.replace(noise="ou").noise_sigma == 0.2  # OU's scale, not the swarm noise's
    assert v1.replace(noise="ou", noise_sigma=0.5).noise_sigma == 0.5  # given: kept
    assert TrainConfig(batch_size=1).batch_size == 1
    assert TrainConfig(clone_swarms=1).clone_swarms == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        v1.batch_size = 64
