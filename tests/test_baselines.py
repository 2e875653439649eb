"""Constant-gain baselines: budgets are honoured and results are reproducible."""

import numpy as np
import pytest

from sb3_flocking import baselines as bl
from sb3_flocking import AESFlockEnv, ActionMeanReward
from sb3_flocking.envs import FlockConfig

CFG = FlockConfig(n_robots=9)


@pytest.mark.parametrize("search", [bl.cma_es, bl.random_search])
def test_budget_is_respected_and_counted(search):
    res = search(CFG, budget_episodes=12, seed=3, episode_steps=40)
    assert res.episodes == 12 and res.env_steps <= 12 * 40
    assert np.all((res.gains >= 0) & (res.gains <= bl.HIGH))
    again = search(CFG, budget_episodes=12, seed=3, episode_steps=40)
    assert np.array_equal(res.gains, again.gains)
    best = [b for _, b in res.history]
    assert best == sorted(best)  # best-so-far never drops


@pytest.mark.parametrize("search", [bl.cma_es, bl.random_search, bl.cma_es_schedule])
def test_a_search_never_runs_on_the_held_out_seeds(search):
    # Seeds 100,000 * seed + k: from seed 10 on they were the held-out 1,000,000 on.
    with pytest.raises(ValueError, match=r"seed must be at most 9 with budget_episodes=12: the "
                       r"search's seeds would reach the held-out ones from 1,000,000"):
        search(CFG, budget_episodes=12, seed=10, episode_steps=40)
    with pytest.raises(ValueError, match="budget_episodes must be at most 100,000"):
        search(CFG, budget_episodes=100_001, seed=0, episode_steps=40)


def test_returns_include_the_action_term_like_the_wrapper():
    gains = np.array([[1.0, 1.5, 0.035]], np.float32).astype(np.float64)
    ret, _ = bl.evaluate_gains(CFG, gains, [5], action_weight=2.0, episode_steps=30)
    env = ActionMeanReward(AESFlockEnv(n_robots=9), weight=2.0)
    env.reset(seed=5)
    total = sum(env.step(gains[0].astype(np.float32))[1] for _ in range(30))
    assert ret[0, 0] == pytest.approx(total, abs=1e-9)


def test_constant_spends_nothing():
    res = bl.constant("middle", (1.0, 1.5, 0.035))
    assert res.env_steps == 0 and res.gains.tolist() == [1.0, 1.5, 0.035]
