"""AESFlockEnv: spaces, API conformance, seeding, errors, robustness, registration."""

import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import sb3_flocking
from sb3_flocking import ENV_IDS, AESFlockEnv


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)


# SB3's checker treats every 3-D Box as an image and warns that ours is not uint8 in
# [0, 255] nor at least 36x36. The observation is a float grid of z-scores, by design (the
# paper's state), and FlockCNN is built for it, so these warnings, and only these, are expected.
SB3_IMAGE_WARNINGS = (
    "is an image but its `dtype`",
    "is an image but the upper and lower bounds",
    "minimal resolution for an image",
    "does not seem to be an image",
)
# docs/physics.md fixes the action box to the paper's gains, Box(0, [2, 3, 0.07]); SB3's DDPG
# maps its tanh output onto that box itself, so its advice to use [-1, 1] is expected too.
SB3_ACTION_BOX_WARNING = "symmetric and normalized Box action space"


@pytest.mark.parametrize("n", [25, 100])
@pytest.mark.parametrize("mode", ["collective", "individual"])
def test_sb3_check_env(n, mode):
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(AESFlockEnv(n_robots=n, action_mode=mode), warn=True)
    allowed = SB3_IMAGE_WARNINGS + (SB3_ACTION_BOX_WARNING,)
    unexpected = [str(w.message) for w in caught if not any(s in str(w.message) for s in allowed)]
    assert unexpected == []


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env_on_every_registered_id(env_id: str) -> None:
    """SB3's checker on each id as gym.make builds it: the v1 ids' own physics, lattice,
    observation and reward, not only the class's v0 defaults."""
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # a -v0 id is "out of date"
        env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, warn=True)
    allowed = SB3_IMAGE_WARNINGS + (SB3_ACTION_BOX_WARNING,)
    unexpected = [str(w.message) for w in caught if not any(s in str(w.message) for s in allowed)]
    assert unexpected == []
    env.close()


