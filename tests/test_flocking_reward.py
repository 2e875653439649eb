"""reward="flocking", observation="relative", open-loop schedules and gradient clipping."""

import math

import gymnasium as gym
import numpy as np
import pytest

from sb3_flocking import ENV_IDS, AESFlockEnv, physics
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.batch_rollout import run_constant_gains, run_paired

FLOCKING_GAINS = np.array([0.5, 1.0, 0.0525])  # the fastest constant triple of the study


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("observation", ["paper", "relative"])
def test_check_env_with_flocking_reward(env_id, observation):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, reward="flocking", observation=observation)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.config.reward == "flocking"


@pytest.mark.parametrize("mode", ["collective", "individual"])
def test_flocking_reward_is_the_progress_plus_the_flocked_bonus(mode):
    env = AESFlockEnv(action_mode=mode, reward="flocking")
    env.reset(seed=3)
    action = FLOCKING_GAINS if mode == "collective" else np.tile(FLOCKING_GAINS, 25)
    seen_flocked = False
    for _ in range(900):
        _, r, _, _, info = env.step(action)
        phi, strain = info["polarisation"], info["mean_strain"]
        progress = min(1.0, phi / 0.95, 0.05 / strain)
        assert r == pytest.approx(progress + float(info["flocked"]), rel=1e-12)
        assert 0.0 <= r <= 2.0
        seen_flocked |= info["flocked"]
    assert seen_flocked  # the bonus was exercised


def test_flock_progress_is_one_exactly_when_flocked():
    phi = np.array([0.5, 0.95, 0.99, 0.99, 1.0])
    strain = np.array([0.01, 0.05, 0.2, 0.0, 0.05])
    progress = physics.flock_progress(phi, strain)
    np.testing.assert_allclose(progress, [0.5 / 0.95, 1.0, 0.25, 1.0, 1.0])
    np.testing.assert_array_equal(progress == 1.0, physics.is_flocked(phi, strain))


def test_paper_reward_is_still_the_default_and_unchanged():
    a, b = AESFlockEnv(), AESFlockEnv(reward="paper")
    a.reset(seed=5)
    b.reset(seed=5)
    for _ in range(50):
        _, ra, _, _, info = a.step(np.array([1.0, 1.5, 0.035]))
        _, rb, _, _, _ = b.step(np.array([1.0, 1.5, 0.035]))
        assert ra == rb == -10.0 * info["global_force"] + info["alignment"]


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(reward="flock"), "reward must be one of 'paper', 'flocking', got 'flock'"),
        (dict(observation="raw"),
         "observation must be one of 'paper', 'relative', 'order', got 'raw'"),
    ],
)
def test_bad_reward_or_observation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AESFlockEnv(**kwargs)
    from sb3_flocking import AESFlockVecEnv

    with pytest.raises(ValueError, match=match):
        AESFlockVecEnv(2, **kwargs)
    from sb3_flocking.train_config import TrainConfig

    with pytest.raises(ValueError, match=match):
        TrainConfig().replace(**kwargs)


def test_springs_off_scores_below_gains_that_flock():
    config = FlockConfig(reward="flocking")
    seeds = list(range(1_000_000, 1_000_006))
    gains = np.array([[0.0, 3.0, 0.07], [0.0, 0.0, 0.0], FLOCKING_GAINS])
    r = run_constant_gains(config, gains, seeds, 1000)
    springs_off, flocking = r.episode_return[:2].mean(axis=1), r.episode_return[2].mean()
    assert (springs_off < 0.2 * flocking).all()
    assert r.flocked[2].mean() >= 0.5 and not r.flocked[:2].any()


def test_vec_env_equals_single_env_with_flocking_options():
    from sb3_flocking import AESFlockVecEnv

    kwargs = dict(reward="flocking", observation="relative")
    venv = AESFlockVecEnv(3, **kwargs)
    venv.seed(7)
    obs = venv.reset()
    envs = [AESFlockEnv(**kwargs) for _ in range(3)]
    single = [e.reset(seed=7 + i)[0] for i, e in enumerate(envs)]
    np.testing.assert_array_equal(obs, np.stack(single))
    for _ in range(20):
        obs, rewards, _, _ = venv.step(np.tile(FLOCKING_GAINS, (3, 1)))
        for i, e in enumerate(envs):
            o, r, *_ = e.step(FLOCKING_GAINS)
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == np.float32(r)


