"""Property-based tests: any constructor arguments, any action sequence."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from sb3_flocking import AESFlockEnv

any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.just("0.1"), st.none()
)

constructor_kwargs = st.fixed_dictionaries(
    {},
    optional={
        "n_robots": st.one_of(st.integers(-3, 40), st.floats(0, 30), st.just("25"), st.booleans()),
        "grid_shape": st.one_of(st.none(), st.tuples(st.integers(-1, 7), st.integers(-1, 7)),
                                st.just("5x5")),
        "neighbours": st.sampled_from(["lattice4", "lattice8", "radius", "hex", ""]),
        "spacing": any_float,
        "sensing_radius": any_float,
        "position_noise": any_float,
        "v0": any_float,
        "dt": any_float,
        "d_r": any_float,
        "d_theta": any_float,
        "action_mode": st.sampled_from(["collective", "individual", "both"]),
        "reward_weights": st.one_of(st.tuples(any_float, any_float), st.just((1.0,))),
        "force_metric": st.sampled_from(["mean_norm", "norm_of_sum", "max"]),
    },
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kwargs=constructor_kwargs)
@example(kwargs={"spacing": 4.49e307})  # once gave a NaN strain at reset: now refused
@example(kwargs={"spacing": 1.1125369292536007e-308})  # its rest area underflowed: refused
@example(kwargs={"dt": 2.2250738585e-313})  # the hold in steps was infinite: now refused
def test_constructor_builds_or_names_the_bad_argument(kwargs):
    try:
        env = AESFlockEnv(**kwargs)
    except (ValueError, TypeError) as e:
        # an argument given: not merely any constructor argument's name (n_robots is in many)
        assert any(name in str(e) for name in kwargs), (kwargs, str(e))
        return
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert all(math.isfinite(float(v)) for v in info.values())


valid_config = st.fixed_dictionaries(
    {
        "n_robots": st.sampled_from([4, 9, 25, 100]),
        "neighbours": st.sampled_from(["lattice4", "lattice8", "radius"]),
        "action_mode": st.sampled_from(["collective", "individual"]),
        "dt": st.floats(1e-3, 100.0),
        "d_r": st.floats(0.0, 10.0),
        "d_theta": st.floats(0.0, 10.0),
        "position_noise": st.floats(0.0, 1.0),
        "v0": st.floats(0.0, 1.0),
        "force_metric": st.sampled_from(["mean_norm", "norm_of_sum"]),
    }
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cfg=valid_config, seed=st.integers(0, 2**31 - 1), data=st.data())
def test_any_action_sequence_stays_in_space_and_finite(cfg, seed, data):
    env = AESFlockEnv(**cfg)
    obs, _ = env.reset(seed=seed)
    size = env.action_space.shape[0]
    actions = data.draw(
        st.lists(
            st.lists(st.floats(-1e30, 1e30, allow_nan=False), min_size=size, max_size=size),
            min_size=1, max_size=25,
        )
    )
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array(a))
        assert env.observation_space.contains(obs)
        assert math.isfinite(reward)
        assert all(math.isfinite(float(v)) for v in info.values())
        if terminated:
            assert info["diverged"]
            break


@settings(max_examples=50, deadline=None)
@given(bad=st.sampled_from([np.nan, np.inf, -np.inf]), index=st.integers(0, 2))
def test_non_finite_actions_are_refused(bad, index):
    env = AESFlockEnv(n_robots=4)
    env.reset(seed=0)
    a = np.array([1.0, 1.0, 0.03])
    a[index] = bad
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(a)


@pytest.mark.parametrize("gap", [0.0, 1e-300, 1e-12, 1e-6])
def test_near_coincident_robots_stay_finite(gap):
    env = AESFlockEnv(n_robots=4, dt=10.0)
    pos = np.array([[0.0, 0.0], [gap, 0.0], [0.0, 0.2], [0.2, 0.2]])
    env.reset(seed=0, options={"positions": pos})
    for _ in range(50):
        obs, r, term, _, info = env.step(env.action_space.high)
        assert np.isfinite(obs).all() and math.isfinite(r)
        assert all(math.isfinite(float(v)) for v in info.values())
        if term:
            assert info["diverged"]
            break


def test_ten_thousand_robots_extreme_gains():
    env = AESFlockEnv(n_robots=10_000, dt=20.0, d_theta=1.0)
    env.reset(seed=0)
    for _ in range(300):
        obs, r, term, _, info = env.step(env.action_space.high)
        assert np.isfinite(obs).all() and math.isfinite(r)
        if term:
            assert info["diverged"]
            break
    assert term  # s = dt k alpha / l = 14: far outside the stable region


@pytest.mark.parametrize("w_force", [1.0, 1e6])
def test_reward_is_finite_in_float32_or_the_episode_ends(w_force):
    """A huge but finite F_g (or weight) must not give an inf reward once SB3 stores it as float32."""
    env = AESFlockEnv(n_robots=9, dt=1e4, reward_weights=(w_force, 1.0))
    env.reset(seed=0)
    for _ in range(50):
        obs, r, term, _, info = env.step(env.action_space.high)
        assert np.isfinite(np.float32(r)) and math.isfinite(info["global_force"])
        if term:
            assert info["diverged"]
            break
