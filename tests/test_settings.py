"""sb3_flocking.settings is the one home of the defaults: a change there shows everywhere."""

from __future__ import annotations

import json
import subprocess
import sys

from sb3_flocking import MAX_EPISODE_STEPS, FlockConfig, settings
from sb3_flocking.settings import SWEEP, TRAIN


def test_defaults_are_the_papers() -> None:
    assert (TRAIN.learning_rate, TRAIN.batch_size, TRAIN.total_steps, TRAIN.episode_steps) \
        == (1e-4, 32, 100_000, 1000)
    assert TRAIN.reward_weights == (10.0, 1.0) == FlockConfig().reward_weights
    assert MAX_EPISODE_STEPS == TRAIN.episode_steps


def test_a_default_changed_in_settings_shows_in_config_help_and_sweep() -> None:
    # Each consumer reads the settings when it is imported, so patch them first (in a fresh
    # interpreter: the package's own modules are imported once per process).
    code = """
import dataclasses, json, sys
import sb3_flocking.settings as s
s.TRAIN = dataclasses.replace(s.TRAIN, learning_rate=3e-4, batch_size=64, buffer_size=5000,
                              learning_starts=77, noise_sigma=0.3, total_steps=1234)
s.SWEEP = dataclasses.replace(s.SWEEP, steps=4321, heartbeat=7, study_name="other")
from sb3_flocking.cli import build_parser
from sb3_flocking.sweep import DEFAULT_HEARTBEAT, SweepSettings
from sb3_flocking.training import TrainConfig
sub = build_parser()._subparsers._group_actions[0].choices
json.dump({"train": TrainConfig().to_dict(), "sweep": SweepSettings().to_dict(),
           "train_help": sub["train"].format_help(), "sweep_help": sub["sweep"].format_help(),
           "heartbeat": DEFAULT_HEARTBEAT}, sys.stdout)
"""
    out = json.loads(subprocess.run([sys.executable, "-c", code], check=True, timeout=300,
                                    capture_output=True, text=True).stdout)
    train, sweep = out["train"], out["sweep"]
    assert (train["learning_rate"], train["batch_size"], train["buffer_size"],
            train["learning_starts"], train["noise_sigma"], train["steps"]) \
        == (3e-4, 64, 5000, 77, 0.3, 1234)
    assert (sweep["learning_rate"], sweep["buffer_size"], sweep["learning_starts"],
            sweep["noise_sigma"], sweep["steps"]) == (3e-4, 5000, 77, 0.3, 4321)
    assert out["heartbeat"] == 7
    help_text = " ".join(out["train_help"].split())
    for shown in ("learning rate (default 3e-4)", "default 64", "replay buffer (default 5000)",
                  "random steps first (default 77)", "(default 0.3)",
                  "total env steps (default 1234"):
        assert shown in help_text, shown
    sweep_help = " ".join(out["sweep_help"].split())
    for shown in ("(default 4321)", "(default 7)", "(default other)", "(default 3e-4)"):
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
