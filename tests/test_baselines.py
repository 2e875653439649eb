"""Constant-gain baselines: budgets are honoured and results are reproducible."""

import numpy as np
import pytest

from sb3_flocking import baselines as bl
from sb3_flocking import AESFlockEnv, ActionMeanReward
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.batch_rollout import run_paired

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
    assert (res.env_steps, res.episodes, res.history) == (0, 0, [])
    assert res.gains.tolist() == [1.0, 1.5, 0.035]


def test_a_search_scores_by_the_reward_its_recipe_trains_with():
    """On v1 (reward="flocking") DDPG trains with w_a = 0: a search there ranks its
    candidates by that return, not by the paper's w_a = 1, which pays the top of the box."""
    flocking = FlockConfig(n_robots=9, reward="flocking")
    gains = np.array([[2.0, 3.0, 0.07], [1.0, 1.5, 0.035]])
    for config, weight in ((CFG, 1.0), (flocking, 0.0)):
        assert bl.search_weight(config, None) == weight
        default, _ = bl.evaluate_gains(config, gains, [5], episode_steps=20)
        given, _ = bl.evaluate_gains(config, gains, [5], action_weight=weight, episode_steps=20)
        assert np.array_equal(default, given)
    assert bl.search_weight(flocking, 2.5) == 2.5
    assert np.array_equal(bl.cma_es(flocking, 8, episode_steps=20, popsize=4).gains,
                          bl.cma_es(flocking, 8, action_weight=0.0, episode_steps=20,
                                    popsize=4).gains)


def test_the_searches_name_a_bad_argument():
    pytest.importorskip("cma")
    for call, said in (
            (lambda: bl.random_search(CFG, 4, batch=0), "batch must be an int >= 1, got 0"),
            (lambda: bl.random_search(CFG, 4, action_weight=float("nan")),
             "action_weight must be a finite number"),
            (lambda: bl.cma_es(CFG, 4, popsize=0), "popsize must be an int >= 2, got 0"),
            (lambda: bl.cma_es(CFG, 4, sigma0=float("nan")), "sigma0 must be a finite number"),
            (lambda: bl.constant("x", (1.0, 1.0)), r"gains must be three finite numbers"),
            (lambda: bl.constant("x", (float("nan"), 1.0, 1.0)), "gains must be three finite"),
            # A schedule of more phases than steps: some would never be played.
            (lambda: run_paired(CFG, np.zeros((1, 5, 3)), [0], 2),
             r"gains: a schedule of 5 phases needs episode_steps >= 5, got 2")):
        with pytest.raises(ValueError, match=said):
            call()


def test_a_cma_es_search_without_cma_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the `results` extra a search said only "No module named 'cma'"."""
    import sys

    from sb3_flocking.extras import import_extra

    monkeypatch.setitem(sys.modules, "cma", None)  # as if it were not installed
    with pytest.raises(ModuleNotFoundError, match=r"CMA-ES searches need cma, which this "
                       r"Python environment lacks: pip install 'sb3-flocking\[results\]'"):
        import_extra("cma", "results", "CMA-ES searches")
    with pytest.raises(ModuleNotFoundError, match=r"sb3-flocking\[results\]"):
        bl.cma_es(FlockConfig(n_robots=4), budget_episodes=8, seed=0, episode_steps=2)
