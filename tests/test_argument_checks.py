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
    # A wrong type is a TypeError (and still a ValueError, as some of these were).
    ("render_size float", lambda: gym.make("AESFlock-v1", render_size=64.0), TypeError,
     "render_size must be an int, got 64.0"),
    ("dt bool", lambda: FlockConfig(dt=True), TypeError, "dt must be a real number, got True"),
    ("total_steps float", lambda: TrainConfig(total_steps=2.5), ValueError,
     "total_steps must be an int, got 2.5"),
    # A set or a dict has no order: its weights could be swapped.
    ("reward_weights set", lambda: FlockConfig(reward_weights={10.0, 1.0}), ValueError,
     r"reward_weights must be a pair \(w_F, w_psi\), got \{"),
    ("reward_weights dict", lambda: FlockConfig(reward_weights={1.0: 2.0, 3.0: 4.0}), ValueError,
     r"reward_weights must be a pair"),
    # Beyond reward_weights' bound a reward is inf in float32.
    ("action_weight huge", lambda: TrainConfig(action_weight=1e300), ValueError,
     r"action_weight must be <= 1e\+06, got 1e\+300"),
    ("ActionMeanReward huge", lambda: sb3_flocking.ActionMeanReward(gym.make("AESFlock-v1"),
                                                                     -1e300), ValueError,
     r"weight must be >= -1e\+06, got -1e\+300"),
    # The one-liner names its own argument, and checks the sub-envs' seeds as TrainConfig does.
    ("paper_ddpg action_weight huge",
     lambda: sb3_flocking.paper_ddpg("AESFlock-v0", action_weight=1e9), ValueError,
     r"^action_weight must be <= 1e\+06, got 1000000000.0$"),
    ("paper_ddpg seed huge", lambda: sb3_flocking.paper_ddpg("AESFlock-v0", seed=2**32),
     ValueError, r"^seed must be an int from 0 to 4294967295 - \(n_envs - 1\) = 4294967295 with "
     r"n_envs=1, got 4294967296$"),
    ("paper_ddpg seed of the last sub-env",
     lambda: sb3_flocking.paper_ddpg("AESFlock-v0", seed=2**32 - 1, n_envs=2), ValueError,
     r"= 4294967294 with n_envs=2, got 4294967295$"),
    # Reset options are checked as actions are: numpy would drop an imaginary part.
    ("headings complex", lambda: _reset(options={"headings": np.full(25, 1j)}), ValueError,
     r"options\['headings'\] must be real numbers of shape \(25,\), got dtype complex128"),
    ("headings bool", lambda: _reset(options={"headings": np.ones(25, bool)}), ValueError,
     r"options\['headings'\] must be real numbers"),
    ("headings text", lambda: _reset(options={"headings": ["a"] * 25}), ValueError,
     r"options\['headings'\] must be real numbers of shape \(25,\), got dtype <U1"),
    ("options pairs", lambda: _reset(options=[("headings", np.zeros(25))]), TypeError,
     r"reset options must be a dict \(with 'positions' and/or 'headings'\), got \["),
    # The batch rollouts read no seed as another, and take only a FlockConfig.
    ("rollout seed float", lambda: _constant(seeds=[1.7, 3]), ValueError,
     r"seeds\[0\] must be an int, got 1.7"),
    ("rollout seed text", lambda: _constant(seeds=[1, "3"]), ValueError,
     r"seeds\[1\] must be an int, got '3'"),
    ("rollout no seed", lambda: _constant(seeds=[]), ValueError,
     "seeds must hold at least one seed"),
    ("rollout 0-d seeds", lambda: _constant(seeds=np.array(3)), TypeError,
     r"seeds must be an iterable of ints >= 0, got array\(3\)"),
    ("seeded_batch seed float", lambda: _seeded([1.7]), ValueError,
     r"seeds\[0\] must be an int, got 1.7"),
    ("rollout dict", lambda: _constant(config={"n_robots": 25}), TypeError,
     r"config must be a FlockConfig, got \{'n_robots': 25\}"),
    # Before reset there is nothing to draw (a raw env has no OrderEnforcing to say it).
    ("render before reset", lambda: sb3_flocking.AESFlockEnv(render_mode="rgb_array").render(),
     RuntimeError, r"render\(\) called before reset\(\): reset the env first"),
    ("env_for no model", lambda: sb3_flocking.env_for(42), ValueError,
     r"model must be a Stable-Baselines3 model .*, got 42"),
]


def _reset(options: object) -> object:
    return gym.make("AESFlock-v0").unwrapped.reset(seed=0, options=options)


def _seeded(seeds: object) -> object:
    from sb3_flocking.envs.batch_rollout import seeded_batch

    return seeded_batch(FlockConfig(), seeds)


def test_a_rollout_takes_its_seeds_from_any_iterable() -> None:
    by_list = _constant(seeds=[4, 5]).episode_return
    for seeds in (range(4, 6), np.arange(4, 6), (s for s in (4, 5))):
        np.testing.assert_array_equal(_constant(seeds=seeds).episode_return, by_list)


