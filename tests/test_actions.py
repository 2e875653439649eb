"""The action modes and eq. 6's action term (sb3_flocking/envs/actions.py)."""

import numpy as np
import pytest

from sb3_flocking import AESFlockEnv
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.actions import (
    ACTION_HIGH,
    ACTION_MODES,
    COLLECTIVE,
    INDIVIDUAL,
    MID_GAINS,
    MODES,
    action_term,
    mode_of_size,
)
from sb3_flocking.envs.core import SwarmBatch


def test_the_modes_are_the_config_names():
    assert ACTION_MODES == ("collective", "individual")
    assert [MODES[name].name for name in ACTION_MODES] == list(ACTION_MODES)
    assert FlockConfig().actions is COLLECTIVE
    assert FlockConfig(action_mode="individual").actions is INDIVIDUAL
    assert FlockConfig(n_robots=9, action_mode="individual").action_size == 27


@pytest.mark.parametrize("mode", ["collective", "individual"])
def test_one_box_for_the_space_and_the_clipping(mode):
    """The env's float32 space and the core's float64 clipping box are the same box."""
    env = AESFlockEnv(n_robots=9, action_mode=mode)
    low, high = MODES[mode].box(9, np.float32)
    assert np.array_equal(env.action_space.low, low) and np.array_equal(env.action_space.high, high)
    assert env.action_space.shape == (MODES[mode].size(9),)
    core = SwarmBatch(FlockConfig(n_robots=9, action_mode=mode))
    assert core.action_high.dtype == np.float64
    assert np.array_equal(core.action_high, np.resize(ACTION_HIGH, core.action_high.shape))
    assert not core.action_low.any() and core.action_low.shape == core.action_high.shape


def test_a_shared_triple_tiled_per_robot_is_the_collective_episode():
    """Computed two ways: collective (k, beta, alpha) and the individual action that gives every
    robot the same triple follow the same trajectory to the bit."""
    g = np.float32([0.7, 2.1, 0.05])
    a = COLLECTIVE.action(g, 9)
    b = INDIVIDUAL.action(g, 9)
    assert a.shape == (3,) and b.shape == (27,) and b.dtype == np.float32
    envs = [AESFlockEnv(n_robots=9, action_mode=m) for m in ACTION_MODES]
    for env in envs:
        env.reset(seed=4)
    for _ in range(30):
        oa, ra, *_ = envs[0].step(a)
        ob, rb, *_ = envs[1].step(b)
    assert np.array_equal(oa, ob) and ra == rb
    assert np.array_equal(envs[0].positions, envs[1].positions)


def test_a_batch_of_triples_tiles_per_row():
    g = np.array([[1.0, 2.0, 0.01], [0.5, 0.0, 0.07]])
    tiled = INDIVIDUAL.action(g, 4)
    assert tiled.shape == (2, 12)
    assert np.array_equal(tiled.reshape(2, 4, 3), np.broadcast_to(g[:, None, :], (2, 4, 3)))


@pytest.mark.parametrize("mode", [COLLECTIVE, INDIVIDUAL])
def test_robot_gains_give_each_robot_its_triple(mode):
    rng = np.random.default_rng(0)
    triples = rng.uniform(0, 1, (3, 4, 3))  # 3 swarms of 4 robots
    actions = triples.reshape(3, 12) if mode.per_robot else triples[:, 0, :]
    k, beta, alpha = mode.robot_gains(actions, 4)
    want = triples if mode.per_robot else np.broadcast_to(triples[:, :1, :], (3, 4, 3))
    assert np.array_equal(np.stack([k, beta, alpha], axis=1), want.reshape(12, 3))


def test_one_swarms_shared_gains_broadcast_without_copies():
    action = np.array([[1.0, 1.5, 0.035]])
    k, beta, alpha = COLLECTIVE.robot_gains(action, 25)
    assert k.shape == (1,) and np.shares_memory(k, action)


def test_mode_of_size():
    assert mode_of_size(3, 25) is COLLECTIVE
    assert mode_of_size(75, 25) is INDIVIDUAL
    assert mode_of_size(4, 25) is None


def test_a_wrong_action_shape_names_the_mode_and_order():
    env = AESFlockEnv(n_robots=4, action_mode="individual")
    env.reset(seed=0)
    with pytest.raises(ValueError) as e:
        env.step(np.zeros(3, np.float32))
    assert str(e.value) == (
        "action must have shape (12,) (individual mode, order (k, beta, alpha) per robot), "
        "got shape (3,)"
    )


def test_the_action_term_normalises_by_a_general_box():
    low, high = np.array([1.0, -1.0]), np.array([3.0, 3.0])
    # (2 - 1) / 2 = 0.5 and (2 - -1) / 4 = 0.75 -> mean 0.625; outside the box it is clipped
    # first (a box whose lows cancel, sum(low / (high - low)) = 0, would not tell a - low
    # from a + low)
    assert action_term([2.0, 2.0], low, high, 2.0) == pytest.approx(1.25)
    assert action_term([[0.0, -9.0], [9.0, 9.0]], low, high, 1.0).tolist() == [0.0, 1.0]
    # with the paper's box (low 0) it is weight * mean(a / high)
    mid = action_term(MID_GAINS, np.zeros(3), np.asarray(ACTION_HIGH), 3.0)
    assert mid == pytest.approx(1.5)


def test_the_action_modes_cannot_be_changed_in_place():
    """COLLECTIVE and INDIVIDUAL are shared by every env: a mode edited in place would change
    them all."""
    with pytest.raises(AttributeError):
        COLLECTIVE.per_robot = True  # type: ignore[misc]
