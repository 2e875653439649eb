"""``observation="order"``: the swarm's order (phi, capped strain, psi) as a (3,) observation,
in the single env, the vectorised env and every registered id, and DDPG's MLP policy on it
(``paper_ddpg``, save and load, ``sb3-flocking train``)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_flocking import ENV_IDS, AESFlockEnv, AESFlockVecEnv, physics
from sb3_flocking.envs import FlockConfig

th.set_num_threads(1)

ORDER_BOX = spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float32)
#: A time step at which an explicit Euler step overshoots: every swarm diverges in ~70 steps.
VIOLENT = dict(n_robots=9, dt=1e4)


def order_of(info: dict[str, Any], after_step: bool = True) -> np.ndarray:
    """The observation that ``info`` implies, computed here from its numbers."""
    strain = min(info["mean_strain"] / 0.05, 4.0) / 4.0
    psi = info["alignment"] if after_step else 0.0
    return np.array([info["polarisation"], strain, psi], dtype=np.float32)


def random_actions(rng: np.random.Generator, space: spaces.Box, n: int) -> np.ndarray:
    """Actions over and beyond the box (the env clips them), float32 as SB3 sends them."""
    return (rng.uniform(-0.2, 1.2, (n, *space.shape)) * space.high).astype(np.float32)


@pytest.mark.parametrize("n", [9, 25, 100])
@pytest.mark.parametrize("mode", ["collective", "individual"])
@pytest.mark.parametrize("reward", ["paper", "flocking"])
def test_the_space_is_a_unit_box_of_three(n: int, mode: str, reward: str) -> None:
    env = AESFlockEnv(n_robots=n, action_mode=mode, reward=reward, observation="order")
    assert env.observation_space == ORDER_BOX
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3,) and obs.dtype == np.float32


def test_the_default_observation_of_each_reward_is_unchanged() -> None:
    from sb3_flocking.envs.config import OBSERVATION_OF_REWARD, OBSERVATIONS

    assert OBSERVATIONS == ("paper", "relative", "order")
    assert OBSERVATION_OF_REWARD == {"paper": "paper", "flocking": "relative"}
    assert FlockConfig().observation == "paper"
    assert FlockConfig(reward="flocking").observation == "relative"


@pytest.mark.parametrize("kwargs", [
    dict(),
    dict(action_mode="individual", reward="flocking"),
    dict(n_robots=16, neighbours="radius", d_r=0.01),
])
def test_values_are_the_info_s_order(kwargs: dict[str, Any]) -> None:
    env = AESFlockEnv(observation="order", **kwargs)
    obs, info = env.reset(seed=3)
    assert np.array_equal(obs, order_of(info, after_step=False)) and obs[2] == 0.0
    # phi of the state, independently of the env's metrics
    phi = physics.polarisation(np.exp(1j * env.headings))[0]
    assert obs[0] == np.float32(phi)
    rng = np.random.default_rng(0)
    strains = []
    for _ in range(300):
        action = random_actions(rng, env.action_space, 1)[0]
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
        assert np.array_equal(obs, order_of(info)), (obs, info)
        assert env.observation_space.contains(obs)
        strains.append(info["mean_strain"])
    assert obs[0] == np.float32(physics.polarisation(np.exp(1j * env.headings))[0])
    obs, info = env.reset(seed=4)  # psi starts again at 0
    assert np.array_equal(obs, order_of(info, after_step=False))


def test_a_stretched_sheet_saturates_the_strain_and_stays_in_the_box() -> None:
    env = AESFlockEnv(observation="order")
    env.reset(seed=0)
    positions = env.positions * 3.0  # every spring at three times its rest length
    obs, info = env.reset(seed=0, options={"positions": positions})
    assert info["mean_strain"] > 0.2 and obs[1] == 1.0 and env.observation_space.contains(obs)


def test_a_diverged_swarm_observes_zeros() -> None:
    env = AESFlockEnv(observation="order", **VIOLENT)
    env.reset(seed=0)
    gains = np.float32([2.0, 3.0, 0.07])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for _ in range(500):
            obs, reward, terminated, _, info = env.step(gains)
            if terminated:
                break
    assert terminated and info["diverged"] and np.isfinite(reward)
    assert np.array_equal(obs, np.zeros(3, np.float32))


@pytest.mark.parametrize(("kwargs", "limit", "steps"), [
    (dict(n_robots=9, d_r=0.01, reward="flocking"), 20, 90),
    (dict(n_robots=16, action_mode="individual"), 20, 90),
    (dict(n_robots=12, grid_shape=(3, 4), neighbours="lattice8"), 20, 90),
    (VIOLENT, 1000, 150),
])
def test_vec_env_matches_single_envs_to_the_bit(kwargs: dict[str, Any], limit: int,
                                                steps: int) -> None:
    """Through truncations (every ``limit`` steps) and, with VIOLENT, divergences:
    observations (the reset ones, psi 0, included), rewards, dones and infos."""
    n = 3
    venv = AESFlockVecEnv(n, max_episode_steps=limit, observation="order", **kwargs)
    ref = DummyVecEnv([lambda: gym.make("AESFlock-v0", max_episode_steps=limit,
                                        observation="order", **kwargs)] * n)
    assert venv.observation_space == ref.observation_space == ORDER_BOX
    venv.seed(5), ref.seed(5)
    obs, r_obs = venv.reset(), ref.reset()
    assert obs.shape == (n, 3) and np.array_equal(obs, r_obs) and not obs[:, 2].any()
    rng = np.random.default_rng(1)
    ends = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for _ in range(steps):
            actions = random_actions(rng, venv.action_space, n)
            obs, rew, done, infos = venv.step(actions)
            r_obs, r_rew, r_done, r_infos = ref.step(actions)
            assert obs.dtype == r_obs.dtype == np.float32 and np.array_equal(obs, r_obs)
            assert np.array_equal(rew, r_rew) and np.array_equal(done, r_done)
            for got, want in zip(infos, r_infos):
                assert got.keys() == want.keys()
                for key, value in want.items():
                    assert np.array_equal(got[key], value), key
                if "terminal_observation" in want:
                    ends += 1
                    assert np.array_equal(want["terminal_observation"], order_of(want)) or (
                        want["diverged"] and not want["terminal_observation"].any())
            for b in np.flatnonzero(done):  # the new episode's first observation: psi 0
                assert obs[b, 2] == 0.0
                assert np.array_equal(obs[b], order_of(venv.reset_infos[b], after_step=False))
    assert ends >= n * (steps // limit) and ends >= 1


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_on_every_registered_id(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, observation="order")
    assert env.observation_space == ORDER_BOX
    assert env.unwrapped.config.observation == "order"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    # Only the advice on the action box is expected (the paper's gains, tests/test_env.py):
    # a 1-D observation raises none of the image warnings of the grid.
    box_advice = ("symmetric and normalized Box action space", "symmetric and normalized space")
    unexpected = [str(w.message) for w in caught
                  if not any(a in str(w.message) for a in box_advice)]
    assert unexpected == []


def test_a_bad_observation_names_the_field_and_the_choices() -> None:
    for make in (lambda: FlockConfig(observation="x"), lambda: AESFlockEnv(observation="x"),
                 lambda: gym.make("AESFlock-v0", observation="x")):
        with pytest.raises(ValueError, match="observation") as e:
            make()
        assert "order" in str(e.value) and "'x'" in str(e.value)


# ---------------------------------------------------------------------------- DDPG


def test_paper_ddpg_keeps_the_cnn_for_the_grids() -> None:
    from sb3_flocking.ddpg import paper_ddpg, policy_for
    from sb3_flocking.policies import FlockMlpPolicy, FlockPolicy

    for obs in ("paper", "relative"):
        m = paper_ddpg(FlockConfig(observation=obs), learning_starts=10)
        assert type(m.policy) is FlockPolicy
    assert policy_for(ORDER_BOX) is FlockMlpPolicy
    assert policy_for(AESFlockEnv().observation_space) is FlockPolicy


@pytest.mark.parametrize("optimizer", ["sgd", "adam"])
def test_paper_ddpg_learns_saves_loads_and_evaluates(optimizer: str, tmp_path: Path) -> None:
    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.evaluation import evaluate_model
    from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
    from sb3_flocking.policies import FlockMlpPolicy, PAPER_MOMENTUM

    opt_class = th.optim.Adam if optimizer == "adam" else th.optim.SGD
    m = paper_ddpg(FlockConfig(observation="order", reward="flocking"), episode_steps=50,
                   learning_starts=50, buffer_size=1000,
                   policy_kwargs=dict(max_grad_norm=10.0, optimizer_class=opt_class))
    assert type(m.policy) is FlockMlpPolicy
    m.learn(total_timesteps=200)
    assert m.num_timesteps == 200
    m.save(tmp_path / "m.zip")
    loaded = load_flock_model(tmp_path / "m.zip")
    assert type(loaded.policy) is FlockMlpPolicy and loaded.policy.max_grad_norm == 10.0
    assert FlockModelSpec.from_model(loaded).config.observation == "order"
    # policies.clip_gradients, torch's step pre-hook, on both; the flocking recipe's actor has
    # its own rate (1e-4, the critic's 1e-3), set by a second hook
    for net, expected in ((loaded.policy.actor, ["clip", "set_rate"]),
                          (loaded.policy.critic, ["clip"])):
        assert type(net.optimizer) is opt_class
        hooks = [h.__name__ for h in net.optimizer._optimizer_step_pre_hooks.values()]
        assert hooks == expected
        if optimizer == "sgd":
            assert net.optimizer.param_groups[0]["momentum"] == PAPER_MOMENTUM
    linears = [layer for layer in loaded.policy.actor.mu if isinstance(layer, th.nn.Linear)]
    assert [(layer.in_features, layer.out_features) for layer in linears] == [
        (3, 400), (400, 300), (300, 3)]
    obs = np.random.default_rng(0).uniform(0, 1, (4, 3)).astype(np.float32)
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0],
                          m.predict(obs, deterministic=True)[0])
    ev = evaluate_model(loaded, episodes=2, episode_steps=30)
    assert len(ev.policy) == len(ev.baseline) == 2
    assert all(e.length == 30 for e in ev.policy)


def test_max_grad_norm_clips_the_mlp(tmp_path: Path) -> None:
    """A gradient of norm >> 1 moves the parameters as one of norm max_grad_norm would."""
    from sb3_flocking.policies import FlockMlpPolicy

    policy = FlockMlpPolicy(ORDER_BOX, AESFlockEnv().action_space, lambda _: 1.0,
                            max_grad_norm=0.5, optimizer_kwargs={"momentum": 0.0})
    opt = policy.actor.optimizer
    params = [p for g in opt.param_groups for p in g["params"]]
    before = [p.detach().clone() for p in params]
    opt.zero_grad()
    (policy.actor(th.ones(1, 3)).sum() * 1e6).backward()
    opt.step()
    moved = th.sqrt(sum(((p.detach() - b) ** 2).sum() for p, b in zip(params, before)))
    assert float(moved) == pytest.approx(0.5, rel=1e-4)


def test_cli_train_and_evaluate_with_the_order_observation(tmp_path: Path, capsys) -> None:
    import json

    from sb3_flocking.cli import main
    from sb3_flocking.modelspec import load_flock_model
    from sb3_flocking.policies import FlockMlpPolicy

    out = tmp_path / "run"
    rc = main(["train", "--out", str(out), "--reward", "flocking", "--observation", "order",
               "--steps", "120", "--episode-steps", "40", "--learning-starts", "40",
               "--buffer-size", "2000", "--max-grad-norm", "10", "--optimizer", "adam",
               "--no-progress"])
    _, err = capsys.readouterr()
    assert rc == 0, err
    config = json.loads((out / "config.json").read_text())
    assert config["env"]["observation"] == "order" and config["env"]["reward"] == "flocking"
    assert config["train"]["optimizer"] == "adam" and config["train"]["max_grad_norm"] == 10.0
    loaded = load_flock_model(out / "model.zip")
    assert type(loaded.policy) is FlockMlpPolicy and loaded.num_timesteps == 120
    assert loaded.env_config["observation"] == "order"
    rc = main(["evaluate", str(out / "model.zip"), "--episodes", "2", "--episode-steps", "20",
               "--json"])
    stdout, err = capsys.readouterr()
    assert rc == 0, err
    data = json.loads(stdout)
    assert data["episode_steps"] == 20 and len(data["episodes"]["policy"]) == 2
