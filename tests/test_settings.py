"""sb3_flocking.settings is the one home of the defaults: a change there shows everywhere."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from sb3_flocking import FlockConfig, settings
from sb3_flocking.envs.registry import MAX_EPISODE_STEPS
from sb3_flocking.settings import SWEEP, TRAIN


def test_defaults_are_the_papers() -> None:
    assert (TRAIN.learning_rate, TRAIN.batch_size, TRAIN.total_steps, TRAIN.episode_steps) \
        == (1e-4, 32, 100_000, 1000)
    assert TRAIN.reward_weights == (10.0, 1.0) == FlockConfig().reward_weights
    assert MAX_EPISODE_STEPS == TRAIN.episode_steps


def _edited_package(tmp_path: Path, edits: dict[str, str]) -> Path:
    """A copy of the package with ``settings.py``'s lines ``old`` replaced by ``new``: a
    default changed in its one place, as a newcomer would change it."""
    root = tmp_path / "pkg"
    shutil.copytree(Path(settings.__file__).parent, root / "sb3_flocking",
                    ignore=shutil.ignore_patterns("__pycache__"))
    path = root / "sb3_flocking" / "settings.py"
    text = path.read_text()
    for old, new in edits.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path.write_text(text)
    return root


def test_a_default_changed_in_settings_shows_in_env_config_help_and_sweep(tmp_path: Path) -> None:
    root = _edited_package(tmp_path, {
        "learning_rate: float = 1e-4": "learning_rate: float = 3e-4",
        "batch_size: int = 32": "batch_size: int = 64",
        "buffer_size: int = 100_000": "buffer_size: int = 5000",
        "learning_starts: int = 1000": "learning_starts: int = 77",
        "noise_sigma: float = 0.2": "noise_sigma: float = 0.3",
        "total_steps: int = 100_000": "total_steps: int = 1234",
        "reward_weights: tuple[float, float] = (10.0, 1.0)":
            "reward_weights: tuple[float, float] = (12.0, 2.0)",
        "episode_steps: int = 1000": "episode_steps: int = 500",
        "total_steps: int = 20_000": "total_steps: int = 4321",
        "heartbeat: int = 60": "heartbeat: int = 7",
        'study_name: str = "sb3-flocking"': 'study_name: str = "other"',
    })
    code = """
import json, sys
import gymnasium as gym
import sb3_flocking
assert sb3_flocking.__file__.startswith(sys.argv[1]), sb3_flocking.__file__
from sb3_flocking.cli import build_parser
from sb3_flocking.sweep import DEFAULT_HEARTBEAT, SweepSettings
from sb3_flocking.train_config import TrainConfig
sub = build_parser()._subparsers._group_actions[0].choices
env = gym.make("AESFlock-v0")
json.dump({"train": TrainConfig().to_dict(), "sweep": SweepSettings().to_dict(),
           "train_help": sub["train"].format_help(), "sweep_help": sub["sweep"].format_help(),
           "heartbeat": DEFAULT_HEARTBEAT, "env_weights": env.unwrapped.config.reward_weights,
           "env_steps": env.spec.max_episode_steps}, sys.stdout)
"""
    environ = {**os.environ, "PYTHONPATH": str(root)}
    ran = subprocess.run([sys.executable, "-c", code, str(root)], timeout=300,
                         capture_output=True, text=True, env=environ, cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    out = json.loads(ran.stdout)
    train, sweep = out["train"], out["sweep"]["train"]
    assert (train["learning_rate"], train["batch_size"], train["buffer_size"],
            train["learning_starts"], train["noise_sigma"], train["total_steps"],
            train["episode_steps"], train["env"]["reward_weights"]) \
        == (3e-4, 64, 5000, 77, 0.3, 1234, 500, [12.0, 2.0])
    assert (sweep["learning_rate"], sweep["buffer_size"], sweep["learning_starts"],
            sweep["noise_sigma"], sweep["total_steps"], sweep["env"]["reward_weights"]) \
        == (3e-4, 5000, 77, 0.3, 4321, [12.0, 2.0])
    assert out["sweep"]["eval_episode_steps"] == 500
    assert out["heartbeat"] == 7
    # The env: the registered episode length and FlockConfig's weights.
    assert (out["env_weights"], out["env_steps"]) == ([12.0, 2.0], 500)
    # config.json is TrainConfig.to_dict() (sb3_flocking.training.run_training), so the run
    # folder of a default run records the new values: the dict above.
    help_text = " ".join(out["train_help"].split())
    # The learning rate and the training length follow the reward: the paper's recipe reads
    # them from settings.
    for shown in ("learning rate (default 3e-4 with --reward paper", "default 64",
                  "replay buffer (default 5000)", "random steps first (default 77)",
                  "[-1, 1] (default 0.3 with --reward paper", "0.3 with another --noise",
                  "total env steps (default 1234 with --reward paper",
                  "w_F of eq. 6 (default 12; the env's with --env)",
                  "episode length (default 500; 100 with a v1 --env)"):
        assert shown in help_text, shown
    sweep_help = " ".join(out["sweep_help"].split())
    for shown in ("(default 4321)", "(default 7)", "(default other)", "(default 3e-4 with"):
        assert shown in sweep_help, shown


def test_settings_import_nothing_but_the_standard_library() -> None:
    import ast
    from pathlib import Path

    tree = ast.parse(Path(settings.__file__).read_text())
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree)
                 if isinstance(n, ast.ImportFrom) and n.module and not n.level}
    assert imported <= set(sys.stdlib_module_names), imported - set(sys.stdlib_module_names)