def test_relative_observation_keeps_the_scale():
    """Aligned headings look aligned, and a stretched lattice looks stretched (z-scores hide
    both)."""
    env = AESFlockEnv(observation="relative")
    pos = physics.lattice_positions(5, 5, 0.2)
    env.reset(options={"positions": pos, "headings": np.full(25, 3.1)})
    obs = env.reset(options={"positions": pos, "headings": np.full(25, 3.1) + 0.01 * np.arange(25)})[0]
    assert np.abs(obs[2]).max() < 0.05  # within 0.12 rad of the mean heading, over pi
    centred = (pos - pos.mean(axis=0)) / 0.2
    np.testing.assert_allclose(obs[0].ravel(), centred[:, 0], atol=1e-6)
    stretched = env.reset(options={"positions": 2 * pos})[0]
    np.testing.assert_allclose(stretched[0].ravel(), 2 * centred[:, 0], atol=1e-6)
    paper = AESFlockEnv()
    z1 = paper.reset(options={"positions": pos, "headings": np.zeros(25)})[0]
    z2 = paper.reset(options={"positions": 2 * pos, "headings": np.zeros(25)})[0]
    np.testing.assert_allclose(z1, z2, atol=1e-6)  # the paper's grid cannot tell them apart


def test_relative_observation_stays_in_the_box_when_the_swarm_falls_apart():
    env = AESFlockEnv(observation="relative")
    env.reset(seed=0)
    for _ in range(1000):
        obs, *_ = env.step(np.array([0.0, 0.0, 0.0]))  # springs off: the robots drift apart
    assert env.observation_space.contains(obs)
    assert np.abs(obs[:2]).max() == pytest.approx(5.0)  # clipped at sqrt(N)


def test_one_phase_schedule_is_the_constant_gains():
    config = FlockConfig()
    gains = np.array([[1.0, 1.5, 0.035], [0.5, 1.0, 0.05]])
    a = run_paired(config, gains, [1, 2], 200)
    b = run_paired(config, gains[:, None, :], [1, 2], 200)
    np.testing.assert_array_equal(a.episode_return, b.episode_return)
    np.testing.assert_array_equal(a.final_polarisation, b.final_polarisation)


def test_schedule_switches_gains_at_the_phase_boundaries():
    config = FlockConfig(reward="flocking")
    schedule = np.array([[[2.0, 3.0, 0.07], [0.5, 1.0, 0.05]]])  # (1, 2 phases, 3)
    r = run_paired(config, schedule, [11], 100)
    env = AESFlockEnv(reward="flocking")
    env.reset(seed=11)
    total = sum(env.step(schedule[0, 0 if t < 50 else 1])[1] for t in range(100))
    assert r.episode_return[0] == pytest.approx(total, rel=1e-12)


def test_cma_es_schedule_spends_its_budget_and_returns_a_schedule():
    pytest.importorskip("cma")
    from sb3_flocking.baselines import HIGH, cma_es_schedule

    res = cma_es_schedule(FlockConfig(reward="flocking"), 12, phases=3, w_action=0.0,
                          episode_steps=60, popsize=6)
    assert res.gains.shape == (3, 3)
    assert res.episodes == 12 and res.env_steps == 12 * 60
    assert ((res.gains >= 0) & (res.gains <= HIGH)).all()
    with pytest.raises(ValueError, match="phases must be an int in"):
        cma_es_schedule(FlockConfig(), 10, phases=0)