def _constant(config: object = None, seeds: object = (0,)) -> object:
    from sb3_flocking.envs.actions import MID_GAINS
    from sb3_flocking.envs.batch_rollout import run_constant_gains

    return run_constant_gains(FlockConfig() if config is None else config, [MID_GAINS], seeds, 2)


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
    from sb3_flocking.envs.rendering import save_gif
    from sb3_flocking.evaluation import baseline_episodes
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
    with pytest.raises(TypeError, match=r"\['reward'\] are env arguments, not DDPG's: pass "
                       r"them as env_kwargs=\{'reward': \.\.\.\}"):
        paper_ddpg("AESFlock-v0", reward="flocking")  # the CLI's --reward, say
    from sb3_flocking.callbacks import FlockMetricsCallback

    with pytest.raises(TypeError, match="q_value must be true or false, got 'no'"):
        FlockMetricsCallback(q_value="no")
    with pytest.raises(ValueError, match=r"start_episode must be an int, got -2.7"):
        FlockMetricsCallback(start_episode=-2.7)
    with pytest.raises(ValueError, match=r"start_episode must be an int >= 0, got -2"):
        FlockMetricsCallback(start_episode=-2)


def test_the_evaluation_of_a_model_checks_its_flags(monkeypatch) -> None:
    from sb3_flocking import paper_ddpg
    from sb3_flocking import evaluation
    from sb3_flocking.evaluation import evaluate_model

    model = paper_ddpg(FlockConfig(n_robots=4), learning_starts=1)
    with monkeypatch.context() as m:  # refused before the policy's episodes, not after them
        m.setattr(evaluation, "run_episodes", lambda *a, **k: pytest.fail("episodes ran"))
        with pytest.raises(TypeError, match="baseline must be true or false, got 'no'"):
            evaluate_model(model, 1, episode_steps=2, baseline="no")  # "no" is true to bool()
    with pytest.raises(TypeError, match=r"frames must be a list \(or anything the frames are "
                       r"appended to\) or None, got 'x'"):
        evaluate_model(model, 1, episode_steps=2, baseline=False, frames="x")
    for steps in ("12", [1.5]):
        with pytest.raises(ValueError, match=r"frame_steps.* must be .*int"):
            evaluate_model(model, 1, episode_steps=2, baseline=False, frame_steps=steps)
    frames: list[np.ndarray] = []
    evaluate_model(model, 1, episode_steps=2, baseline=False, frames=frames,
                   frame_steps=(np.int64(0), 2))
    assert len(frames) == 2


def test_run_sweep_checks_its_arguments_before_the_storage(tmp_path: Path) -> None:
    pytest.importorskip("optuna")
    from sb3_flocking.sweep import run_sweep

    storage = tmp_path / "never.db"
    for kwargs, message in ((dict(heartbeat=0), "heartbeat must be an int >= 1, got 0"),
                            (dict(sampler_seed=-1), "sampler_seed must be an int >= 0"),
                            (dict(sampler_seed=2**32), "sampler_seed must be an int from 0 to "
                             "4294967295"),
                            (dict(timeout="10"), r"timeout must be a number of seconds > 0 "
                             r"\(or None\), got '10'"),
                            (dict(timeout=0), "timeout must be a number of seconds > 0")):
        with pytest.raises(SweepError, match=message):
            run_sweep(SweepSettings(), storage=str(storage), **kwargs)
    assert not storage.exists()


def test_the_config_bounds_are_inclusive_and_refused_one_past():
    """Each bound the errors state is itself allowed; one past it is refused."""
    from sb3_flocking.envs.config import MAX_ROBOTS, MAX_SUBSTEPS

    assert FlockConfig(n_robots=2, grid_shape=(1, 2)).n_robots == 2
    assert FlockConfig(n_robots=MAX_ROBOTS).grid_shape == (1000, 1000)
    with pytest.raises(ValueError, match="n_robots must be an int from 2 to 1,000,000, got 1"):
        FlockConfig(n_robots=1, grid_shape=(1, 1))
    with pytest.raises(ValueError, match="got 1000001"):
        FlockConfig(n_robots=MAX_ROBOTS + 1)
    assert FlockConfig(n_robots=4, grid_shape=(1, 4)).grid_shape == (1, 4)  # a single row
    assert FlockConfig(n_robots=4, grid_shape=(4, 1)).grid_shape == (4, 1)
    edge = FlockConfig(dt=0.25, decision_interval=0.25 * MAX_SUBSTEPS)
    assert edge.decision_interval == 2500.0
    with pytest.raises(ValueError, match=f"at most {MAX_SUBSTEPS} physics steps"):
        FlockConfig(dt=0.25, decision_interval=0.25 * (MAX_SUBSTEPS + 1))
    with pytest.raises(ValueError, match="flock_hold"):
        FlockConfig(flock_hold=-1.0)
    # a hold of 0 still asks one decision flocked; 25 time units at 10 a decision take 3
    assert FlockConfig(flock_hold=0.0).hold_steps == 1
    assert FlockConfig(dt=0.25, decision_interval=10.0, flock_hold=25.0).hold_steps == 3
