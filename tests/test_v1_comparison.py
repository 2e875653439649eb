"""examples/v1_comparison.py: TD3 and SAC on the v1 task with DDPG's recipe (issue 19's
comparison rows). The builder's settings, and a tiny run whose selected policy loads from its
file alone and evaluates."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch as th
from stable_baselines3 import SAC, TD3

from sb3_flocking import FlockCNN, FlockPolicy
from sb3_flocking.envs.vec_env import AESFlockVecEnv
from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
from sb3_flocking.policies import SaturationPenalty
from sb3_flocking.train_config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def comparison():
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        yield importlib.import_module("v1_comparison")
    finally:
        sys.path.remove(str(ROOT / "examples"))


def test_the_recipe_is_ddpgs_run_of_the_v1_task(comparison) -> None:
    config = comparison.recipe(3)
    # without imitation: TD3 and SAC take no imitation term here
    assert config == TrainConfig.for_env("AESFlock-v1", seed=3, imitation=False)
    # The values docs/v1_agents.md gives and the committed comparison ran with, written out on
    # purpose: a change of the recipe must fail here, as it leaves those results to run again.
    assert (config.n_envs, config.total_steps, config.select_every, config.select_episodes,
            config.batch_size, config.buffer_size, config.learning_starts,
            config.gamma) == (4, 60_000, 5_000, 50, 32, 100_000, 1000, 0.99)


def test_td3_has_the_papers_networks_with_the_recipes_optimiser(comparison) -> None:
    model = comparison.build("td3", comparison.recipe(0))
    assert type(model) is TD3 and isinstance(model.policy, FlockPolicy)
    assert model.n_envs == 4 and isinstance(model.get_env().unwrapped, AESFlockVecEnv)
    assert len(model.critic.q_networks) == 2
    assert (model.policy_delay, model.target_policy_noise, model.target_noise_clip) == (2, 0.2, 0.5)
    assert (model.learning_rate, model.batch_size, model.buffer_size, model.learning_starts,
            model.gamma, model.tau) == (1e-3, 32, 100_000, 1000, 0.99, 0.005)
    assert isinstance(model.actor.optimizer, th.optim.Adam)
    assert model.policy.max_grad_norm == 10 and model.policy.actor_learning_rate == 1e-4
    assert any(isinstance(m, SaturationPenalty) for m in model.actor.modules())
    assert isinstance(model.actor.features_extractor, FlockCNN)
    assert model.action_noise is not None  # the recipe's OU noise, one per swarm
    spec = FlockModelSpec.from_model(model)
    assert spec.config == comparison.recipe(0).env and spec.train_seeds == (0, 1, 2, 3)
    assert spec.action_weight == 0.0 and spec.max_episode_steps == 100
    assert th.get_num_threads() == 1


def test_sac_has_the_papers_extractor_and_its_own_rate(comparison) -> None:
    model = comparison.build("sac", comparison.recipe(1))
    assert type(model) is SAC and model.n_envs == 4
    assert isinstance(model.actor.features_extractor, FlockCNN)
    assert isinstance(model.critic.features_extractor, FlockCNN)
    assert model.actor.features_extractor is not model.critic.features_extractor
    assert model.learning_rate == comparison.SAC_LEARNING_RATE
    assert (model.batch_size, model.buffer_size, model.learning_starts, model.gamma,
            model.tau) == (32, 100_000, 1000, 0.99, 0.005)
    assert model.policy.normalize_images is False and model.action_noise is None
    assert FlockModelSpec.from_model(model).train_seeds == (1, 2, 3, 4)


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_a_tiny_runs_selected_policy_loads_from_its_file_and_evaluates(
        comparison, algo: str, tmp_path: Path) -> None:
    config = comparison.recipe(0, total_steps=40, learning_starts=20, select_every=20,
                               select_episodes=1)
    times = comparison.train(algo, config, tmp_path)
    assert times["cpu_s"] > 0
    rows = (tmp_path / "selection.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [20, 40]
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["algorithm"]["algorithm"] == comparison.ALGOS[algo].__name__
    assert TrainConfig.from_dict(saved["train"]) == config
    model = load_flock_model(tmp_path / "best_model.zip")
    assert type(model) is comparison.ALGOS[algo]
    ev = evaluate_model(model, episodes=1, seed=1_000_000, baseline=False)
    assert ev.spec.config == config.env and len(ev.policy) == 1


def test_the_mean_gains_of_a_committed_agent(comparison) -> None:
    """``--gains``'s loop, on the first held-out swarm: TD3's seed 1 keeps low springs and
    turning (docs/v1_agents.md: (0.70, 0.86, 0.042) over five swarms)."""
    folder = ROOT / "results" / "agents" / "n25_collective_td3_s1"
    step, gains = comparison.mean_gains(folder, seeds=(1_000_000,))
    assert step == 20_000
    assert gains.shape == (3,) and ((0 <= gains) & (gains <= [2.0, 3.0, 0.07])).all()
    assert gains[0] < 1.0 and gains[1] < 1.5  # TD3's low springs and turning


def test_a_fresh_agent_run_records_its_commands(comparison, tmp_path: Path,
                                                monkeypatch) -> None:
    """examples/v1_agents.py: a run that trains writes train.json beside the copied files,
    its commands as typed from the repository root (it passed the evaluate function to the
    command's formatter and crashed once the files were copied)."""
    agents = importlib.import_module("v1_agents")  # on sys.path through the fixture
    monkeypatch.setattr(agents, "ROOT", tmp_path)
    calls: list[list[str]] = []

    def run(cmd, check=True, **kwargs):  # train writes its folder, evaluate prints JSON
        calls.append(list(cmd))
        if cmd[1] == "train":
            out = Path(cmd[cmd.index("--out") + 1])
            out.mkdir(parents=True)
            for name in ("best_model.zip", "model.zip", *agents.KEPT):
                (out / name).write_text(name)
        return subprocess.CompletedProcess(cmd, 0, stdout='{"episodes": []}\n')

    monkeypatch.setattr(agents.subprocess, "run", run)
    out = agents.run_agent(25, "collective", 7, [])
    assert [c[1] for c in calls] == ["train", "evaluate"]
    record = json.loads((out / "train.json").read_text())
    name = "n25_collective_s7"
    assert record["train"] == (f"sb3-flocking train --env AESFlock-v1 --seed 7 --out "
                               f"runs/agents/{name} --no-progress")
    assert record["evaluate"] == (
        f"sb3-flocking evaluate runs/agents/{name}/best_model.zip --seed 1000000 --episodes "
        f"100 --json > results/agents/{name}/evaluation.json")
    assert (out / "evaluation.json").read_text() == '{"episodes": []}\n'
