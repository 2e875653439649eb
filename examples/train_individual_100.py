"""Train the paper's DDPG agent on 100 robots, each with its own gains (3N = 300 actions).

The paper's hardest case (Figure 3 purple). This example also shows reward weights inside the
paper's ranges: w_F = 20, w_psi = 1 (the env's ``reward_weights``) and w_a = 2
(``action_weight``), and Gaussian action noise instead of Ornstein-Uhlenbeck.

    .venv/bin/python examples/train_individual_100.py                # 100,000 steps
    .venv/bin/python examples/train_individual_100.py --steps 200    # a quick check
    .venv/bin/python examples/train_individual_100.py --quick         # 200 steps
    SB3_FLOCKING_EXAMPLE_STEPS=200 .venv/bin/python examples/train_individual_100.py

Same from the shell: ``sb3-flocking train --robots 100 --mode individual --w-force 20
--w-action 2 --noise normal --out DIR``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from sb3_flocking import FlockMetricsCallback, paper_ddpg
from sb3_flocking.cli.options import int_at_least


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int_at_least(1),
                   default=int(os.environ.get("SB3_FLOCKING_EXAMPLE_STEPS", 100_000)))
    p.add_argument("--out", type=Path, default=Path("runs/examples/individual100"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="200 steps: a smoke run")
    args = p.parse_args()
    if args.quick:
        args.steps = 200
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)

    model = paper_ddpg(
        "AESFlock100Individual-v0", noise="normal", seed=args.seed,
        action_weight=2.0,                          # w_a of eq. 6
        env_kwargs={"reward_weights": (20.0, 1.0)},  # (w_F, w_psi) of eq. 6
        learning_starts=min(1000, args.steps),
        tensorboard_log=str(args.out / "tensorboard"),
    )
    print(model.policy)  # the paper's networks: actor ends in Linear(200, 300) + tanh
    callback = FlockMetricsCallback(csv_path=args.out / "episodes.csv", verbose=1)
    model.learn(args.steps, callback=callback, progress_bar=True)
    model.save(args.out / "model.zip")
    print(f"saved {args.out / 'model.zip'} after {model.num_timesteps} steps")


if __name__ == "__main__":
    main()
