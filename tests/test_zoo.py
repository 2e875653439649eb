"""rl-zoo3 integration: the shipped ``hyperparams/ddpg.yml`` trains and replays the paper's set-up."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rl_zoo3", reason="rl_zoo3 is not installed (pip install -e '.[zoo]')")

import gymnasium as gym  # noqa: E402
from rl_zoo3.utils import get_class_by_name, get_wrapper_class  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
import torch as th  # noqa: E402

import sb3_flocking  # noqa: E402
from sb3_flocking import ActionMeanReward, FlockPolicy  # noqa: E402
from sb3_flocking.envs.registry import V1_IDS  # noqa: E402
from sb3_flocking.hyperparams import MONITOR_INFO_KEYWORDS  # noqa: E402
from sb3_flocking.zoo import (  # noqa: E402
    HYPERPARAMS_FILE, action_mean_reward, zoo_train_command)

ZOO_TIMEOUT_S = 300


def hyperparams(env_id: str = "AESFlock-v0") -> dict:
    return yaml.safe_load(HYPERPARAMS_FILE.read_text())[env_id]


def test_the_file_ships_in_the_package_with_every_env() -> None:
    assert HYPERPARAMS_FILE.is_file()
    assert HYPERPARAMS_FILE.parent.parent == Path(sb3_flocking.__file__).parent
    data = yaml.safe_load(HYPERPARAMS_FILE.read_text())
    for env_id in sb3_flocking.ENV_IDS:
        assert env_id in data, env_id


def test_the_shipped_file_is_the_one_the_settings_write() -> None:
    """ddpg.yml is written from sb3_flocking.settings (python -m sb3_flocking.hyperparams):
    a default changed there and the file rewritten, or the file edited by hand, shows here."""
    from sb3_flocking.hyperparams import ddpg_hyperparams, ddpg_yaml

    assert HYPERPARAMS_FILE.read_text() == ddpg_yaml(), (
        "ddpg.yml is not what the settings give: run python -m sb3_flocking.hyperparams")
    assert yaml.safe_load(ddpg_yaml()) == ddpg_hyperparams()


def test_the_docs_quote_the_shipped_block() -> None:
    """docs/sweeps.md's yaml block is the file's AESFlock-v0 block, so it cannot drift from it."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "sweeps.md").read_text()
    blocks = [yaml.safe_load(b) for b in re.findall(r"```yaml\n(.*?)```", text, re.DOTALL)]
    assert blocks, "docs/sweeps.md quotes no yaml block"
    assert blocks[0] == {"AESFlock-v0": hyperparams("AESFlock-v0")}


def test_the_package_form_of_conf_reads_the_same_file() -> None:
    import importlib

    # rl-zoo3's -conf sb3_flocking.hyperparams reads this attribute.
    module = importlib.import_module("sb3_flocking.hyperparams")
    assert module.hyperparams == yaml.safe_load(HYPERPARAMS_FILE.read_text())
    assert module.DDPG_FILE == HYPERPARAMS_FILE


def test_paper_hyperparameters() -> None:
    from sb3_flocking.settings import TRAIN

    hp = hyperparams()
    assert get_class_by_name(hp["policy"]) is FlockPolicy
    assert hp["n_timesteps"] == TRAIN.total_steps
    assert hp["learning_rate"] == TRAIN.learning_rate
    assert hp["batch_size"] == TRAIN.batch_size
    assert hp["buffer_size"] == TRAIN.buffer_size
    assert hp["learning_starts"] == TRAIN.learning_starts
    assert hp["noise_type"] == "ornstein-uhlenbeck" and hp["noise_std"] == TRAIN.noise_sigma
    assert tuple(hp["env_kwargs"]["reward_weights"]) == (10.0, 1.0)
    monitor_kwargs = eval(hp["monitor_kwargs"])  # as rl-zoo3 does
    assert tuple(monitor_kwargs["info_keywords"]) == MONITOR_INFO_KEYWORDS


def _zoo_vec_env(hp: dict, monitor_dir: str | None = None):
    """The training env exactly as rl-zoo3's ExperimentManager.create_envs builds it."""
    spec = gym.spec("AESFlock-v0")
    return make_vec_env(
        lambda **kw: spec.make(**kw), n_envs=1, seed=5,
        env_kwargs={**hp["env_kwargs"], "max_episode_steps": 30},
        monitor_dir=monitor_dir, wrapper_class=get_wrapper_class(hp),
        monitor_kwargs=eval(hp["monitor_kwargs"]),
    )


