"""paper_ddpg, FlockMetricsCallback, saving and loading, checkpoints, evaluation."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import (
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
    VectorizedActionNoise,
)
from stable_baselines3.common.vec_env import VecMonitor

from sb3_flocking import (
    ActionMeanReward,
    AESFlockEnv,
    FlockMetricsCallback,
    FlockPolicy,
    paper_ddpg,
)
from sb3_flocking.callbacks import CSV_FIELDS, SCALAR_FIELDS
from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.ddpg import make_flock_env
from sb3_flocking.modelspec import FlockModelSpec
from sb3_flocking.runfiles import list_checkpoints, load_replay_buffer, write_checkpoint

th.set_num_threads(1)
TINY = dict(learning_starts=30, buffer_size=1000, device="cpu")


class RecordRaw(gym.Wrapper):
    """Records the env's own reward and the action, inside ActionMeanReward."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.episodes: list[list[tuple[float, np.ndarray]]] = []

    def reset(self, **kw):
        self.episodes.append([])
        return self.env.reset(**kw)

    def step(self, action):
        out = self.env.step(action)
        self.episodes[-1].append((float(out[1]), np.array(action, dtype=np.float64)))
        return out


def test_paper_ddpg_defaults_and_wrapping() -> None:
    model = paper_ddpg("AESFlock-v0", buffer_size=100)
    assert model.policy_class is FlockPolicy
    assert model.learning_rate == pytest.approx(1e-4) and model.batch_size == 32
    noise = model.action_noise
    assert isinstance(noise, OrnsteinUhlenbeckActionNoise)
    assert noise._theta == pytest.approx(0.15)
    np.testing.assert_allclose(noise._sigma, 0.2)
    mon = model.env.envs[0]
    assert isinstance(mon, Monitor) and isinstance(mon.env, ActionMeanReward)
    assert isinstance(mon.env.env, gym.wrappers.TimeLimit)
    assert mon.env.env._max_episode_steps == 1000  # the registered limit, untouched
    assert model.env_config == AESFlockEnv().config.to_dict()
    assert model.train_seeds == [0] and model.action_weight == 1.0
    normal = paper_ddpg("AESFlock100Individual-v0", noise="normal", seed=3, buffer_size=10,
                        noise_sigma=0.1, action_weight=2.0)
    assert isinstance(normal.action_noise, NormalActionNoise)
    assert normal.action_noise._sigma.shape == (300,)
    np.testing.assert_allclose(normal.action_noise._sigma, 0.1)
    assert normal.env.envs[0].env.weight == 2.0
    assert paper_ddpg("AESFlock-v0", noise="none", buffer_size=10).action_noise is None
    # An instance (gym.make, with its own TimeLimit) and overrides.
    inst = paper_ddpg(gym.make("AESFlock-v0"), batch_size=8, buffer_size=10,
                      env_kwargs=None, learning_rate=3e-4)
    assert inst.batch_size == 8 and inst.learning_rate == 3e-4
    assert inst.max_episode_steps == 1000


def test_paper_ddpg_bad_arguments() -> None:
    with pytest.raises(ValueError, match="noise must be one of 'ou', 'normal', 'swarm', 'pink', 'none'"):
        paper_ddpg("AESFlock-v0", noise="brown", buffer_size=10)
    with pytest.raises(ValueError, match="unknown env ID 'Nope-v0'"):
        paper_ddpg("Nope-v0")
    with pytest.raises(ValueError, match="not a flocking env"):
        paper_ddpg("CartPole-v1")
    with pytest.raises(ValueError, match="n_envs must be an int >= 1"):
        paper_ddpg("AESFlock-v0", n_envs=0)
    with pytest.raises(ValueError, match="noise_sigma must be >= 0"):
        paper_ddpg("AESFlock-v0", noise_sigma=-1, buffer_size=10)
    # SB3's own arguments, which SB3 takes as they come (a minibatch of 0 trained quietly).
    for kw, message in ((dict(batch_size=0), "batch_size must be an int >= 1, got 0"),
                        (dict(buffer_size=0), "buffer_size must be an int >= 1, got 0"),
                        (dict(learning_starts=-1), "learning_starts must be an int >= 0"),
                        (dict(gamma=5.0), r"gamma must be in \[0, 1\], got 5.0"),
                        (dict(tau=-1.0), "tau must be >= 0"),
                        (dict(seed="a"), "seed must be an int, got 'a'"),
                        (dict(seed=-1), "seed must be an int >= 0"),
                        (dict(device="bogus"), "device must be a torch device")):
        with pytest.raises(ValueError, match=message):
            paper_ddpg("AESFlock-v0", **{"buffer_size": 10, **kw})
    # Their edges are allowed: a discount and a soft update of 1, no warm-up, and a
    # schedule for the rate (SB3's), which only a number is checked as.
    edge = paper_ddpg("AESFlock-v0", buffer_size=1, batch_size=1, learning_starts=0,
                      gamma=1.0, tau=1.0, learning_rate=lambda progress: 1e-4 * progress)
    assert (edge.gamma, edge.tau, edge.learning_starts, edge.batch_size) == (1.0, 1.0, 0, 1)
    assert edge.lr_schedule(0.5) == pytest.approx(5e-5)
    with pytest.raises(ValueError, match="learning_rate must be > 0, got -0.001"):
        paper_ddpg("AESFlock-v0", buffer_size=10, learning_rate=-1e-3)


def test_vectorised_training_env() -> None:
    from sb3_flocking.envs.vec_env import AESFlockVecEnv
    from sb3_flocking.vec_wrappers import VecActionMeanReward

    model = paper_ddpg("AESFlock-v0", n_envs=3, seed=5, episode_steps=40,
                       action_weight=2.0, **TINY)
    env = model.get_env()
    assert isinstance(env, VecMonitor)
    assert isinstance(env.venv, VecActionMeanReward) and env.venv.weight == 2.0
    assert isinstance(env.venv.venv, AESFlockVecEnv)
    assert env.venv.venv.max_episode_steps == 40
    assert isinstance(model.action_noise, VectorizedActionNoise)
    assert model.train_seeds == [5, 6, 7]
    cb = FlockMetricsCallback()
    model.learn(240, callback=cb)  # 80 steps of each sub-env: 2 episodes each
    assert len(cb.episodes) == 6 and all(r["length"] == 40 for r in cb.episodes)
    assert sorted({r["env_index"] for r in cb.episodes}) == [0, 1, 2]
    monitor_returns = sorted(ep["r"] for ep in model.ep_info_buffer)
    np.testing.assert_allclose(sorted(r["return"] for r in cb.episodes), monitor_returns,
                               atol=1e-4)


