"""examples/reproduce.py --quick: trains, draws Figure 3, searches baselines, writes the table."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_reproduce_quick(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "reproduce.py"), "--quick", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "figure3.png").stat().st_size > 10_000
    table = json.loads((tmp_path / "table.json").read_text())
    names = " | ".join(row["policy"] for row in table)
    for row in ("DDPG, collective", "DDPG, individual", "middle of the box", "top of the box",
                "CMA-ES (4 episodes)", "CMA-ES (8 episodes)", "random search (4 episodes)"):
        assert row in names
    cache = json.loads((tmp_path / "baselines.json").read_text())["25"]
    assert cache["CMA-ES (4 episodes)"]["env_steps"] == 4 * 100  # one 100-step episode each
    for row in table:
        assert 0.0 <= row["flocked_fraction"] <= 1.0
    assert "| policy | return |" in (tmp_path / "table.md").read_text()
    # every run's held-out episodes are cached beside it, and the cache stands in for a
    # model file too large to commit
    reproduce = load_reproduce()
    run = tmp_path / "runs" / "n25_collective_s0"
    cached = json.loads((run / "evaluation.json").read_text())
    seeds, steps = cached["seeds"], cached["episode_steps"]
    assert len(cached["return"]) == len(seeds) == 2 and cached["model"] == "model.zip"
    (run / "model.zip").rename(tmp_path / "elsewhere.zip")
    assert reproduce.policy_episodes(run, seeds, steps) == cached
    with pytest.raises(SystemExit, match="other seeds"):
        reproduce.policy_episodes(run, [s + 1 for s in seeds], steps)
    (tmp_path / "elsewhere.zip").rename(run / "model.zip")
    again = reproduce.policy_episodes(run, seeds, steps)  # evaluated again: deterministic
    assert again == cached


def load_reproduce():
    if str(ROOT / "examples") not in sys.path:  # as a script has it: its siblings import
        sys.path.append(str(ROOT / "examples"))
    spec = importlib.util.spec_from_file_location("reproduce", ROOT / "examples" / "reproduce.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["reproduce"] = module
    spec.loader.exec_module(module)
    return module
