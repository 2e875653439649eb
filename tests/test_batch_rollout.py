"""The batched constant-gain rollout reproduces single-env episodes."""

import numpy as np
import pytest

from sb3_flocking import AESFlockEnv
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.batch_rollout import run_constant_gains


def test_rows_equal_single_env_episodes():
    gains = np.array([[1.0, 1.5, 0.035], [2.0, 0.5, 0.07]], np.float32)  # as the env sees them
    seeds = [3, 11]
    r = run_constant_gains(FlockConfig(n_robots=16, d_r=0.01), gains, seeds, episode_steps=120)
    for g, s in np.ndindex(2, 2):
        env = AESFlockEnv(n_robots=16, d_r=0.01)
        env.reset(seed=seeds[s])
        total = 0.0
        for _ in range(120):
            _, rew, _, _, info = env.step(gains[g].astype(np.float32))
            total += rew
        assert r.episode_return[g, s] == pytest.approx(total, abs=1e-9)
        assert r.final_polarisation[g, s] == pytest.approx(info["polarisation"], abs=1e-12)
        assert r.time_to_flock[g, s] == info["time_to_flock"]


def test_diverged_swarms_stop_counting():
    r = run_constant_gains(FlockConfig(n_robots=9, dt=80.0), np.array([[2.0, 0.0, 0.07]]), [0], 200)
    assert r.diverged[0, 0] and r.length[0, 0] < 200 and np.isfinite(r.episode_return).all()


def test_bad_gains_shape():
    with pytest.raises(ValueError, match=r"gains must have shape \(G, 3\)"):
        run_constant_gains(FlockConfig(), np.zeros((2, 4)), [0])


def test_a_rollouts_former_steps_is_its_length_with_a_warning() -> None:
    """Issue 20: ``RolloutResult.steps`` was ``EpisodeResult.length`` under another name."""
    r = run_constant_gains(FlockConfig(), np.array([[1.0, 1.5, 0.035]]), [0], 3)
    assert r.length.tolist() == [[3]]
    with pytest.warns(DeprecationWarning, match="RolloutResult.steps is deprecated.*use "
                                                "RolloutResult.length"):
        assert r.steps is r.length