@pytest.mark.parametrize("mode", ["collective", "individual"])
def test_tiny_learn_logs_every_scalar(mode: str, tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    raw = RecordRaw(AESFlockEnv(n_robots=25, action_mode=mode))
    model = paper_ddpg(raw, seed=1, episode_steps=50, action_weight=2.0,
                       tensorboard_log=str(tmp_path / "tb"), **TINY)
    csv_path = tmp_path / "episodes.csv"
    cb = FlockMetricsCallback(csv_path=csv_path)
    model.learn(200, callback=cb)

    # CSV: one row per episode, every column filled.
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4]
    assert list(rows[0]) == list(CSV_FIELDS)
    for r in rows:
        assert all(r[k] != "" for k in CSV_FIELDS)
        assert math.isfinite(float(r["q_value"]))
        assert int(r["length"]) == 50
    # The logged return is the sum of every reward term, the action-mean term included.
    low, high = raw.action_space.low.astype(np.float64), raw.action_space.high.astype(np.float64)
    for r, episode in zip(rows, raw.episodes):
        env_sum = sum(rew for rew, _ in episode)
        action_sum = sum(2.0 * np.mean((np.clip(a, low, high) - low) / (high - low))
                         for _, a in episode)
        assert action_sum > 0
        assert float(r["return"]) == pytest.approx(env_sum + action_sum, rel=1e-6)  # float32 steps
        assert float(r["action_reward"]) == pytest.approx(action_sum, rel=1e-9)
    monitor = [ep["r"] for ep in model.ep_info_buffer]
    np.testing.assert_allclose([float(r["return"]) for r in rows], monitor, atol=1e-5)

    # TensorBoard: every scalar, one value per episode, against the episode number.
    (run,) = (tmp_path / "tb").iterdir()
    acc = EventAccumulator(str(run))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for name in SCALAR_FIELDS:
        assert f"episode/{name}" in tags
        events = acc.Scalars(f"episode/{name}")
        assert [e.step for e in events] == [1, 2, 3, 4]
    q = [e.value for e in acc.Scalars("episode/q_value")]
    np.testing.assert_allclose(q, [float(r["q_value"]) for r in rows], rtol=1e-5)
    for name in ("return", "mean_global_force", "mean_alignment", "mean_polarisation",
                 "mean_mean_strain", "time_to_flock"):
        assert f"episode/{name}" in tags


def test_logged_time_to_flock_keeps_a_fraction(tmp_path: Path) -> None:
    """At dt = 0.5 a swarm flocks at a half time unit: the row and the CSV say the env's time
    (488.5), not its whole part."""
    from gymnasium.wrappers import TimeLimit

    class LastInfo(gym.Wrapper):
        def step(self, action):
            out = super().step(action)
            self.last = out[-1]
            return out

    raw = LastInfo(AESFlockEnv(dt=0.5))
    model = DDPG("MlpPolicy", Monitor(TimeLimit(raw, 1200)), learning_starts=0,
                 gradient_steps=0, buffer_size=1300, seed=2, device="cpu")
    with th.no_grad():  # an actor that holds the middle of the box
        for p in model.actor.mu[-2].parameters():
            p.zero_()
    csv_path = tmp_path / "episodes.csv"
    cb = FlockMetricsCallback(csv_path=csv_path, q_value=False)
    model.learn(1200, callback=cb)
    ttf = raw.last["time_to_flock"]
    assert ttf > 0 and ttf != int(ttf)  # flocked, at a fraction of a time unit
    (row,) = cb.episodes
    assert row["time_to_flock"] == ttf and row["flocked"] == 1
    with open(csv_path, newline="") as f:
        (logged,) = csv.DictReader(f)
    assert float(logged["time_to_flock"]) == ttf


def test_q_value_is_critic_of_actor_on_visited_states() -> None:
    from sb3_flocking.callbacks import q_value_estimate

    class Keep(FlockMetricsCallback):
        def _q_estimate(self, observations):
            self.kept = np.stack(observations)
            obs = th.as_tensor(self.kept)
            with th.no_grad():  # the critic as it is now, at the episode's end
                self.expected = self.model.critic(obs, self.model.actor(obs))[0].mean().item()
            self.last_obs_at_end = self.model._last_obs.copy()
            return super()._q_estimate(observations)

    model = paper_ddpg("AESFlock-v0", seed=0, episode_steps=40, **TINY)
    cb = Keep()
    model.learn(40, callback=cb)
    assert cb.kept.shape == (40, 3, 5, 5)
    # The visited states are those the actions were taken in: the reset observation first.
    assert not np.array_equal(cb.kept[0], cb.kept[1])
    np.testing.assert_array_equal(cb.kept[-1], cb.last_obs_at_end[0])
    assert cb.episodes[0]["q_value"] == pytest.approx(cb.expected, rel=1e-5)
    expected = cb.expected
    with th.no_grad():
        obs = th.as_tensor(cb.kept)
        expected = model.critic(obs, model.actor(obs))[0].mean().item()
    assert q_value_estimate(model, cb.kept, batch=7) == pytest.approx(expected, rel=1e-5)


def test_same_seed_same_run() -> None:
    def run() -> list[th.Tensor]:
        model = paper_ddpg("AESFlock-v0", seed=7, episode_steps=40, **TINY)
        model.learn(80)
        return [p.detach().clone() for p in model.policy.parameters()]

    a, b = run(), run()
    assert all(th.equal(x, y) for x, y in zip(a, b))


def _script(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=180)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.mark.parametrize("mode", ["collective", "individual"])
def test_save_then_plain_load_in_fresh_process(mode: str, tmp_path: Path) -> None:
    env_id = "AESFlock-v0" if mode == "collective" else "AESFlockIndividual-v0"
    model = paper_ddpg(env_id, seed=2, episode_steps=30, **TINY)
    model.learn(60)
    path = tmp_path / "model.zip"
    model.save(path)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(5, 3, 5, 5)).astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    expected, _ = model.predict(obs, deterministic=True)
    code = (
        "import json, numpy as np, warnings\n"
        "warnings.simplefilter('error')\n"
        "import torch; torch.set_num_threads(1)  # as here: same float rounding\n"
        "from stable_baselines3 import DDPG\n"
        f"m = DDPG.load({str(path)!r})\n"
        f"a, _ = m.predict(np.load({str(tmp_path / 'obs.npy')!r}), deterministic=True)\n"
        f"np.save({str(tmp_path / 'actions.npy')!r}, a)\n"
        "print(json.dumps({'env_config': m.env_config, 'w': m.action_weight,\n"
        "                  'steps': m.max_episode_steps, 'policy': type(m.policy).__name__}))\n"
        # Evaluation from the file alone.
        "from sb3_flocking.evaluation import evaluate_model\n"
        "from sb3_flocking.modelspec import load_flock_model\n"
        f"ev = evaluate_model(load_flock_model({str(path)!r}), episodes=2, episode_steps=20)\n"
        "print(len(ev.policy), len(ev.baseline), ev.spec.config.action_mode)\n"
    )
    first, second = _script(code).splitlines()
    info = json.loads(first)
    np.testing.assert_array_equal(np.load(tmp_path / "actions.npy"), expected)
    assert info["env_config"] == model.env_config
    assert info["policy"] == "FlockPolicy" and info["steps"] == 30 and info["w"] == 1.0
    assert second.split() == ["2", "2", mode]


