"""What DDPG adds to its start: each committed imitating agent's clone judged on the held-out
swarms beside the agent itself (docs/v1_agents.md, "DDPG that imitates the local law" and
"DDPG that imitates the best constant gains").

    .venv/bin/python examples/v1_imitation_start.py     # about 2 CPU-minutes per agent
    .venv/bin/python examples/v1_imitation_start.py --again   # every agent, not only new ones

A run that imitates a law starts from the actor cloned from it (:mod:`sb3_flocking.imitation`),
which its ``model.zip`` no longer holds. The clone is rebuilt here from the run's own
``config.json`` (``build_model``: the same seed, the same law's episodes, the same cloning, so
the same actor), checked against the run's judgement of it at step 0 (the first row of its
``selection.csv``, on the 50 validation swarms), then judged on the 100 held-out swarms by
``sb3-flocking evaluate``, as the agent was (with the run's fold repair, if it has one). A
clone that does not match that judgement (cloning on another machine can end elsewhere: the
chaos of docs/v1_agents.md) is left out, with a message. An
agent already in results/v1/imitation_start.json keeps its row there (its clone is the same
actor) unless ``--again``. Writes results/v1/imitation_start.json and
docs/data/v1_imitation_start.md.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch as th

from sb3_flocking.ddpg import build_model
from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.runfiles import save_small_model
from sb3_flocking.settings import TRAIN
from sb3_flocking.train_config import TrainConfig
from v1_agents import ROOT, evaluate  # examples/ is on sys.path
from v1_agents_table import paired

th.set_num_threads(1)


def times(ev: dict) -> np.ndarray:
    """Per held-out swarm, its time to flock (-1: never) of an ``evaluate --json`` output."""
    return np.array([-1.0 if e["time_to_flock"] is None else e["time_to_flock"]
                     for e in ev["episodes"]["policy"]])


def start_of(folder: Path) -> dict | None:
    config = TrainConfig.from_dict(json.loads((folder / "config.json").read_text())["train"])
    model = build_model(config)  # the clone, the run's start
    first = next(csv.DictReader(open(folder / "selection.csv")))
    assert int(first["timesteps"]) == 0, f"{folder.name} did not judge its start"
    check = evaluate_model(model, episodes=config.select_episodes, seed=TRAIN.select_seed,
                           baseline=False)
    t = np.array([e.time_to_flock for e in check.policy if e.flocked])
    recorded = (float(first["flocked"]), float(first["mean_time_to_flock"]))
    if (len(t) / config.select_episodes, t.mean()) != recorded:
        # Not the actor the run started from (here it was another machine's cloning): no
        # row, rather than a comparison with another start.
        print(f"{folder.name}: the clone rebuilt here is not the run's start (validation: "
              f"{len(t)}/{config.select_episodes} in {t.mean():.1f}, the run's "
              f"{recorded[0]:.0%} in {recorded[1]:.1f}); left out", file=sys.stderr)
        return None
    with tempfile.TemporaryDirectory() as tmp:
        path = save_small_model(model, Path(tmp) / "clone.zip")
        out = evaluate(path)
    clone = times(json.loads(out))
    agent = times(json.loads((folder / "evaluation.json").read_text()))
    return {"agent": folder.name, "clone": clone.tolist(), "trained": agent.tolist(),
            "validation_start": float(first["mean_time_to_flock"])}


def row(r: dict) -> str:
    c, a = np.array(r["clone"]), np.array(r["trained"])
    fmt = lambda t: f"{(t >= 0).mean():.0%} in {t[t >= 0].mean():.0f}"  # noqa: E731
    return f"| `{r['agent']}` | {fmt(c)} | {fmt(a)} | {paired(a, c, interval=True)} |"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--again", action="store_true", help="judge every agent's clone anew")
    args = ap.parse_args(argv)
    path = ROOT / "results" / "v1" / "imitation_start.json"
    cached = {r["agent"]: r for r in json.loads(path.read_text())} if path.is_file() else {}
    done = {} if args.again else cached
    folders = [f for f in sorted((ROOT / "results" / "agents").glob("n*_*_s*"))
               if TrainConfig.from_dict(json.loads((f / "config.json").read_text())["train"])
               .imitation]
    rows = []
    for folder in folders:
        r = done.get(folder.name) or start_of(folder)
        if r is None and folder.name in cached:  # --again, where the clone is not rebuilt
            r = cached[folder.name]
            print(f"{folder.name}: its committed row is kept", file=sys.stderr)
        if r is not None:
            rows.append(r)
            print(row(r), flush=True)
    path.write_text(json.dumps(rows) + "\n")
    table = ["| agent | its clone (step 0) | the agent (selected) | agent's time / clone's "
             "(95 % interval; swarms) |", "|---|---|---|---|", *map(row, rows)]
    (ROOT / "docs" / "data" / "v1_imitation_start.md").write_text("\n".join(table) + "\n")
    print("\n".join(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