def test_action_term_is_inside_the_monitor(tmp_path: Path) -> None:
    venv = _zoo_vec_env(hyperparams(), str(tmp_path))
    env = venv.envs[0]
    assert isinstance(env, Monitor) and isinstance(env.env, ActionMeanReward)
    assert env.env.weight == 1.0
    rng = np.random.default_rng(0)
    venv.reset()
    total, episode = 0.0, None
    for _ in range(30):
        _, rewards, dones, infos = venv.step(rng.uniform(-1, 1, size=(1, 3)).astype(np.float32))
        total += float(rewards[0])
        if dones[0]:
            episode = infos[0]["episode"]
    assert episode is not None
    # The Monitor's return is the reward the agent trains on, action term included.
    assert episode["r"] == pytest.approx(total, abs=1e-4)
    for key in MONITOR_INFO_KEYWORDS:
        assert key in episode, key
    venv.close()
    with open(tmp_path / "0.monitor.csv") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    assert len(rows) == 1 and float(rows[0]["r"]) == pytest.approx(total, abs=1e-4)
    assert set(MONITOR_INFO_KEYWORDS) <= set(rows[0])


def test_action_mean_reward_without_a_monitor_and_twice() -> None:
    env = gym.make("AESFlock-v0")
    wrapped = action_mean_reward(env, weight=2.0)
    assert isinstance(wrapped, ActionMeanReward) and wrapped.weight == 2.0
    with pytest.raises(ValueError, match="already"):
        action_mean_reward(Monitor(ActionMeanReward(gym.make("AESFlock-v0"))))
    with pytest.raises(ValueError, match="already"):  # anywhere inside, not only under Monitor
        action_mean_reward(ActionMeanReward(gym.make("AESFlock-v0")))


@pytest.mark.slow
def test_rl_zoo3_trains_and_enjoys(tmp_path: Path) -> None:
    """A tiny ``python -m rl_zoo3.train`` with the shipped file, then ``rl_zoo3.enjoy``."""
    from sb3_flocking.evaluation import evaluate_model
    from sb3_flocking.modelspec import load_flock_model

    common = ["--algo", "ddpg", "--env", "AESFlock-v0", "--gym-packages", "sb3_flocking",
              "-f", str(tmp_path / "logs"), "--num-threads", "1"]
    # --env-kwargs replaces the file's env_kwargs, so the reward weights are given again.
    env_kwargs = ["--env-kwargs", "max_episode_steps:40", "reward_weights:[12.0,1.0]"]
    command = zoo_train_command("AESFlock-v0", *common[6:], "-n", "120", "--eval-freq", "-1",
                                "--seed", "7", *env_kwargs,
                                "-params", "learning_starts:40", "buffer_size:1000")
    assert command[:9] == [sys.executable, "-m", "rl_zoo3.train", *common[:6]]
    assert command[9:11] == ["-conf", str(HYPERPARAMS_FILE)]
    train = subprocess.run(
        command,
        cwd=tmp_path, capture_output=True, text=True, timeout=ZOO_TIMEOUT_S,
    )
    assert train.returncode == 0, train.stdout[-3000:] + train.stderr[-3000:]
    run = tmp_path / "logs" / "ddpg" / "AESFlock-v0_1"
    model_path = run / "AESFlock-v0.zip"
    assert model_path.is_file()
    with open(run / "0.monitor.csv") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    assert len(rows) == 3 and all(int(r["l"]) == 40 for r in rows)
    assert set(MONITOR_INFO_KEYWORDS) <= set(rows[0])

    model = load_flock_model(model_path)
    assert isinstance(model.policy, FlockPolicy)
    assert model.action_weight == 1.0
    assert model.max_episode_steps == 40
    assert list(model.train_seeds) == [7]
    assert tuple(model.env_config["reward_weights"]) == (12.0, 1.0)
    ev = evaluate_model(model, episodes=1, episode_steps=10, baseline=False)
    assert ev.seeds[0] != 7 and len(ev.policy) == 1

    enjoy = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.enjoy", *common, "--no-render", "-n", "90",
         "--exp-id", "1", *env_kwargs],
        cwd=tmp_path, capture_output=True, text=True, timeout=ZOO_TIMEOUT_S,
    )
    assert enjoy.returncode == 0, enjoy.stdout[-3000:] + enjoy.stderr[-3000:]
    assert enjoy.stdout.count("Episode Reward:") == 2, enjoy.stdout[-3000:]