def test_evaluate_model_uses_unseen_seeds_and_matches_single_env(tmp_path: Path) -> None:
    model = paper_ddpg("AESFlock-v0", seed=0, episode_steps=30, **TINY)
    ev = evaluate_model(model, episodes=2, episode_steps=25)
    assert ev.seeds == (1_000_000, 1_000_001)
    assert not set(ev.seeds) & set(model.train_seeds)
    with pytest.raises(ValueError, match="include training seed"):
        evaluate_model(model, episodes=2, seed=0)
    # The first policy episode equals a plain single-env rollout on the same seed.
    env = ActionMeanReward(AESFlockEnv(), 1.0)
    obs, _ = env.reset(seed=1_000_000)
    total = 0.0
    for _ in range(25):
        obs, r, term, trunc, info = env.step(model.predict(obs, deterministic=True)[0])
        total += r
    assert ev.policy[0].episode_return == pytest.approx(total, rel=1e-5)
    assert ev.policy[0].final_global_force == pytest.approx(info["global_force"], rel=1e-6)
    # The baseline holds the mid gains.
    env = ActionMeanReward(AESFlockEnv(), 1.0)
    env.reset(seed=1_000_001)
    total = sum(env.step(np.array([1.0, 1.5, 0.035], np.float32))[1] for _ in range(25))
    assert ev.baseline[1].episode_return == pytest.approx(total, rel=1e-6)
    d = ev.to_dict()
    json.dumps(d, allow_nan=False)
    assert set(d["policy"]) == {"return", "final_global_force", "final_alignment",
                                "final_polarisation", "time_to_flock", "flocked",
                                "time_to_flock_shape", "flocked_shape"}  # evaluate tracks it


def test_spec_is_inferred_for_a_plain_sb3_model(tmp_path: Path) -> None:
    model = DDPG(FlockPolicy, AESFlockEnv(n_robots=100, action_mode="individual"),
                 buffer_size=10, seed=4)
    spec = FlockModelSpec.from_model(model)
    assert spec.inferred and spec.config.n_robots == 100
    assert spec.config.action_mode == "individual" and spec.train_seeds == (4,)
    model.save(tmp_path / "plain.zip")
    assert load_flock_model(tmp_path / "plain.zip").policy_class is FlockPolicy


def test_a_guessed_env_is_said(tmp_path: Path, capsys) -> None:
    """A model made with plain SB3 carries no env: env_for and evaluate_model warn that they
    take v0's default env of its N and mode; the command line says it once, as a note."""
    import warnings

    from sb3_flocking import env_for
    from sb3_flocking.cli import main
    from sb3_flocking.modelspec import GuessedEnvWarning

    model = DDPG("MlpPolicy", gym.make("AESFlock-v1"), buffer_size=10, seed=4)
    model.save(tmp_path / "plain.zip")
    with pytest.warns(GuessedEnvWarning, match=r"plain.zip carries no env configuration; "
                      r"assuming the defaults for N=25 collective .* \(the paper's v0 env\)"):
        env = env_for(tmp_path / "plain.zip")
    assert env.unwrapped.config.integrator == "euler"  # v0's, not the v1 it trained on
    with pytest.warns(GuessedEnvWarning, match="the model carries no env configuration"):
        evaluate_model(model, episodes=1, episode_steps=5, baseline=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GuessedEnvWarning)
        assert main(["evaluate", str(tmp_path / "plain.zip"), "--episodes", "1",
                     "--episode-steps", "5", "--no-baseline"]) == 0
        env_for(paper_ddpg("AESFlock-v1", imitation=False, buffer_size=10))  # it has its env
    notes = [line for line in capsys.readouterr().err.splitlines() if "carries no env" in line]
    assert len(notes) == 1 and notes[0].startswith(f"note: {tmp_path / 'plain.zip'} carries")


def test_checkpoints_are_complete_and_pruned(tmp_path: Path) -> None:
    model = paper_ddpg("AESFlock-v0", seed=0, episode_steps=30, **TINY)
    model.learn(40)
    for _ in range(3):
        write_checkpoint(model, tmp_path)
        model.num_timesteps += 10
    ckpts = list_checkpoints(tmp_path)
    assert [p.name for p in ckpts] == ["step-000000000050", "step-000000000060"]
    assert not [p for p in (tmp_path / "checkpoints").iterdir() if p.name.startswith(".")]
    loaded = DDPG.load(ckpts[-1] / "model.zip")
    load_replay_buffer(loaded, ckpts[-1] / "replay_buffer.npz")
    assert loaded.replay_buffer.size() == model.replay_buffer.size() > 0


