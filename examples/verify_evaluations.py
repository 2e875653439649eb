"""Evaluate every committed agent again and compare with its committed ``evaluation.json``.

    .venv/bin/python examples/verify_evaluations.py                  # every results/agents/*/
    .venv/bin/python examples/verify_evaluations.py --agents n25_collective_s0 n25_individual_s0
    .venv/bin/python examples/verify_evaluations.py --quick          # two agents, seconds
    ONEDNN_MAX_CPU_ISA=ALL .venv/bin/python examples/verify_evaluations.py   # the CPU's own kernels

Each folder's ``evaluation.json`` was written by ``sb3-flocking evaluate MODEL --seed S
--episodes 100 --json``; this runs the same evaluation (its seeds, its episode length, the
committed ``model.zip``) and says, episode by episode, whether it came out the same to the
bit, and how far the flocked fraction and the mean time to flock moved where it did not.

The physics (numpy, numba) and the linear layers gave the same bits on the CPUs checked (an AMD
EPYC with AVX-512 against the CPUs without it that made the committed files); the conv layers
need oneDNN held to its AVX2 kernels, which ``import sb3_flocking`` does where
``ONEDNN_MAX_CPU_ISA`` is not set (:mod:`sb3_flocking.portable_kernels`). With ``ALL`` on
a CPU with AVX-512, this shows what the CPU's own kernels make of the committed agents: the
swarm's chaotic dynamics grow their last-bit differences into other trajectories
(docs/evaluation.md, "What reproduces, and how closely"). The first line says the machine,
torch's CPU capability and the limit in the environment, so a table says where it was made.

Writes nothing; exits 1 if an agent's episodes differ, so it can gate a check, and 2 on an
argument or a file it cannot check (before any episode runs).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "results" / "agents"
#: ``--quick``'s agents: one on conv layers (the relative observation), one on linear layers.
QUICK = ("n25_collective_s0", "n25_collective_order_s0")


class BadInput(Exception):
    """An argument or a committed file this cannot check; main says it and exits 2."""


#: What an ``evaluate --json`` file holds that the comparison reads.
REQUIRED = ("seeds", "episode_steps", "policy", "episodes")


def committed_agents(root: Path, names: list[str] | None) -> list[Path]:
    """The agent folders of ``root`` to check: those named, else every one with both files."""
    def complete(d: Path) -> bool:
        return (d / "evaluation.json").is_file() and (d / "model.zip").is_file()

    if not root.is_dir():
        raise BadInput(f"--dir: {root} is not a folder")
    if names:
        missing = [n for n in names if not complete(root / n)]
        if missing:
            raise BadInput(f"--agents: no model.zip and evaluation.json under {root} for "
                           f"{', '.join(missing)}")
        return [root / n for n in names]
    dirs = sorted(d for d in root.iterdir() if complete(d))
    if not dirs:
        raise BadInput(f"--dir: no folder of {root} has a model.zip and an evaluation.json")
    return dirs


def read_committed(d: Path) -> dict:
    """The folder's evaluation.json, checked before any episode runs."""
    path = d / "evaluation.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise BadInput(f"{path}: not readable as JSON ({e})") from None
    missing = [k for k in REQUIRED if not isinstance(data, dict) or k not in data]
    if missing:  # e.g. results/runs/*: the paper's reproduction's caches, another format
        raise BadInput(f"{path} is not an `sb3-flocking evaluate --json` file: it has no "
                       f"{', '.join(missing)}")
    summary = data["policy"]
    if not all(isinstance(summary.get(k), dict) and "mean" in summary[k]
               for k in ("flocked", "time_to_flock")):
        raise BadInput(f"{path}: its policy summary has no flocked and time_to_flock means")
    model = d / "model.zip"
    if not zipfile.is_zipfile(model) or "policy.pth" not in zipfile.ZipFile(model).namelist():
        raise BadInput(f"{model} is not an SB3 model file (a zip with policy.pth)")
    seeds = data["seeds"]
    if (not seeds or not all(isinstance(x, int) for x in seeds)
            or seeds != list(range(seeds[0], seeds[0] + len(seeds)))):
        raise BadInput(f"{path}: its seeds must be consecutive ints, as `evaluate --seed S "
                       f"--episodes K` gives them, got {seeds[:5]}...")
    return data


def same_episode(now: dict, then: dict) -> bool:
    """Every field the committed episode has, equal to the bit (a field the package added
    since is not compared; one it no longer writes counts as a difference)."""
    return all(k in now and now[k] == v for k, v in then.items())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dir", type=Path, default=AGENTS,
                        help="the folder of the agents' folders (default: results/agents)")
    parser.add_argument("--agents", nargs="+", metavar="NAME",
                        help="the agents' folders in --dir to check (default: every one)")
    parser.add_argument("--quick", action="store_true",
                        help=f"check {' and '.join(QUICK)} only (not with --agents)")
    args = parser.parse_args(argv)
    if args.quick and args.agents:
        parser.error("--quick checks its own two agents: leave out --agents, or --quick")
    try:
        dirs = committed_agents(args.dir, list(QUICK) if args.quick else args.agents)
        committed = {d: read_committed(d) for d in dirs}
    except BadInput as e:
        parser.error(str(e))

    import torch as th

    from sb3_flocking.evaluation import evaluate_model
    from sb3_flocking.modelspec import load_flock_model
    from sb3_flocking.portable_kernels import onednn_isa_limit
    from precision_spread import cpu_name  # this folder's: the CPU's model name

    import numpy as np
    try:
        from numba import __version__ as numba_version
    except ImportError:  # the physics then runs on numpy (sb3_flocking.kernels)
        numba_version = "missing"

    th.set_num_threads(1)  # as the committed evaluations ran
    print(f"{cpu_name()} ({platform.machine()}), torch {th.__version__} (CPU capability "
          f"{th.backends.cpu.get_cpu_capability()}), numpy {np.__version__}, numba "
          f"{numba_version}, oneDNN's limit in the environment: {onednn_isa_limit()}\n")
    print("| agent | episodes the same to the bit | policy episodes that flocked at another "
          "time, or in only one of the two | flocked, committed -> now | mean time to flock "
          "over the flocked episodes, committed -> now | seconds |")
    print("|---|---|---|---|---|---|")
    differ = 0
    for d in dirs:
        then = committed[d]
        t0 = time.perf_counter()
        ev = evaluate_model(load_flock_model(d / "model.zip"), episodes=len(then["seeds"]),
                            seed=then["seeds"][0], episode_steps=then["episode_steps"],
                            baseline="baseline" in then["episodes"]).to_dict()
        same = sum(same_episode(a, b) for who, eps in then["episodes"].items()
                   for a, b in zip(ev["episodes"][who], eps))
        total = sum(len(v) for v in then["episodes"].values())
        differ += same != total
        # an episode's outcome: whether and when it flocked
        outcome = sum(a.get("time_to_flock") != b.get("time_to_flock")
                      for a, b in zip(ev["episodes"]["policy"], then["episodes"]["policy"]))

        def moved(key: str, fmt: str) -> str:
            a, b = then["policy"][key]["mean"], ev["policy"][key]["mean"]
            shown = ["never" if x is None else format(x, fmt) for x in (a, b)]
            return shown[0] if a == b else " -> ".join(shown)

        print(f"| {d.name} | {same} of {total} | {outcome} | {moved('flocked', '.2f')} | "
              f"{moved('time_to_flock', '.1f')} | {time.perf_counter() - t0:.0f} |", flush=True)
    print(f"\n{len(dirs) - differ} of {len(dirs)} agents the same to the bit")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
