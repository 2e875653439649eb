"""Evaluate a saved policy beside the constant-gain baseline and render one episode as a GIF.

    .venv/bin/python examples/evaluate_and_render.py runs/examples/collective25/model.zip
    .venv/bin/python examples/evaluate_and_render.py        # trains a tiny model first
    .venv/bin/python examples/evaluate_and_render.py --quick   # the same, in seconds

The model file alone is enough: its env configuration travels inside it. Episodes use seeds
never used in training (from 1,000,000 up) and deterministic actions; the baseline holds the
middle of the action box, (k, beta, alpha) = (1.0, 1.5, 0.035). ``--episodes`` and
``--episode-steps`` (or ``SB3_FLOCKING_EXAMPLE_STEPS``, which also sets the tiny model's
training steps) keep it quick. The same from the shell:
``sb3-flocking evaluate MODEL.zip --episodes 10 --gif runs/out.gif``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from sb3_flocking import paper_ddpg
from sb3_flocking.envs.rendering import save_gif
from sb3_flocking.evaluation import evaluate_model, format_table
from sb3_flocking.cli.options import int_at_least
from sb3_flocking.modelspec import load_flock_model


def main() -> None:
    quick = os.environ.get("SB3_FLOCKING_EXAMPLE_STEPS")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", nargs="?", type=Path, help="a model.zip (default: train a tiny one)")
    p.add_argument("--episodes", type=int_at_least(1), default=3 if quick else 10)
    p.add_argument("--episode-steps", type=int_at_least(1), default=int(quick) if quick else None,
                   help="default: the model's training episode length")
    p.add_argument("--gif", type=Path, default=Path("runs/examples/episode.gif"))
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: a tiny model, 2 episodes of 100 steps (in place of "
                        "--episodes and --episode-steps)")
    args = p.parse_args()
    if args.gif.suffix.lower() != ".gif":  # before any episode: save_gif would refuse it then
        p.error(f"--gif must name a .gif file, got {str(args.gif)!r}")
    if args.model is not None and not args.model.is_file():
        p.error(f"model {str(args.model)!r} is not a file")
    if args.quick:
        quick = quick or "100"
        args.episodes, args.episode_steps = 2, int(quick)
    torch.set_num_threads(1)
    args.gif.parent.mkdir(parents=True, exist_ok=True)

    if args.model is None:
        steps = int(quick or 500)
        print(f"no model given: training a tiny one ({steps} steps, 100-step episodes), saved "
              f"beside the GIF")
        tiny = paper_ddpg("AESFlock-v0", seed=0, episode_steps=100,
                          learning_starts=min(100, steps))
        tiny.learn(steps)
        args.model = args.gif.parent / "tiny_model.zip"
        tiny.save(args.model)

    model = load_flock_model(args.model)  # DDPG, TD3 or SAC, read from the file
    frames: list = []
    ev = evaluate_model(model, episodes=args.episodes, episode_steps=args.episode_steps,
                        frames=frames, frame_every=5)
    print(format_table(ev))
    save_gif(frames, args.gif)
    print(f"rendered the first episode ({len(frames)} frames) to {args.gif}")


if __name__ == "__main__":
    main()