def test_a_checkpoint_of_the_same_step_is_never_missing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A resumed run stopped before its first step writes its step's checkpoint again. The
    old one stays findable throughout: restored if the write is interrupted, found aside if
    a kill falls between the two renames, and gone once the new one is in place."""
    import sb3_flocking.runfiles as runfiles

    model = paper_ddpg("AESFlock-v0", seed=0, episode_steps=30, **TINY)
    model.learn(40)
    first = write_checkpoint(model, tmp_path)
    (first / "marker").write_text("the first checkpoint's folder")  # not a timestamp: exact
    real = os.replace
    calls: list[str] = []

    def interrupted(src: Any, dst: Any) -> None:
        calls.append(Path(dst).name)
        if len(calls) == 2:  # the new folder's move into place
            raise KeyboardInterrupt
        real(src, dst)

    monkeypatch.setattr(runfiles.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_checkpoint(model, tmp_path)
    monkeypatch.setattr(runfiles.os, "replace", real)
    assert calls[0] == "step-000000000040-replaced"
    assert list_checkpoints(tmp_path) == [first]  # put back
    assert (first / "marker").is_file()  # the first folder itself
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [first.name]

    aside = first.with_name(first.name + "-replaced")
    real(first, aside)  # what a kill between the two renames leaves
    assert list_checkpoints(tmp_path) == [aside]
    assert write_checkpoint(model, tmp_path) == first
    assert list_checkpoints(tmp_path) == [first] and not aside.exists()
    assert not (first / "marker").exists()  # the new one


def test_make_flock_env_wraps_an_instance_once() -> None:
    env, spec = make_flock_env(ActionMeanReward(AESFlockEnv(n_robots=100), 3.0))
    chain = []
    e = env
    while isinstance(e, gym.Wrapper):
        chain.append(type(e))
        e = e.env
    assert chain[0] is Monitor and chain.count(ActionMeanReward) == 1
    assert gym.wrappers.TimeLimit in chain
    assert spec.action_weight == 3.0 and spec.config.n_robots == 100
    assert spec.max_episode_steps == 1000
    with pytest.raises(ValueError, match="Monitor without ActionMeanReward .* action_weight=1.0"):
        make_flock_env(Monitor(AESFlockEnv()))
    # With w_a = 0 the monitor's returns miss nothing: taken as it is.
    monitored = Monitor(gym.wrappers.TimeLimit(AESFlockEnv(), 100))
    env, spec = make_flock_env(monitored, action_weight=0.0)
    assert env is monitored and spec.action_weight == 0.0 and spec.max_episode_steps == 100
    # A TimeLimit outside a Monitor would end episodes that the monitor never records.
    with pytest.raises(ValueError, match="Monitor without a TimeLimit inside it"):
        make_flock_env(Monitor(AESFlockEnv()), action_weight=0.0)


@pytest.mark.parametrize("n_envs", [1, 2])
def test_make_flock_env_gives_the_env_and_the_spec_one_config(n_envs: int) -> None:
    """The walk: the FlockConfig is made once, and the env holds that object, not a rebuild."""
    from sb3_flocking.envs.config import FlockConfig

    env, spec = make_flock_env(FlockConfig(n_robots=9), n_envs=n_envs, env_kwargs={"dt": 2.0})
    held = env.unwrapped.config if n_envs == 1 else env.get_attr("config")
    assert (held if n_envs == 1 else held[0]) is spec.config
    assert spec.config == FlockConfig(n_robots=9, dt=2.0)
    given = FlockConfig(n_robots=9)
    assert make_flock_env(given, n_envs=n_envs)[1].config is given


def test_load_flock_model_reads_the_algorithm_from_the_file(tmp_path: Path) -> None:
    from stable_baselines3 import SAC, TD3

    from sb3_flocking import FlockCNN
    from sb3_flocking.modelspec import spec_from_env

    env, _ = make_flock_env("AESFlock-v0", episode_steps=20)
    models = {
        "ddpg": DDPG(FlockPolicy, env, buffer_size=10),
        "td3": TD3(FlockPolicy, env, buffer_size=10),
        "sac": SAC("MlpPolicy", env, buffer_size=10,
                   policy_kwargs=dict(features_extractor_class=FlockCNN, net_arch=[200],
                                      normalize_images=False)),
    }
    for name, model in models.items():
        spec_from_env(env).attach(model)
        model.save(tmp_path / f"{name}.zip")
        loaded = load_flock_model(tmp_path / f"{name}.zip")
        assert type(loaded) is type(model)
        ev = evaluate_model(loaded, episodes=1, baseline=False)
        assert ev.episode_steps == 20 and ev.policy[0].length == 20


# ---------------------------------------------------------------------------- issue 13


def test_paper_ddpg_sets_one_torch_thread() -> None:
    """Item 4: the README one-liner runs on one torch thread (torch's default of one per
    core makes these small networks many times slower)."""
    before = th.get_num_threads()
    try:
        th.set_num_threads(2)
        paper_ddpg("AESFlock-v0", buffer_size=10)
        assert th.get_num_threads() == 1
        th.set_num_threads(2)
        paper_ddpg("AESFlock-v0", buffer_size=10, threads=None)
        assert th.get_num_threads() == 2
        paper_ddpg("AESFlock-v0", buffer_size=10, threads=3)
        assert th.get_num_threads() == 3
        with pytest.raises(ValueError, match="threads must be an int >= 1, got 0"):
            paper_ddpg("AESFlock-v0", buffer_size=10, threads=0)
    finally:
        th.set_num_threads(before)


def test_make_flock_env_puts_the_action_term_inside_a_given_vec_monitor() -> None:
    """Item 13: a monitored VecEnv without the term inside is refused, not wrapped wrongly;
    n_envs that contradicts the VecEnv is refused; a correct stack is kept as it is."""
    from sb3_flocking import AESFlockVecEnv
    from sb3_flocking.vec_wrappers import VecActionMeanReward

    with pytest.raises(ValueError, match="VecMonitor .* without the action term inside"):
        make_flock_env(VecMonitor(AESFlockVecEnv(2, n_robots=25)))
    with pytest.raises(ValueError, match="outside its VecMonitor"):
        make_flock_env(VecActionMeanReward(VecMonitor(AESFlockVecEnv(2, n_robots=25)), 2.0))
    with pytest.raises(ValueError, match="n_envs=4, but the given VecEnv has 2 envs"):
        make_flock_env(AESFlockVecEnv(2, n_robots=25), n_envs=4)
    good = VecMonitor(VecActionMeanReward(AESFlockVecEnv(2, n_robots=25), 2.0))
    env, spec = make_flock_env(good, n_envs=2)
    assert env is good and spec.action_weight == 2.0
    bare, spec = make_flock_env(AESFlockVecEnv(2, n_robots=25), action_weight=1.5)
    assert [type(v).__name__ for v in (bare, bare.venv, bare.venv.venv)] == [
        "VecMonitor", "VecActionMeanReward", "AESFlockVecEnv"]
    assert spec.action_weight == 1.5
    # A VecEnv of envs that already add the term gets no second one.
    from stable_baselines3.common.vec_env import DummyVecEnv

    dummy = DummyVecEnv([lambda: Monitor(ActionMeanReward(AESFlockEnv(), 2.5))])
    env, spec = make_flock_env(dummy)
    assert env is dummy and spec.action_weight == 2.5



def test_sb3_make_vec_env_trains_with_the_v1_recipe() -> None:
    """SB3's make_vec_env puts a Monitor in every sub-env; v1's recipe has w_a = 0, so the
    monitor's returns are whole and paper_ddpg takes the VecEnv as it is."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_flocking import paper_ddpg

    venv = make_vec_env("AESFlock-v1", n_envs=2)
    model = paper_ddpg(venv, imitation=False, buffer_size=100, learning_starts=10)
    assert model.get_env() is venv and model.n_envs == 2
    model.learn(20)
    with pytest.raises(ValueError, match="action_weight=1.0 its logged returns would miss"):
        paper_ddpg(make_vec_env("AESFlock-v0", n_envs=2), buffer_size=100)


def test_spec_finds_the_action_weight_in_a_subproc_vec_env() -> None:
    """Item 12: rl-zoo3's --vec-env subproc keeps each env in another process."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from sb3_flocking.modelspec import spec_from_env

    venv = SubprocVecEnv([_zoo_like_env] * 2)  # each env: Monitor(ActionMeanReward(...))
    try:
        assert spec_from_env(venv).action_weight == 2.5
    finally:
        venv.close()


def _zoo_like_env() -> gym.Env:
    from sb3_flocking.zoo import action_mean_reward

    return action_mean_reward(Monitor(gym.make("AESFlock-v0")), weight=2.5)


def _tiny_run(steps: int, **kw) -> "TrainConfig":
    from sb3_flocking.train_config import TrainConfig

    return TrainConfig(total_steps=steps, episode_steps=40, learning_starts=40, buffer_size=2000,
                       checkpoint_every=0, seed=3).replace(**kw)


def _run(config, out: Path, resume: bool = False):
    from sb3_flocking.training import run_training

    return run_training(config, out, resume=resume, progress_bar=False, log=lambda m: None,
                        handle_signals=False)


def _weights(path: Path) -> dict[str, th.Tensor]:
    return DDPG.load(path).policy.state_dict()


def test_checkpoint_holds_only_the_filled_transitions(tmp_path: Path) -> None:
    """Item 16: a checkpoint's buffer costs what it holds, and loads back the same contents."""
    from sb3_flocking.runfiles import REPLAY_BUFFER_FILE, save_replay_buffer

    model = paper_ddpg("AESFlock-v0", seed=0, episode_steps=30, learning_starts=30,
                       buffer_size=5000)
    model.learn(70)
    buf = model.replay_buffer
    assert buf.pos == 70 and not buf.full
    (ckpt,) = [write_checkpoint(model, tmp_path)]
    assert not (ckpt / "replay_buffer.pkl").exists()
    umask = os.umask(0)
    os.umask(umask)  # a checkpoint folder has the usual mode, as the run's others (not 0700)
    assert stat.S_IMODE(ckpt.stat().st_mode) == 0o777 & ~umask
    per_transition = sum(a.nbytes for a in vars(buf).values()
                         if isinstance(a, np.ndarray) and a.shape[:1] == (5000,)) // 5000
    size = (ckpt / REPLAY_BUFFER_FILE).stat().st_size
    assert 70 * per_transition <= size < 70 * per_transition + 4096
    fresh = paper_ddpg("AESFlock-v0", seed=1, episode_steps=30, buffer_size=5000)
    load_replay_buffer(fresh, ckpt / REPLAY_BUFFER_FILE)
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        assert np.array_equal(getattr(fresh.replay_buffer, name), getattr(buf, name)), name
    assert (fresh.replay_buffer.pos, fresh.replay_buffer.full) == (70, False)
    # A buffer that has wrapped around is stored whole, with its write position.
    buf.pos, buf.full = 7, True
    save_replay_buffer(buf, tmp_path / "full.npz")
    load_replay_buffer(fresh, tmp_path / "full.npz")
    assert (fresh.replay_buffer.pos, fresh.replay_buffer.full) == (7, True)
    small = paper_ddpg("AESFlock-v0", buffer_size=100)
    with pytest.raises(ValueError, match="5000 x 1 envs, but the model's holds 100 x 1"):
        load_replay_buffer(small, tmp_path / "full.npz")


