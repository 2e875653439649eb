"""How fast can any policy flock a v1 swarm? An oracle that knows each swarm (docs/v1_agents.md).

    .venv/bin/python examples/v1_speed_limit.py            # about 10 CPU-minutes
    .venv/bin/python examples/v1_speed_limit.py --quick    # seconds, a smoke run in runs/

A v1 episode is deterministic given its seed: the start state and every noise draw come from
the seed, and the number of draws does not depend on the gains. So whatever a policy does
on a swarm is one open-loop sequence of gains, and the best sequence for that swarm bounds
every policy, closed-loop or not, from below. Two oracles search it for each swarm alone:

* **the swarm's best constant**: the fastest of a 7 x 7 x 7 grid of constant gains over the
  whole box (343 triples) and the best constant gains, chosen per swarm;
* **the swarm's best sequence**: CMA-ES over the gains of the first ``DECISIONS`` decisions
  (one triple per decision, the last one then held), started from the best constant gains,
  ``GENERATIONS`` generations of ``POPSIZE`` candidates, for each swarm alone.

Both run on the first ``SWARMS`` held-out swarms (seeds 1,000,000-...), the swarms the agents
and ``examples/v1_baselines.py`` are judged on, beside the best constant gains of the
baselines' grid search (one triple for every swarm). An oracle's time is an achievable time
for that swarm, so its mean is an upper bound on the fastest possible mean; the ratio to the
best constant gains says how much room the 0.8x target of issue 19 has.

Writes results/v1/speed_limit_n25.json and docs/data/v1_speed_limit_n25.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.envs.actions import ACTION_HIGH
from sb3_flocking.envs.batch_rollout import run_constant_gains, run_paired
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.settings import EVAL
from v1_baselines import best_constant as baselines_best_constant  # examples/ on sys.path

ROOT = Path(__file__).resolve().parents[1]
SWARMS = 50
#: Decisions of the search (each 10 time units); the last triple is then held.
DECISIONS = 12
#: Episode length of the search in decisions: a swarm that flocks by t = 300 completes its
#: 100-unit hold inside it.
HORIZON = 40
POPSIZE = 16
GENERATIONS = 60
POINTS = 7


def cost(r) -> np.ndarray:
    """Time to flock, 10 x the horizon for never; the return breaks ties (a smooth signal for
    CMA-ES on a time that moves in steps of one decision)."""
    t = np.where(r.time_to_flock >= 0, r.time_to_flock, 10.0 * HORIZON * 10)
    return t - 1e-3 * r.episode_return


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    import cma

    swarms, gens, points, pop, horizon = SWARMS, GENERATIONS, POINTS, POPSIZE, HORIZON
    out_dir, data = ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        swarms, gens, points, pop = 2, 2, 2, 4
        out_dir = data = ROOT / "runs" / "v1_quick"
    out_dir.mkdir(parents=True, exist_ok=True)
    config = FlockConfig(**ENV_KWARGS["AESFlock-v1"])
    seeds = list(range(EVAL.seed, EVAL.seed + swarms))
    high = np.asarray(ACTION_HIGH, dtype=np.float64)
    best_constant = baselines_best_constant(25)
    t0 = time.process_time()
    base = run_constant_gains(config, best_constant[None], seeds, horizon)
    base_t = base.time_to_flock[0]

    # The swarm's best constant, from a grid over the whole box.
    axes = [np.linspace(0.0, h, points) for h in high]
    grid = np.array([*itertools.product(*axes), best_constant])  # the grid, and the best
    g = run_constant_gains(config, grid, seeds, horizon)
    c = cost(g)
    per_swarm = np.argmin(c, axis=0)
    grid_t = g.time_to_flock[per_swarm, np.arange(swarms)]
    grid_cpu = time.process_time() - t0
    print(f"grid oracle: {grid_cpu:.0f} CPU-s", file=sys.stderr, flush=True)

    # The swarm's best sequence: CMA-ES per swarm, all swarms' candidates in one batch.
    x0 = np.tile(best_constant / high, DECISIONS)
    es = [cma.CMAEvolutionStrategy(x0, 0.2, {"bounds": [0.0, 1.0], "popsize": pop,
                                             "seed": 1 + i, "verbose": -9})
          for i in range(swarms)]
    best_cost = cost(base)[0].copy()
    best_seq = np.tile(best_constant, (swarms, DECISIONS, 1))
    history = []
    for gen in range(gens):
        xs = [e.ask() for e in es]
        x = np.clip(np.asarray(xs), 0.0, 1.0).reshape(swarms * pop, DECISIONS, 3) * high
        sched = np.concatenate([x, np.repeat(x[:, -1:], horizon - DECISIONS, axis=1)], axis=1)
        r = run_paired(config, sched, [s for s in seeds for _ in range(pop)], horizon)
        cs = cost(r).reshape(swarms, pop)
        for i, e in enumerate(es):
            e.tell(xs[i], list(cs[i]))
            j = int(np.argmin(cs[i]))
            if cs[i, j] < best_cost[i]:
                best_cost[i], best_seq[i] = cs[i, j], x.reshape(swarms, pop, DECISIONS, 3)[i, j]
        history.append(float(np.mean(best_cost)))
        print(f"generation {gen + 1}: mean cost {history[-1]:.1f}", file=sys.stderr, flush=True)
    sched = np.concatenate([best_seq, np.repeat(best_seq[:, -1:], horizon - DECISIONS, 1)], 1)
    check = run_paired(config, sched, seeds, horizon)  # the sequences found, run again
    seq_t = check.time_to_flock
    cpu = time.process_time() - t0

    def row(name, t):
        ok = (t >= 0) & (base_t >= 0)
        return {"name": name, "flocked": int((t >= 0).sum()), "swarms": swarms,
                "time_to_flock": float(t[t >= 0].mean()) if (t >= 0).any() else None,
                "x_best_constant": float(np.mean(t[ok] / base_t[ok])) if ok.any() else None,
                "min_time": float(t[t >= 0].min()) if (t >= 0).any() else None}

    rows = [row(f"best constant gains {tuple(round(float(v), 3) for v in best_constant)}", base_t),
            row(f"the swarm's best constant ({points}^3 grid and the best constant, per swarm)",
                grid_t),
            row(f"the swarm's best sequence (CMA-ES, {DECISIONS} decisions, "
                f"{gens * pop} episodes per swarm)", seq_t)]
    result = {"seeds": seeds, "horizon_decisions": horizon, "rows": rows,
              "history": history, "cpu_s": cpu,
              "times": {"best_constant": base_t.tolist(), "grid": grid_t.tolist(),
                        "sequence": seq_t.tolist()},
              "grid_gains": grid[per_swarm].tolist(), "sequences": best_seq.tolist()}
    (out_dir / "speed_limit_n25.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = ["| policy | flocked (by t = 300) | mean time to flock | x best constant (mean of "
             "per-swarm ratios, same swarms) | fastest swarm |", "|---|---|---|---|---|"]
    for r in rows:
        fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
        lines.append(f"| {r['name']} | {r['flocked']} of {r['swarms']} | "
                     f"{fmt(r['time_to_flock'], '.0f')} | {fmt(r['x_best_constant'], '.2f')} | "
                     f"{fmt(r['min_time'], '.0f')} |")
    (data / "v1_speed_limit_n25.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"{cpu:.0f} CPU-s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
