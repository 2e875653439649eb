"""Bad arguments across the package: each refused at once, naming the argument and what is
allowed (not a traceback from deep inside, and not read as something else)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sb3_flocking  # noqa: F401 (registers the ids)
from sb3_flocking import AESFlockVecEnv, FlockConfig
from sb3_flocking.recipes import with_recipe
from sb3_flocking.sweep_settings import SweepError, SweepSettings
from sb3_flocking.train_config import TrainConfig

CASES: list[tuple[str, Callable[[], Any], type[Exception], str]] = [
    # Text is no number, though float() reads it.
    ("spacing text", lambda: FlockConfig(spacing="0.2"), TypeError,
     "spacing must be a real number, got '0.2'"),
    ("v0 bytes", lambda: FlockConfig(v0=b"0.01"), TypeError, "v0 must be a real number"),
    ("reward_weights text", lambda: FlockConfig(reward_weights="12"), ValueError,
     r"reward_weights must be a pair \(w_F, w_psi\), got '12'"),
    ("learning_rate text", lambda: TrainConfig(learning_rate="1e-3"), TypeError,
     "learning_rate must be a real number, got '1e-3'"),
    # A truth value must be one: "no" is true to bool().
    ("track_shape text", lambda: gym.make("AESFlock-v1", track_shape="no"), TypeError,
     "track_shape must be true or false, got 'no'"),
    ("tune_noise text", lambda: SweepSettings(tune_noise="no"), SweepError,
     "tune_noise must be true or false, got 'no'"),
    ("tune_lr int", lambda: SweepSettings(tune_lr=1), SweepError,
     "tune_lr must be true or false, got 1"),
    ("imitation text", lambda: TrainConfig.for_env("AESFlock-v1", imitation="yes"), TypeError,
     "imitation must be true or false, got 'yes'"),
    # The vec env.
    ("make unknown", lambda: AESFlockVecEnv.make("AESFlock-v1", 2, bogus=1), TypeError,
     r"unknown AESFlockEnv arguments \['bogus'\]"),
    ("max_episode_steps text", lambda: AESFlockVecEnv(2, max_episode_steps="Task"), ValueError,
     "max_episode_steps must be an int >= 1, \"task\" .* or None .*, got 'Task'"),
    # A misspelt setting would be passed over, and the recipe's taken.
    ("recipe misspelt", lambda: with_recipe(FlockConfig(), {"max_grad_nrom": 5.0}), ValueError,
     r"unknown with_recipe's values \['max_grad_nrom'\]; allowed: .*'max_grad_norm'"),
    ("render_size huge", lambda: gym.make("AESFlock-v1", render_size=10**6), ValueError,
     "render_size must be an int from 16 to 4096 pixels, got 1000000"),
]


@pytest.mark.parametrize(("make", "error", "message"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_a_bad_argument_is_named(make: Callable[[], Any], error: type[Exception],
                                 message: str) -> None:
    with pytest.raises(error, match=message):
        make()


def test_no_renderer_is_built_without_a_render_mode() -> None:
    """Its canvas grows with render_size; an env that never draws holds none."""
    assert gym.make("AESFlock-v1", render_size=4096).unwrapped._renderer is None
    env = gym.make("AESFlock-v1", render_mode="rgb_array", render_size=64)
    env.reset(seed=0)
    assert env.render().shape == (64, 64, 3)


def test_the_evaluation_and_the_gif_check_their_arguments(tmp_path: Path) -> None:
    from sb3_flocking.evaluation import baseline_episodes, save_gif
    from sb3_flocking.modelspec import FlockModelSpec

    spec = FlockModelSpec(FlockConfig())
    with pytest.raises(ValueError, match="seeds must hold at least one seed"):
        baseline_episodes(spec, [], 5)
    with pytest.raises(ValueError, match=r"seeds\[1\] must be an int, got 1.5"):
        baseline_episodes(spec, [1, 1.5], 5)  # not run as seed 1
    assert len(baseline_episodes(spec, [np.int64(3)], 5)) == 1
    frame = np.zeros((8, 8, 3), np.uint8)
    for fps in (0, -5, 5000):
        with pytest.raises(ValueError, match="fps must be"):
            save_gif([frame], tmp_path / "a.gif", fps=fps)
    assert not (tmp_path / "a.gif").exists()


def test_the_sb3_parts_check_their_arguments(tmp_path: Path) -> None:
    from sb3_flocking import paper_ddpg
    from sb3_flocking.selection import SelectBest

    for every in (0, -3):
        with pytest.raises(ValueError, match="every must be an int >= 1"):
            SelectBest(every=every, episodes=4, run_dir=tmp_path)
    with pytest.raises(TypeError, match="judge_start must be true or false"):
        SelectBest(every=10, episodes=4, run_dir=tmp_path, judge_start="no")
    with pytest.raises(TypeError, match="env_kwargs must be a dict .* got list"):
        paper_ddpg("AESFlock-v1", env_kwargs=["n_robots", 100])


def test_run_sweep_checks_its_arguments_before_the_storage(tmp_path: Path) -> None:
    pytest.importorskip("optuna")
    from sb3_flocking.sweep import run_sweep

    storage = tmp_path / "never.db"
    for kwargs, message in ((dict(heartbeat=0), "heartbeat must be an int >= 1, got 0"),
                            (dict(sampler_seed=-1), "sampler_seed must be an int >= 0"),
                            (dict(sampler_seed=2**32), "sampler_seed must be an int from 0 to "
                             "4294967295")):
        with pytest.raises(SweepError, match=message):
            run_sweep(SweepSettings(), storage=str(storage), **kwargs)
    assert not storage.exists()