@pytest.mark.parametrize(("stop", "n_envs"), [(80, 1), (110, 1), (110, 2)])
def test_a_resumed_run_ends_as_an_uninterrupted_one(stop: int, n_envs: int, tmp_path: Path) -> None:
    """Item 17: stopping at ``stop`` (an episode boundary, or the middle of one) and resuming
    to 200 steps gives the run that went straight to 200: the same weights, episodes.csv and
    training seeds."""
    kw = {"n_envs": n_envs, "action_mode": "individual"} if n_envs > 1 else {}
    _run(_tiny_run(200, **kw), tmp_path / "straight")
    _run(_tiny_run(stop, **kw), tmp_path / "resumed")
    _run(_tiny_run(200, **kw), tmp_path / "resumed", resume=True)
    a, b = _weights(tmp_path / "straight" / "model.zip"), _weights(tmp_path / "resumed" / "model.zip")
    assert a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)
    assert (tmp_path / "straight" / "episodes.csv").read_text() == (
        tmp_path / "resumed" / "episodes.csv").read_text()
    for run in ("straight", "resumed"):
        assert DDPG.load(tmp_path / run / "model.zip").train_seeds == list(range(3, 3 + n_envs))
    # SB3's progress.csv too: the rows logged before the stop are kept (SB3's logger alone
    # opens the file anew), and the logs fall at the same steps as the straight run's.
    from sb3_flocking.callbacks import PROGRESS_STEPS

    def logged_steps(run: str) -> list[str]:
        with open(tmp_path / run / "tensorboard" / "progress.csv", newline="") as f:
            return [row[PROGRESS_STEPS] for row in csv.DictReader(f)]

    straight = logged_steps("straight")
    assert straight and logged_steps("resumed") == straight
    assert any(int(t) <= stop for t in straight) and any(int(t) > stop for t in straight)


def test_resume_refuses_to_restart_a_run_whose_checkpoints_are_gone(tmp_path: Path) -> None:
    """A finished run (or one past its first checkpoint) without checkpoints is not trained
    again from step 0 over its own files; a run killed before its first checkpoint is."""
    from sb3_flocking.runfiles import CHECKPOINT_DIR
    from sb3_flocking.training import RunSetupError

    out = tmp_path / "run"
    _run(_tiny_run(120, checkpoint_every=50), out)
    shutil.rmtree(out / CHECKPOINT_DIR)
    model, episodes = (out / "model.zip").read_bytes(), (out / "episodes.csv").read_text()
    with pytest.raises(RunSetupError, match=r"no checkpoint there to continue from, but the "
                       r"run went further \(model.zip, a finished run\)"):
        _run(_tiny_run(200, checkpoint_every=50), out, resume=True)
    (out / "model.zip").rename(tmp_path / "moved.zip")
    with pytest.raises(RunSetupError, match=r"episodes.csv up to step 1[0-9][0-9], past the "
                       r"first checkpoint at 50"):
        _run(_tiny_run(200, checkpoint_every=50), out, resume=True)
    assert (tmp_path / "moved.zip").read_bytes() == model
    assert (out / "episodes.csv").read_text() == episodes
    # Killed before its first checkpoint: its episodes end before step 50; it starts again.
    first = tmp_path / "first"
    _run(_tiny_run(45, checkpoint_every=0), first)
    shutil.rmtree(first / CHECKPOINT_DIR)
    (first / "model.zip").unlink()
    _run(_tiny_run(120, checkpoint_every=50), first, resume=True)
    assert DDPG.load(first / "model.zip").num_timesteps == 120


def test_resume_refuses_other_settings_than_the_runs(tmp_path: Path) -> None:
    """run_training itself (not only the CLI) keeps a resumed run's settings: only
    RESUMABLE's may change, and config.json is left as it was."""
    from sb3_flocking.training import RunSetupError

    out = tmp_path / "run"
    _run(_tiny_run(80), out)
    saved = (out / "config.json").read_text()
    with pytest.raises(RunSetupError, match=r"batch_size=16 does not match the run's 32; "
                       r"env.n_robots=36 does not match the run's 25; env.grid_shape=\[6, 6\] "
                       r"does not match the run's \[5, 5\] \(config.json\); only "
                       r"checkpoint_every, device, threads, total_steps may change"):
        _run(_tiny_run(120, batch_size=16, n_robots=36), out, resume=True)
    assert (out / "config.json").read_text() == saved
    _run(_tiny_run(120, checkpoint_every=40), out, resume=True)  # RESUMABLE's may change
    assert DDPG.load(out / "model.zip").num_timesteps == 120


def test_resume_skips_a_row_that_a_hard_kill_cut_off(tmp_path: Path) -> None:
    """A torn last row of episodes.csv (killed while writing it) is dropped on resume, and the
    run ends as the uninterrupted one."""
    _run(_tiny_run(200), tmp_path / "straight")
    out = tmp_path / "resumed"
    _run(_tiny_run(80), out)
    with open(out / "episodes.csv", "a") as f:
        f.write("3,1")
    _run(_tiny_run(200), out, resume=True)
    assert (out / "episodes.csv").read_text() == (
        tmp_path / "straight" / "episodes.csv").read_text()


