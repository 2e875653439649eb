"""The recipe's agents and the baselines on 1000 held-out swarms: the differences that 100
cannot resolve.

    .venv/bin/python examples/v1_thousand_swarms.py            # about 15 CPU-minutes
    .venv/bin/python examples/v1_thousand_swarms.py --quick    # a minute, in runs/

Issue 19's targets are judged on the 100 held-out swarms 1,000,000-1,000,099
(``sb3-flocking evaluate``'s). Some of the comparisons they settle are closer than 100
swarms can tell: the individual agents flock 99 or 100 of them at N = 100 against the best
constant gains' 97, and the collective agents' times are within a few percent of those
gains'. This script runs every committed recipe agent (the untagged rows of
``results/agents/``, ``model.zip``) with ``evaluate_model`` on the 1000 swarms
1,000,000-1,000,999 (held out from training, model selection, the imitation's swarms and
every search), and on the same swarms the best constant gains, the middle of the box and the
feedback law (``examples/v1_baselines.py``'s rows) and the local feedback law with the fold
repair (``examples/v1_fold_repair.py``'s). Each fraction has its 95 % Wilson interval, each
ratio of mean times (on the swarms both flock) its 95 % paired bootstrap interval. The agents
are not trained again.

The first 100 of these swarms are ``sb3-flocking evaluate``'s, on which the recipe's
choices were measured (its probes: docs/training.md). The other 900, 1,000,100-1,000,999,
no probe, search or choice of this package has seen: their own table is the untouched test.

Writes results/v1/thousand_swarms.json (with every swarm's time, -1 for never),
docs/data/v1_thousand_swarms.md and docs/data/v1_untouched_swarms.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.envs.episodes import wilson_interval
from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.fold_repair import FoldRepair
from sb3_flocking.local_feedback import V1_LOCAL_LAW
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.settings import EVAL
from v1_agents_table import paired_ratio  # examples/ is on sys.path
from v1_agents_table import references as table_references
from v1_baselines import BEST, LAW
from v1_fold_repair import times as law_times
from v1_local_law import config_of

ROOT = Path(__file__).resolve().parents[1]
SEED, SWARMS = EVAL.seed, 1000
SEEDS = {25: (0, 1, 2), 100: (0, 1)}  # the committed recipe agents' training seeds
MIDDLE, LOCAL = "middle of the box", "local feedback law with the fold repair"
#: The held-out swarms that the recipe's probes were judged on: the first 100.
PROBED = 100


def agents(n: int, quick: bool) -> list[str]:
    names = [f"n{n}_{mode}_s{s}" for mode in ("collective", "individual") for s in SEEDS[n]]
    return [names[0], names[len(SEEDS[n])]] if quick else names


def references(n: int, seeds: list[int]) -> dict[str, np.ndarray]:
    """Per-swarm times (-1: never) of the baselines on ``seeds``: the agent tables' rows
    (:func:`v1_agents_table.references`) and the local law with the fold repair."""
    out = {name: np.asarray(t, float) for name, t in
           table_references(n, seeds, (BEST, MIDDLE, LAW)).items()}
    repair = FoldRepair.for_config(config_of(n, "individual"))
    out[LOCAL] = law_times(V1_LOCAL_LAW, repair, n, seeds)[0]
    return out


def agent_times(name: str, swarms: int) -> np.ndarray:
    """The agent's time to flock on each swarm (-1: never)."""
    ev = evaluate_model(load_flock_model(ROOT / "results" / "agents" / name / "model.zip"),
                        episodes=swarms, seed=SEED, baseline=False)
    return np.array([-1 if e.time_to_flock is None else e.time_to_flock for e in ev.policy],
                    float)


def row(t: np.ndarray, best: np.ndarray, law: np.ndarray) -> dict:
    ok = t >= 0
    lo, hi = wilson_interval(int(ok.sum()), len(t))
    out = {"flocked": int(ok.sum()), "swarms": len(t), "interval": [lo, hi],
           "mean_time": float(t[ok].mean()) if ok.any() else None}
    for key, ref in (("x_best_constant", best), ("x_feedback_law", law)):
        try:  # a row against itself: 1 (1-1), as the bootstrap of equal times gives
            out[key] = list(paired_ratio(t, ref))
        except ValueError:  # no swarm flocked under both: no ratio
            out[key] = None
    return out


def table(results: dict, swarms: int) -> str:
    lines = [f"| N | policy | flocked of {swarms} (95 % interval) | time to flock | × best constant "
             "(95 % interval) | × feedback law (95 % interval) |", "|---|---|---|---|---|---|"]
    for n, rows in results.items():
        for name, r in rows.items():
            lo, hi = r["interval"]
            ratio = ["-" if x is None else f"{x[0]:.2f} ({x[1]:.2f}–{x[2]:.2f})"
                     for x in (r["x_best_constant"], r["x_feedback_law"])]
            label = f"`{name}`" if name.startswith("n") and "_s" in name else name
            mean = "never" if r["mean_time"] is None else f"{r['mean_time']:.0f}"
            lines.append(f"| {n} | {label} | {r['flocked']} ({100 * lo:.1f}–{100 * hi:.1f} %) | "
                         f"{mean} | {ratio[0]} | {ratio[1]} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    swarms, out, data = SWARMS, ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        swarms, out = 20, ROOT / "runs" / "thousand_swarms_quick"
        data = out
        out.mkdir(parents=True, exist_ok=True)
    start = time.process_time()
    seeds = list(range(SEED, SEED + swarms))
    untouched = slice(PROBED if swarms > PROBED else swarms // 2, None)  # --quick: a half
    results: dict[int, dict] = {}
    held: dict[int, dict] = {}  # the untouched swarms' rows
    times: dict[str, dict[str, list[float]]] = {}
    for n in (25, 100):
        refs = references(n, seeds)
        print(f"N = {n}: baselines run ({time.process_time() - start:.0f} CPU-s)", flush=True)
        every = {name: agent_times(name, swarms) for name in agents(n, args.quick)}
        for name in every:
            print(f"  {name}: {int((every[name] >= 0).sum())}/{swarms} flocked", flush=True)
        every.update((name, refs[name]) for name in (BEST, MIDDLE, LAW, LOCAL))
        results[n] = {name: row(t, refs[BEST], refs[LAW]) for name, t in every.items()}
        held[n] = {name: row(t[untouched], refs[BEST][untouched], refs[LAW][untouched])
                   for name, t in every.items()}
        times[str(n)] = {name: t.tolist() for name, t in every.items()}
    cpu = time.process_time() - start
    first = SEED + untouched.start
    atomic_write_text(out / "thousand_swarms.json", json.dumps(
        {"seed": SEED, "swarms": swarms, "cpu_s": round(cpu, 1),
         "results": {str(n): r for n, r in results.items()},
         "untouched": {"first_seed": first, "swarms": swarms - untouched.start,
                       "results": {str(n): r for n, r in held.items()}},
         "times": times}, indent=1) + "\n")
    atomic_write_text(data / "v1_thousand_swarms.md", table(results, swarms))
    atomic_write_text(data / "v1_untouched_swarms.md", table(held, swarms - untouched.start))
    print(table(results, swarms))
    print(f"The {swarms - untouched.start:,} swarms from {first:,} on, which no probe saw:")
    print(table(held, swarms - untouched.start))
    print(f"{cpu / 60:.1f} CPU-minutes; wrote {out / 'thousand_swarms.json'}, "
          f"{data / 'v1_thousand_swarms.md'} and {data / 'v1_untouched_swarms.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
