"""Evaluate every committed agent again and compare with its committed ``evaluation.json``.

    .venv/bin/python examples/verify_evaluations.py                  # every results/agents/*/
    .venv/bin/python examples/verify_evaluations.py --agents n25_collective_s0 n25_individual_s0
    .venv/bin/python examples/verify_evaluations.py --quick          # two agents, seconds
    ONEDNN_MAX_CPU_ISA=ALL .venv/bin/python examples/verify_evaluations.py   # the CPU's own kernels

Each folder's ``evaluation.json`` was written by ``sb3-flocking evaluate MODEL --seed S
--episodes 100 --json``; this runs the same evaluation (its seeds, its episode length, the
committed ``model.zip``) and says, episode by episode, whether it came out the same to the
bit, and how far the flocked fraction and the mean time to flock moved where it did not.

The physics (numpy, numba) and the linear layers gave the same bits on every CPU this was run
on; the conv layers need oneDNN held to its AVX2 kernels, which ``import sb3_flocking`` does
where ``ONEDNN_MAX_CPU_ISA`` is not set (:mod:`sb3_flocking.portable_kernels`). With ``ALL`` on
a CPU with AVX-512, this shows what the CPU's own kernels make of the committed agents: the
swarm's chaotic dynamics grow their last-bit differences into other trajectories
(docs/evaluation.md, "What reproduces, and how closely"). The first line says the CPU's
instruction sets, torch's and oneDNN's limit, so a table says where it was made.

Writes nothing; exits 1 if an agent's episodes differ, so it can gate a check.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "results" / "agents"
#: ``--quick``'s agents: one on conv layers (the relative observation), one on linear layers.
QUICK = ("n25_collective_s0", "n25_collective_order_s0")


def committed_agents(root: Path, names: list[str] | None) -> list[Path]:
    """The agent folders of ``root`` to check: those named, else every one with both files."""
    def complete(d: Path) -> bool:
        return (d / "evaluation.json").is_file() and (d / "model.zip").is_file()

    if not root.is_dir():
        raise SystemExit(f"--dir: {root} is not a folder")
    if names:
        missing = [n for n in names if not complete(root / n)]
        if missing:
            raise SystemExit(f"--agents: no model.zip and evaluation.json under {root} for "
                             f"{', '.join(missing)}")
        return [root / n for n in names]
    dirs = sorted(d for d in root.iterdir() if complete(d))
    if not dirs:
        raise SystemExit(f"--dir: no folder of {root} has a model.zip and an evaluation.json")
    return dirs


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
    dirs = committed_agents(args.dir, list(QUICK) if args.quick else args.agents)

    import torch as th

    from sb3_flocking.evaluation import evaluate_model
    from sb3_flocking.modelspec import load_flock_model
    from sb3_flocking.portable_kernels import onednn_isa_limit

    th.set_num_threads(1)  # as the committed evaluations ran
    print(f"{platform.machine()}, torch {th.__version__}, torch's CPU capability "
          f"{th.backends.cpu.get_cpu_capability()}, oneDNN's limit: {onednn_isa_limit()}")
    print("| agent | episodes the same to the bit | policy episodes flocked at another time "
          "| flocked, committed -> now | time to flock, committed -> now |")
    print("|---|---|---|---|---|")
    differ = 0
    for d in dirs:
        committed = json.loads((d / "evaluation.json").read_text())
        seeds = committed["seeds"]
        t0 = time.perf_counter()
        ev = evaluate_model(load_flock_model(d / "model.zip"), episodes=len(seeds),
                            seed=seeds[0], episode_steps=committed["episode_steps"],
                            baseline="baseline" in committed).to_dict()
        if ev["seeds"] != seeds:
            raise SystemExit(f"{d.name}: its evaluation.json's seeds are not consecutive")
        now, then = ev["episodes"], committed["episodes"]
        same = sum(a == b for who in then for a, b in zip(now[who], then[who]))
        total = sum(len(v) for v in then.values())
        differ += same != total
        # an episode's outcome: whether and when it flocked
        outcome = sum(a["time_to_flock"] != b["time_to_flock"]
                      for a, b in zip(now["policy"], then["policy"]))

        def moved(key: str, fmt: str) -> str:
            a, b = committed["policy"][key]["mean"], ev["policy"][key]["mean"]
            shown = ["never" if x is None else format(x, fmt) for x in (a, b)]
            return shown[0] if a == b else " -> ".join(shown)

        print(f"| {d.name} | {same} of {total} | {outcome} | {moved('flocked', '.2f')} | "
              f"{moved('time_to_flock', '.1f')} |  ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    print(f"\n{len(dirs) - differ} of {len(dirs)} agents the same to the bit")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