def test_resume_from_a_checkpoint_without_state_records_its_seeds(tmp_path: Path) -> None:
    """Item 17: a checkpoint of an older version (no resume state, a pickled buffer) resumes
    with the env reset on seed + step, and that seed joins the model's training seeds."""
    from sb3_flocking.runfiles import REPLAY_BUFFER_FILE, RESUME_STATE_FILE

    out = tmp_path / "old"
    _run(_tiny_run(80), out)
    (ckpt,) = list_checkpoints(out)
    (ckpt / RESUME_STATE_FILE).unlink()
    model = DDPG.load(ckpt / "model.zip")
    load_replay_buffer(model, ckpt / REPLAY_BUFFER_FILE)
    model.save_replay_buffer(ckpt / "replay_buffer.pkl")  # SB3's own format
    (ckpt / REPLAY_BUFFER_FILE).unlink()
    _run(_tiny_run(120), out, resume=True)
    final = DDPG.load(out / "model.zip")
    assert final.train_seeds == [3, 83] and final.num_timesteps == 120
    # Resumed so again, it keeps the seeds that the first resume added.
    (ckpt,) = [c for c in list_checkpoints(out) if c.name.endswith("120")]
    (ckpt / RESUME_STATE_FILE).unlink()
    _run(_tiny_run(160), out, resume=True)
    assert DDPG.load(out / "model.zip").train_seeds == [3, 83, 123]


def test_a_small_model_file_acts_as_the_full_one(tmp_path: Path, capsys) -> None:
    """Item 20: save_small_model drops the optimiser state and the targets' own copies; the
    file loads with plain DDPG.load, load_flock_model and sb3-flocking evaluate, and acts
    exactly as the full model."""
    from sb3_flocking.cli import main
    from sb3_flocking.runfiles import atomic_save_model, save_small_model

    model = paper_ddpg("AESFlock100-v0", seed=2, learning_starts=20, buffer_size=100,
                       episode_steps=30)
    model.learn(40)
    atomic_save_model(model, tmp_path / "full.zip")
    save_small_model(model, tmp_path / "small.zip")
    assert "get_parameters" not in vars(model)
    # What is left out: the momentum buffers and the targets' weights.
    momentum = sum(t.numel() * t.element_size() for opt in (model.actor.optimizer,
                   model.critic.optimizer) for st in opt.state.values() for t in st.values()
                   if isinstance(t, th.Tensor))
    targets = sum(p.numel() * p.element_size() for net in (model.actor_target,
                  model.critic_target) for p in net.parameters())
    full, small = (tmp_path / "full.zip").stat().st_size, (tmp_path / "small.zip").stat().st_size
    assert momentum > 0 and full - small > 0.95 * (momentum + targets)
    loaded = load_flock_model(tmp_path / "small.zip")
    assert FlockModelSpec.from_model(loaded) == FlockModelSpec.from_model(model)
    for name, value in model.actor.state_dict().items():
        assert th.equal(loaded.actor.state_dict()[name], value), name
    for name, value in model.critic.state_dict().items():
        assert th.equal(loaded.critic.state_dict()[name], value), name
    DDPG.load(tmp_path / "small.zip", env=model.get_env()).learn(5)  # it trains on
    tables = []
    for name in ("full", "small"):
        assert main(["evaluate", str(tmp_path / f"{name}.zip"), "--episodes", "2",
                     "--episode-steps", "30"]) == 0
        tables.append(capsys.readouterr().out)
    assert tables[0] == tables[1]


def test_a_saved_model_trains_on_with_any_number_of_envs(tmp_path: Path) -> None:
    """The v1 recipe explores four swarms, each with its own noise process; a model file
    keeps one (file_noise), which SB3's learn vectorises again for the env it is loaded
    with. The vectorised noise of 4 broke a model loaded with one env, and the small model
    (best_model.zip) kept no noise, so it trained on without exploring."""
    from stable_baselines3.common.noise import VectorizedActionNoise

    from sb3_flocking import AESFlockVecEnv
    from sb3_flocking.noise import SwarmActionNoise
    from sb3_flocking.runfiles import atomic_save_model, save_small_model

    model = paper_ddpg("AESFlock-v1", imitation=False, buffer_size=200, learning_starts=10)
    model.learn(12)
    assert isinstance(model.action_noise, VectorizedActionNoise) and model.n_envs == 4
    before = repr(model.action_noise)
    atomic_save_model(model, tmp_path / "model.zip")
    save_small_model(model, tmp_path / "best_model.zip")
    assert repr(model.action_noise) == before  # the caller's model is left as it was
    for name in ("model.zip", "best_model.zip"):
        for env in (gym.make("AESFlock-v1"), AESFlockVecEnv.make("AESFlock-v1", 2)):
            loaded = DDPG.load(tmp_path / name, env=env)
            assert type(loaded.action_noise) is SwarmActionNoise, name
            loaded.learn(15)  # one env, or two: SB3 vectorises the one process
            n = loaded.get_env().num_envs
            noise = loaded.action_noise
            assert (noise() if n == 1 else np.stack(noise())).shape == ((3,) if n == 1 else (n, 3))


def test_a_device_the_machine_lacks_is_refused() -> None:
    """Item 7: SB3 would quietly train on the CPU."""
    from sb3_flocking.modelspec import check_device

    assert check_device("cpu") == th.device("cpu")
    assert check_device("auto").type in ("cpu", "cuda")
    with pytest.raises(ValueError, match="device must be a torch device .* got 'gpu'"):
        check_device("gpu")
    if not th.cuda.is_available():
        with pytest.raises(ValueError, match="finds no CUDA device here"):
            check_device("cuda")
        with pytest.raises(ValueError, match="finds no CUDA device here"):
            load_flock_model("any.zip", device="cuda")


def test_episode_steps_has_one_name_and_its_former_one_still_works() -> None:
    from sb3_flocking.modelspec import FlockModelSpec

    new = paper_ddpg("AESFlock-v0", seed=0, episode_steps=30)
    with pytest.warns(DeprecationWarning, match=r"max_episode_steps=\.\.\. is deprecated and "
                      r"will be removed in 0\.5\.0: use episode_steps="):
        old = paper_ddpg("AESFlock-v0", seed=0, max_episode_steps=30)
    assert FlockModelSpec.from_model(new) == FlockModelSpec.from_model(old)
    assert FlockModelSpec.from_model(new).max_episode_steps == 30
    with pytest.raises(ValueError, match="episode_steps and max_episode_steps"):
        paper_ddpg("AESFlock-v0", episode_steps=30, max_episode_steps=30)


def test_the_discount_of_a_run_reaches_the_agent() -> None:
    from sb3_flocking.ddpg import build_model
    from sb3_flocking.train_config import TrainConfig

    assert build_model(TrainConfig(gamma=0.999, buffer_size=100)).gamma == 0.999
    assert build_model(TrainConfig(buffer_size=100)).gamma == 0.99  # SB3's, as before


