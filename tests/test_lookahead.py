"""The lookahead controller of examples/v1_lookahead.py: it plays the candidate whose branches
score best, on the noise draws that every candidate shares."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.seeding import np_random

from sb3_flocking import FlockConfig
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.registry import ENV_KWARGS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lookahead():
    spec = importlib.util.spec_from_file_location("v1_lookahead", ROOT / "examples" / "v1_lookahead.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["v1_lookahead"] = module
    spec.loader.exec_module(module)
    return module


def _swarms(seeds):
    config = FlockConfig(**{**ENV_KWARGS["AESFlock-v1"], "n_robots": 16})
    real = SwarmBatch(config, n_swarms=len(seeds), track_shape=True)
    for b, s in enumerate(seeds):
        real.reset_swarm(b, np_random(s)[0])
    return real


def test_it_plays_the_candidate_with_the_best_branches(lookahead) -> None:
    seeds = [3, 4]
    real = _swarms(seeds)
    candidates = np.array([[2.0, 3.0, 0.0], [2.0, 3.0, 0.07], [0.0, 0.0, 0.0]])
    base = np.array([2.0, 3.0, 0.028])
    chosen = lookahead.lookahead_gains(real, np.arange(2), 0, seeds, candidates, base,
                                       hold=2, horizon=5, samples=2)
    # The same branches by hand, one candidate at a time.
    for i, s in enumerate(seeds):
        scores = []
        for c in candidates:
            branch = SwarmBatch(real.config, n_swarms=2, track_shape=True)
            z, h = real.z.reshape(2, -1)[i], real.headings.reshape(2, -1)[i]
            branch.load_states(np.tile(z, 2), np.tile(h, 2))
            rngs = [np.random.default_rng((s, 0, m, 7)) for m in range(2)]
            total = np.zeros(2)
            for d in range(5):
                g = np.tile(c if d < 2 else base, (2, 1))
                total += branch.step(branch.robot_gains(g), rngs).reward
            scores.append(total.mean())
        assert np.array_equal(chosen[i], candidates[int(np.argmax(scores))])
    # Springs and turning off never order a random sheet: never the choice.
    assert not (chosen == 0.0).all(axis=1).any()


def test_a_run_is_reproducible_and_holds_its_choices(lookahead) -> None:
    config = FlockConfig(**{**ENV_KWARGS["AESFlock-v1"], "n_robots": 16})
    candidates = np.array([[2.0, 3.0, 0.014], [2.0, 3.0, 0.056]])
    base = np.array([2.0, 3.0, 0.028])
    runs = [lookahead.run(config, [5, 6], 6, candidates, base, 2, 3, 2, (0, 4)) for _ in range(2)]
    assert runs[0] == runs[1]
    gains = np.array(runs[0]["gains"])
    assert np.array_equal(gains[:, 0], gains[:, 1]) and np.array_equal(gains[:, 2], gains[:, 3])
    assert (gains[:, 4:] == base).all()  # outside the window: the best constant gains
