"""What one decision of another alpha is worth, beside the same alpha held longer (docs/v1_agents.md).

    .venv/bin/python examples/v1_deviation_probe.py --robots 100   # about 6 CPU-minutes
    .venv/bin/python examples/v1_deviation_probe.py --robots 25    # about 2 CPU-minutes
    .venv/bin/python examples/v1_deviation_probe.py --quick        # seconds, a smoke run in runs/

DDPG improves its policy one decision at a time: the actor follows the critic's slope
dQ/da, the value of playing ``a`` now and the policy afterwards. This probe measures that
value by simulation instead of a critic. Under the best constant gains of
``examples/v1_baselines.py`` (the policy), at decisions ``TIMES`` of ``SWARMS`` swarms
(seeds ``PROBE_SEED``-..., apart from training, validation and the held-out swarms), each alpha
of ``ALPHAS`` (k and beta kept) is played for ``HOLD`` decisions and the best constant gains
after it, ``HORIZON`` decisions ahead, on ``SAMPLES`` noise draws that every alpha shares
(:meth:`sb3_flocking.envs.lookahead.Lookahead.scores`, discounted by the recipe's gamma,
0.99, as DDPG's Q is). The table gives the mean over those states of each alpha's value
minus the best constant's, and how often it is higher.

Writes results/v1/deviation_probe_n<N>.json and docs/data/v1_deviation_probe_n<N>.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.envs.actions import COLLECTIVE
from sb3_flocking.envs.batch_rollout import seeded_batch
from sb3_flocking.envs.lookahead import Lookahead
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.settings import TRAIN
from v1_agents import IDS  # examples/ is on sys.path
from v1_baselines import best_constant

ROOT = Path(__file__).resolve().parents[1]
ENV_OF = {n: IDS[n, "collective"] for n in (25, 100)}
PROBE_SEED = 4_000_000
SWARMS = 50
TIMES = (0, 5, 10)  # decisions at which the states are taken
ALPHAS = (0.0, 0.014, None, 0.042, 0.056, 0.07)  # None: the best constant's alpha
HOLDS = (1, 3, 10, 30)
HORIZON = 60
SAMPLES = 4


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, choices=sorted(ENV_OF), default=100)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    config = replace(FlockConfig(**ENV_KWARGS[ENV_OF[args.robots]]), action_mode=COLLECTIVE.name)
    swarms, times, holds, horizon, samples = SWARMS, TIMES, HOLDS, HORIZON, SAMPLES
    out_dir, data = ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        swarms, times, holds, horizon, samples = 2, (0, 1), (1, 2), 3, 1
        out_dir = data = ROOT / "runs" / "v1_quick"
    out_dir.mkdir(parents=True, exist_ok=True)
    base = tuple(best_constant(args.robots).tolist())
    alphas = [base[2] if a is None else a for a in ALPHAS]
    candidates = tuple((base[0], base[1], a) for a in alphas)
    seeds = list(range(PROBE_SEED, PROBE_SEED + swarms))
    gamma = TRAIN.gamma
    t0 = time.process_time()
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    gains = batch.robot_gains(batch.check_action(np.tile(base, (swarms, 1)), (swarms, 3)))
    values: dict[int, list[np.ndarray]] = {h: [] for h in holds}
    for t in range(max(times) + 1):
        if t in times:
            for h in holds:
                probe = Lookahead(base=base, candidates=candidates, hold=h,
                                  horizon=max(horizon, h), samples=samples)
                order = [probe.candidates.index(c) for c in candidates]
                v = probe.scores(batch, np.arange(swarms), t, seeds, discount=gamma)
                values[h].append(v[:, order])
            print(f"decision {t}: done", file=sys.stderr, flush=True)
        batch.step(gains, rngs)
    cpu = time.process_time() - t0
    mine = alphas.index(base[2])
    lines = [f"{ENV_OF[args.robots]}: {swarms} swarms x decisions {', '.join(map(str, times))} "
             f"under the best constant gains {tuple(round(g, 3) for g in base)}; each cell: "
             f"the mean over those states of the value (reward discounted by {gamma}, "
             f"{horizon} decisions ahead, {samples} noise draws) of that alpha held for the "
             "row's decisions and the best constant gains after it, minus the best constant's "
             "value, and in brackets how often it is higher.", "",
             "| alpha held for | " + " | ".join(f"alpha {a:g}" for a in alphas) + " |",
             "|---" * (len(alphas) + 1) + "|"]
    result = {"seeds": seeds, "times": list(times), "alphas": alphas, "base": list(base),
              "horizon": horizon, "samples": samples, "gamma": gamma, "cpu_s": cpu,
              "values": {str(h): np.concatenate(v).tolist() for h, v in values.items()}}
    for h in holds:
        v = np.concatenate(values[h])
        diff = v - v[:, [mine]]
        cells = [f"{d:+.2f} ({(col > 0).mean():.0%})" if j != mine else "0"
                 for j, (d, col) in enumerate(zip(diff.mean(axis=0), diff.T))]
        lines.append(f"| {h} decision{'s' if h > 1 else ''} | " + " | ".join(cells) + " |")
    (out_dir / f"deviation_probe_n{args.robots}.json").write_text(json.dumps(result) + "\n")
    (data / f"v1_deviation_probe_n{args.robots}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"{cpu:.0f} CPU-s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