def test_an_episodes_csv_of_an_earlier_version_still_reads_truncates_and_plots(tmp_path: Path) -> None:
    """Before 0.3 the episode mean of the step metric ``mean_strain`` was the column
    ``mean_strain``; it is ``mean_mean_strain`` now, and the old files still work."""
    import csv

    from sb3_flocking.callbacks import OLD_CSV_FIELDS, read_episodes_csv, truncate_csv_after
    from sb3_flocking.evaluation import plot_learning_curve

    old_header = [{v: k for k, v in OLD_CSV_FIELDS.items()}.get(n, n) for n in CSV_FIELDS]
    assert "mean_strain" in old_header and "mean_mean_strain" in CSV_FIELDS
    path = tmp_path / "episodes.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(old_header)
        for episode, steps in ((1, 100), (2, 200), (3, 300)):
            w.writerow([episode, steps] + ["0.5"] * (len(old_header) - 2))
    assert truncate_csv_after(path, 200) == 2
    assert path.read_text().splitlines()[0] == ",".join(old_header)  # its own header kept
    rows = read_episodes_csv(path)
    assert [r["episode"] for r in rows] == ["1", "2"] and rows[0]["mean_mean_strain"] == "0.5"
    assert "mean_strain" not in rows[0]
    assert plot_learning_curve(path, tmp_path / "curve.png").stat().st_size > 0



def test_an_interrupt_while_episodes_csv_is_truncated_keeps_every_row(tmp_path: Path,
                                                                     monkeypatch) -> None:
    """Resuming rewrites ``episodes.csv`` whole or not at all: an interrupt before the new
    file is on disk leaves the old one, every row, and no temporary file beside it."""
    import os

    from sb3_flocking.callbacks import truncate_csv_after

    path = tmp_path / "episodes.csv"
    path.write_text("episode,timesteps\r\n1,100\r\n2,200\r\n3,300\r\n")
    before = path.read_bytes()

    def interrupted(fd: int) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        truncate_csv_after(path, 200)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["episodes.csv"]
    monkeypatch.undo()
    assert truncate_csv_after(path, 200) == 2
    assert path.read_text() == "episode,timesteps\n1,100\n2,200\n"
    # A row with more fields than the header (a rewrite torn by a hard kill) is dropped too.
    path.write_text("episode,timesteps\r\n1,100\r\n2,200,7\r\n")
    assert truncate_csv_after(path, 200) == 1
    assert path.read_text() == "episode,timesteps\n1,100\n"

def test_an_error_of_the_env_while_training_is_a_run_error(tmp_path: Path, monkeypatch) -> None:
    """A ValueError from inside learn (the env refusing something) while the networks are
    finite is a failure while running (the command line's exit 1), with the last checkpoint
    named, not a bad argument."""
    from sb3_flocking.training import RunError, RunSetupError

    calls = {"n": 0}
    step = AESFlockEnv.step

    def failing(self, action):
        calls["n"] += 1
        if calls["n"] > 60:
            raise ValueError("the env refuses this")
        return step(self, action)

    monkeypatch.setattr(AESFlockEnv, "step", failing)
    with pytest.raises(RunError, match=r"training stopped at step 60 \(the last complete "
                       r"checkpoint is .*step-000000000050\): the env refuses this") as err:
        _run(_tiny_run(120, checkpoint_every=50), tmp_path / "run")
    assert not isinstance(err.value, RunSetupError)


def test_a_resumed_runs_progress_bar_counts_the_whole_run() -> None:
    """The bar runs over ``total_steps`` from the steps the run has (SB3's starts at 0 with
    the steps still to go)."""
    from sb3_flocking.training import _RunProgressBar

    model = paper_ddpg("AESFlock-v0", episode_steps=30, buffer_size=10)
    model.num_timesteps = 300
    bar = _RunProgressBar()
    bar.init_callback(model)
    bar.locals = {"total_timesteps": 500}  # what learn() passes on: the run's own total
    bar._on_training_start()
    try:
        assert (bar.pbar.total, bar.pbar.n) == (500, 300)
    finally:
        bar.pbar.close()


def test_progress_csv_columns_do_not_follow_the_string_hash(tmp_path: Path) -> None:
    """SB3 adds a row's new columns in set order, which follows PYTHONHASHSEED: two runs of
    one seed wrote progress.csv's columns in other orders. They go in sorted."""
    code = (
        "import sys\n"
        "from sb3_flocking.callbacks import ContinuedCSVOutputFormat\n"
        "f = ContinuedCSVOutputFormat(sys.argv[1], 0)\n"
        "keys = ['time/total_timesteps', 'train/actor_loss', 'rollout/ep_rew_mean', "
        "'select/cost', 'train/critic_loss', 'time/fps', 'rollout/ep_len_mean']\n"
        "f.write({k: 1 for k in keys[:4]}, {k: None for k in keys[:4]}, 0)\n"
        "f.write({k: 2 for k in keys}, {k: None for k in keys}, 1)\n"
        "f.close()\n")
    headers = set()
    for seed in ("1", "2", "3", "4"):
        path = tmp_path / f"progress-{seed}.csv"
        subprocess.run([sys.executable, "-c", code, str(path)], check=True,
                       env={**os.environ, "PYTHONHASHSEED": seed})
        headers.add(path.read_text().splitlines()[0])
    (header,) = headers
    first, rest = header.split(",")[:4], header.split(",")[4:]
    assert first == sorted(first) and rest == sorted(rest)


def test_paper_ddpg_without_tensorboard_logs_to_stdout_and_makes_no_temp_folder(
        tmp_path, monkeypatch, capsys) -> None:
    """SB3's default logger makes an empty SB3-<date> folder in the temp dir at every learn
    call; the one builder's model logs as SB3 would (stdout at verbose 1), without it."""
    import tempfile

    from sb3_flocking import FlockConfig, paper_ddpg

    monkeypatch.delenv("SB3_LOGDIR", raising=False)  # conftest's: SB3 would use it
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    model = paper_ddpg(FlockConfig(n_robots=4), learning_starts=2, episode_steps=2, verbose=1)
    capsys.readouterr()  # the stdout of learn, not of the build, holds the table
    model.learn(8, log_interval=1)
    assert "time/" in capsys.readouterr().out  # SB3's table of the episode's values
    paper_ddpg(FlockConfig(n_robots=4), learning_starts=2).learn(4)
    made = lambda: sorted(p.name for p in tmp_path.iterdir()  # noqa: E731
                          if not p.name.startswith("torchinductor"))  # torch's own cache
    assert made() == []
    paper_ddpg(FlockConfig(n_robots=4), learning_starts=2,
               tensorboard_log=str(tmp_path / "tb")).learn(4)  # SB3's logger, as asked
    assert made() == ["tb"] and [p.name for p in (tmp_path / "tb").iterdir()] == ["DDPG_1"]


