"""The batched constant-gain rollout reproduces single-env episodes."""

import numpy as np
import pytest

from sb3_flocking import AESFlockEnv
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.batch_rollout import run_constant_gains


def test_rows_equal_single_env_episodes():
    gains = np.array([[1.0, 1.5, 0.035], [2.0, 0.5, 0.07]], np.float32)  # as the env sees them
    seeds = [3, 11]
    r = run_constant_gains(FlockConfig(n_robots=16, d_r=0.01), gains, seeds, episode_steps=120)
    for g, s in np.ndindex(2, 2):
        env = AESFlockEnv(n_robots=16, d_r=0.01)
        env.reset(seed=seeds[s])
        total = 0.0
        for _ in range(120):
            _, rew, _, _, info = env.step(gains[g].astype(np.float32))
            total += rew
        assert r.episode_return[g, s] == pytest.approx(total, abs=1e-9)
        assert r.final_polarisation[g, s] == pytest.approx(info["polarisation"], abs=1e-12)
        assert r.time_to_flock[g, s] == info["time_to_flock"]


def test_a_v0_rollout_times_each_criterion_as_the_env_does():
    """v0's sheets collapse: the order criterion calls seed 0 flocked, the shape criterion
    never does; the rollout keeps the two times apart, as a lone env's info does."""
    mid = np.array([1.0, 1.5, 0.035], np.float32)
    r = run_constant_gains(FlockConfig(), mid[None], [0], 1000)
    env = AESFlockEnv(track_shape=True)
    env.reset(seed=0)
    for _ in range(1000):
        *_, info = env.step(mid)
    assert r.time_to_flock[0, 0] == info["time_to_flock"] > 0
    assert r.time_to_flock_shape[0, 0] == info["time_to_flock_shape"] == -1


def test_diverged_swarms_stop_counting():
    r = run_constant_gains(FlockConfig(n_robots=9, dt=80.0), np.array([[2.0, 0.0, 0.07]]), [0], 200)
    assert r.diverged[0, 0] and r.length[0, 0] < 200 and np.isfinite(r.episode_return).all()


_FIELDS = ("episode_return", "final_global_force", "final_alignment", "final_polarisation",
           "final_mean_strain", "time_to_flock", "length", "diverged", "time_to_flock_shape")


@pytest.mark.parametrize("criterion", ["shape", "order"])
def test_every_runner_under_constant_gains_is_run_constant_gains(criterion):
    """A one-phase schedule, a schedule of as many equal phases as decisions, a closed loop
    and a state feedback that all give the same gains are the constant-gain episodes, every
    field: the shape criterion's time too, which a rollout tracks under the order criterion
    (v1's physics here, whose sheets keep their shape: v0's collapse and never pass it)."""
    from sb3_flocking.envs.batch_rollout import run_closed_loop, run_paired, run_state_feedback
    from sb3_flocking.envs.registry import ENV_KWARGS

    config = FlockConfig(**{**ENV_KWARGS["AESFlock-v1"], "n_robots": 16, "criterion": criterion})
    steps, seeds = 40, [1, 2]
    gains = np.array([2.0, 3.0, 0.028], np.float32)
    want = run_constant_gains(config, gains[None], seeds, steps)
    assert (want.time_to_flock_shape >= 0).any()  # the shape time is not trivially -1
    rows = np.repeat(gains[None], 2, 0)
    runs = {
        "one phase": run_paired(config, rows[:, None, :], seeds, steps),
        "a phase a decision": run_paired(config, np.repeat(rows[:, None, :], steps, 1), seeds,
                                         steps),
        "closed loop": run_closed_loop(config, lambda t, *order: rows, seeds, steps),
        "state feedback": run_state_feedback(config, lambda t, batch: rows, seeds, steps),
    }
    for name, r in runs.items():
        for f in _FIELDS:
            np.testing.assert_array_equal(getattr(r, f), getattr(want, f)[0], err_msg=name + f)


def test_bad_gains_shape():
    with pytest.raises(ValueError, match=r"gains must have shape \(G, 3\)"):
        run_constant_gains(FlockConfig(), np.zeros((2, 4)), [0])


def test_a_rollouts_former_steps_is_its_length_with_a_warning() -> None:
    """Issue 20: ``RolloutResult.steps`` was ``EpisodeResult.length`` under another name."""
    r = run_constant_gains(FlockConfig(), np.array([[1.0, 1.5, 0.035]]), [0], 3)
    assert r.length.tolist() == [[3]]
    with pytest.warns(DeprecationWarning, match="RolloutResult.steps is deprecated.*use "
                                                "RolloutResult.length") as caught:
        assert r.steps is r.length
    assert caught[0].filename == __file__  # the warning points at the caller's line


