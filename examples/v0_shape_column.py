"""The v0 table's rows judged by v1's shape criterion (docs/results.md, "The table").

    .venv/bin/python examples/v0_shape_column.py

Runs every row of results/table.md again on its 20 held-out seeds (1,000,000-019, 1000 steps
of the v0 env) with the shape criterion tracked: the constant gains of results/baselines.json
and every committed model file of results/runs/. Writes results/v0_shape.json and
docs/data/v0_shape.md. The v0 table itself stays as committed: this script only adds the
column. Its DDPG rows are re-evaluated here, so their v0 numbers (not shown) may differ
from the table's by the rounding of another build or CPU than the one that made the table
(docs/results.md; docs/evaluation.md, "What reproduces, and how closely"); the shape column does not depend on that: no v0 swarm keeps its shape.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.envs.actions import ACTION_HIGH, MID_GAINS
from sb3_flocking.envs.batch_rollout import run_constant_gains
from sb3_flocking.envs.episodes import wilson_interval
from sb3_flocking.settings import EVAL

ROOT = Path(__file__).resolve().parents[1]
SEEDS = list(range(EVAL.seed, EVAL.seed + 20))
STEPS = 1000


def models(n: int) -> dict[str, list[Path]]:
    """The DDPG rows' model files: each run's model.zip or newest model_step*.zip."""
    rows: dict[str, list[Path]] = {}
    for run in sorted((ROOT / "results" / "runs").glob(f"n{n}_*_s*")):
        case = run.name.rsplit("_s", 1)[0]
        found = sorted(run.glob("model_step*.zip"), key=lambda p: int(p.stem.split("step")[1]))
        path = run / "model.zip" if (run / "model.zip").exists() else (found[-1] if found else None)
        if path is not None:
            rows.setdefault(f"DDPG, {case.split('_', 1)[1]}", []).append(path)
    return rows


def main() -> None:
    import torch

    from sb3_flocking.evaluation import run_episodes
    from sb3_flocking.modelspec import FlockModelSpec, load_flock_model

    torch.set_num_threads(1)
    baselines = json.loads((ROOT / "results" / "baselines.json").read_text())
    out: dict[str, dict] = {}
    lines = ["| N | policy | episodes | flocked by v1's shape criterion (95 % interval) |",
             "|---|---|---|---|"]
    for n in (25, 100):
        rows: dict[str, list[bool]] = {}
        for name, paths in models(n).items():
            flags = []
            for path in paths:
                model = load_flock_model(path)
                spec = FlockModelSpec.from_model(model)
                eps = run_episodes(lambda o: model.predict(o, deterministic=True)[0], spec,
                                   SEEDS, STEPS)
                flags += [bool(e.flocked_shape) for e in eps]
            rows[f"{name} ({len(paths)} run{'s' * (len(paths) > 1)} with a model file)"] = flags
        gains = {"middle of the box": MID_GAINS, "top of the box": ACTION_HIGH,
                 **{name: b["gains"] for name, b in baselines.get(str(n), {}).items()}}
        cfg = FlockConfig(n_robots=n)
        for name, g in gains.items():
            r = run_constant_gains(cfg, np.asarray([g]), SEEDS, STEPS)
            rows[f"{name}: ({', '.join(f'{x:.3g}' for x in g)})"] = (
                r.time_to_flock_shape[0] >= 0).tolist()
        for name, flags in rows.items():
            k, total = sum(flags), len(flags)
            lo, hi = wilson_interval(k, total)
            out[f"{n}: {name}"] = {"flocked_shape": k / total, "episodes": total,
                                   "ci95": [lo, hi]}
            lines.append(f"| {n} | {name} | {total} | {k / total:.0%} ({lo:.0%}-{hi:.0%}) |")
            print(lines[-1], flush=True)
    (ROOT / "results" / "v0_shape.json").write_text(json.dumps(out, indent=1) + "\n")
    (ROOT / "docs" / "data" / "v0_shape.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__,  # --help, and no unknown arguments
                            formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    main()