def test_stdout_logger_is_the_models_own(tmp_path, monkeypatch) -> None:
    """paper_ddpg's docstring: a ``tensorboard_log`` set on the model afterwards goes unused
    (the model keeps its logger), and a model loaded from a file has SB3's logger again,
    which follows the ``tensorboard_log`` given to ``load``."""
    import tempfile

    from stable_baselines3 import DDPG

    from sb3_flocking import FlockConfig, paper_ddpg

    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "temp"))
    (tmp_path / "temp").mkdir()
    model = paper_ddpg(FlockConfig(n_robots=4), learning_starts=2, episode_steps=2)
    own = model.logger
    model.tensorboard_log = str(tmp_path / "late")
    model.learn(4)
    assert model.logger is own and not (tmp_path / "late").exists()
    model.save(tmp_path / "model.zip")  # with the attribute: a loaded model follows it
    loaded = DDPG.load(tmp_path / "model.zip", env=model.get_env())
    loaded.learn(4)
    assert loaded.logger is not own
    assert [p.name for p in (tmp_path / "late").iterdir()] == ["DDPG_1"]
    DDPG.load(tmp_path / "model.zip", env=model.get_env(),
              tensorboard_log=str(tmp_path / "tb")).learn(4)
    assert [p.name for p in (tmp_path / "tb").iterdir()] == ["DDPG_1"]
    DDPG.load(tmp_path / "model.zip", env=model.get_env(), tensorboard_log=None).learn(4)
    assert [p.name[:4] for p in (tmp_path / "temp").iterdir()  # SB3's default logger's
            if not p.name.startswith("torchinductor")] == ["SB3-"]


def test_a_damaged_checkpoint_names_its_file_and_the_one_before_it(tmp_path) -> None:
    """A checkpoint is written whole; one damaged since is refused, naming the file that
    does not load, and the older checkpoint that may be whole."""
    from sb3_flocking.runfiles import RESUME_STATE_FILE, list_checkpoints
    from sb3_flocking.training import RunError

    out = tmp_path / "run"
    _run(_tiny_run(100, checkpoint_every=40), out)  # checkpoints at 40 and 80 (and the last)
    ckpts = list_checkpoints(out)
    assert len(ckpts) >= 2
    (ckpts[-1] / RESUME_STATE_FILE).write_bytes(b"garbage\n")
    with pytest.raises(RunError, match=(
            rf"cannot load checkpoint {re.escape(str(ckpts[-1]))}: its resume_state.pkl is "
            rf"damaged or was not written by this package \(\w+Error.*\); the checkpoint "
            rf"before it, {ckpts[-2].name}, may be whole: move {ckpts[-1].name} out of ")):
        _run(_tiny_run(160, checkpoint_every=40), out, resume=True)
    shutil.rmtree(ckpts[-1])  # as the message says: the run goes on from the one before
    from sb3_flocking.training import run_training

    said: list[str] = []
    result = run_training(_tiny_run(160, checkpoint_every=40), out, resume=True,
                          progress_bar=False, log=said.append, handle_signals=False)
    assert any(m.startswith(f"resuming from {ckpts[-2]} at step ") for m in said), said
    assert result.num_timesteps == 160  # model.zip of the first run had 100
    assert DDPG.load(out / "model.zip").num_timesteps == 160


def test_progress_csv_has_one_row_per_step_at_which_the_swarms_episodes_end(
        tmp_path: Path) -> None:
    """Four swarms whose episodes end together: one row of SB3's progress.csv at that step,
    with the train/ values and the four episodes counted (it wrote four alike rows, only the
    first with train/, counting 1, 2, 3 and 4 episodes)."""
    config = _tiny_run(320, n_envs=4)  # 40-step episodes: they end at 160 and 320 steps
    _run(config, tmp_path / "run")
    with open(tmp_path / "run" / "tensorboard" / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["time/total_timesteps"] for r in rows] == ["160", "320"]
    assert [r["time/episodes"] for r in rows] == ["4", "8"]
    assert all(r["train/actor_loss"] != "" for r in rows)


def test_a_vec_normalize_must_hold_the_action_term_and_the_monitor() -> None:
    """SB3 stores VecNormalize's original reward, from beneath it: a term or a monitor added
    outside it was never trained on (the term) or logged normalised returns (the monitor)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from sb3_flocking import AESFlockVecEnv
    from sb3_flocking.vec_wrappers import VecActionMeanReward

    def base() -> AESFlockVecEnv:
        return AESFlockVecEnv.make("AESFlock-v0", 1, max_episode_steps=20)

    with pytest.raises(ValueError, match=r"^the VecEnv has a VecNormalize: eq\. 6's action term "
                       r"\(action_weight=1\.0\) and the monitor must be inside it, .*wrap it as "
                       r"VecNormalize\(VecMonitor\(sb3_flocking\.vec_wrappers\."):
        paper_ddpg(VecNormalize(base(), norm_obs=False), action_weight=1.0)
    with pytest.raises(ValueError, match=r"VecNormalize: the monitor must be inside it, .* "
                       r"VecNormalize\(VecMonitor\(venv\)\)$"):
        paper_ddpg(VecNormalize(base(), norm_obs=False), action_weight=0.0)
    inside = VecNormalize(VecMonitor(VecActionMeanReward(base(), 1.0)), norm_obs=False,
                          norm_reward=False)
    model = paper_ddpg(inside, action_weight=1.0, learning_starts=10, buffer_size=100, seed=0)
    model.learn(12)
    assert model.get_env() is inside  # taken as it is: nothing wrapped around it again


def test_a_metrics_callback_used_again_starts_from_the_reset_env() -> None:
    """learn() resets the env (reset_num_timesteps, SB3's default): the callback's half
    episode from the last call is over, not carried into the next row (a 30-step row once);
    with reset_num_timesteps=False the episode goes on, as in a resumed run."""
    from sb3_flocking import FlockMetricsCallback

    model = paper_ddpg("AESFlock-v0", learning_starts=10, episode_steps=20, buffer_size=100,
                       seed=0)
    metrics = FlockMetricsCallback(q_value=False)
    model.learn(30, callback=metrics)  # one episode and half of the next
    model.learn(20, callback=metrics)  # from a reset: one whole episode
    assert [(r["episode"], r["length"]) for r in metrics.episodes] == [(1, 20), (2, 20)]
    model.learn(10, callback=metrics)
    model.learn(10, callback=metrics, reset_num_timesteps=False)  # the same episode goes on
    assert [r["length"] for r in metrics.episodes] == [20, 20, 20]


def test_an_actor_with_its_own_rate_logs_it_beside_sb3s_learning_rate(tmp_path: Path) -> None:
    """SB3 logs train/learning_rate, the critic's; the recipe's actor learns at its own rate
    (kept by a step pre-hook), which the metrics callback logs as train/actor_learning_rate."""
    import csv as csv_module

    from stable_baselines3.common.logger import configure

    from sb3_flocking import FlockMetricsCallback

    rows = {}
    for name, rate in (("own", 1e-4), ("shared", None)):
        model = paper_ddpg("AESFlock-v0", learning_starts=10, episode_steps=20, buffer_size=100,
                           optimizer="adam", learning_rate=1e-3, actor_learning_rate=rate)
        model.set_logger(configure(str(tmp_path / name), ["csv"]))
        model.learn(60, callback=FlockMetricsCallback(q_value=False), log_interval=1)
        with open(tmp_path / name / "progress.csv") as f:
            rows[name] = list(csv_module.DictReader(f))
    assert {r["train/learning_rate"] for r in rows["own"] if r["train/learning_rate"]} == {"0.001"}
    assert {r["train/actor_learning_rate"] for r in rows["own"][1:]} == {"0.0001"}
    assert "train/actor_learning_rate" not in rows["shared"][0]  # one rate: SB3's says it