@pytest.mark.parametrize("env_id", ["AESFlock-v0", "AESFlock-v1"])
def test_loaded_states_step_as_their_source(env_id: str) -> None:
    """A batch put in another's state (a lookahead's branches) steps as that batch does, for
    the same noise: every swarm, every metric, the reward."""
    from sb3_flocking.envs.core import SwarmBatch
    from sb3_flocking.envs.registry import ENV_KWARGS

    config = FlockConfig(**{**ENV_KWARGS[env_id], "n_robots": 16})
    source = SwarmBatch(config, n_swarms=2, track_shape=True)
    for b in range(2):
        source.reset_swarm(b, np.random.default_rng(b))
    gains = source.robot_gains(np.array([[2.0, 3.0, 0.03], [1.0, 1.5, 0.05]]))
    warm = [np.random.default_rng(10 + b) for b in range(2)]
    for _ in range(3):  # away from the start, with a speed of its own
        source.step(gains, warm)
    branch = SwarmBatch(config, n_swarms=2, track_shape=True)
    branch.load_states(source.z, source.headings)
    assert np.array_equal(branch.positions, source.positions)
    # The source's clocks and centroid run on; a branch starts its own from here.
    for clock in source.clocks + source.shape_clocks:
        clock.reset()
    for _ in range(4):
        a = source.step(gains, [np.random.default_rng(s) for s in (5, 6)])
        b = branch.step(gains, [np.random.default_rng(s) for s in (5, 6)])
        assert np.array_equal(a.reward, b.reward) and np.array_equal(a.polarisation, b.polarisation)
    np.testing.assert_array_equal(branch.z, source.z)
    np.testing.assert_array_equal(branch.headings, source.headings)


def test_loading_a_state_of_the_wrong_size_names_both() -> None:
    from sb3_flocking.envs.core import SwarmBatch

    batch = SwarmBatch(FlockConfig(n_robots=16), n_swarms=2)
    with pytest.raises(ValueError, match=r"z and headings must have shape \(32,\)"):
        batch.load_states(np.zeros(16, complex), np.zeros(16))


def test_episodes_last_as_long_as_their_task_by_default() -> None:
    """Without ``episode_steps`` every runner plays its task's own episode: 100 decisions of
    10 time units on v1's physics (it played v0's 1000 steps, 10,000 time units), 1000 steps
    on v0's; the feedback laws' rollouts and searches go through the same runners, and
    ``AESFlockVecEnv`` truncates its episodes the same way."""
    from sb3_flocking.envs.batch_rollout import run_closed_loop, run_paired, run_state_feedback
    from sb3_flocking.envs.registry import V1_PHYSICS, default_episode_steps
    from sb3_flocking.feedback import FEATURES, FeedbackLaw

    v1 = FlockConfig(n_robots=9, reward="flocking", **V1_PHYSICS)
    v0 = FlockConfig(n_robots=9)
    assert (default_episode_steps(v1), default_episode_steps(v0)) == (100, 1000)
    gains = np.array([[0.0, 0.0, 0.0]])  # springs off: no swarm flocks, none stops early
    for config, steps in ((v1, 100), (v0, 1000)):
        assert run_constant_gains(config, gains, [0]).length.tolist() == [[steps]]
        assert run_paired(config, gains, [0]).length.tolist() == [steps]
        assert run_closed_loop(config, lambda t, *order: gains, [0]).length.tolist() == [steps]
    assert run_state_feedback(v1, lambda t, batch: gains, [0]).length.tolist() == [100]
    law = FeedbackLaw(np.zeros((3, len(FEATURES))))  # W = 0: the middle of the box
    assert law.rollout(v1, [0, 1]).length.tolist() == [100, 100]
    with pytest.raises(ValueError, match="episode_steps"):
        run_constant_gains(v1, gains, [0], episode_steps=0)
    # The vec env too, where None still means never truncated.
    from sb3_flocking.envs.vec_env import AESFlockVecEnv

    assert AESFlockVecEnv(1, config=v1).max_episode_steps == 100
    assert AESFlockVecEnv(1, config=v0).max_episode_steps == 1000
    assert AESFlockVecEnv(1, max_episode_steps=None, config=v1).max_episode_steps is None
