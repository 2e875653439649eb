"""The recipe's imitation: of the package's local feedback law with the fold repair in the
individual mode, of the best constant gains in the collective mode, the defaults of
``reward="flocking"`` where an actor can imitate, off elsewhere, the same through every way
in, and a config.json written before them loads as the run it was."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pytest

import sb3_flocking  # noqa: F401 (the env ids)
from sb3_flocking.cli.commands import CLIError
from sb3_flocking.cli.options import train_command
from sb3_flocking.ddpg import build_model, paper_ddpg
from sb3_flocking.envs.registry import V0_IDS, V1_IDS, env_kwargs
from sb3_flocking.envs import FlockConfig
from sb3_flocking.fold_repair import FoldRepair
from sb3_flocking.local_feedback import (V1_BEST_CONSTANT, V1_CONSTANT_LAW, V1_LOCAL_LAW,
                                        LocalFeedbackLaw, package_law)
from sb3_flocking.recipes import imitates_by_default
from sb3_flocking.train_config import TrainConfig

from test_one_builder import TINY, agent, cli_config

ROOT = Path(__file__).resolve().parents[1]
#: A cloning small enough for a test.
SMALL = dict(clone_epochs=1, clone_swarms=2)


def test_the_package_law_is_the_committed_search_result() -> None:
    """V1_LOCAL_LAW is the law that examples/v1_local_law.py found and committed."""
    found = LocalFeedbackLaw.load(ROOT / "results" / "v1" / "local_law.json")
    assert found.weights == V1_LOCAL_LAW.weights
    assert isinstance(found.env, FlockConfig) and found.env.neighbours == "triangular"
    assert imitates_by_default(found.env)  # its own env imitates by default


def test_the_collective_law_is_the_best_constant_gains_of_the_baselines() -> None:
    """V1_CONSTANT_LAW gives V1_BEST_CONSTANT (a hair inside the box's top), the grid's best
    constant gains of examples/v1_baselines.py at both sizes; its file is committed."""
    for n in (25, 100):
        found = json.loads((ROOT / "results" / "v1" / f"baselines_n{n}.json").read_text())
        assert found["searches"]["grid"]["gains"] == pytest.approx(V1_BEST_CONSTANT, abs=1e-12)
    assert LocalFeedbackLaw.load(ROOT / "results" / "v1" / "constant_law.json") == V1_CONSTANT_LAW
    features = np.random.default_rng(0).normal(size=(7, 5))
    features[:, 0] = 1.0  # the bias, then any state's
    gains = V1_CONSTANT_LAW.gains(features)
    np.testing.assert_allclose(gains, [[1.99, 2.985, 0.028]] * 7, rtol=1e-9)
    assert package_law(True) is V1_LOCAL_LAW and package_law(False) is V1_CONSTANT_LAW


@pytest.mark.parametrize("env_id", V0_IDS + V1_IDS)
def test_imitation_and_the_repair_are_the_defaults_of_the_v1_ids(env_id: str) -> None:
    """Every v1 id imitates; the fold repair, a repair of gains per robot, only the
    individual ones."""
    config = TrainConfig.for_env(env_id)
    on = env_id in V1_IDS
    repair = on and "Individual" in env_id
    assert (config.imitation, config.fold_repair, config.imitation_law) == (on, repair, None)
    if on:  # off by hand: both, or the repair alone
        off = config.replace(imitation=False)
        assert (off.imitation, off.fold_repair) == (False, False)
        assert config.replace(fold_repair=False).imitation
        # a setting given again unchanged keeps the user's choice
        assert not off.replace(observation="relative").imitation
        assert not off.replace(env=off.env).imitation
        # where the actor cannot imitate, the recipe's default is off, not an error
        other = config.replace(observation="order")
        assert (other.imitation, other.fold_repair) == (False, False)
        # the other mode: imitation still, the repair with gains per robot only
        mode = "collective" if repair else "individual"
        other = config.replace(action_mode=mode)
        assert (other.imitation, other.fold_repair) == (True, not repair), mode
        square = TrainConfig(env=FlockConfig(**{**env_kwargs(env_id), "neighbours": "lattice4"}))
        assert not square.imitation  # a lattice the package's law was not searched on


def test_a_law_given_is_imitated_and_imitation_off_refuses_one(tmp_path: Path) -> None:
    law = V1_LOCAL_LAW.save(tmp_path / "law.json")
    config = TrainConfig.for_env("AESFlockIndividual-v1", imitation_law=str(law))
    assert config.imitation and config.fold_repair
    with pytest.raises(ValueError, match="imitation_law is given .* but imitation is false"):
        TrainConfig.for_env("AESFlockIndividual-v1", imitation=False, imitation_law=str(law))
    with pytest.raises(ValueError, match="imitation_law is given .* but imitation is false"):
        paper_ddpg("AESFlockIndividual-v1", imitation=False, imitation_law=str(law), **TINY)
    with pytest.raises(ValueError, match="^imitation needs observation='relative'"):
        TrainConfig.for_env("AESFlock-v1", observation="order", imitation=True)
    with pytest.raises(TypeError, match="imitation must be true or false, got 'yes'"):
        TrainConfig.for_env("AESFlockIndividual-v1", imitation="yes")
    with pytest.raises(TypeError, match="imitation must be True, False or None, got 1"):
        paper_ddpg("AESFlockIndividual-v1", imitation=1, **TINY)
    with pytest.raises(CLIError, match="^--imitation needs --observation 'relative'"):
        cli_config("--env", "AESFlock-v1", "--observation", "order", "--imitation",
                   out=tmp_path / "x")


def test_a_config_json_from_before_the_defaults_loads_as_its_run() -> None:
    """A config.json without ``imitation`` imitated exactly where it names a law, and one
    without ``fold_repair`` had no repair: the recipe of the day it was written."""
    base = TrainConfig.for_env("AESFlockIndividual-v1").to_dict()
    for law in (None, "results/v1/local_law.json"):
        old = {k: v for k, v in base.items() if k not in ("imitation", "fold_repair")}
        old["imitation_law"] = law
        config = TrainConfig.from_dict(old)
        assert (config.imitation, config.fold_repair) == (law is not None, False)
    assert TrainConfig.from_dict(base) == TrainConfig.for_env("AESFlockIndividual-v1")


def test_the_commands_of_a_run_say_each_flag_on_or_off(tmp_path: Path) -> None:
    for changes in ({}, {"imitation": False}, {"fold_repair": False}):
        config = TrainConfig.for_env("AESFlockIndividual-v1", **changes)
        words = shlex.split(train_command(config, "sb3-flocking", str(tmp_path)))
        assert ("--imitation" if config.imitation else "--no-imitation") in words
        assert ("--fold-repair" if config.fold_repair else "--no-fold-repair") in words
        assert words[2:4] == ["--env", "AESFlockIndividual-v1"]  # v1's physics, not v0's
        assert cli_config(*words[2:-2], out=tmp_path) == config, changes
    assert cli_config("--env", "AESFlockIndividual-v1", "--no-imitation",
                      out=tmp_path).fold_repair is False
    # a resumed run keeps its flags, and the message says the flag as it was given
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"train": TrainConfig.for_env(
        "AESFlockIndividual-v1").to_dict()}))
    with pytest.raises(CLIError, match="^--no-fold-repair does not match the run in"):
        cli_config("--resume", str(run), "--no-fold-repair", out=run)


@pytest.mark.parametrize("env", ["AESFlockIndividual-v1", "AESFlock-v1"])
def test_the_default_agent_is_the_same_through_every_way_in(tmp_path: Path, env: str) -> None:
    """paper_ddpg, TrainConfig and the command line, with nothing said of imitation: the same
    cloned actor, imitating the package's law of the mode, with the fold repair of its env
    where the gains are per robot."""
    per_robot = "Individual" in env
    one_liner = paper_ddpg(env, seed=3, **SMALL, **TINY)
    config = TrainConfig.for_env(env, seed=3, **SMALL, **TINY)
    command = cli_config("--env", env, "--seed", "3", "--clone-epochs", "1", "--clone-swarms",
                         "2", "--buffer-size", "200", "--learning-starts", "20",
                         "--batch-size", "8", out=tmp_path)
    assert command == config
    ways = [agent(one_liner), agent(build_model(config)), agent(build_model(command))]
    assert ways[0] == ways[1] == ways[2]
    assert one_liner.policy.imitation.weights == package_law(per_robot).weights
    assert one_liner.policy.imitation.shared is not per_robot
    assert one_liner.policy.fold_repair == (FoldRepair.for_config(config.env) if per_robot
                                            else None)
    # the clone is not the untrained actor: the cloning ran
    plain = paper_ddpg(env, seed=3, imitation=False, **TINY)
    assert plain.policy.imitation is None and plain.policy.fold_repair is None
    assert agent(plain)["weights"] != ways[0]["weights"]
    saved = json.loads(json.dumps(config.to_dict()))
    assert TrainConfig.from_dict(saved) == config
