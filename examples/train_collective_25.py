"""Train the paper's DDPG agent on 25 robots with collective gains (paper IV, Figure 3 green).

    .venv/bin/python examples/train_collective_25.py                 # the paper's 100,000 steps
    .venv/bin/python examples/train_collective_25.py --steps 300     # a quick check
    .venv/bin/python examples/train_collective_25.py --quick         # 200 steps
    SB3_FLOCKING_EXAMPLE_STEPS=300 .venv/bin/python examples/train_collective_25.py

Writes ``runs/examples/collective25/``: ``model.zip`` (it carries its env configuration, so
``sb3-flocking evaluate runs/examples/collective25/model.zip`` needs nothing else),
``episodes.csv`` (Figure 3 (a)-(c): return, mean global force, Q-value per episode) and
TensorBoard logs (``tensorboard --logdir runs/examples``). The same run from the shell, with
checkpoints and Ctrl-C handling: ``sb3-flocking train --robots 25 --mode collective --out DIR``.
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
    p.add_argument("--out", type=Path, default=Path("runs/examples/collective25"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="200 steps: a smoke run")
    args = p.parse_args()
    if args.quick:
        args.steps = 200
    torch.set_num_threads(1)  # small networks: one thread is fastest
    args.out.mkdir(parents=True, exist_ok=True)

    # DDPG + FlockPolicy, lr 1e-4, batch 32, SGD momentum 0.3, OU noise (theta 0.15, sigma 0.2),
    # env wrapped as Monitor(ActionMeanReward(...)) with w_a = 1; 1000-step episodes.
    model = paper_ddpg(
        "AESFlock-v0", noise="ou", seed=args.seed,
        learning_starts=min(1000, args.steps),
        tensorboard_log=str(args.out / "tensorboard"),
    )
    callback = FlockMetricsCallback(csv_path=args.out / "episodes.csv", verbose=1)
    model.learn(args.steps, callback=callback, progress_bar=True)
    model.save(args.out / "model.zip")
    print(f"saved {args.out / 'model.zip'} after {model.num_timesteps} steps, "
          f"{len(callback.episodes)} episodes")


if __name__ == "__main__":
    main()
