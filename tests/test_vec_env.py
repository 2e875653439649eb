"""AESFlockVecEnv and VecActionMeanReward: the same trajectories, episode ends and VecEnv API
as SB3's DummyVecEnv over separate AESFlockEnv, and training on top of them."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor

import sb3_flocking
from sb3_flocking import ActionMeanReward, AESFlockEnv, AESFlockVecEnv
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.vec_wrappers import VecActionMeanReward

#: A time step at which an explicit Euler step overshoots: every swarm diverges in ~70 steps.
VIOLENT = dict(n_robots=9, dt=1e4)
V1_KWARGS = {k: v for k, v in ENV_KWARGS["AESFlock-v1"].items()
             if k not in ("n_robots", "action_mode")}
CONFIGS = [
    dict(n_robots=9, d_r=0.01),
    dict(n_robots=16, neighbours="radius", action_mode="individual"),
    dict(n_robots=12, grid_shape=(3, 4), neighbours="lattice8", force_metric="norm_of_sum"),
    # v1's physics (the compiled kernel where numba is there) and its per-link gains
    dict(n_robots=9, **V1_KWARGS),
    dict(n_robots=25, **V1_KWARGS),
    dict(n_robots=12, grid_shape=(3, 4), action_mode="individual", d_r=0.01, **V1_KWARGS),
]


def dummy(n: int, max_episode_steps: int, **kwargs: Any) -> DummyVecEnv:
    """The reference: SB3's DummyVecEnv over separate registered envs."""
    return DummyVecEnv(
        [lambda: gym.make("AESFlock-v0", max_episode_steps=max_episode_steps, **kwargs)] * n
    )


def random_actions(rng: np.random.Generator, venv: Any) -> np.ndarray:
    """Actions over and beyond the box (the env clips them), float32 as SB3 sends them."""
    shape = (venv.num_envs, *venv.action_space.shape)
    return (rng.uniform(-0.2, 1.2, shape) * venv.action_space.high).astype(np.float32)


def assert_same_info(got: dict, want: dict, exact: bool = True) -> None:
    """Equal keys and values, to the bit. ``exact=False`` (radius links, whose swarms own
    different numbers of links) allows floats 1e-12: the batch then sums the mean strain in
    another order than a lone swarm."""
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, float) and not exact:
            assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
        elif isinstance(value, float):
            assert got[key] == value, key
        else:
            assert type(got[key]) is type(value), key
            assert np.array_equal(got[key], value), key


def run_both(venv: Any, ref: Any, steps: int, seed: int = 0) -> dict[str, int]:
    """Step both with the same actions; everything they return must agree. Counts episode ends."""
    rng = np.random.default_rng(seed)
    exact = venv.config.neighbours != "radius"
    assert np.array_equal(venv.reset(), ref.reset())
    for got, want in zip(venv.reset_infos, ref.reset_infos):
        assert_same_info(got, want, exact)
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(steps):
        actions = random_actions(rng, venv)
        obs, rew, done, infos = venv.step(actions)
        r_obs, r_rew, r_done, r_infos = ref.step(actions)
        assert obs.dtype == r_obs.dtype == np.float32 and np.array_equal(obs, r_obs)
        assert rew.dtype == r_rew.dtype and np.array_equal(rew, r_rew)
        assert done.dtype == r_done.dtype == bool and np.array_equal(done, r_done)
        for got, want in zip(infos, r_infos):
            assert_same_info(got, want, exact)
            if "terminal_observation" in want:
                ends["truncated" if want["TimeLimit.truncated"] else "terminated"] += 1
        for got, want in zip(venv.reset_infos, ref.reset_infos):
            assert_same_info(got, want, exact)
    return ends


@pytest.mark.parametrize("kwargs", CONFIGS)
def test_matches_dummy_vec_env_through_truncations(kwargs):
    venv = AESFlockVecEnv(4, max_episode_steps=20, **kwargs)
    ref = dummy(4, 20, **kwargs)
    assert venv.seed(7) == ref.seed(7) == [7, 8, 9, 10]
    ends = run_both(venv, ref, steps=50)
    assert ends == {"terminated": 0, "truncated": 8}  # at steps 20 and 40, all four


