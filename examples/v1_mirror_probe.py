"""Does a v1 sheet ever turn over as a whole, into its mirror image, which the shape criterion
does not count as a flock?

    .venv/bin/python examples/v1_mirror_probe.py                # ~70 CPU-seconds
    .venv/bin/python examples/v1_mirror_probe.py --quick        # 100 swarms at N = 25

The model is symmetric under a mirror (y -> -y, theta -> -theta), and a mirrored sheet keeps
every distance, but the criterion's areas are signed: its ``sheet_area`` and
``min_cell_area`` are -1 there, and it never flocks (docs/v1.md, "A flock, not a collapsed
sheet"). A reset's sheet is counter-clockwise, so a swarm can only reach the mirror by
folding through. This runs constant gains (the best constant gains of N = 25, the middle and
the top of the box) on held-out swarms (seeds 1,000,000-) and counts the decision ends where
a sheet is mirrored (``sheet_area`` <= -0.8), with the smallest ``sheet_area`` met. Prints a
markdown table; writes nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from sb3_flocking import AESFlockVecEnv
from sb3_flocking.evaluation import EVAL_SEED_BASE

from v1_agents import IDS  # examples/ is on sys.path

GAINS = {"(2, 3, 0.028), N = 25's best constant gains": (2.0, 3.0, 0.028),
         "middle of the box": (1.0, 1.5, 0.035), "top of the box": (2.0, 3.0, 0.07)}
MIRRORED = -0.8  # the criterion's sheet_area threshold, with the mirror's sign


def probe(robots: int, gains: tuple[float, float, float], swarms: int,
          batch: int = 100) -> tuple[int, int, int, float]:
    """(swarms mirrored at some decision end, decision ends mirrored, decision ends, the
    smallest sheet_area) over ``swarms`` held-out swarms of ``robots``."""
    mirrored_swarms = mirrored = decisions = 0
    lowest = np.inf
    for first in range(0, swarms, batch):
        n = min(batch, swarms - first)
        venv = AESFlockVecEnv.make(IDS[robots, "collective"], n)
        venv.seed(EVAL_SEED_BASE + first)
        venv.reset()
        action = np.tile(np.array(gains, np.float32), (n, 1))
        alive, ever = np.ones(n, bool), np.zeros(n, bool)
        while alive.any():  # the vec env resets a finished swarm: its next episode is not read
            _, _, dones, infos = venv.step(action)
            area = np.array([info["sheet_area"] for info in infos])
            now = (area <= MIRRORED) & alive
            ever |= now
            mirrored += int(now.sum())
            decisions += int(alive.sum())
            lowest = min(lowest, float(area[alive].min()))
            alive &= ~dones
        mirrored_swarms += int(ever.sum())
        venv.close()
    return mirrored_swarms, mirrored, decisions, lowest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--swarms", type=int, nargs=2, default=(1000, 300), metavar=("N25", "N100"),
                    help="held-out swarms at N = 25 and at N = 100 (default 1000 300)")
    ap.add_argument("--quick", action="store_true", help="100 swarms at N = 25 only")
    args = ap.parse_args(argv)
    if min(args.swarms) < 0:
        ap.error("--swarms must be >= 0")
    counts = {25: 100, 100: 0} if args.quick else dict(zip((25, 100), args.swarms))
    warnings.simplefilter("ignore", DeprecationWarning)
    t0 = time.process_time()
    print("| N | gains | swarms mirrored at some decision end | decision ends mirrored | "
          "smallest sheet_area |\n|---|---|---|---|---|")
    for robots, swarms in counts.items():
        for name, gains in GAINS.items() if swarms else ():
            ever, mirrored, decisions, lowest = probe(robots, gains, swarms)
            print(f"| {robots} | {name} | {ever} of {swarms} | {mirrored} of {decisions:,} | "
                  f"{lowest:.2f} |", flush=True)
    print(f"{time.process_time() - t0:.0f} CPU-s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
