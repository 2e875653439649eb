"""The fold repair added to committed agents that were trained without it.

    .venv/bin/python examples/v1_fold_repair_agents.py     # about 10 CPU-minutes

Every committed DDPG agent of the individual mode on the relative observation
(results/agents/*_individual_*/, trained without the repair) is judged on the 100 held-out
swarms twice: as committed (its evaluation.json) and with
:class:`~sb3_flocking.fold_repair.FoldRepair`'s defaults set on its policy
(``model.policy.fold_repair``), as ``sb3-flocking evaluate`` judges a model. What the repair
does to a policy that never saw it; the agents trained with it are the recipe's own in the
individual mode (``examples/v1_agents.py --mode individual``: imitation and the repair).

Writes results/v1/fold_repair_agents.json and docs/data/v1_fold_repair_agents.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from sb3_flocking.envs.episodes import wilson_interval
from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.fold_repair import FoldRepair
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
from sb3_flocking.train_config import TrainConfig
from v1_agents import HELD_OUT_EPISODES, HELD_OUT_SEED  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]


def agents() -> list[Path]:
    """The committed DDPG agents of the individual mode on the relative observation that
    were trained without the repair."""
    out = []
    for folder in sorted((ROOT / "results" / "agents").glob("n*_individual_*")):
        config = TrainConfig.from_dict(json.loads((folder / "config.json").read_text())["train"])
        if config.env.observation == "relative" and not config.fold_repair:
            out.append(folder)
    return out


def mean_time(t: np.ndarray) -> str:
    return f"{t[t >= 0].mean():.0f}" if (t >= 0).any() else "never"


def fraction(t: np.ndarray) -> str:
    k = int((t >= 0).sum())
    lo, hi = wilson_interval(k, len(t))
    return f"{k / len(t):.0%} ({lo:.0%}-{hi:.0%})"


def main() -> int:
    start = time.process_time()
    rows = []
    for folder in agents():
        committed = json.loads((folder / "evaluation.json").read_text())
        seeds = committed["seeds"]
        assert seeds == list(range(HELD_OUT_SEED, HELD_OUT_SEED + HELD_OUT_EPISODES))
        model = load_flock_model(folder / "model.zip")
        model.policy.fold_repair = FoldRepair.for_config(FlockModelSpec.from_model(model).config)
        ev = evaluate_model(model, episodes=len(seeds), seed=seeds[0], baseline=False)
        before = np.array([e["time_to_flock_shape"] if e["flocked_shape"] else -1
                           for e in committed["episodes"]["policy"]], float)
        after = np.array([e.time_to_flock_shape for e in ev.policy], float)
        both = (before >= 0) & (after >= 0)
        row = {"agent": folder.name, "before": before.astype(int).tolist(),
               "after": after.astype(int).tolist(),
               "changed": [s for s, a, b in zip(seeds, after, before) if a != b]}
        rows.append(row)
        ratio = f"{after[both].mean() / before[both].mean():.2f}" if both.any() else "-"
        print(f"{folder.name}: {fraction(before)} -> {fraction(after)}, time "
              f"{mean_time(before)} -> {mean_time(after)} ({ratio} on {both.sum()} both "
              f"flocked); changed {row['changed']}", flush=True)
    out = ROOT / "results" / "v1" / "fold_repair_agents.json"
    out.write_text(json.dumps({"held_out_seed": HELD_OUT_SEED, "agents": rows,
                               "cpu_s": round(time.process_time() - start, 1)}, indent=1) + "\n")
    lines = ["| agent (trained without the repair) | flocked as committed | with the repair | "
             "time as committed | with the repair | swarms changed |", "|---|---|---|---|---|---|"]
    for r in rows:
        b, a = np.array(r["before"], float), np.array(r["after"], float)
        lines.append(f"| `{r['agent']}` | {fraction(b)} | {fraction(a)} | "
                     f"{mean_time(b)} | {mean_time(a)} | {len(r['changed'])} |")
    (ROOT / "docs" / "data" / "v1_fold_repair_agents.md").write_text("\n".join(lines) + "\n")
    print(f"{out}; {time.process_time() - start:.0f} CPU-s")
    return 0


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__,  # --help, and no unknown arguments
                            formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    sys.exit(main())
