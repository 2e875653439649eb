"""Can gains that every robot shares undo a fold? Two-phase schedules from the folded state.

    .venv/bin/python examples/v1_shared_fold.py            # about 2 CPU-minutes
    .venv/bin/python examples/v1_shared_fold.py --quick    # seconds, in runs/

The swarms that the best constant gains (``V1_BEST_CONSTANT``) leave unflocked on the agents'
100 held-out swarms are aligned sheets with a cell turned over, and so are the collective
agents', which imitate those gains (docs/v1_agents.md). Per-robot gains undo such a fold
(:class:`~sb3_flocking.fold_repair.FoldRepair`); constant gains do not. This script asks
whether *any* shared gains do, for a while: from each such swarm's state under the best
constant gains at decision ``FROM`` (just after its first aligned fold, and later), every
schedule "the gains G for m decisions, then the best constant gains" to the episode's end
(G on a grid of ``GRID`` fractions of the action box for each of k, beta and alpha; m in
``HOLDS``), each continuing the swarm's own noise (the schedule "the best constant gains
throughout" is the swarm's own episode, to the bit). A schedule undoes a swarm's fold if the
swarm flocks by v1's criterion within the episode.

Writes results/v1/shared_fold.json and docs/data/v1_shared_fold.md.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from sb3_flocking.envs.actions import ACTION_HIGH
from sb3_flocking.envs.batch_rollout import run_constant_gains, seeded_batch
from sb3_flocking.envs.registry import default_episode_steps
from sb3_flocking.fold_repair import FoldRepair
from sb3_flocking.local_feedback import V1_BEST_CONSTANT
from v1_agents import HELD_OUT_EPISODES, HELD_OUT_SEED  # examples/ is on sys.path
from v1_local_law import config_of

ROOT = Path(__file__).resolve().parents[1]
GRID = (0.0, 0.02, 0.33, 0.67, 1.0)  # fractions of the box, for each of k, beta and alpha
HOLDS = (1, 3, 10, 30)  # decisions of G before the best constant gains again
FROM = (15, 60)  # the decision the schedule starts at


def unflocked_swarms(n: int, seeds: list[int]) -> list[int]:
    """The swarms of ``seeds`` that the best constant gains leave unflocked (N = ``n``)."""
    res = run_constant_gains(config_of(n, "collective"), np.asarray([V1_BEST_CONSTANT]), seeds)
    return [s for s, t in zip(seeds, np.asarray(res.time_to_flock).ravel()) if t < 0]


def schedules(n: int, seeds: list[int], start: int, grid: tuple[float, ...],
              holds: tuple[int, ...]) -> dict:
    """Every schedule from decision ``start`` of the swarms ``seeds``: which of them flock."""
    config = config_of(n, "collective")
    steps = default_episode_steps(config)
    best = np.asarray(V1_BEST_CONSTANT)  # float64, as run_constant_gains steps them
    folds = FoldRepair.for_config(config_of(n, "individual"))  # reads the cells of the sheet
    batch, rngs = seeded_batch(config, seeds, track_shape=True)

    def step(b, r, gains) -> None:
        g = np.tile(gains, (len(seeds), 1))
        b.step(b.robot_gains(b.check_action(g, g.shape)), r)

    for _ in range(start):
        step(batch, rngs, best)
    folded = folds.robots_of(batch).any(axis=1).tolist()

    def run(gains: np.ndarray, hold: int) -> list[bool]:
        b, r = copy.deepcopy(batch), copy.deepcopy(rngs)  # the swarm's own noise goes on
        for d in range(steps - start):
            step(b, r, gains if d < hold else best)
        return [b.time_to_flock(i, shape=True) >= 0 for i in range(len(seeds))]

    own = run(best, 0)
    rows = []
    for frac in itertools.product(grid, repeat=3):
        gains = np.asarray(frac) * np.asarray(ACTION_HIGH)
        for hold in holds:
            rows.append({"gains": [round(float(g), 6) for g in gains], "hold": hold,
                         "flocked": run(gains, hold)})
    return {"robots": n, "from_decision": start, "swarms": seeds,
            "aligned_fold_at_start": folded, "best_constant_flocks": own,
            "schedules": len(rows), "most_flocked": max(sum(r["flocked"]) for r in rows),
            "flocking": [r for r in rows if any(r["flocked"])]}


def table(results: list[dict]) -> str:
    lines = ["| N | from decision | swarms (the best constant gains' unflocked) | aligned with a "
             "cell turned over there | schedules | swarms any one schedule flocks |",
             "|---|---|---|---|---|---|"]
    for r in results:
        seeds = ", ".join(f"{s:,}" for s in r["swarms"])
        lines.append(f"| {r['robots']} | {r['from_decision']} | {seeds} | "
                     f"{sum(r['aligned_fold_at_start'])} of {len(r['swarms'])} | "
                     f"{r['schedules']} | {r['most_flocked']} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    grid, holds, episodes = GRID, HOLDS, HELD_OUT_EPISODES
    out, data = ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        grid, holds, episodes = GRID[::2], HOLDS[:2], 10
        out = data = ROOT / "runs" / "shared_fold_quick"
        out.mkdir(parents=True, exist_ok=True)
    start = time.process_time()
    held_out = list(range(HELD_OUT_SEED, HELD_OUT_SEED + episodes))
    results = []
    for n in (25, 100):
        seeds = unflocked_swarms(n, held_out)
        print(f"N = {n}: the best constant gains leave {seeds} unflocked", flush=True)
        if not seeds:
            continue
        for first in FROM:
            r = schedules(n, seeds, first, grid, holds)
            # their own episode, run again from the copied state: unflocked, as in the batch
            assert not any(r["best_constant_flocks"]), r["best_constant_flocks"]
            print(f"  from decision {first}: {r['schedules']} schedules, at most "
                  f"{r['most_flocked']} of {len(seeds)} flocked", flush=True)
            results.append(r)
    cpu = time.process_time() - start
    (out / "shared_fold.json").write_text(json.dumps(
        {"grid": grid, "holds": holds, "from": FROM, "held_out_seed": HELD_OUT_SEED,
         "episodes": episodes, "cpu_s": round(cpu, 1), "results": results}, indent=1) + "\n")
    (data / "v1_shared_fold.md").write_text(table(results))
    print(table(results))
    print(f"{cpu:.0f} CPU-s; wrote {out / 'shared_fold.json'} and {data / 'v1_shared_fold.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