def _requirements(extra: str | None) -> list:
    import configparser

    from packaging.requirements import Requirement

    cfg = configparser.ConfigParser()
    cfg.read(Path(__file__).resolve().parents[1] / "setup.cfg")
    text = (cfg["options"]["install_requires"] if extra is None
            else cfg["options.extras_require"][extra])
    return [Requirement(line) for line in text.splitlines() if line.strip()]


def _closure(requirements: list) -> set[str]:
    """Every distribution that pip installs for ``requirements`` (read from what is
    installed here: each one's declared requirements, markers and extras applied)."""
    import importlib.metadata as md

    from packaging.requirements import Requirement

    norm = lambda name: name.lower().replace("_", "-").replace(".", "-")  # noqa: E731
    seen: set[str] = set()
    todo = list(requirements)
    while todo:
        req = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = norm(req.name)
        if name in seen:
            continue
        seen.add(name)
        try:
            dist = md.distribution(req.name)
        except md.PackageNotFoundError:
            continue
        for line in dist.requires or []:
            sub = Requirement(line)
            if sub.marker is None or any(sub.marker.evaluate({"extra": e})
                                         for e in [""] + sorted(req.extras)):
                sub.marker = None
                todo.append(sub)
    return seen


def test_the_zoo_extra_alone_installs_what_rl_zoo3_imports() -> None:
    """Issue 13 item 11: ``pip install -e '.[zoo]'`` then ``python -m rl_zoo3.enjoy`` failed
    with "No module named 'requests'" (the docs extra brought it in for ``make``)."""
    import ast
    import importlib.metadata as md

    import rl_zoo3

    closure = _closure(_requirements(None) + _requirements("zoo"))
    providers = md.packages_distributions()
    missing = set()
    for path in Path(rl_zoo3.__file__).parent.glob("*.py"):
        for node in ast.parse(path.read_text()).body:  # top-level imports, not optional ones
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.module
                     and not node.level else [])
            for name in names:
                top = name.split(".")[0]
                if top in sys.stdlib_module_names or top == "rl_zoo3":
                    continue
                dists = {d.lower().replace("_", "-") for d in providers.get(top, [])}
                if dists and not dists & closure:
                    missing.add(f"{path.name}: {top} ({', '.join(sorted(dists))})")
    assert not missing, missing


def test_under_rl_zoo3_torch_gets_one_thread_unless_the_user_chose(capsys) -> None:
    """Issue 21 item 11: rl-zoo3 without --num-threads 1 trained 23 times slower, silently."""
    from types import SimpleNamespace

    import torch as th

    from sb3_flocking.zoo import one_thread_under_zoo

    zoo = {"__main__": SimpleNamespace(__spec__=SimpleNamespace(name="rl_zoo3.train"))}
    mine = {"__main__": SimpleNamespace(__spec__=None)}
    before = th.get_num_threads()
    try:
        th.set_num_threads(2)
        assert not one_thread_under_zoo(["x.py"], {}, mine)  # not rl-zoo3: leave torch alone
        assert not one_thread_under_zoo(["train.py", "--num-threads", "2"], {}, zoo)
        assert not one_thread_under_zoo(["train.py", "--num-threads=2"], {}, zoo)
        assert not one_thread_under_zoo(["train.py"], {"OMP_NUM_THREADS": "2"}, zoo)
        assert th.get_num_threads() == 2 and capsys.readouterr().err == ""
        assert one_thread_under_zoo(["train.py", "--algo", "ddpg"], {}, zoo)
        assert th.get_num_threads() == 1
        assert "torch set to 1 thread for rl_zoo3.train" in capsys.readouterr().err
        assert one_thread_under_zoo([], {}, {"rl_zoo3.enjoy": SimpleNamespace(), **mine})
    finally:
        th.set_num_threads(before)


