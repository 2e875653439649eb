"""The baseline searches do what their docstrings say, step by step: uniform draws or CMA-ES
from the box's centre, each candidate scored on one episode of its own search seed, the best
ever kept; and the search seeds' range is refused exactly where it would reach the held-out
ones. Each search here is replayed by hand from its documented parts (numpy's generator, cma,
the batched core), so a changed default, seed, bound or sign shows."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_flocking import baselines as bl
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.batch_rollout import run_paired

CFG = FlockConfig(n_robots=9)  # the paper's reward: the searches score with w_a = 1
STEPS = 6


def _scored(gains: np.ndarray, seeds: list[int], steps: int = STEPS) -> tuple[np.ndarray, int]:
    """Each candidate's eq. 6 return on its seed, and the env steps spent."""
    r = run_paired(CFG, gains, seeds, steps)
    return bl.with_action_term(r, gains, 1.0), int(r.length.sum())


def test_the_search_seeds_stop_just_before_the_held_out_ones():
    bl.check_search_seeds(9, 100_000)  # its last seed is 999,999
    bl.check_search_seeds(0, 1)
    with pytest.raises(ValueError, match=r"seed must be at most 9 with budget_episodes=1: .* "
                                         r"\(got seed=10, last search seed 1,000,000\)"):
        bl.check_search_seeds(10, 1)
    with pytest.raises(ValueError, match=r"seed must be at most 9 with budget_episodes=100,000"):
        bl.check_search_seeds(10, 100_000)
    with pytest.raises(ValueError, match="budget_episodes must be an int >= 1, got 0"):
        bl.check_search_seeds(0, 0)


def test_random_search_is_uniform_draws_each_on_its_own_search_seed():
    res = bl.random_search(CFG, budget_episodes=12, seed=2, episode_steps=STEPS, batch=5)
    rng = np.random.default_rng(2)
    best, gains, history, done, steps = -np.inf, None, [], 0, 0
    for size in (5, 5, 2):  # the last batch is what the budget leaves
        g = rng.uniform(0.0, 1.0, size=(size, 3)) * bl.HIGH
        ret, spent = _scored(g, [200_000 + done + i for i in range(size)])  # seed 2's block
        done, steps = done + size, steps + spent
        if ret.max() > best:
            best, gains = float(ret.max()), g[int(ret.argmax())]
        history.append((done, best))
    assert np.array_equal(res.gains, gains)
    assert res.history == history
    assert (res.episodes, res.env_steps) == (12, steps) and steps > 0


def test_random_search_draws_fifty_at_a_time_from_seed_0_by_default():
    res = bl.random_search(CFG, budget_episodes=120, episode_steps=1)
    assert [done for done, _ in res.history] == [50, 100, 120]
    seeded = bl.random_search(CFG, budget_episodes=120, seed=0, episode_steps=1)
    assert np.array_equal(res.gains, seeded.gains)


def _cma_replayed(phases: int, budget: int, seed: int, popsize: int, steps: int = STEPS):
    """CMA-ES as the docstrings say: from the centre of [0, 1]^(3 phases) with step size 0.3,
    cma's seed ``seed + 1``, a truncated last generation scored but not told."""
    cma = pytest.importorskip("cma")
    es = cma.CMAEvolutionStrategy([0.5] * (3 * phases), 0.3,
                                  {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9,
                                   "popsize": popsize})
    best, gains, history, done = -np.inf, None, [], 0
    while done < budget:
        xs = es.ask()[: budget - done]
        g = np.clip(np.asarray(xs), 0.0, 1.0).reshape(len(xs), phases, 3) * bl.HIGH
        ret, _ = _scored(g, [100_000 * seed + done + i for i in range(len(xs))], steps)
        done += len(xs)
        if len(xs) == popsize:
            es.tell(xs, list(-ret))
        if ret.max() > best:
            best, gains = float(ret.max()), g[int(ret.argmax())]
        history.append((done, best))
    return gains, history


def test_cma_es_starts_at_the_centre_and_maximises_the_return(capsys):
    res = bl.cma_es(CFG, budget_episodes=10, seed=1, episode_steps=STEPS, popsize=4)
    gains, history = _cma_replayed(1, 10, 1, 4)
    assert res.gains.shape == (3,) and np.array_equal(res.gains, gains[0])
    assert res.history == history and [d for d, _ in history] == [4, 8, 10]
    assert capsys.readouterr().out == ""  # cma says nothing


def test_cma_es_schedule_defaults_to_four_phases_and_seed_0():
    res = bl.cma_es_schedule(CFG, budget_episodes=6, episode_steps=8, popsize=3)
    gains, history = _cma_replayed(4, 6, 0, 3, steps=8)
    assert res.gains.shape == (4, 3) and np.array_equal(res.gains, gains)
    assert res.history == history
    again = bl.cma_es(CFG, budget_episodes=3, episode_steps=2, popsize=3)
    assert np.array_equal(again.gains, bl.cma_es(CFG, budget_episodes=3, seed=0,
                                                 episode_steps=2, popsize=3).gains)


def test_a_schedule_has_from_one_phase_to_one_a_step():
    pytest.importorskip("cma")
    for phases in (1, 3):
        res = bl.cma_es_schedule(CFG, budget_episodes=2, phases=phases, episode_steps=3,
                                 popsize=2)
        assert res.gains.shape == (phases, 3)
    with pytest.raises(ValueError, match=r"phases must be an int in \[1, episode_steps=3\], "
                                         r"got 4"):
        bl.cma_es_schedule(CFG, budget_episodes=2, phases=4, episode_steps=3)
    with pytest.raises(ValueError, match="sigma0 must be > 0, got 0.0"):
        bl.cma_es(CFG, budget_episodes=2, sigma0=0.0)


def test_the_returns_of_several_triples_on_several_seeds_are_each_pairs():
    gains = np.array([[1.0, 1.5, 0.035], [2.0, 0.5, 0.01]])
    seeds = [3, 4, 5]
    ret, _ = bl.evaluate_gains(CFG, gains, seeds, episode_steps=STEPS)
    assert ret.shape == (2, 3)
    for i in range(2):
        for j, seed in enumerate(seeds):
            one, _ = bl.evaluate_gains(CFG, gains[i:i + 1], [seed], episode_steps=STEPS)
            assert ret[i, j] == pytest.approx(one[0, 0], rel=1e-12)