def test_diverged_swarms_terminate_and_reset():
    venv = AESFlockVecEnv(3, max_episode_steps=1000, **VIOLENT)
    ref = dummy(3, 1000, **VIOLENT)
    venv.seed(0), ref.seed(0)
    with warnings.catch_warnings():  # rewards beyond float32 range before divergence
        warnings.simplefilter("ignore", RuntimeWarning)
        ends = run_both(venv, ref, steps=120)
    assert ends["terminated"] >= 3 and ends["truncated"] == 0


def test_diverged_episode_end_contents():
    venv = AESFlockVecEnv(2, **VIOLENT)
    venv.seed(0)
    venv.reset()
    gains = np.tile(np.float32([2.0, 3.0, 0.07]), (2, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for t in range(1, 200):
            obs, rew, done, infos = venv.step(gains)
            if done.any():
                break
    b = int(np.flatnonzero(done)[0])
    info = infos[b]
    assert info["diverged"] and not info["TimeLimit.truncated"]
    assert np.array_equal(info["terminal_observation"], np.zeros((3, 3, 3), np.float32))
    assert np.isfinite(rew[b]) and np.all(np.isfinite(obs)) and np.abs(obs[b]).max() > 0
    # the last step's metrics are the stand-ins of a blown-up swarm: no order, the force and
    # strain at the threshold, the reward of that force
    from sb3_flocking.envs.core import DIVERGED_FORCE, DIVERGED_STRAIN, diverged_reward

    assert info["polarisation"] == 0.0 and info["alignment"] == 0.0
    assert info["global_force"] == DIVERGED_FORCE and info["mean_strain"] == DIVERGED_STRAIN
    assert rew[b] == np.float32(diverged_reward(venv.config, DIVERGED_FORCE))
    assert venv.get_attr("elapsed_steps", b) == [0]
    assert venv.reset_infos[b]["time_to_flock"] == -1


def test_each_sub_env_follows_a_single_env_with_seed_s_plus_i():
    """Through its auto-reset at 1000 steps (the registered limit), with the state attributes."""
    n, seed, steps = 3, 11, 1010
    venv = AESFlockVecEnv(n, n_robots=4, d_r=0.01)
    singles = [AESFlockEnv(n_robots=4, d_r=0.01) for _ in range(n)]
    venv.seed(seed)
    obs = venv.reset()
    for i, env in enumerate(singles):
        assert np.array_equal(obs[i], env.reset(seed=seed + i)[0])
    rng = np.random.default_rng(0)
    for t in range(1, steps + 1):
        actions = random_actions(rng, venv)
        obs, rew, done, infos = venv.step(actions)
        assert done.tolist() == [t == 1000] * n
        for i, env in enumerate(singles):
            o, r, term, _, info = env.step(actions[i])
            assert not term and np.float32(r) == rew[i]
            if t == 1000:
                assert infos[i]["TimeLimit.truncated"]
                assert np.array_equal(infos[i]["terminal_observation"], o)
                o, _ = env.reset()
            else:
                assert not infos[i]["TimeLimit.truncated"] and "terminal_observation" not in infos[i]
            assert np.array_equal(obs[i], o)
    for name in ("positions", "headings", "links", "rest_lengths", "gains"):
        for got, env in zip(venv.get_attr(name), singles):
            assert np.array_equal(got, getattr(env, name)), name


def test_seeds_and_options_are_used_once_then_generators_go_on():
    n = 3
    venv = AESFlockVecEnv(n, n_robots=9)
    singles = [AESFlockEnv(n_robots=9) for _ in range(n)]
    state = dict(positions=np.random.default_rng(1).uniform(0, 1, (9, 2)), headings=np.zeros(9))
    venv.seed(5)
    venv.set_options([{}, state, {}])
    obs = venv.reset()
    assert venv._seeds == [None] * n and venv._options == [{}] * n
    for i, env in enumerate(singles):
        o, info = env.reset(seed=5 + i, options=state if i == 1 else None)
        assert np.array_equal(obs[i], o)
        assert_same_info(venv.reset_infos[i], info)
    assert np.array_equal(venv.get_attr("positions", 1)[0], state["positions"])
    obs = venv.reset()  # no seed: each generator continues, as a single env's does
    for i, env in enumerate(singles):
        assert np.array_equal(obs[i], env.reset()[0])


def test_get_attr_set_attr_env_method_with_indices():
    venv = AESFlockVecEnv(4, n_robots=9)
    venv.seed(0)
    venv.reset()
    assert venv.get_attr("config") == [venv.config] * 4
    assert len(venv.get_attr("np_random", indices=[1, 3])) == 2
    assert venv.has_attr("positions") and not venv.has_attr("no_such_attribute")
    with pytest.raises(AttributeError, match="object has no attribute 'no_such_attribute'"):
        venv.get_attr("no_such_attribute")
    venv.set_attr("tag", "x", indices=[0, 2])
    assert venv.get_attr("tag", indices=[0, 2]) == ["x", "x"]
    with pytest.raises(AttributeError, match="object has no attribute 'tag'"):  # only 0, 2
        venv.get_attr("tag", indices=1)
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 4

    before = venv.get_attr("positions")
    (obs, info), = venv.env_method("reset", seed=42, indices=2)
    want_obs, want_info = AESFlockEnv(n_robots=9).reset(seed=42)
    assert np.array_equal(obs, want_obs)
    assert_same_info(info, want_info)
    after = venv.get_attr("positions")
    for i in (0, 1, 3):
        assert np.array_equal(before[i], after[i])
    with pytest.raises(NotImplementedError, match="step together"):
        venv.env_method("step", np.zeros(3), indices=0)


def test_rgb_array_frames_match_the_single_env():
    venv = AESFlockVecEnv(2, n_robots=9, render_mode="rgb_array", render_size=64)
    single = AESFlockEnv(n_robots=9, render_mode="rgb_array", render_size=64)
    venv.seed(3)
    venv.reset()
    single.reset(seed=4)
    frames = venv.get_images()
    assert np.array_equal(frames[1], single.render())
    assert venv.render().shape == (128, 64, 3)  # two frames tiled by SB3
    plain = AESFlockVecEnv(2, n_robots=9)
    with pytest.warns(UserWarning, match="render mode"):
        assert plain.get_images() == [None, None]


@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        (dict(num_envs=0), ValueError, "num_envs"),
        (dict(num_envs=2, max_episode_steps=0), ValueError, "max_episode_steps"),
        (dict(num_envs=2, render_mode="human"), ValueError,
         "AESFlockVecEnv supports render_mode=None or 'rgb_array'"),
        (dict(num_envs=2, n_robots=10), ValueError, "perfect square"),
        (dict(num_envs=2, no_such_argument=1), TypeError, "no_such_argument"),
    ],
)
def test_bad_constructor_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        AESFlockVecEnv(**kwargs)