def test_an_env_process_of_rl_zoo3_sets_one_thread_silently() -> None:
    """With --vec-env subproc each env process imports the plugin: it says nothing (the
    notice came once per process)."""
    import contextlib
    import io
    import multiprocessing
    from types import SimpleNamespace

    import torch as th

    from sb3_flocking.zoo import one_thread_under_zoo

    zoo = {"__main__": SimpleNamespace(__spec__=SimpleNamespace(name="rl_zoo3.train"))}

    def child(queue) -> None:
        th.set_num_threads(2)
        said = io.StringIO()
        with contextlib.redirect_stderr(said):
            set_one = one_thread_under_zoo(["train.py"], {}, zoo)
        queue.put((set_one, th.get_num_threads(), said.getvalue()))

    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    process = ctx.Process(target=child, args=(queue,))
    process.start()
    got = queue.get(timeout=60)
    process.join(timeout=60)
    assert got == (True, 1, "")


def test_the_files_policy_kwargs_are_the_recipes_as_paper_ddpg_builds_them() -> None:
    """ddpg.yml writes the recipe's FlockPolicy arguments as text (rl-zoo3 evaluates it with
    torch as ``th``); they must be those that paper_ddpg gives FlockPolicy
    (sb3_flocking.ddpg.flock_policy_kwargs), id by id."""
    import torch as th

    from sb3_flocking.ddpg import flock_policy_kwargs
    from sb3_flocking.envs.registry import ENV_IDS
    from sb3_flocking.hyperparams import ddpg_hyperparams
    from sb3_flocking.train_config import TrainConfig

    for env_id, hp in ddpg_hyperparams().items():
        c = TrainConfig.for_env(env_id)
        actor_rate = None if c.actor_learning_rate == c.learning_rate else c.actor_learning_rate
        expected = flock_policy_kwargs(c.optimizer, c.max_grad_norm, actor_rate,
                                       c.actor_saturation_penalty, c.robot_head)
        written = eval(hp["policy_kwargs"], {"th": th}) if "policy_kwargs" in hp else {}
        assert written == expected, env_id
    assert set(ddpg_hyperparams()) == set(ENV_IDS)


def test_the_files_noise_is_the_recipes_as_paper_ddpg_builds_it() -> None:
    """Each id's exploration noise from ddpg.yml (rl-zoo3's ``noise_type``, or the
    ExplorationNoise callback for the v1 ids' ``"swarm"``) draws what paper_ddpg's does."""
    from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.hyperparams import ddpg_hyperparams
    from sb3_flocking.zoo import ExplorationNoise

    for env_id, hp in ddpg_hyperparams().items():
        model = paper_ddpg(env_id, buffer_size=10, imitation=False)  # the noise alone
        callbacks = [c for c in hp["callback"] if isinstance(c, dict)
                     and "sb3_flocking.zoo.Imitate" not in c]
        if "noise_type" in hp:
            assert not callbacks, env_id
            assert hp["noise_type"] == "ornstein-uhlenbeck", env_id
            assert isinstance(model.action_noise, OrnsteinUhlenbeckActionNoise), env_id
            np.testing.assert_allclose(model.action_noise._sigma, hp["noise_std"])
            continue
        (entry,) = callbacks
        ((name, kwargs),) = entry.items()
        assert get_class_by_name(name) is ExplorationNoise, env_id
        callback = ExplorationNoise(**kwargs)
        zoo = paper_ddpg(env_id, buffer_size=10, noise="none", imitation=False)
        callback.init_callback(zoo)
        callback.on_training_start({}, {})
        np.random.seed(4)
        drawn = zoo.action_noise()
        np.random.seed(4)
        assert np.array_equal(drawn, model.action_noise()), env_id
        assert repr(zoo.action_noise) == repr(model.action_noise), env_id


