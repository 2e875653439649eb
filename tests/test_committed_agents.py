"""The committed v1 agents (results/agents/): each loads as the run that made it, and its
evaluation is on held-out swarms that neither its training nor its selection saw."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from stable_baselines3 import SAC, TD3

from sb3_flocking.envs.registry import EPISODE_STEPS, V1_IDS, registered_id
from sb3_flocking.fold_repair import FoldRepair
from sb3_flocking.local_feedback import LocalFeedbackLaw, package_law
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
from sb3_flocking.portable_kernels import ISA_VARIABLES
from sb3_flocking.settings import EVAL, TRAIN
from sb3_flocking.train_config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]
#: In :data:`TAGS`: the recipe's own value of the setting for the row's case.
RECIPE_VALUE = object()
#: A comparison row's tag (``n25_individual_<tag>_s0``) and the train options it changes
#: (examples/v1_agents.py --tag).
TAGS = {"order": {"observation": "order"},
        "normal": {"noise": "normal", "noise_sigma": 0.3, "imitation": False},
        "normal02": {"noise": "normal", "noise_sigma": 0.2, "imitation": False},
        # the recipe's noise until "swarm"
        "ou": {"noise": "ou", "noise_sigma": 0.2, "imitation": False},
        # the swarm noise without a per-robot part
        "shared": {"noise_robot_sigma": 0.0, "imitation": False},
        "sigma02": {"noise_sigma": 0.2, "imitation": False},  # the swarm noise at sigma 0.2
        # its shared draw pink, with the recipe's per-robot part (0.1 in the individual mode)
        "pink": {"noise": "pink", "noise_sigma": 0.3, "noise_robot_sigma": RECIPE_VALUE,
                 "imitation": False},
        "nstep10": {"n_steps": 10, "imitation": False},  # n-step returns
        # twice the recipe's training
        "long": {"total_steps": 120_000, "imitation": False},
        # the per-robot part of the noise at 0.3
        "robotsigma03": {"noise_robot_sigma": 0.3, "imitation": False},
        # the recipe's runs until imitation (and, with gains per robot, the fold repair)
        # became its own
        "noimitation": {"imitation": False},
        # the actor imitates the local feedback law, without the fold repair
        "imitation": {"fold_repair": False},
        "imitationw3": {"fold_repair": False, "imitation_weight": 3.0},
        # the collective recipe with the term's weight at 1
        "imitationw1": {"imitation_weight": 1.0},
        # the same with the paper's Linear layer to the 3N gains in place of the shared head
        "imitationflat": {"fold_repair": False, "robot_head": 0}}
#: Another algorithm's comparison rows (examples/v1_comparison.py), by the tag of their folders.
COMPARISON_ALGOS = {"td3": TD3, "sac": SAC}


def _comparison(folder: Path) -> str | None:
    return next((tag for tag in COMPARISON_ALGOS if f"_{tag}_" in folder.name), None)


_FOLDERS = sorted(p for p in (ROOT / "results" / "agents").glob("n*_*_s*") if p.is_dir())
#: The DDPG agents, runs of ``sb3-flocking train``.
AGENTS = [p for p in _FOLDERS if _comparison(p) is None]
#: TD3 and SAC on DDPG's recipe: their config.json records the recipe and the algorithm.
COMPARISONS = [p for p in _FOLDERS if _comparison(p) is not None]


def test_there_are_agents_of_every_case_the_docs_show() -> None:
    names = {p.name for p in AGENTS}
    for n, mode, seeds in ((25, "collective", 3), (25, "collective_order", 3),
                           (25, "individual", 3), (100, "collective", 2), (100, "individual", 2)):
        for seed in range(seeds):  # issue 19: 3 training seeds at N = 25, 2 at N = 100
            assert f"n{n}_{mode}_s{seed}" in names, (n, mode, seed)


@pytest.mark.parametrize("folder", AGENTS, ids=[p.name for p in AGENTS])
def test_an_agent_is_its_runs_recipe_and_was_judged_on_unseen_swarms(folder: Path) -> None:
    config = TrainConfig.from_dict(json.loads((folder / "config.json").read_text())["train"])
    env_id = registered_id(config.env)
    assert env_id in V1_IDS, folder.name
    # The run is the recipe of its id, but for what its name's tag says.
    recipe = TrainConfig.for_env(env_id, seed=config.seed)
    own_law = package_law(config.env.actions.per_robot)
    if config.imitation_law is not None:  # the package's law, from its file in results/v1
        assert LocalFeedbackLaw.load(ROOT / config.imitation_law) == own_law
        recipe = recipe.replace(imitation_law=config.imitation_law)
    for tag, changes in TAGS.items():
        if f"_{tag}_" in folder.name:
            recipe = recipe.replace(**{k: getattr(recipe, k) if v is RECIPE_VALUE else v
                                       for k, v in changes.items()})
    assert config == recipe, folder.name
    model = _check_judged(folder, config, env_id)
    assert (getattr(model.policy, "imitation", None) is not None) == config.imitation
    if config.imitation:  # it imitated, and still carries, that very law
        law = own_law if config.imitation_law is None else LocalFeedbackLaw.load(
            ROOT / config.imitation_law)
        assert model.policy.imitation.weights == law.weights
        assert model.policy.imitation.shared is not config.env.actions.per_robot
        assert model.policy.imitation.weight == config.imitation_weight
        clone_seeds = range(TRAIN.clone_seed, TRAIN.clone_seed + config.clone_swarms)
        held_out = range(EVAL.seed, EVAL.seed + 100)
        assert not set(clone_seeds) & set(held_out)
    # a repairing agent carries the repair of its env; the others none
    assert (getattr(model.policy, "fold_repair", None) is not None) == config.fold_repair
    if config.fold_repair:
        assert model.policy.fold_repair == FoldRepair.for_config(config.env)


@pytest.mark.parametrize("folder", COMPARISONS, ids=[p.name for p in COMPARISONS])
def test_a_comparison_row_is_its_algorithm_on_the_recipe_judged_on_unseen_swarms(
        folder: Path) -> None:
    saved = json.loads((folder / "config.json").read_text())
    config = TrainConfig.from_dict(saved["train"])
    env_id = registered_id(config.env)
    assert env_id in V1_IDS, folder.name
    # the recipe as it was when they ran: before the collective mode imitated
    assert config == TrainConfig.for_env(env_id, seed=config.seed, imitation=False), folder.name
    algo = COMPARISON_ALGOS[_comparison(folder)]
    assert saved["algorithm"]["algorithm"] == algo.__name__
    model = _check_judged(folder, config, env_id)
    assert type(model) is algo and model.n_envs == config.n_envs


def _check_judged(folder: Path, config: TrainConfig, env_id: str):
    """The checks every committed run passes: its model file is its run's env and its
    selected policy, judged on held-out swarms; returns the model."""
    model = load_flock_model(folder / "model.zip")
    spec = FlockModelSpec.from_model(model)
    assert spec.config == config.env and spec.max_episode_steps == EPISODE_STEPS[env_id]
    assert model.num_timesteps <= config.total_steps  # the selected policy, not later
    ev = json.loads((folder / "evaluation.json").read_text())
    seeds = [e["seed"] for e in ev["episodes"]["policy"]]
    assert seeds == list(range(EVAL.seed, EVAL.seed + 100))
    assert ev["episode_steps"] == EPISODE_STEPS[env_id]
    assert not set(seeds) & set(range(config.seed, config.seed + config.n_envs))
    validation = range(TRAIN.select_seed, TRAIN.select_seed + config.select_episodes)
    assert not set(seeds) & set(validation)
    # model.zip is the selected policy: the judgement of lowest cost in selection.csv
    rows = (folder / "selection.csv").read_text().splitlines()[1:]
    costs = {int(r.split(",")[0]): float(r.split(",")[3]) for r in rows}
    assert model.num_timesteps == min(costs, key=lambda t: (costs[t], t))
    assert (folder / "model.zip").stat().st_size < 5 * 2**20  # small: no buffer, no optimiser
    return model


#: A conv agent (relative observation: FlockCNN, whose layers run on oneDNN) and an MLP one:
#: examples/verify_evaluations.py --quick.
REPLAYED = ("n25_collective_s0", "n25_collective_order_s0")


def _verify(*args: str) -> subprocess.CompletedProcess[str]:
    """examples/verify_evaluations.py in a process of its own, oneDNN's limit the package's
    (read once, before oneDNN's first kernel, which an earlier test of this worker may have
    made) and the physics on its compiled path, as the committed evaluations ran."""
    env = {k: v for k, v in os.environ.items()
           if k not in ISA_VARIABLES and k != "SB3_FLOCKING_NUMBA"}
    return subprocess.run([sys.executable, str(ROOT / "examples" / "verify_evaluations.py"),
                           *args], env=env, capture_output=True, text=True, timeout=600)


def _agent_copy(tmp_path: Path, name: str = "n25_collective_order_s0") -> Path:
    agent = tmp_path / name
    shutil.copytree(ROOT / "results" / "agents" / name, agent)
    return agent


def _recorded_versions() -> dict[str, str]:
    """The versions SB3 recorded in a committed model file (its system_info.txt)."""
    import zipfile

    path = ROOT / "results" / "agents" / REPLAYED[0] / "model.zip"
    text = zipfile.ZipFile(path).read("system_info.txt").decode()
    return dict(line[2:].split(": ", 1) for line in text.splitlines() if line.startswith("- "))


def _why_not_comparable() -> str | None:
    """Why a committed evaluation cannot be expected to repeat to the bit here, or None."""
    import importlib.util
    import platform

    import numpy as np
    import stable_baselines3
    import torch

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return "the committed evaluations ran on x86-64 (docs/evaluation.md, what reproduces)"
    if importlib.util.find_spec("numba") is None:
        return "the committed evaluations ran their physics on numba"
    recorded = _recorded_versions()
    here = {"PyTorch": torch.__version__, "Numpy": np.__version__,
            "Stable-Baselines3": stable_baselines3.__version__}
    other = [f"{k} {v} (committed: {recorded.get(k)})" for k, v in here.items()
             if recorded.get(k) != v]
    return f"other versions than the committed runs': {', '.join(other)}" if other else None


_NOT_COMPARABLE = _why_not_comparable()


@pytest.mark.slow
@pytest.mark.skipif(_NOT_COMPARABLE is not None, reason=str(_NOT_COMPARABLE))
def test_committed_evaluations_play_again_to_the_bit() -> None:
    """``sb3-flocking evaluate`` on a committed model gives its evaluation.json episode for
    episode, to the bit: the v1 physics, the observation and the policy still compute what
    they computed for the committed numbers, on a CPU with AVX-512 too (oneDNN held to AVX2,
    docs/evaluation.md, "What reproduces")."""
    out = _verify("--quick")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "oneDNN's limit in the environment: ONEDNN_MAX_CPU_ISA=AVX2\n" in out.stdout
    assert f"{len(REPLAYED)} of {len(REPLAYED)} agents the same to the bit" in out.stdout
    for name in REPLAYED:
        assert f"| {name} | 200 of 200 | 0 |" in out.stdout, out.stdout


@pytest.mark.slow
@pytest.mark.skipif(_NOT_COMPARABLE is not None, reason=str(_NOT_COMPARABLE))
def test_verify_evaluations_fails_on_an_evaluation_that_differs(tmp_path: Path) -> None:
    agent = _agent_copy(tmp_path)
    data = json.loads((agent / "evaluation.json").read_text())
    policy = data["episodes"]["policy"]
    policy[0]["return"] += 1e-9  # one last-bit change of one episode
    flocked = next(e for e in policy[1:] if e["time_to_flock"] is not None)
    flocked["time_to_flock"] += 10.0  # and one episode that flocked at another time
    (agent / "evaluation.json").write_text(json.dumps(data))
    out = _verify("--dir", str(tmp_path))
    assert out.returncode == 1, out.stdout + out.stderr
    assert f"| {agent.name} | 198 of 200 | 1 | " in out.stdout
    assert "0 of 1 agents the same to the bit" in out.stdout


def test_verify_evaluations_refuses_what_it_cannot_check_before_any_episode(
        tmp_path: Path) -> None:
    """Exit 2 and a message naming the argument or the file, never 1 (an episode differs)."""
    def refused(*args: str) -> str:
        out = _verify(*args)
        assert out.returncode == 2 and not out.stdout, out.stdout + out.stderr
        return out.stderr

    err = refused("--agents", "n25_nobody_s0")
    assert "--agents: no model.zip and evaluation.json" in err and "n25_nobody_s0" in err
    assert "is not a folder" in refused("--dir", str(tmp_path / "none"))
    assert "no folder of" in refused("--dir", str(tmp_path))
    assert "leave out --agents" in refused("--quick", "--agents", REPLAYED[0])
    # The paper's reproduction's caches are of another format.
    assert "is not an `sb3-flocking evaluate --json` file: it has no policy, episodes" in refused(
        "--dir", str(ROOT / "results" / "runs"))
    agent = _agent_copy(tmp_path)
    data = json.loads((agent / "evaluation.json").read_text())
    for seeds in ([], [1_000_000, 1_000_002]):
        (agent / "evaluation.json").write_text(json.dumps({**data, "seeds": seeds}))
        assert "its seeds must be consecutive ints" in refused("--dir", str(tmp_path))
    (agent / "evaluation.json").write_text("{")
    assert "not readable as JSON" in refused("--dir", str(tmp_path))
    (agent / "evaluation.json").write_text(json.dumps({**data, "policy": {}}))
    assert "no flocked and time_to_flock means" in refused("--dir", str(tmp_path))
    (agent / "evaluation.json").write_text(json.dumps(data))
    (agent / "model.zip").write_bytes(b"not a zip")
    assert "is not an SB3 model file" in refused("--dir", str(tmp_path))