def test_the_least_arguments_allowed_one_swarm_and_one_step_episodes():
    venv = AESFlockVecEnv(1, max_episode_steps=1, n_robots=9)
    venv.seed(3)
    venv.reset()
    single = gym.make("AESFlock-v0", max_episode_steps=1, n_robots=9)
    single.reset(seed=3)
    _, reward, dones, infos = venv.step(np.full((1, 3), 0.5, np.float32))
    _, r, terminated, truncated, _ = single.step(np.full(3, 0.5, np.float32))
    assert venv.num_envs == 1 and dones.tolist() == [True] and truncated and not terminated
    assert infos[0]["TimeLimit.truncated"] and reward[0] == np.float32(r)


def test_bad_actions_raise_with_the_expected_shape():
    venv = AESFlockVecEnv(2, n_robots=9)
    venv.reset()
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        venv.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match=r"^action must be finite \(no NaN or inf\)"):
        venv.step(np.full((2, 3), np.nan, np.float32))


def test_lazy_export():
    from sb3_flocking.envs.vec_env import AESFlockVecEnv as direct

    assert sb3_flocking.AESFlockVecEnv is direct


@pytest.mark.parametrize("mode", ["collective", "individual"])
def test_vec_action_mean_reward_matches_the_gym_wrapper(mode):
    kwargs = dict(n_robots=9, action_mode=mode)
    venv = VecActionMeanReward(AESFlockVecEnv(3, max_episode_steps=15, **kwargs), weight=2.0)
    ref = DummyVecEnv(
        [lambda: ActionMeanReward(gym.make("AESFlock-v0", max_episode_steps=15, **kwargs), 2.0)]
        * 3
    )
    venv.seed(1), ref.seed(1)
    venv.reset(), ref.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = random_actions(rng, venv)
        obs, rew, done, infos = venv.step(actions)
        r_obs, r_rew, r_done, r_infos = ref.step(actions)
        assert np.array_equal(obs, r_obs) and np.array_equal(done, r_done)
        assert rew.dtype == np.float32
        # float32 rounding twice here (env reward, then the sum), once in DummyVecEnv (the
        # sum): they differ by up to an ulp of the env reward (|r| is O(1))
        np.testing.assert_allclose(rew, r_rew, rtol=1e-6, atol=1e-6)
        assert [i["action_reward"] for i in infos] == [i["action_reward"] for i in r_infos]


