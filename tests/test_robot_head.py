"""RobotHeadActor: the individual mode's actor whose robots share one head."""

from __future__ import annotations

import dataclasses
import numpy as np
import pytest
import torch as th

from sb3_flocking import AESFlockEnv, FlockConfig, paper_ddpg
from sb3_flocking.ddpg import build_model
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.policies import RobotHeadActor, SaturationPenalty
from sb3_flocking.recipes import FLOCKING_RECIPE, has_robot_head
from sb3_flocking.runfiles import save_small_model
from sb3_flocking.train_config import TrainConfig

th.set_num_threads(1)


def _model(n: int = 25, head: int = 16, **kw):
    env = AESFlockEnv(config=FlockConfig(n_robots=n, action_mode="individual",
                                         reward="flocking"))
    return paper_ddpg(env, seed=0, buffer_size=64, learning_starts=8, robot_head=head, **kw)


def _obs(actor: RobotHeadActor, n: int, seed: int = 0) -> th.Tensor:
    side = int(n**0.5)
    g = th.Generator().manual_seed(seed)
    return th.rand(2, 3, side, side, generator=g) * 2 - 1


def test_structure_and_shared_parameters() -> None:
    small, large = _model(25).actor, _model(100).actor
    assert isinstance(small, RobotHeadActor) and isinstance(large, RobotHeadActor)
    # The per-robot head and the collective layer are the same size for 25 and 100 robots:
    # one set of weights that every robot uses.
    for name in ("robot", "collective"):
        assert ([p.shape for p in getattr(small, name).parameters()]
                == [p.shape for p in getattr(large, name).parameters()])
    assert small.robot[0].in_features == 200 + 3 and small.robot[0].out_features == 16
    assert isinstance(small.squash[0], SaturationPenalty) and isinstance(small.squash[-1], th.nn.Tanh)
    # Both last layers at the paper's +-3e-3.
    for layer in (small.collective, small.robot[-1]):
        assert layer.weight.abs().max() <= 3e-3 and layer.bias.abs().max() <= 3e-3
    assert small(_obs(small, 25)).shape == (2, 75)


def test_robot_i_gains_are_the_shared_head_of_its_own_cell() -> None:
    actor = _model(25).actor
    obs = _obs(actor, 25)
    with th.no_grad():
        out = actor(obs)
        h = actor.mu(actor.features_extractor(obs))
        for i in (0, 7, 24):
            cell = obs[:, :, i // 5, i % 5]
            pre = actor.collective(h) + actor.robot(th.cat([h, cell], dim=1))
            assert th.allclose(out[:, 3 * i:3 * i + 3], th.tanh(pre), atol=1e-6)


def test_untrained_robots_get_nearly_one_triple_and_zeroed_head_gives_exactly_one() -> None:
    actor = _model(25).actor
    obs = _obs(actor, 25)
    with th.no_grad():
        gains = actor(obs).reshape(2, 25, 3)
        assert (gains.std(dim=1) < 1e-2).all()
        actor.robot[-1].weight.zero_()
        actor.robot[-1].bias.zero_()
        gains = actor(obs).reshape(2, 25, 3)
        assert th.equal(gains, gains[:, :1].expand_as(gains))


def test_a_robot_whose_cell_changes_changes_most() -> None:
    actor = _model(25, head=32).actor
    with th.no_grad():  # a head large enough that the per-robot part is visible
        actor.robot[-1].weight.mul_(100.0)
    obs = _obs(actor, 25)
    moved = obs.clone()
    moved[:, :, 2, 3] += 0.5  # robot 13's cell
    with th.no_grad():
        delta = (actor(moved) - actor(obs)).abs().reshape(2, 25, 3).sum(dim=2)
    assert (delta.argmax(dim=1) == 13).all()


def test_learns_saves_and_loads_the_same_actor(tmp_path) -> None:
    model = _model(25)
    model.learn(40)
    path = save_small_model(model, tmp_path / "m.zip")
    loaded = load_flock_model(path)
    assert isinstance(loaded.actor, RobotHeadActor)
    assert loaded.policy.robot_head == 16
    obs = np.asarray(model.env.reset())
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0],
                               model.predict(obs, deterministic=True)[0], rtol=1e-6)


@pytest.mark.parametrize("mode,observation", [("collective", "relative"),
                                              ("individual", "order")])
def test_robot_head_needs_the_individual_mode_on_a_grid(mode: str, observation: str) -> None:
    config = FlockConfig(action_mode=mode, observation=observation, reward="flocking")
    assert not has_robot_head(config)
    with pytest.raises(ValueError, match="robot_head must be 0 for action_mode"):
        TrainConfig(env=config, robot_head=8)
    with pytest.raises(ValueError, match="robot_head needs the individual mode's actions"):
        paper_ddpg(AESFlockEnv(config=config), buffer_size=64, robot_head=8)
    with pytest.raises(ValueError, match="robot_head must be an int >= 0"):
        TrainConfig(env=FlockConfig(action_mode="individual"), robot_head=-1)


def test_the_recipe_gives_the_head_only_where_there_is_one() -> None:
    individual = TrainConfig.for_env("AESFlockIndividual-v1")
    assert individual.robot_head == FLOCKING_RECIPE.robot_head
    assert TrainConfig.for_env("AESFlock-v1").robot_head == 0
    assert TrainConfig.for_env("AESFlockIndividual-v0").robot_head == 0  # the paper's
    assert TrainConfig.for_env("AESFlockIndividual-v1", observation="order").robot_head == 0
    # Changing the mode brings the recipe's head back, or takes it away.
    assert TrainConfig.for_env("AESFlock-v1").replace(
        action_mode="individual").robot_head == FLOCKING_RECIPE.robot_head
    assert individual.replace(action_mode="collective").robot_head == 0
    # A mode given again unchanged keeps the user's head, and the robots' noise.
    own = individual.replace(robot_head=32, noise_robot_sigma=0.2)
    again = own.replace(action_mode="individual", observation="relative")
    assert (again.robot_head, again.noise_robot_sigma) == (32, 0.2)
    # What changes is read from the env the call makes, an env given with it included.
    order = dataclasses.replace(own.env, observation="order")
    assert own.replace(env=order, action_mode="individual").robot_head == 0  # no head there
    collective = dataclasses.replace(own.env, action_mode="collective")
    moved = own.replace(env=collective, observation="relative")
    assert (moved.robot_head, moved.noise_robot_sigma) == (0, 0.0)
    assert own.replace(env=collective).robot_head == 0
    # A config.json from before the field: the paper's flat actor.
    d = individual.to_dict()
    del d["robot_head"]
    assert TrainConfig.from_dict(d).robot_head == 0
    # The one-liner and the config build the same actor.
    tiny = dict(buffer_size=64, learning_starts=8, imitation=False)  # the head alone
    a = paper_ddpg("AESFlockIndividual-v1", **tiny).policy.robot_head
    b = build_model(individual.replace(**tiny)).policy.robot_head
    assert a == b == FLOCKING_RECIPE.robot_head
