"""Eq. 6's action term, added by the reward wrappers and by the baselines' returns: one function."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_flocking import baselines as bl
from sb3_flocking import AESFlockEnv, ActionMeanReward
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.actions import action_term
from sb3_flocking.envs.batch_rollout import run_paired
from sb3_flocking.vec_wrappers import VecActionMeanReward


class ShiftedBox(gym.Env):
    """An env whose action box does not start at 0: the term must subtract the low."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(np.float32([1.0, -2.0]), np.float32([3.0, 2.0]), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        return np.zeros(1, np.float32), 0.0, False, False, {}


def test_the_former_name_warns_and_is_the_same_function():
    from sb3_flocking import wrappers

    with pytest.warns(DeprecationWarning, match="wrappers.action_mean_term is deprecated.*"
                      "use sb3_flocking.envs.actions.action_term"):
        old = getattr(wrappers, "action_mean_term")  # the former name, on purpose
    assert old is action_term


def test_the_wrappers_normalise_by_the_box_low():
    env = ActionMeanReward(ShiftedBox(), weight=2.0)
    env.reset(seed=0)
    # (2 - 1) / 2 = 0.5 and (0 - -2) / 4 = 0.5: mean 0.5, times w_a = 2
    _, reward, *_, info = env.step(np.float32([2.0, 0.0]))
    assert reward == info["action_reward"] == pytest.approx(1.0)
    venv = VecActionMeanReward(DummyVecEnv([ShiftedBox] * 2), weight=2.0)
    venv.reset()
    _, rewards, _, infos = venv.step(np.float32([[2.0, 0.0], [3.0, 2.0]]))
    assert rewards.tolist() == pytest.approx([1.0, 2.0])
    assert [i["action_reward"] for i in infos] == pytest.approx([1.0, 2.0])


def test_a_schedules_return_adds_the_wrappers_term_of_each_phase():
    """Computed two ways: the baselines' eq. 6 return of an open-loop schedule, and the
    wrapped env stepped through it."""
    config = FlockConfig(n_robots=9)
    schedule = np.float32([[[2.0, 3.0, 0.07], [0.5, 1.0, 0.02]]]).astype(np.float64)
    r = run_paired(config, schedule, [6], 80)
    ret = bl.with_action_term(r, schedule, 1.5)
    env = ActionMeanReward(AESFlockEnv(n_robots=9), weight=1.5)
    env.reset(seed=6)
    total = sum(env.step(schedule[0, t // 40].astype(np.float32))[1] for t in range(80))
    assert ret[0] == pytest.approx(total, abs=1e-9)


def test_the_baselines_box_is_the_action_spaces():
    space = AESFlockEnv().action_space
    assert np.array_equal(bl.LOW, space.low) and np.array_equal(bl.HIGH, space.high)
    assert bl.HIGH.dtype == np.float64