@pytest.mark.parametrize("n,mode,size", [(25, "collective", 3), (100, "individual", 300)])
def test_exact_spaces(n, mode, size):
    env = AESFlockEnv(n_robots=n, action_mode=mode)
    side = int(math.sqrt(n))
    assert env.observation_space.shape == (3, side, side)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.shape == (size,) and env.action_space.dtype == np.float32
    assert np.array_equal(env.action_space.low, np.zeros(size, np.float32))
    assert np.array_equal(env.action_space.high, np.tile(np.float32([2.0, 3.0, 0.07]), size // 3))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for c in range(3):  # each channel is a z-score over the robots
        assert abs(obs[c].mean()) < 1e-5 and abs(obs[c].std() - 1) < 1e-5


def test_state_attributes():
    env = gym.make("AESFlock-v0")
    env.reset(seed=0)
    u = env.unwrapped
    assert u.positions.shape == (25, 2) and u.positions.dtype == np.float64
    assert u.headings.shape == (25,) and np.all((u.headings >= -math.pi) & (u.headings < math.pi))
    assert u.links.shape == (40, 2) and np.all(u.links[:, 0] < u.links[:, 1])
    assert u.rest_lengths.shape == (40,) and np.allclose(u.rest_lengths, 0.2)
    # Copies: one kept of an episode's end stays it after the next reset, and a write to it
    # leaves the swarm as it was (they were the model's arrays, which reset overwrote).
    env.step(np.float32([1.0, 1.5, 0.035]))
    kept_p, kept_h = u.positions, u.headings
    end_p, end_h = kept_p.copy(), kept_h.copy()
    env.reset(seed=1)
    assert np.array_equal(kept_p, end_p) and np.array_equal(kept_h, end_h)
    start = u.positions
    kept_p[:] = 0.0
    u.positions[:] = 0.0
    u.headings[:] = 0.0
    assert np.array_equal(u.positions, start) and not np.array_equal(u.headings, 0.0)


def rollout(env, seed, steps=50, action_seed=0):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(action_seed)
    out = [obs]
    for _ in range(steps):
        obs, r, *_ = env.step(env.action_space.sample())
        out += [obs, np.array([r])]
    return np.concatenate([o.ravel() for o in out]), env.unwrapped.positions.copy()


def test_same_seed_same_trajectory_different_seed_differs():
    a, pa = rollout(gym.make("AESFlock-v0"), 3)
    b, pb = rollout(gym.make("AESFlock-v0"), 3)
    c, _ = rollout(gym.make("AESFlock-v0"), 4)
    assert np.array_equal(a, b) and np.array_equal(pa, pb)
    assert not np.array_equal(a, c)


def test_reset_options_set_the_state():
    env = AESFlockEnv(n_robots=4)
    pos = np.array([[0, 0], [0.2, 0], [0, 0.2], [0.2, 0.2]], float)
    th = np.array([0.1, 0.2, 0.3, 4.0])
    obs, info = env.reset(seed=0, options={"positions": pos, "headings": th})
    assert np.array_equal(env.positions, pos)
    assert np.allclose(env.headings, [0.1, 0.2, 0.3, 4.0 - 2 * math.pi])
    assert info["mean_strain"] == 0.0
    radius = AESFlockEnv(n_robots=4, neighbours="radius", sensing_radius=0.25)
    radius.reset(options={"positions": pos * 2})  # spacing 0.4 > radius: no links at all
    assert radius.links.shape == (0, 2)
    radius.reset(options={"positions": pos})
    assert radius.links.tolist() == [[0, 1], [0, 2], [1, 3], [2, 3]]


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n_robots=24), "n_robots=24 is not a perfect square"),
        (dict(n_robots=1), "n_robots must be an int from 2 to 1,000,000, got 1"),
        (dict(n_robots=10**8), "n_robots must be an int from 2 to 1,000,000, got 100000000"),
        (dict(n_robots=2.5), "n_robots must be an int"),
        (dict(n_robots=24, grid_shape=(5, 5)), "rows \\* cols == n_robots=24"),
        (dict(dt=0.0), "dt must be > 0"),
        (dict(dt=float("nan")), "dt must be a finite number"),
        (dict(dt=2.2250738585e-313), "dt must be >= 1e-06"),
        (dict(spacing=-0.2), "spacing must be > 0"),
        (dict(spacing=float("inf")), "spacing must be a finite number"),
        (dict(spacing=4.49e307), "spacing must be <= 1e\\+06"),
        (dict(spacing=1.1125369292536007e-308), "spacing must be >= 1e-06"),
        (dict(sensing_radius=1e-9), "sensing_radius must be >= 1e-06"),
        (dict(d_theta=-0.1), "d_theta must be >= 0"),
        (dict(d_r=-1), "d_r must be >= 0"),
        (dict(position_noise=-0.01), "position_noise must be >= 0"),
        (dict(v0=-1.0), "v0 must be >= 0"),
        (dict(neighbours="hex"), "neighbours must be one of 'lattice4', 'lattice8', 'radius'"),
        (dict(action_mode="shared"), "action_mode must be one of 'collective', 'individual'"),
        (dict(force_metric="sum"), "force_metric must be one of"),
        (dict(sensing_radius=0), "sensing_radius must be > 0"),
        (dict(reward_weights=(1.0,)), "reward_weights must be a pair"),
        (dict(reward_weights=(1.0, float("nan"))), "w_psi"),
        (dict(reward_weights=(1e7, 1.0)), r"reward_weights must lie in \[-1e\+06, 1e\+06\]"),
        (dict(render_mode="window"), "render_mode must be None, 'human' or 'rgb_array'"),
        (dict(render_size=3), "render_size must be an int >= 16"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        AESFlockEnv(**kwargs)


def test_grid_shape_allows_non_square():
    env = AESFlockEnv(n_robots=24, grid_shape=(4, 6))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 4, 6)


