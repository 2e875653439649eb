"""Frame strips of a committed v1 agent: the swarm itself, on held-out swarms
(docs/figures/v1_individual_strip.png: the individual agent without imitation, on a swarm
it flocks and one it leaves folded; docs/v1_agents.md).

    .venv/bin/python examples/v1_agent_strip.py \
        [--agent results/agents/n25_individual_noimitation_s0] \
        [--seeds 1000000 1000071] [--out docs/figures/v1_individual_strip.png] \
        [--times 0 100 200 300 500 1000]

Two rows of three frames per held-out swarm, at six simulated times (default 0, 100, 200, 300,
500 and 1000),
each captioned with the time, the polarisation and FLOCKED while v1's shape criterion holds
(the env's own rendering, as the README's GIF), and titled with the same state, readable at
the docs' size: the polarisation, the smallest cell's signed area over its rest area
(negative: a cell turned over) and FLOCKED while all six conditions hold. Seconds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sb3_flocking.envs.episodes import as_time
from sb3_flocking.envs.registry import registered_id
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
from sb3_flocking.settings import EVAL
from v1_frames import episode  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
PICKS = (0, 100, 200, 300, 500, 1000)  # simulated times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    # the default figure's agent: with the defaults the script makes that figure again
    ap.add_argument("--agent", type=Path,
                    default=ROOT / "results" / "agents" / "n25_individual_noimitation_s0")
    ap.add_argument("--seeds", type=int, nargs="+", default=[EVAL.seed, EVAL.seed + 71])
    ap.add_argument("--out", type=Path,
                    default=ROOT / "docs" / "figures" / "v1_individual_strip.png")
    ap.add_argument("--times", type=int, nargs=6, default=list(PICKS),
                    help="the six simulated times shown, multiples of 10")
    args = ap.parse_args(argv)
    if not (args.agent / "model.zip").is_file():
        ap.error(f"--agent {args.agent}: no model.zip there (a folder of results/agents/)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    torch.set_num_threads(1)
    model = load_flock_model(args.agent / "model.zip")
    env_id = registered_id(FlockModelSpec.from_model(model).config)
    # two rows of three frames per swarm, so that the figure fits the docs' column
    fig, axes = plt.subplots(2 * len(args.seeds), 3, figsize=(6.0, 4.1 * len(args.seeds)),
                             squeeze=False)
    for i, seed in enumerate(args.seeds):
        frames, infos = episode(env_id, 10.0, size=240, seed=seed, model=model)
        last = infos[-1]
        print(f"swarm {seed}: flocked {bool(last['flocked_shape'])} "
              f"(at {as_time(last['time_to_flock_shape'])}), final polarisation "
              f"{last['polarisation']:.2f}, smallest cell area {last['min_cell_area']:.2f}")
        for c, t in enumerate(args.times):
            ax = axes[2 * i + c // 3, c % 3]
            k = min(len(frames) - 1, t // 10)
            ax.imshow(frames[k])
            ax.set_xticks([])
            ax.set_yticks([])
            # The frame's own caption is small at the docs' size: its state, readable.
            state = "the start" if k == 0 else (
                f"pol {infos[k - 1]['polarisation']:.2f}, cell "
                f"{infos[k - 1]['min_cell_area']:.2f}"
                + (", FLOCKED" if infos[k - 1]["flocked_shape"] else ""))
            ax.set_title(f"swarm {seed:,}, t = {t}\n{state}", fontsize=7)
    fig.suptitle(f"{args.agent.name} on {env_id}: held-out swarms", fontsize=9)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
