"""The benchmark scripts' own logic (not their timings): tiny runs must produce their tables
and logs, so that the commands docs/performance.md shows keep working."""

import csv
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_time_to_flock_logs_every_evaluation(tmp_path, capsys):
    bench = load("bench_vec")
    log = tmp_path / "ttf.csv"
    bench.main(["--no-throughput", "--time-to-flock", "--n-envs", "2", "--budget", "3",
                "--eval-every", "100", "--eval-seeds", "2", "--learning-starts", "50",
                "--log", str(log)])
    rows = list(csv.DictReader(log.open()))
    assert rows and list(rows[0]) == list(bench.LOG_FIELDS)
    assert int(rows[0]["transitions"]) == 2 and int(rows[0]["gradient_steps"]) == 0  # untrained
    steps = [int(r["transitions"]) for r in rows]
    assert steps == sorted(steps) and all(r["n_envs"] == "2" and r["eval_seeds"] == "2" for r in rows)
    # gradient_steps=-1: one update per transition once learning starts
    last = rows[-1]
    assert int(last["gradient_steps"]) <= int(last["transitions"])
    assert all(0 <= int(r["flocked"]) <= 2 for r in rows)
    table = capsys.readouterr().out
    assert "| n_envs | flocked untrained |" in table and "\n| 2 | " in table
    bench.main(["--summarise", str(log)])
    summary = capsys.readouterr().out.strip().splitlines()
    assert len(summary) == 3 and summary[2].startswith("| 2 | ")  # header, rule, one run
    assert f"| {len(rows)} |" in summary[2]  # its evaluations


def test_throughput_backends_agree_on_shape():
    bench = load("bench_vec")
    for name in ("AESFlockVecEnv", "DummyVecEnv"):
        venv = bench.make_backend(name, 2)
        assert venv.num_envs == 2 and venv.observation_space.shape == (3, 10, 10)
        venv.close()
    with pytest.raises(ValueError, match="does not split evenly"):
        bench.make_backend("SubprocVecEnv", 3)


def test_time_to_flock_on_the_flocking_reward(tmp_path, capsys):
    bench = load("bench_vec")
    log = tmp_path / "ttf.csv"
    bench.main(["--no-throughput", "--time-to-flock", "--n-envs", "2", "--budget", "2",
                "--eval-every", "100", "--eval-seeds", "2", "--learning-starts", "50",
                "--reward", "flocking", "--flocked-fraction", "0.5", "--log", str(log)])
    rows = list(csv.DictReader(log.open()))
    # the flocking score is in [0, 2] per step: a 1000-step return in [0, 2000]
    assert rows and all(0.0 <= float(r["mean_return"]) <= 2000.0 for r in rows)
    table = capsys.readouterr().out
    assert "reward='flocking'" in table and "target: 50% flocked" in table
    bench.main(["--summarise", str(log), "--flocked-fraction", "0.5"])
    assert "| 50% flocked at |" in capsys.readouterr().out


def test_time_to_policy_checks_every_interval_and_stops_at_its_budget(tmp_path, capsys):
    bench = load("bench_time_to_policy")
    out = tmp_path / "ttp.json"
    bench.main(["--quick", "--json", str(out)])
    import json

    rows = json.loads(out.read_text())
    assert [r["n_envs"] for r in rows] == [1, 4]
    for r in rows:
        steps = [c["env_steps"] for c in r["checks"]]
        # a check every 40 env steps (a step of n swarms is n env steps)
        assert steps == sorted(steps) and all(s % 40 < r["n_envs"] for s in steps)
        # the budget (1 CPU-s) ends a run whose target was not met at its last check
        assert r["met"] is None or r["met"]["flocked"] >= 0.95
        assert r["met"] is not None or r["checks"][-1]["train_cpu_s"] >= 1.0
    table = capsys.readouterr().out
    assert "| n_envs | seed | CPU-min to target |" in table and "\n| 4 | 0 | " in table


def test_robot_head_benchmark_times_both_actors_of_both_sizes(capsys):
    bench = load("bench_robot_head")
    bench.main(["--quick"])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| N=")]
    assert [r.split(" | ")[0] for r in rows] == ["| N=25 individual"] * 2 + ["| N=100 individual"] * 2
    assert "the paper's" in rows[0] and rows[0].endswith("| 1.00x |")
    assert "shared robot head (64)" in rows[1]
    assert float(rows[1].split(" | ")[2]) > 0
