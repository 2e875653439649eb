"""What holding oneDNN to AVX2 costs a DDPG training step, against oneDNN's own choice.

``import sb3_flocking`` sets ``ONEDNN_MAX_CPU_ISA=AVX2`` where no limit is set
(:mod:`sb3_flocking.portable_kernels`), so that a run gives the same bits on CPUs with and
without AVX-512. oneDNN reads the limit once per process, so each setting runs in processes of
its own, alternating (AVX2, ALL, AVX2, ALL, ...) so that a machine's drift hits both alike.
Each process times :func:`bench_train.bench_case` (``paper_ddpg``, the paper's networks, one
gradient step per env step) for the paper's four cases; the table gives the median over the
rounds of the training time per step outside the env, and the ratio of the two settings. On a
CPU without AVX-512 both settings run the same kernels, and the ratio is 1 within noise.

    .venv/bin/python benchmarks/bench_onednn.py                 # 500 timed steps, 2 rounds
    .venv/bin/python benchmarks/bench_onednn.py --quick         # a smoke run (seconds)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
LIMITS = ("AVX2", "ALL")

_CHILD = """
import json, sys
import torch as th
sys.path.insert(0, {here!r})
import bench_train
th.set_num_threads(1)
rows = [bench_train.bench_case(n, mode, {steps}, {starts}, 0) for _, n, mode in bench_train.CASES]
print(json.dumps({{"capability": th.backends.cpu.get_cpu_capability(),
                  "train_ms": [r["train_ms"] for r in rows],
                  "cases": [f"N={{r['n']}} {{r['mode']}}" for r in rows]}}))
"""


def run_child(limit: str, steps: int, starts: int) -> dict:
    """One process with ``ONEDNN_MAX_CPU_ISA=limit``: the per-case train ms per step."""
    env = {**os.environ, "ONEDNN_MAX_CPU_ISA": limit}
    env.pop("DNNL_MAX_CPU_ISA", None)  # the old name, which oneDNN reads too
    code = _CHILD.format(here=str(HERE), steps=steps, starts=starts)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode:  # its traceback, which CalledProcessError would not show
        raise SystemExit(f"the process with ONEDNN_MAX_CPU_ISA={limit} failed "
                         f"({out.returncode}):\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    from sb3_flocking.cli.options import int_at_least

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int_at_least(1), default=500,
                   help="timed training steps per case and process")
    p.add_argument("--learning-starts", type=int_at_least(1), default=200)
    p.add_argument("--rounds", type=int_at_least(1), default=2,
                   help="processes per setting, alternating")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: 20 timed steps after 40 warm-up steps, one round")
    args = p.parse_args()
    if args.quick:
        args.steps, args.learning_starts, args.rounds = 20, 40, 1
    runs: dict[str, list[dict]] = {limit: [] for limit in LIMITS}
    for _ in range(args.rounds):
        for limit in LIMITS:
            runs[limit].append(run_child(limit, args.steps, args.learning_starts))
    first = runs[LIMITS[0]][0]
    print(f"DDPG + FlockPolicy, 1 torch thread, torch's CPU capability {first['capability']}, "
          f"{args.steps} timed steps per case after {args.learning_starts} warm-up steps, "
          f"median of {args.rounds} process(es) per setting\n")
    print("| case | rest of training ms/step, AVX2 (the package's) | the same, ALL "
          "(oneDNN's own choice) | AVX2 / ALL |")
    print("|---|---|---|---|")
    for i, case in enumerate(first["cases"]):
        held, lifted = (statistics.median(r["train_ms"][i] for r in runs[limit])
                        for limit in LIMITS)
        print(f"| {case} | {held:.2f} | {lifted:.2f} | {held / lifted:.2f} |")


if __name__ == "__main__":
    main()
