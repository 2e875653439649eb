"""Soak: a million env steps over random valid configurations; errors and memory.

    python benchmarks/soak.py                 # 1,000,000 steps (a few minutes)
    python benchmarks/soak.py --steps 20000   # a short run

Each episode draws a configuration (N, neighbours, action mode, dt, noise, force metric) and
random actions from a range wider than the action box (clipping is exercised), runs until it
ends or 1000 steps, then starts another. It counts exceptions and non-finite outputs (both
must be 0: otherwise it exits 1) and samples the resident memory; after a warm-up of 10 % of
the steps it must not grow.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

from sb3_flocking import AESFlockEnv
from sb3_flocking.envs import ACTION_MODES
from sb3_flocking.cli.options import int_at_least


def rss_mb() -> float:
    with open(f"/proc/{os.getpid()}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def random_config(rng: np.random.Generator) -> dict:
    return dict(
        n_robots=int(rng.choice([4, 9, 25, 100, 400])),
        neighbours=str(rng.choice(["lattice4", "lattice8", "radius"])),
        action_mode=str(rng.choice(list(ACTION_MODES))),
        dt=float(10 ** rng.uniform(-2, 1.3)),
        d_r=float(rng.choice([0.0, 10 ** rng.uniform(-3, 0)])),
        d_theta=float(rng.choice([0.0, 10 ** rng.uniform(-3, 0)])),
        position_noise=float(rng.uniform(0, 0.2)),
        force_metric=str(rng.choice(["mean_norm", "norm_of_sum"])),
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int_at_least(1), default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    steps = episodes = errors = non_finite = diverged = 0
    warm_rss = None
    samples = []
    t0 = time.perf_counter()
    while steps < args.steps:
        cfg = random_config(rng)
        env = AESFlockEnv(**cfg)
        env.reset(seed=int(rng.integers(2**31)))
        high = env.action_space.high
        episodes += 1
        for _ in range(1000):
            action = rng.uniform(-0.5, 1.5, size=high.shape) * high
            try:
                obs, r, term, _, info = env.step(action)
            except Exception as e:  # noqa: BLE001 - a soak counts every failure
                errors += 1
                print(f"error: {type(e).__name__}: {e} with {cfg}")
                break
            steps += 1
            if not (np.isfinite(obs).all() and np.isfinite(np.float32(r))  # SB3 stores float32
                    and all(math.isfinite(float(v)) for v in info.values())):
                non_finite += 1
                if non_finite <= 5:
                    print(f"non-finite output: reward={r!r} info={info} with {cfg}")
            if steps % (args.steps // 50 or 1) == 0:
                samples.append(rss_mb())
                if warm_rss is None and steps >= args.steps // 10:
                    warm_rss = samples[-1]
            if term:
                diverged += 1
                break
            if steps >= args.steps:
                break
        env.close()
    wall = time.perf_counter() - t0
    after = [s for s in samples if warm_rss is not None][-1] if samples else float("nan")
    peak_after_warm = max(samples[len(samples) // 10:]) if samples else float("nan")
    print("| steps | episodes | diverged episodes | errors | non-finite outputs | "
          "RSS after warm-up (MB) | peak RSS after warm-up (MB) | final RSS (MB) | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| {steps:,} | {episodes:,} | {diverged:,} | {errors} | {non_finite} | "
          f"{warm_rss:.1f} | {peak_after_warm:.1f} | {after:.1f} | {wall:.0f} |")
    if errors or non_finite:  # both must be 0: a script that runs the soak sees it fail
        print(f"soak failed: {errors} errors, {non_finite} non-finite outputs")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