@pytest.mark.parametrize("weight,error,match", [
    (float("nan"), ValueError, "^weight must be a finite number, got nan$"),
    ("heavy", TypeError, "^weight must be a real number, got 'heavy'$")])
def test_vec_action_mean_reward_rejects_bad_weights(weight, error, match):
    with pytest.raises(error, match=match):
        VecActionMeanReward(AESFlockVecEnv(2, n_robots=4), weight)


def test_vec_monitor_logs_episodes_with_every_reward_term():
    keys = ("time_to_flock", "polarisation")
    venv = VecMonitor(
        VecActionMeanReward(AESFlockVecEnv(2, max_episode_steps=10, n_robots=9), 1.0),
        info_keywords=keys,
    )
    venv.seed(0)
    venv.reset()
    total = np.zeros(2)
    gains = np.tile(np.float32(sb3_flocking.MID_GAINS), (2, 1))
    for _ in range(10):
        _, rew, done, infos = venv.step(gains)
        total += rew
    assert done.all()
    for info, ret in zip(infos, total):
        episode = info["episode"]
        assert episode["l"] == 10 and episode["r"] == pytest.approx(ret, rel=1e-5)
        assert set(keys) <= set(episode)


def test_vec_check_nan_sees_nothing_over_a_long_random_run():
    venv = VecCheckNan(AESFlockVecEnv(8, max_episode_steps=500), raise_exception=True)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(2000):
        _, _, done, _ = venv.step(random_actions(rng, venv))
        dones += int(done.sum())
    assert dones == 8 * 4


def test_ddpg_trains_with_8_envs_and_vectorized_noise():
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

    torch.set_num_threads(1)
    n = 8
    venv = VecMonitor(VecActionMeanReward(AESFlockVecEnv(n, max_episode_steps=25, n_robots=9)))
    noise = VectorizedActionNoise(NormalActionNoise(np.zeros(3), 0.1 * np.ones(3)), n)
    model = DDPG(
        "MlpPolicy", venv, action_noise=noise, buffer_size=1000, learning_starts=64,
        batch_size=32, train_freq=1, gradient_steps=n, policy_kwargs=dict(net_arch=[32, 32]),
        seed=0, device="cpu",
    )
    actor_before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=400)
    assert model.num_timesteps == 400 and model.replay_buffer.size() == 400 // n
    assert model._n_updates > 0
    assert any(not torch.equal(a, b) for a, b in zip(actor_before, model.actor.parameters()))
    assert len(model.ep_info_buffer) == 400 // 25  # 8 envs x 2 episodes of 25 steps


def test_render_human_shows_the_tiled_frame_without_opencv() -> None:
    """Issue 13 item 14: SB3's VecEnv.render(mode="human") needs cv2; this one uses
    matplotlib, as the single env does, and warns once where no window can open."""
    import matplotlib

    matplotlib.use("Agg")
    venv = AESFlockVecEnv(2, n_robots=9, render_mode="rgb_array", render_size=32)
    venv.seed(0)
    venv.reset()
    with pytest.warns(UserWarning, match="render_mode='human' shows nothing here"):
        assert venv.render(mode="human") is None
    assert np.array_equal(venv._window[1].get_array(), venv.render())
    venv.step(np.tile(np.asarray(sb3_flocking.MID_GAINS, np.float32), (2, 1)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the warning came once, with the window
        venv.render(mode="human")
    assert np.array_equal(venv._window[1].get_array(), venv.render())
    venv.close()
    assert venv._window is None


@pytest.mark.parametrize("neighbours", ["lattice4", "radius"])
def test_render_before_reset_says_so(neighbours: str) -> None:
    """As AESFlockEnv says it (it was an AttributeError, or a TypeError, of None)."""
    venv = AESFlockVecEnv(2, render_mode="rgb_array", neighbours=neighbours)
    for render in (venv.render, lambda: venv.env_method("render", indices=0)):
        with pytest.raises(RuntimeError, match=r"render\(\) called before reset\(\): reset the "
                           "vec env first"):
            render()
    venv.reset()
    assert venv.render().dtype == np.uint8
