"""The best constant gains and the triple that the collective recipe's actor imitates
(docs/v1_agents.md, "DDPG that imitates the best constant gains").

    .venv/bin/python examples/v1_constant_margin.py     # about 50 CPU-seconds

``V1_CONSTANT_LAW`` is the best constant gains (2, 3, 0.028) a hair inside the top of the box,
(1.99, 2.985, 0.028), where the actor's tanh reaches short of the saturation penalty. This runs
both, (1.995, 2.9925, 0.028) between them and the best constant gains with alpha 1 % lower
and higher, at both sizes on three sets of swarms: the
held-out swarms of every agent, the validation swarms of the model selection and 100
training-range swarms, and writes docs/data/v1_constant_margin.md: how much of a time to
flock a move of half a per cent of the box costs on a rugged landscape.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.envs.batch_rollout import run_constant_gains
from sb3_flocking.envs.episodes import wilson_interval
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from sb3_flocking.local_feedback import V1_BEST_CONSTANT, V1_CONSTANT_LAW, LocalFeedbackLaw
from sb3_flocking.settings import EVAL, TRAIN
from v1_baselines import best_constant  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
BIAS = np.array([[1.0, 0.0, 0.0, 0.0, 0.0]])  # a constant law's gains: its bias alone counts
SETS = {"held out": range(EVAL.seed, EVAL.seed + 100),
        "validation": range(TRAIN.select_seed, TRAIN.select_seed + TRAIN.select_episodes),
        "training range": range(7_000_000, 7_000_100)}


def main() -> int:
    triples = {"best constant": np.array(V1_BEST_CONSTANT),
               "V1_CONSTANT_LAW": V1_CONSTANT_LAW.gains(BIAS)[0],
               "half its margin": LocalFeedbackLaw.constant(V1_BEST_CONSTANT,
                                                           margin=0.0025).gains(BIAS)[0],
               # alpha moved by 1 %, about as far as the agents hold it (0.0277 for 0.028)
               "alpha 1 % lower": np.array(V1_BEST_CONSTANT) * (1.0, 1.0, 0.99),
               "alpha 1 % higher": np.array(V1_BEST_CONSTANT) * (1.0, 1.0, 1.01)}
    lines = ["| N | swarms | " + " | ".join(
                 f"{name} ({', '.join(f'{g:.4g}' for g in triple)})"
                 for name, triple in triples.items()) + " |",
             "|---|---|" + "---|" * len(triples)]
    for env_id in ("AESFlock-v1", "AESFlock100-v1"):
        config = FlockConfig(**ENV_KWARGS[env_id])
        gains = np.stack([best_constant(config.n_robots), *list(triples.values())[1:]])
        for set_name, seeds in SETS.items():
            t = run_constant_gains(config, gains, list(seeds),
                                   EPISODE_STEPS[env_id]).time_to_flock_shape
            cells = []
            for row in t:
                both = (t[0] >= 0) & (row >= 0)
                low, high = wilson_interval(int((row >= 0).sum()), len(row))
                cells.append(f"{(row >= 0).mean():.0%} ({low:.0%}-{high:.0%}) in "
                             f"{row[row >= 0].mean():.0f}, x {row[both].mean() / t[0][both].mean():.2f}")
            lines.append(f"| {config.n_robots} | {set_name} ({len(seeds)}) | "
                         + " | ".join(cells) + " |")
            print(lines[-1], flush=True)
    caption = ("Constant gains on v1's registered episodes, flocked by v1's criterion: flocked "
               "(95 % interval) in the mean time to flock (time units), and x the paired ratio "
               "of mean times to the best constant gains' on the swarms both flocked (the "
               "grid's stored triple, alpha 0.028000000000000004, as in the agent tables). "
               "`.venv/bin/python examples/v1_constant_margin.py`.")
    out = ROOT / "docs" / "data" / "v1_constant_margin.md"
    out.write_text(caption + "\n\n" + "\n".join(lines) + "\n")
    print(out)
    return 0


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__,  # --help, and no unknown arguments
                            formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    sys.exit(main())
