"""The sweep's score to the number: its formula, its edges, and the reference return it
measures (the env's reward under the reference weights, without the action term) for the
mid-box baseline and for a model, each checked against an episode stepped by hand."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sb3_flocking import AESFlockEnv, paper_ddpg
from sb3_flocking.envs.actions import MID_GAINS
from sb3_flocking.envs.episodes import EpisodeResult
from sb3_flocking.sweep.scoring import (
    REFERENCE_REWARD_WEIGHTS,
    baseline_score,
    flock_score,
    score_model,
)
from sb3_flocking.sweep_settings import SweepSettings
from sb3_flocking.train_config import TrainConfig


def ep(ttf: float = -1, ret: float = -10.0) -> EpisodeResult:
    return EpisodeResult(seed=0, episode_return=ret, length=100, final_global_force=0.1,
                         final_alignment=0.5, final_polarisation=0.5, time_to_flock=ttf)


def test_the_score_is_f_plus_s_over_e_plus_1_plus_q_over_e_e_plus_1_t():
    s = flock_score([ep(20, -4.0), ep(40, -6.0), ep(-1, -8.0), ep(-1, -2.0)], 100)
    f, speed, q = 0.5, 1 - 30 / 100, 0.5 + math.atan(-5.0 / 100) / math.pi
    assert s.value == pytest.approx(f + speed / 5 + q / (4 * 5 * 100), rel=1e-15)
    on_v1 = flock_score([ep(200, -4.0)], 100, time_per_step=10.0)
    assert on_v1.value == pytest.approx(1 + (1 - 200 / 1000) / 2
                                        + (0.5 + math.atan(-0.04) / math.pi) / 200, rel=1e-15)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.value = 2.0


def test_one_episode_of_one_step_is_scored_and_a_return_that_is_not_finite_adds_nothing():
    one = flock_score([ep(0, 0.0)], 1)
    assert one.value == pytest.approx(1 + 1 / 2 + 0.5 / 2) and one.episodes == 1
    for ret in (-math.inf, math.nan):
        assert flock_score([ep(-1, ret)], 100).value == 0.0
    with pytest.raises(ValueError, match="at least one episode of at least one step"):
        flock_score([ep(0)], 0)


def _by_hand(config, act, seeds, steps) -> float:
    """The mean return of ``steps`` env steps from each seed: the env's reward alone."""
    env = AESFlockEnv(dataclasses.replace(config, reward_weights=REFERENCE_REWARD_WEIGHTS))
    total = 0.0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        for _ in range(steps):
            obs, r, *_ = env.step(act(obs))
            total += float(r)
    return total / len(seeds)


def test_the_baseline_and_a_model_score_the_envs_reward_without_the_action_term():
    """The sweep trains with w_a > 0 on v0 (and searches it): the reference return leaves
    the action term out, for the baseline and for a trial's model alike."""
    settings = SweepSettings(train=TrainConfig.for_env("AESFlock-v0", action_weight=3.0),
                             eval_episodes=2, eval_episode_steps=5)
    seeds = range(settings.eval_seed, settings.eval_seed + 2)
    mid = np.asarray(MID_GAINS, np.float32)
    expected = _by_hand(settings.train.env, lambda obs: mid, seeds, 5)
    assert baseline_score(settings).reference_return == pytest.approx(expected, rel=1e-6)
    model = paper_ddpg("AESFlock-v0", n_envs=1, learning_starts=10, buffer_size=100)
    expected = _by_hand(model.get_env().get_attr("config")[0],
                        lambda obs: model.predict(obs, deterministic=True)[0], seeds, 5)
    assert score_model(model, 2, settings).reference_return == pytest.approx(expected, rel=1e-6)
