"""How far apart two copies of the best constant gains are: the noise floor of "x best constant".

    .venv/bin/python examples/v1_chaos_floor.py     # about 4 CPU-minutes

A v1 episode is chaotic in the gains (docs/v1_agents.md, "Can a network learn what the
lookahead chooses?"): a change of alpha far below any policy's precision gives each swarm
another time to flock. So the best constant gains' mean time on 100 swarms is one draw of
that chaos, and every ratio to it carries the draw. This runs ``--copies`` copies of the best
constant gains (the grid's stored triple), each with alpha multiplied by 1 + 1e-5 u (u a
standard normal draw of a fixed generator; k and beta stay at the top of the box), at both
sizes on the three sets of swarms of ``v1_constant_margin.py``, and then reads the committed
recipe agents' held-out times against the copies. It writes docs/data/v1_chaos_floor.md and
results/v1/chaos_floor.json (every copy's gains and per-swarm times).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.envs.batch_rollout import run_constant_gains
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from v1_agents_table import ENV_OF, agent_times, paired_ratio as ratio  # examples/ on sys.path
from v1_baselines import best_constant
from v1_constant_margin import SETS

ROOT = Path(__file__).resolve().parents[1]
#: The relative size of a copy's change of alpha (times a standard normal draw): three orders
#: below the 1 % by which n25_collective_s1 holds it off (0.0277 for 0.028).
RELATIVE = 1e-5
#: The committed agents of the recipe (untagged folders) read against the copies.
AGENTS = {25: [f"n25_{m}_s{s}" for m in ("collective", "individual") for s in (0, 1, 2)],
          100: [f"n100_{m}_s{s}" for m in ("collective", "individual") for s in (0, 1)]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--copies", type=int, default=20,
                        help="copies of the best constant gains (default 20)")
    args = parser.parse_args()
    if args.copies < 2:
        parser.error(f"--copies must be at least 2; got {args.copies}")
    u = np.random.default_rng(0).standard_normal(args.copies)
    results: dict[str, Any] = {"relative": RELATIVE, "u": u.tolist(), "sizes": {}}
    floor = ["| N | swarms | best constant: flocked, time | the copies: flocked, time (range) | "
             "copies x best constant: mean (range) | copies whose interval excludes 1 |",
             "|---|---|---|---|---|---|"]
    against = ["| agent | x best constant (95 % interval) | x the copies: median (range) | "
               "copies it is faster / slower than, by its interval |", "|---|---|---|---|"]
    for n, env_id in ENV_OF.items():
        config = FlockConfig(**ENV_KWARGS[env_id])
        best = best_constant(n)
        gains = np.array([best] + [[best[0], best[1], best[2] * (1 + RELATIVE * x)] for x in u])
        size: dict[str, Any] = {"gains": gains.tolist(), "sets": {}}
        for set_name, seeds in SETS.items():
            t = run_constant_gains(config, gains, list(seeds),
                                   EPISODE_STEPS[env_id]).time_to_flock_shape
            r = np.array([ratio(row, t[0]) for row in t[1:]])
            flocked = (t[1:] >= 0).mean(axis=1)
            times = [row[row >= 0].mean() for row in t[1:]]
            floor.append(
                f"| {n} | {set_name} ({len(seeds)}) | {(t[0] >= 0).mean():.0%}, "
                f"{t[0][t[0] >= 0].mean():.0f} | {flocked.min():.0%}-{flocked.max():.0%}, "
                f"{np.mean(times):.0f} ({min(times):.0f}-{max(times):.0f}) | "
                f"{r[:, 0].mean():.2f} ({r[:, 0].min():.2f}-{r[:, 0].max():.2f}) | "
                f"{int((r[:, 1] > 1).sum())} above, {int((r[:, 2] < 1).sum())} below, "
                f"of {args.copies} |")
            print(floor[-1], flush=True)
            size["sets"][set_name] = {"seeds": [seeds[0], seeds[-1]], "times": t.tolist()}
            if set_name != "held out":
                continue
            for name in AGENTS[n]:
                agent_seeds, a = agent_times(json.loads(
                    (ROOT / "results" / "agents" / name / "evaluation.json").read_text()))
                if agent_seeds != list(seeds):
                    raise RuntimeError(f"{name} was evaluated on other swarms")
                x, lo, hi = ratio(a, t[0])
                vs = np.array([ratio(a, row) for row in t[1:]])
                against.append(
                    f"| `{name}` | {x:.2f} ({lo:.2f}-{hi:.2f}) | {np.median(vs[:, 0]):.2f} "
                    f"({vs[:, 0].min():.2f}-{vs[:, 0].max():.2f}) | "
                    f"{int((vs[:, 2] < 1).sum())} / {int((vs[:, 1] > 1).sum())} of {args.copies} |")
                print(against[-1], flush=True)
        results["sizes"][str(n)] = size
    caption = (
        "Copies of the best constant gains on v1's registered episodes, flocked by v1's "
        f"criterion: {args.copies} copies, each alpha times 1 + {RELATIVE:g} u (u standard "
        "normal), k and beta at the top of the box. Time: mean time to flock in time units. "
        "x: the paired ratio of mean times on the swarms both flocked, with its 95 % paired "
        "bootstrap interval. `.venv/bin/python examples/v1_chaos_floor.py`; every copy's "
        "times in results/v1/chaos_floor.json.")
    atomic_write_text(ROOT / "results" / "v1" / "chaos_floor.json",
                      json.dumps(results, indent=1) + "\n")
    out = ROOT / "docs" / "data" / "v1_chaos_floor.md"
    atomic_write_text(out, caption + "\n\n" + "\n".join(floor) + "\n\nThe recipe's committed "
                      "agents on the held-out swarms, against the best constant gains and "
                      "against each copy:\n\n" + "\n".join(against) + "\n")
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