@pytest.mark.parametrize("env_id", ["AESFlockIndividual-v1", "AESFlock-v1"])
def test_the_imitation_callback_gives_the_model_paper_ddpgs_imitating_actor(
        tmp_path: Path, env_id: str) -> None:
    """The v1 ids name the Imitate callback (and only they): on the model that rl-zoo3
    builds it clones the actor from the package's law of the mode and sets the term and, with
    gains per robot, the repair, to the weights of paper_ddpg's own imitating agent."""
    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.hyperparams import ddpg_hyperparams
    from stable_baselines3 import DDPG

    from sb3_flocking.zoo import Imitate

    named = {env_id: [c["sb3_flocking.zoo.Imitate"] for c in hp["callback"]
                      if isinstance(c, dict) and "sb3_flocking.zoo.Imitate" in c]
             for env_id, hp in ddpg_hyperparams().items()}
    assert {e for e, c in named.items() if c} == set(V1_IDS)
    (kwargs,) = named[env_id]
    per_robot = "Individual" in env_id
    assert kwargs == {"weight": 10.0, "clone_epochs": 40, "clone_swarms": 300,
                      "fold_repair": per_robot}
    small = dict(kwargs, clone_epochs=1, clone_swarms=2)
    tiny = dict(buffer_size=10, seed=3)
    want = paper_ddpg(env_id, clone_epochs=1, clone_swarms=2, **tiny)
    assert want.policy.imitation.shared is not per_robot
    assert (want.policy.fold_repair is not None) is per_robot
    zoo = paper_ddpg(env_id, imitation=False, **tiny)
    callback = Imitate(**small)
    callback.init_callback(zoo)
    callback.on_training_start({}, {})
    assert zoo.policy.imitation == want.policy.imitation
    assert zoo.policy.fold_repair == want.policy.fold_repair
    for a, b in ((zoo.actor, want.actor), (zoo.actor_target, want.actor_target)):
        for (k, v), w in zip(a.state_dict().items(), b.state_dict().values()):
            assert th.equal(v, w), k
    callback.on_training_start({}, {})  # a second start (a resumed run) clones nothing more
    assert all(th.equal(v, w) for v, w in zip(zoo.actor.state_dict().values(),
                                              want.actor.state_dict().values()))
    # the saved model keeps both, and a model loaded to train on is not cloned again
    zoo.save(tmp_path / "zoo.zip")
    loaded = DDPG.load(tmp_path / "zoo.zip", env=zoo.get_env())
    assert loaded.policy.imitation == want.policy.imitation
    assert loaded.policy.fold_repair == want.policy.fold_repair
    with th.no_grad():
        for p in loaded.actor.parameters():
            p.add_(1.0)  # as if trained on: a cloning would undo it
    trained = [v.clone() for v in loaded.actor.state_dict().values()]
    again = Imitate(**small)
    again.init_callback(loaded)
    again.on_training_start({}, {})
    assert all(th.equal(v, w) for v, w in zip(loaded.actor.state_dict().values(), trained))


def test_the_noise_callback_refuses_bad_arguments() -> None:
    from sb3_flocking.zoo import ExplorationNoise

    with pytest.raises(ValueError, match="noise_robot_sigma must be 0 unless noise is one of"):
        ExplorationNoise("normal", 0.3, robot_sigma=0.1)
    with pytest.raises(ValueError, match="noise must be one of"):
        ExplorationNoise("brown", 0.3)


def test_the_noise_callback_gives_pink_noise_over_the_envs_episodes() -> None:
    """``"pink"``'s series is one episode long: the callback reads the length from the env."""
    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.zoo import ExplorationNoise

    model = paper_ddpg("AESFlock-v1", noise="pink", noise_sigma=0.3, buffer_size=10,
                       imitation=False)
    zoo = paper_ddpg("AESFlock-v1", noise="none", buffer_size=10, imitation=False)
    callback = ExplorationNoise("pink", 0.3)
    callback.init_callback(zoo)
    callback.on_training_start({}, {})
    assert zoo.action_noise.noises[0].horizon == model.action_noise.noises[0].horizon == 100
    np.random.seed(5)
    drawn = [zoo.action_noise() for _ in range(150)]
    np.random.seed(5)
    assert np.array_equal(drawn, [model.action_noise() for _ in range(150)])


