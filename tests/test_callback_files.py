"""The helpers that read a run's logs back (sb3_flocking.callbacks), on files made here: row
counts, the last whole row's step, the critic's estimate in batches, and what verbose prints."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_flocking import paper_ddpg
from sb3_flocking.callbacks import (
    FlockMetricsCallback,
    count_csv_rows,
    last_csv_timesteps,
    q_value_estimate,
)


def test_rows_are_counted_without_the_header(tmp_path):
    path = tmp_path / "episodes.csv"
    assert count_csv_rows(path) == 0  # no file
    path.write_text("")
    assert count_csv_rows(path) == 0  # an empty file: no row, not -1
    path.write_text("episode,timesteps\r\n")
    assert count_csv_rows(path) == 0
    path.write_text("episode,timesteps\r\n1,50\r\n2,100\r\n")
    assert count_csv_rows(path) == 2


def test_the_last_step_is_of_the_last_whole_row(tmp_path):
    path = tmp_path / "episodes.csv"
    assert last_csv_timesteps(path) == 0  # no file
    path.write_text("episode,timesteps,return\r\n")
    assert last_csv_timesteps(path) == 0  # no row
    path.write_text("episode,timesteps,return\r\n1,50,3.0\r\n2,100,4.0\r\n3,15")  # torn
    assert last_csv_timesteps(path) == 100
    path.write_text("episode,timesteps,return\r\n1,150,3.0\r\n2,100,4.0\r\n")
    assert last_csv_timesteps(path) == 150  # the largest, as rows of envs may interleave


@pytest.mark.parametrize("batch", [1, 3, 7, 1024])
def test_the_q_estimate_is_the_mean_over_every_observation_in_any_batch(batch):
    model = paper_ddpg("AESFlock-v1", imitation=False, buffer_size=10)
    obs = np.stack([model.observation_space.sample() for _ in range(7)])
    with th.no_grad():
        t = th.as_tensor(obs)
        want = float(model.policy.critic.q1_forward(t, model.policy.actor(t)).mean())
    model.policy.set_training_mode(True)
    assert q_value_estimate(model, obs, batch=batch) == pytest.approx(want, rel=1e-5)
    assert model.policy.training  # its mode given back


@pytest.mark.parametrize("verbose", [0, 1])
def test_verbose_prints_a_line_an_episode(verbose, capsys):
    model = paper_ddpg("AESFlock-v1", imitation=False, n_envs=1, episode_steps=5,
                       learning_starts=5, buffer_size=50, batch_size=4)
    model.learn(10, callback=FlockMetricsCallback(verbose=verbose))
    lines = [line for line in capsys.readouterr().out.splitlines()
             if line.startswith("episode ")]
    if verbose:
        assert [line.split(" (")[0] for line in lines] == ["episode 1", "episode 2"]
        assert "return " in lines[0] and "time to flock " in lines[0]
    else:
        assert lines == []


def test_the_q_estimate_is_nan_without_a_continuous_critic_or_states():
    from types import SimpleNamespace

    cb = FlockMetricsCallback()
    obs = [np.zeros((3, 5, 5), np.float32)]
    for policy in (SimpleNamespace(actor=None, critic=None),  # PPO's: no actor at all
                   SimpleNamespace(actor=object(), critic=None),  # an actor, no Q critic
                   SimpleNamespace(actor=None, critic=SimpleNamespace(q1_forward=None))):
        cb.model = SimpleNamespace(policy=policy)
        assert np.isnan(cb._q_estimate(obs))
    cb.model = paper_ddpg("AESFlock-v1", imitation=False, buffer_size=10)
    assert np.isnan(cb._q_estimate([]))
    assert np.isfinite(cb._q_estimate([cb.model.observation_space.sample()]))


def test_each_episode_row_holds_the_means_and_last_values_of_its_steps(tmp_path):
    """The CSV's mean_<metric> is the mean of the step infos (a product passed before) and
    final_<metric> the last; the folder of csv_path is made, parents and all."""
    import csv

    import gymnasium as gym

    from sb3_flocking.callbacks import STEP_METRICS

    class Infos(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.episodes: list[list[dict]] = []

        def reset(self, **kw):
            self.episodes.append([])
            return self.env.reset(**kw)

        def step(self, action):
            out = self.env.step(action)
            self.episodes[-1].append(dict(out[-1]))
            return out

    env = Infos(gym.make("AESFlock-v1").unwrapped)
    model = paper_ddpg(env, imitation=False, n_envs=1, episode_steps=4, learning_starts=4,
                       buffer_size=50, batch_size=4)
    path = tmp_path / "deep" / "er" / "episodes.csv"
    model.learn(8, callback=FlockMetricsCallback(csv_path=path))
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    for row, infos in zip(rows, env.episodes):
        assert int(row["length"]) == len(infos) == 4
        for m in STEP_METRICS:
            assert float(row[f"mean_{m}"]) == pytest.approx(np.mean([i[m] for i in infos]))
            assert float(row[f"final_{m}"]) == pytest.approx(infos[-1][m])
    # A second callback on the same file (a resumed run's) appends under the one header.
    model.learn(8, callback=FlockMetricsCallback(csv_path=path, start_episode=2),
                reset_num_timesteps=False)
    with open(path, newline="") as f:
        assert [int(r["episode"]) for r in csv.DictReader(f)] == [1, 2, 3, 4]
    assert path.read_text().count("episode,") == 1
