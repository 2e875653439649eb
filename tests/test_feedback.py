"""FeedbackLaw: closed-loop gains of the swarm's order, in the batched core and in the env."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sb3_flocking import AESFlockEnv
from sb3_flocking.envs import ACTION_HIGH, FlockConfig
from sb3_flocking.feedback import (
    FEATURES,
    UNFLOCKED_COST,
    FeedbackLaw,
    search_feedback_law,
    time_to_flock_cost,
)
from sb3_flocking.physics import order_features

#: A law that flocks some swarms fast: k on when the sheet stretches, beta high while unaligned.
LAW = FeedbackLaw(((-7.3, -0.5, 7.2, 0.9), (1.2, -3.8, 0.7, 1.2), (2.2, -2.7, 2.2, 7.3)))


def test_the_gains_are_the_sigmoid_of_the_features_inside_the_box() -> None:
    f = order_features(np.array([0.5]), np.array([0.5]), np.array([0.2]))
    assert f.tolist() == [[1.0, 0.5, 4.0, 0.2]]  # strain / 0.05, capped at 4
    g = LAW.gains(np.array([0.0, 1.0]), np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    assert g.shape == (2, 3) and (g > 0).all() and (g < np.asarray(ACTION_HIGH)).all()
    z = np.asarray(LAW.weights)[0] @ [1.0, 0.0, 0.0, 0.0]
    assert g[0, 0] == pytest.approx(ACTION_HIGH[0] / (1 + np.exp(-z)))
    # W = 0 is the middle of the box.
    zero = FeedbackLaw(((0.0,) * 4,) * 3)
    assert zero.gains(np.zeros(1), np.zeros(1), np.zeros(1)).tolist() == [
        [h / 2 for h in ACTION_HIGH]]


def test_the_batched_rollout_is_the_env_stepped_with_act() -> None:
    config = FlockConfig(n_robots=25, reward="flocking")
    seeds = [3, 11]
    res = LAW.rollout(config, seeds, 300)
    for b, seed in enumerate(seeds):
        env = AESFlockEnv(**config.to_dict())
        _, info = env.reset(seed=seed)
        total = 0.0
        for _ in range(300):
            _, r, term, _, info = env.step(LAW.act(info))
            total += r
        assert info["time_to_flock"] == res.time_to_flock[b]
        assert info["polarisation"] == pytest.approx(res.final_polarisation[b], rel=1e-6)
        assert total == pytest.approx(res.episode_return[b], rel=1e-5)


def test_save_load_and_bad_weights(tmp_path) -> None:
    law = FeedbackLaw(LAW.weights, env=FlockConfig())
    assert FeedbackLaw.load(law.save(tmp_path / "law.json")) == law
    loaded = FeedbackLaw.load(tmp_path / "law.json")
    assert loaded.env == FlockConfig() and isinstance(loaded.env, FlockConfig)  # typed, not a dict
    assert json.loads((tmp_path / "law.json").read_text())["env"] == FlockConfig().to_dict()
    assert FeedbackLaw(LAW.weights, env=FlockConfig().to_dict()).env == FlockConfig()  # a file's record is read
    with pytest.raises(ValueError, match=r"env must be a FlockConfig \(or its to_dict\(\)\) or "
                       r"None, got str"):
        FeedbackLaw(LAW.weights, env="AESFlock-v1")
    with pytest.raises(ValueError, match=r"weights must be 3 rows of 4 finite numbers"):
        FeedbackLaw(((1.0, 2.0),) * 3)
    with pytest.raises(ValueError, match="a law of features"):
        FeedbackLaw.from_dict({"features": ["bias"], "weights": LAW.weights})


def test_the_cost_counts_an_unflocked_episode_as_more_than_an_episode() -> None:
    res = LAW.rollout(FlockConfig(), [0, 1], 50)
    assert not res.flocked.any()  # 50 steps are too few to flock
    assert time_to_flock_cost(res, 50) == UNFLOCKED_COST * 50


def test_the_search_is_seeded_and_keeps_its_best() -> None:
    pytest.importorskip("cma")
    config = FlockConfig(n_robots=25, reward="flocking")
    said: list[str] = []
    runs = [search_feedback_law(config, [0, 1], generations=2, popsize=4, seed=5,
                                episode_steps=40, log=log) for log in (said.append, None)]
    assert runs[0].law == runs[1].law and runs[0].costs == runs[1].costs
    assert [line.split(":")[0] for line in said] == ["generation 1/2", "generation 2/2"]
    assert said[-1].endswith(f"so far {runs[0].best[1]:.1f}")
    assert runs[0].episodes == 2 * 4 * 2 and len(runs[0].costs) == 2
    assert runs[0].best[1] == min(runs[0].costs)
    assert len(FEATURES) == 4 and runs[0].law.env == config


def test_in_the_individual_mode_the_law_gives_every_robot_its_gains() -> None:
    config = FlockConfig(n_robots=25, reward="flocking")
    res = LAW.rollout(config, [4], 200)
    env = AESFlockEnv(**{**config.to_dict(), "action_mode": "individual"})
    _, info = env.reset(seed=4)
    for _ in range(200):
        _, _, _, _, info = env.step(np.tile(LAW.act(info), 25))
    assert info["polarisation"] == res.final_polarisation[0]
    assert info["mean_strain"] == res.final_mean_strain[0]


def test_a_law_is_its_weights_whatever_env_it_was_searched_on() -> None:
    w = np.zeros((3, len(FEATURES)))
    assert FeedbackLaw(w, env=FlockConfig(n_robots=100)) == FeedbackLaw(w)
    assert FeedbackLaw(w) != FeedbackLaw(w + 1.0)