def test_the_hyperparams_writer_checks_and_leaves_an_installed_copy_alone(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`python -m sb3_flocking.hyperparams` rewrote ddpg.yml for any argument, --help
    included, and in an installed package's site-packages too (behind pip's record)."""
    import importlib

    from sb3_flocking.hyperparams import ddpg_yaml

    writer = importlib.import_module("sb3_flocking.hyperparams.__main__")
    stale = tmp_path / "checkout" / "ddpg.yml"
    stale.parent.mkdir()
    stale.write_text("# stale\n")
    monkeypatch.setattr(writer, "DDPG_FILE", stale)
    assert writer.main(["--check"]) == 1 and stale.read_text() == "# stale\n"
    with pytest.raises(SystemExit) as e:
        writer.main(["--help"])
    assert e.value.code == 0 and stale.read_text() == "# stale\n"
    assert writer.main([]) == 0 and stale.read_text() == ddpg_yaml()
    assert writer.main(["--check"]) == 0
    installed = tmp_path / "lib" / "site-packages" / "sb3_flocking" / "ddpg.yml"
    installed.parent.mkdir(parents=True)
    installed.write_text("# stale\n")
    monkeypatch.setattr(writer, "DDPG_FILE", installed)
    with pytest.raises(SystemExit) as e:
        writer.main([])
    assert e.value.code == 2 and installed.read_text() == "# stale\n"
    assert "is an installed package's file" in capsys.readouterr().err


def test_training_under_the_callbacks_runs_to_its_total() -> None:
    """The callbacks that ddpg.yml names each let training go on at every step (a callback
    whose ``_on_step`` returns False stops SB3's ``learn`` at once)."""
    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.zoo import ExplorationNoise, FlockSpecCallback, Imitate

    model = paper_ddpg("AESFlock-v1", noise="none", imitation=False, buffer_size=100,
                       learning_starts=1000, n_envs=2)
    callbacks = [FlockSpecCallback(), ExplorationNoise("swarm", 0.2),
                 Imitate(weight=1.0, clone_epochs=0, clone_swarms=2, fold_repair=False)]
    model.learn(total_timesteps=12, callback=callbacks)
    assert model.num_timesteps == 12
    assert model.train_seeds == [0, 1]  # the spec callback's, for the two envs' seeds


def test_the_noise_callbacks_per_robot_part_is_none_unless_given() -> None:
    """``robot_sigma`` defaults to 0: the noises that refuse a per-robot part take the
    callback's default, and ``"swarm"``'s robots then share one draw."""
    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.zoo import ExplorationNoise

    assert ExplorationNoise("normal", 0.3).robot_sigma == 0.0
    zoo = paper_ddpg("AESFlockIndividual-v1", noise="none", buffer_size=10, imitation=False)
    callback = ExplorationNoise("swarm", 0.3)
    callback.init_callback(zoo)
    callback.on_training_start({}, {})
    triples = zoo.action_noise().reshape(zoo.n_envs, -1, 3)  # one draw an env
    assert triples.shape[1] == 25 and np.ptp(triples, axis=1).max() == 0.0
    assert np.ptp(triples, axis=0).min() > 0.0


def test_python_m_prints_the_file_and_an_import_prints_nothing() -> None:
    run = lambda *a: subprocess.run([sys.executable, *a], capture_output=True,  # noqa: E731
                                    text=True, timeout=120, check=True).stdout
    assert run("-m", "sb3_flocking.zoo") == f"{HYPERPARAMS_FILE}\n"
    assert run("-c", "import sb3_flocking.zoo") == ""


def test_the_imitation_callback_clones_a_model_without_a_seed_as_paper_ddpg_does() -> None:
    """A model built with ``seed=None`` is cloned with paper_ddpg's seed for it (0): from the
    same initial weights, the same cloned actor."""
    from sb3_flocking.ddpg import paper_ddpg
    from sb3_flocking.zoo import Imitate

    small = dict(weight=10.0, clone_epochs=1, clone_swarms=2, fold_repair=False)
    th.manual_seed(11)
    want = paper_ddpg("AESFlock-v1", clone_epochs=1, clone_swarms=2, buffer_size=10, seed=None)
    th.manual_seed(11)
    zoo = paper_ddpg("AESFlock-v1", imitation=False, buffer_size=10, seed=None)
    callback = Imitate(**small)
    callback.init_callback(zoo)
    callback.on_training_start({}, {})
    for (k, v), w in zip(zoo.actor.state_dict().items(), want.actor.state_dict().values()):
        assert th.equal(v, w), k
