"""The one place where training settings follow the reward (sb3_flocking.recipes): which
configs imitate by default, and what a given imitation law or a refusal of it does."""

from __future__ import annotations

import dataclasses

import pytest

from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.registry import env_kwargs
from sb3_flocking.recipes import FLOCKING_RECIPE, imitates_by_default, with_recipe

V1 = FlockConfig.from_dict(env_kwargs("AESFlock-v1"))
V1_ROBOTS = FlockConfig.from_dict(env_kwargs("AESFlockIndividual-v1"))


def test_only_the_relative_grid_of_the_laws_lattice_imitates_by_default():
    assert (V1.observation, V1.neighbours) == ("relative", "triangular")
    assert imitates_by_default(V1) and imitates_by_default(V1_ROBOTS)
    assert not imitates_by_default(V1.replace(observation="order"))
    assert not imitates_by_default(V1.replace(neighbours="lattice4"))
    assert not imitates_by_default(V1.replace(observation="order", neighbours="lattice4"))
    assert with_recipe(V1.replace(observation="order"), {})["imitation"] is False
    assert with_recipe(V1, {})["imitation"] is True


def test_a_law_given_is_imitated_and_a_refusal_alone_is_no_error():
    law = "results/v1/local_law.json"
    got = with_recipe(V1.replace(observation="order"), {"imitation_law": law})
    assert got["imitation"] is True  # given, though that config would not by default
    off = with_recipe(V1_ROBOTS, {"imitation": False})
    assert off["imitation"] is False and off["fold_repair"] is False  # the repair follows
    with pytest.raises(ValueError, match="imitation_law is given .* but imitation is false"):
        with_recipe(V1, {"imitation": False, "imitation_law": law})
    # the repair only on gains per robot
    assert with_recipe(V1_ROBOTS, {})["fold_repair"] is True
    assert with_recipe(V1, {})["fold_repair"] is False


def test_a_recipe_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        FLOCKING_RECIPE.n_envs = 1


def test_a_robot_head_only_where_the_actor_can_have_one_unless_given():
    assert with_recipe(V1_ROBOTS, {})["robot_head"] == FLOCKING_RECIPE.robot_head == 64
    assert with_recipe(V1, {})["robot_head"] == 0  # shared gains: no head
    assert with_recipe(V1_ROBOTS.replace(observation="order"), {})["robot_head"] == 0
    # given: kept as given
    assert with_recipe(V1, {"robot_head": 32})["robot_head"] == 32
    assert with_recipe(V1_ROBOTS, {"robot_head": 0})["robot_head"] == 0