def test_max_grad_norm_clips_every_optimiser_step_and_is_saved(tmp_path):
    import torch as th
    from stable_baselines3 import DDPG

    from sb3_flocking.policies import FlockPolicy, clip_gradients

    layer = th.nn.Linear(4, 1)
    opt = th.optim.SGD(layer.parameters(), lr=0.0)
    clip_gradients(opt, 0.5)
    (1e3 * layer(th.ones(8, 4))).sum().backward()
    opt.step()
    norm = math.sqrt(sum(float((p.grad ** 2).sum()) for p in layer.parameters()))
    assert norm == pytest.approx(0.5, rel=1e-5)

    model = DDPG(FlockPolicy, AESFlockEnv(), policy_kwargs=dict(max_grad_norm=2.0),
                 learning_starts=10, buffer_size=200, batch_size=8)
    model.learn(30)
    model.save(tmp_path / "m.zip")
    assert DDPG.load(tmp_path / "m.zip").policy.max_grad_norm == 2.0
    with pytest.raises(ValueError, match="max_grad_norm must be >= 0, got -1"):
        DDPG(FlockPolicy, AESFlockEnv(), policy_kwargs=dict(max_grad_norm=-1))
    # 0 clips nothing, as in TrainConfig; None, its spelling in older model files, reads as 0
    for off in (0, None):
        policy = DDPG(FlockPolicy, AESFlockEnv(), policy_kwargs=dict(max_grad_norm=off)).policy
        assert policy.max_grad_norm == 0.0
        assert not policy.actor.optimizer._optimizer_step_pre_hooks  # nothing clips


def test_frames_carry_the_time_and_the_polarisation():
    from sb3_flocking import AESFlockVecEnv
    from sb3_flocking.envs.rendering import FLOCKED_TEXT, TEXT, caption

    assert caption(250, 0.9712, True) == "TIME 250  POL 0.97  FLOCKED"
    assert caption(2.5, 0.5, False) == "TIME 2.5  POL 0.50"
    env = AESFlockEnv(render_mode="rgb_array", d_theta=0.0)
    env.reset(seed=0, options={"positions": physics.lattice_positions(5, 5, 0.2),
                               "headings": np.zeros(25)})
    assert env._swarm.caption(0) == "TIME 0  POL 1.00"  # no step yet: its speed is unknown
    env.step(np.array([1.0, 1.5, 0.035]))
    assert env._swarm.caption(0) == "TIME 1  POL 1.00  FLOCKED"  # aligned, at rest, moving
    frame = env.render()
    corner = frame[:20, :200]
    assert (corner == FLOCKED_TEXT).all(axis=-1).sum() > 50
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([1.0, 1.5, 0.035]))
    text = env._swarm.caption(0)
    assert text.startswith("TIME 3  POL ") and not text.endswith("FLOCKED")
    assert (env.render()[:20, :200] == TEXT).all(axis=-1).sum() > 50
    venv = AESFlockVecEnv(2, render_mode="rgb_array")
    venv.seed(0)
    venv.reset()
    sub = venv.env_method("render", indices=[1])[0]
    assert (sub[:20, :200] == TEXT).all(axis=-1).sum() > 50


def test_sweep_on_the_flocking_reward_searches_w_a_only():
    optuna = pytest.importorskip("optuna")
    from sb3_flocking.sweep import FLOCKING_W_ACTION_RANGE, SweepSettings, suggest_params

    from sb3_flocking.train_config import TrainConfig

    settings = SweepSettings(train=TrainConfig(env=FlockConfig(reward="flocking"), total_steps=100))
    trial = optuna.create_study().ask()
    params = suggest_params(trial, settings)
    assert set(params) == {"w_action"}
    low, high = FLOCKING_W_ACTION_RANGE
    assert low <= params["w_action"] <= high
    config = settings.train_config(params)
    assert (config.env.reward, config.env.observation, config.n_envs) == ("flocking", "relative", 4)
    assert config.action_weight == params["w_action"]


def test_simulate_takes_the_reward(capsys):
    import json

    from sb3_flocking.cli import main

    assert main(["simulate", "--reward", "flocking", "--episode-steps", "5", "--every", "5"]) == 0
    out = capsys.readouterr().out
    assert "reward='flocking'" in out
    total = json.loads(out.strip().splitlines()[-1])["return"]
    assert 0.0 <= total <= 10.0  # five steps of a score in [0, 2]