@pytest.mark.parametrize(
    "mode,action,match",
    [
        ("collective", np.zeros(4), r"shape \(3,\) \(collective mode"),
        ("collective", np.zeros((1, 3)), r"got shape \(1, 3\)"),
        ("individual", np.zeros(3), r"shape \(75,\) \(individual mode.*per robot"),
        ("collective", np.array([1.0, np.nan, 0.0]), "action must be finite"),
        ("collective", np.array([1.0, np.inf, 0.0]), "action must be finite"),
        ("collective", "abc", r"action must be real numbers of shape \(3,\), got 'abc'"),
        ("collective", [1.0, 2.0, "x"], r"action must be real numbers of shape \(3,\)"),
        ("collective", np.array([1.0 + 1.0j, 1.0, 0.0]), "action must be real numbers"),
    ],
)
def test_bad_actions(mode, action, match):
    env = AESFlockEnv(action_mode=mode)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_out_of_bounds_actions_are_clipped():
    a, b = AESFlockEnv(), AESFlockEnv()
    a.reset(seed=1)
    b.reset(seed=1)
    ra = a.step(np.array([5.0, -1.0, 0.5]))
    rb = b.step(np.array([2.0, 0.0, 0.07]))
    assert np.array_equal(ra[0], rb[0]) and ra[1] == rb[1]
    assert np.allclose(a.gains[0], [2.0, 0.0, 0.07])


def test_bad_reset_options():
    env = AESFlockEnv()
    with pytest.raises(ValueError, match=r"options\['positions'\] must have shape \(25, 2\)"):
        env.reset(options={"positions": np.zeros((3, 2))})
    with pytest.raises(ValueError, match=r"options\['headings'\] must be finite"):
        env.reset(options={"headings": np.full(25, np.nan)})
    with pytest.raises(ValueError, match=r"reset options may contain 'positions' and "
                       r"'headings', got unknown \['velocity'\]"):
        env.reset(options={"velocity": 1})


def all_finite(obs, reward, info):
    return (
        np.all(np.isfinite(obs))
        and math.isfinite(reward)
        and all(math.isfinite(float(v)) for v in info.values())
    )


@pytest.mark.parametrize("n", [25, 100])
def test_violent_configuration_stays_finite_or_diverges(n):
    env = AESFlockEnv(n_robots=n, dt=50.0, d_r=5.0, d_theta=5.0, position_noise=0.5)
    env.reset(seed=0)
    top = env.action_space.high
    diverged = False
    for _ in range(300):
        obs, r, term, trunc, info = env.step(top)
        assert all_finite(obs, r, info)
        assert env.observation_space.contains(obs)
        if term:
            assert info["diverged"] is True
            diverged = True
            break
    assert diverged  # dt=50 at the top gains is far outside the stable region


def test_coincident_robots_stay_finite():
    env = AESFlockEnv(n_robots=4)
    env.reset(options={"positions": np.zeros((4, 2)), "headings": np.zeros(4)})
    obs, r, term, _, info = env.step(env.action_space.high)
    assert all_finite(obs, r, info) and not term


def test_norm_of_sum_is_zero_with_shared_gains():
    env = AESFlockEnv(force_metric="norm_of_sum")
    env.reset(seed=0)
    for _ in range(20):
        *_, info = env.step(env.action_space.sample())
        assert info["global_force"] < 1e-12
    ind = AESFlockEnv(force_metric="norm_of_sum", action_mode="individual")
    ind.reset(seed=0)
    *_, info = ind.step(ind.action_space.sample())
    assert info["global_force"] > 1e-6  # unequal k_i break the pairwise cancellation


def test_info_keys_and_reward():
    env = AESFlockEnv(reward_weights=(20.0, 2.0))
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.array([1.0, 1.5, 0.035]))
    assert set(info) >= {"global_force", "alignment", "polarisation", "mean_strain", "flocked",
                         "diverged", "time_to_flock"}
    assert r == pytest.approx(-20.0 * info["global_force"] + 2.0 * info["alignment"])
    assert 0 <= info["alignment"] <= 1 and 0 <= info["polarisation"] <= 1


@pytest.mark.parametrize("env_id", ["AESFlock-v0", "AESFlock-v1"])
def test_the_reset_info_says_what_a_state_without_gains_can(env_id):
    """Nothing has flocked, diverged or been timed at reset; v1 also holds the shape
    criterion's verdict (not flocked, no time)."""
    import gymnasium as gym

    env = gym.make(env_id)
    _, info = env.reset(seed=4)
    headings = env.unwrapped.headings
    polarisation = float(abs(np.exp(1j * headings).mean()))
    assert info["mean_strain"] > 0  # the start's jitter stretches the springs
    want = {"polarisation": polarisation, "mean_strain": info["mean_strain"], "flocked": False,
            "diverged": False, "time_to_flock": -1.0, "time": 0.0}
    if env_id.endswith("v1"):
        want.update(flocked_shape=False, time_to_flock_shape=-1.0)
    assert info == pytest.approx(want) and set(info) == set(want)
    assert all(type(info[k]) is type(v) for k, v in want.items())


