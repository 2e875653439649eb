"""LocalFeedbackLaw: gains per robot of its alignment, in the batched core and in the env."""

from __future__ import annotations

import json

import math

import numpy as np
import pytest

from sb3_flocking import AESFlockEnv
from sb3_flocking.envs import ACTION_HIGH, FlockConfig
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.local_feedback import LocalFeedbackLaw, search_local_law
from sb3_flocking.physics import LOCAL_FEATURES, local_features

CONFIG = FlockConfig(**{**ENV_KWARGS["AESFlockIndividual-v1"], "n_robots": 16})
#: Misaligned robots turn hard, aligned ones hold their heading (the sign of the law found).
LAW = LocalFeedbackLaw(((5.5, -0.4, 3.2, -0.8, -1.6), (3.4, -0.2, -0.5, -6.2, 0.1),
                        (-0.5, 1.2, -1.3, -1.7, -0.2)))


def test_the_features_of_three_robots_in_a_line() -> None:
    # Robots 0 - 1 - 2, headings 0, pi/2, pi: the mean heading is pi/2, |mean| 1/3.
    f = local_features(np.array([0.0, math.pi / 2, math.pi]), np.array([[0, 1], [1, 2]]), 1)
    r = math.sqrt(0.5)
    expected = [[1, 1 / 3, r, 0, r],  # robot 0 with 1: (1 + i) / 2, heading pi/4
                [1, 1 / 3, 1 / 3, 1, 1],  # robot 1 with both: i / 3
                [1, 1 / 3, r, 0, r]]  # robot 2 with 1: (i - 1) / 2, heading 3 pi/4
    np.testing.assert_allclose(f, expected, atol=1e-12)


def test_the_features_have_no_preferred_direction_and_keep_swarms_apart() -> None:
    rng = np.random.default_rng(0)
    h = rng.uniform(-math.pi, math.pi, 8)
    links = np.array([[0, 1], [1, 2], [2, 3], [4, 5], [5, 6], [6, 7]])  # two swarms of 4
    f = local_features(h, links, 2)
    turned = local_features(np.angle(np.exp(1j * (h + 1.3))), links, 2)
    np.testing.assert_allclose(turned, f, atol=1e-12)
    # Swarm 1's robots do not see swarm 0's.
    alone = local_features(h[4:], links[3:] - 4, 1)
    np.testing.assert_allclose(f[4:], alone, atol=1e-12)
    assert f[:4, 1].tolist() == [f[0, 1]] * 4 and f[0, 1] != f[4, 1]


def test_bad_features_input_names_what_is_wrong() -> None:
    with pytest.raises(ValueError, match=r"headings must be \(n_swarms \* n,\)"):
        local_features(np.zeros(5), np.zeros((0, 2), int), 2)
    with pytest.raises(ValueError, match="links must index the 4 robots"):
        local_features(np.zeros(4), np.array([[0, 4]]), 1)


def test_the_constant_law_gives_every_robot_the_gains() -> None:
    law = LocalFeedbackLaw.constant((1.0, 1.5, 0.0))
    f = np.random.default_rng(1).normal(size=(6, len(LOCAL_FEATURES)))
    f[:, 0] = 1.0  # the bias; the rest weigh nothing
    g = law.gains(f)
    np.testing.assert_allclose(g, [[1.0, 1.5, 0.0014]] * 6)  # 0 moved 2 % into the box
    assert (g < np.asarray(ACTION_HIGH)).all()


def test_the_batched_rollout_is_the_env_stepped_with_act() -> None:
    seeds = [3, 11]
    res = LAW.rollout(CONFIG, seeds, 40)
    for b, seed in enumerate(seeds):
        env = AESFlockEnv(**CONFIG.to_dict())
        _, info = env.reset(seed=seed)
        total = 0.0
        for _ in range(40):
            _, r, term, trunc, info = env.step(LAW.act(env))
            total += r
            if term or trunc:
                break
        assert info["time_to_flock"] == res.time_to_flock[b]
        assert info["polarisation"] == pytest.approx(res.final_polarisation[b], rel=1e-9)
        assert total == pytest.approx(res.episode_return[b], rel=1e-9)
    # Per robot: the robots' gains differ as their alignments do.
    env = AESFlockEnv(**CONFIG.to_dict())
    env.reset(seed=3)
    beta = LAW.act(env).reshape(-1, 3)[:, 1]
    assert beta.shape == (16,) and beta.max() - beta.min() > 1.0


def test_save_load_and_bad_weights(tmp_path) -> None:
    law = LocalFeedbackLaw(LAW.weights, env=CONFIG)
    assert LocalFeedbackLaw.load(law.save(tmp_path / "law.json")) == law
    loaded = LocalFeedbackLaw.load(tmp_path / "law.json")
    assert loaded.env == CONFIG and isinstance(loaded.env, FlockConfig)  # typed, not a dict
    assert json.loads((tmp_path / "law.json").read_text())["env"] == CONFIG.to_dict()
    assert LocalFeedbackLaw(LAW.weights, env=CONFIG.to_dict()).env == CONFIG  # a file's record is read
    with pytest.raises(ValueError, match=r"env must be a FlockConfig \(or its to_dict\(\)\) or "
                       r"None, got str"):
        LocalFeedbackLaw(LAW.weights, env="AESFlock-v1")
    with pytest.raises(ValueError, match=r"weights must be 3 rows of 5 finite numbers"):
        LocalFeedbackLaw(((1.0, 2.0),) * 3)
    with pytest.raises(ValueError, match="a law of features"):
        LocalFeedbackLaw.from_dict({"features": ["bias"], "weights": LAW.weights})


def test_the_search_is_seeded_starts_where_asked_and_keeps_its_best() -> None:
    pytest.importorskip("cma")
    start = LocalFeedbackLaw.constant((2.0, 3.0, 0.028))
    runs = [search_local_law(CONFIG, [0, 1], start, generations=2, popsize=4, seed=5,
                             episode_steps=20) for _ in range(2)]
    assert runs[0].law == runs[1].law and runs[0].costs == runs[1].costs
    assert isinstance(runs[0].law, LocalFeedbackLaw) and runs[0].law.env == CONFIG
    assert runs[0].episodes == 2 * 4 * 2 and runs[0].best[1] == min(runs[0].costs)
    for kwargs, said in ((dict(seeds=[]), "seeds must hold at least one seed"),
                         (dict(generations=2.5), "generations must be an int, got 2.5"),
                         (dict(popsize=1), "popsize must be an int >= 2, got 1"),
                         # cma takes seed + 1 = 0 for a seed from the clock: not reproducible
                         (dict(seed=-1), "seed must be an int >= 0, got -1")):
        with pytest.raises(ValueError, match=said):
            search_local_law(CONFIG, **{"seeds": [0], **kwargs}, start=start)


def test_a_search_without_a_start_starts_from_the_middle_of_the_box() -> None:
    """start=None is W = 0: the middle of the box for every robot, whatever it sees; a law
    equals another of the same weights whatever env it was searched on."""
    pytest.importorskip("cma")
    found = search_local_law(CONFIG, [0], generations=1, popsize=2, episode_steps=2)
    assert np.asarray(found.law.weights).shape == (3, len(LOCAL_FEATURES))
    middle = LocalFeedbackLaw(np.zeros((3, len(LOCAL_FEATURES))))
    f = np.random.default_rng(0).normal(size=(4, len(LOCAL_FEATURES)))
    np.testing.assert_allclose(middle.gains(f), np.tile(np.asarray(ACTION_HIGH) / 2, (4, 1)))
    assert LocalFeedbackLaw(middle.weights, env=CONFIG) == middle