def test_a_frame_is_400_pixels_a_side_by_default():
    env = AESFlockEnv(n_robots=9, render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (400, 400, 3)


def test_defaults_leave_something_to_tune():
    """The study's requirement on the defaults (docs/physics.md): at the middle of the box
    most 25-robot swarms flock within an episode; at N=100 it depends on the gains."""
    from sb3_flocking.envs import FlockConfig
    from sb3_flocking.envs.batch_rollout import run_constant_gains

    r25 = run_constant_gains(FlockConfig(), np.array([sb3_flocking.MID_GAINS]), range(16))
    assert r25.flocked.sum() > 8
    assert np.all(r25.time_to_flock[r25.flocked] <= 900)
    r100 = run_constant_gains(
        FlockConfig(n_robots=100), np.array([sb3_flocking.MID_GAINS, [1.0, 0.5, 0.035]]), range(8)
    )
    n_mid, n_good = r100.flocked.sum(axis=1)
    assert n_good >= 2 and n_mid < n_good


@pytest.mark.parametrize("n", [25, 100])
def test_rgb_array_render(n):
    env = AESFlockEnv(n_robots=n, render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 3  # background, links, robots
    env.step(env.action_space.high)
    assert not np.array_equal(env.render(), frame)


def test_registration_is_idempotent_and_module_prefix_works():
    sb3_flocking.register_envs()
    sb3_flocking.register_envs()
    assert all(i in gym.registry for i in ENV_IDS)
    assert gym.spec("AESFlock-v0").max_episode_steps == 1000
    code = (
        "import sys, gymnasium as gym\n"
        "e = gym.make('sb3_flocking:AESFlock-v0'); e.reset(seed=0)\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
        "print(e.spec.max_episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1000"


def test_truncation_at_1000_steps():
    env = gym.make("AESFlock-v0")
    env.reset(seed=0)
    for t in range(1, 1001):
        _, _, term, trunc, _ = env.step(np.array(sb3_flocking.MID_GAINS, np.float32))
        assert trunc == (t == 1000) and not term


def test_human_render_without_a_display_warns() -> None:
    """Issue 13 item 15: render_mode="human" on a machine without a display used to show
    nothing, silently."""
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    env = AESFlockEnv(render_mode="human", render_size=32)
    with pytest.warns(UserWarning, match="backend is 'agg', which opens no window"):
        env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(np.asarray(sb3_flocking.MID_GAINS, np.float32))
    assert np.array_equal(env._window[1].get_array(), env._renderer.draw(
        env.positions, env.headings, env.links, env._swarm.caption(0)))
    env.close()


@pytest.mark.parametrize("was_on", [False, True])
def test_a_human_window_leaves_matplotlibs_interactive_mode_as_it_was(was_on: bool) -> None:
    """show_frame turned interactive mode on and close never undid it (a global change to
    the user's own plots); under Agg, which opens no window, it is not touched at all."""
    import matplotlib
    import matplotlib.pyplot as plt

    from sb3_flocking.envs.rendering import close_window, show_frame

    matplotlib.use("Agg")
    plt.ion() if was_on else plt.ioff()
    try:
        env = AESFlockEnv(render_mode="human", render_size=32)
        with pytest.warns(UserWarning, match="shows nothing here"):
            env.reset(seed=0)
        assert plt.isinteractive() is was_on
        env.close()
        assert plt.isinteractive() is was_on and env._window is None
        # A window that a backend with windows opened (interactive mode on while it is open)
        # gives the mode back as it was before the window.
        with pytest.warns(UserWarning, match="shows nothing here"):
            window = show_frame(None, np.zeros((8, 8, 3), np.uint8), 30.0)
        assert window[2] is was_on
        plt.ion()
        close_window(window)
        assert plt.isinteractive() is was_on
    finally:
        plt.ioff()


def test_stepping_before_reset_is_a_clear_error() -> None:
    """gym.make's OrderEnforcing says it for a made env; the raw env and the VecEnv say it
    themselves, with an exception that `python -O` keeps (it was an assert)."""
    from sb3_flocking import MID_GAINS, AESFlockVecEnv

    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        AESFlockEnv().step(np.array(MID_GAINS, np.float32))
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        AESFlockVecEnv(2).step(np.tile(np.array(MID_GAINS, np.float32), (2, 1)))


@pytest.mark.parametrize("heading", [0.3, 1.0, math.pi / 4])
def test_polarisation_of_agreeing_headings_is_one_not_more(heading: float) -> None:
    """The mean of 100 equal unit vectors at these headings rounds to 1.0000000000000002;
    info's phi stays in [0, 1], as environment.md says."""
    env = gym.make("AESFlock100-v1", observation="order")
    obs, info = env.reset(seed=0, options={"headings": np.full(100, heading)})
    assert info["polarisation"] == 1.0 and env.observation_space.contains(obs)


def test_replace_derives_again_what_was_derived():
    """FlockConfig.replace: a field that holds its derived value follows its source into the
    copy; a value of its own stays (dataclasses.replace would copy the old derived value)."""
    from dataclasses import replace

    from sb3_flocking import FlockConfig

    radius = FlockConfig(neighbours="radius")
    assert radius.replace(spacing=0.4).sensing_radius == pytest.approx(0.6)
    assert replace(radius, spacing=0.4).sensing_radius == pytest.approx(0.3)  # as documented
    given = FlockConfig(neighbours="radius", sensing_radius=0.5)
    assert given.replace(spacing=0.4).sensing_radius == 0.5
    assert FlockConfig().replace(reward="flocking").observation == "relative"
    assert FlockConfig(observation="order").replace(reward="flocking").observation == "order"
    assert FlockConfig().replace(n_robots=16).grid_shape == (4, 4)
    assert FlockConfig(n_robots=24, grid_shape=(4, 6)).replace(v0=0.01).grid_shape == (4, 6)
    assert FlockConfig().replace() == FlockConfig()
    # the rule reads the values alone: a config of a model file, or unpickled, follows it too
    for again in (FlockConfig.from_dict(radius.to_dict()), pickle.loads(pickle.dumps(radius))):
        assert again == radius
        assert again.replace(spacing=0.4).sensing_radius == pytest.approx(0.6)
    assert FlockConfig.from_dict(FlockConfig(n_robots=100).to_dict()).replace(
        n_robots=25).grid_shape == (5, 5)
    # a value given that equals the derived one is that value: it follows as well
    assert FlockConfig(observation="paper").replace(reward="flocking").observation == "relative"
    with pytest.raises(TypeError, match=r"unknown FlockConfig arguments \['spacin'\]"):
        radius.replace(spacin=0.4)


def test_dir_lists_the_lazy_exports_without_importing_them():
    code = ("import sys, sb3_flocking; assert set(sb3_flocking.__all__) <= set(dir(sb3_flocking));"
            " assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("d, message", [
    ({"reward_weights": {20.0, 1.0}}, r"reward_weights must be a pair \(w_F, w_psi\), got \{"),
    ({"reward_weights": {"w_F": -10.0, "w_psi": 1.0}}, "reward_weights must be a pair"),
    ({"grid_shape": 5}, r"grid_shape must be a pair of ints \(rows, cols\), got 5$"),
    ({"grid_shape": {5}}, "grid_shape must be a pair of ints"),
    ({"n_robots": 6, "grid_shape": {2: 0, 3: 0}}, "grid_shape must be a pair of ints"),
])
def test_from_dict_checks_as_the_constructor_does(d: dict, message: str) -> None:
    """from_dict made tuples before the checks ran: a set of weights came out in its own
    order ({20, 1} as (1, 20)), a dict gave its keys, an int a raw TypeError."""
    from sb3_flocking.envs import FlockConfig

    for build in (FlockConfig.from_dict, lambda kwargs: FlockConfig(**kwargs)):
        with pytest.raises(ValueError, match=message):
            build(d)
    as_json = {"reward_weights": [-10, 1], "grid_shape": [5, 5]}
    assert FlockConfig.from_dict(as_json) == FlockConfig(reward_weights=(-10.0, 1.0))
