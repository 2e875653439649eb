"""Which per-step reward scores flocking? Candidates ranked against the time to flock.

    python examples/reward_study.py              # about 3 minutes on one core
    python examples/reward_study.py --quick      # a few seconds, a coarse grid

Every constant gain triple (k, beta, alpha) of a grid over the whole action box runs on
held-out seeds in the batched core (numpy only). For each candidate reward the script sums
it over each episode and reports:

- rho: the Spearman correlation, over the grid, between the mean episode return of a
  triple and minus its mean time to flock (an episode that never flocks counts as
  ``steps + 1``), so 1 means the return orders the gains exactly as their time to flock;
- springs off, fastest: the best mean return of a springs-off triple (k = 0) and the mean
  return of the fastest-flocking triple, per step: the first must be the lower;
- argmax: the triple the return rates best, its time to flock and flocked fraction.

At N = 100 almost no constant triple flocks within 1000 steps, so every time is censored
and the ranking is all ties; the script also ranks 3000-step episodes there. The table is in
docs/environment.md ("Reward").
"""

from __future__ import annotations

import argparse
import itertools
from collections.abc import Callable

import numpy as np
from gymnasium.utils.seeding import np_random

from sb3_flocking import physics
from sb3_flocking.envs.config import FlockConfig
from sb3_flocking.envs.core import DIVERGED_FORCE, SwarmBatch
from sb3_flocking.envs.episodes import spearman
from sb3_flocking.settings import EVAL

SEED_BASE = EVAL.seed  # the held-out evaluation seeds of sb3-flocking evaluate

Metrics = dict[str, np.ndarray]

#: name -> per-step reward from the step's metrics (each (B,)).
CANDIDATES: dict[str, Callable[[Metrics], np.ndarray]] = {
    "paper eq. 6: -10 F_g + psi": lambda m: -10.0 * m["force"] + m["psi"],
    "-10 x unit force (f_i / k_i)": lambda m: -10.0 * m["unit_force"],
    "-mean strain": lambda m: -m["strain"],
    "polarisation": lambda m: m["phi"],
    "flocked (0/1)": lambda m: m["flocked"],
    "polarisation - 10 x strain": lambda m: m["phi"] - 10.0 * m["strain"],
    "polarisation + flocked": lambda m: m["phi"] + m["flocked"],
    "progress: min(1, phi/0.95, 0.05/strain)": lambda m: physics.flock_progress(m["phi"], m["strain"]),
    "progress + flocked (chosen)": lambda m: physics.flocking_reward(m["phi"], m["strain"]),
    "progress + 3 x flocked": lambda m: physics.flocking_reward(m["phi"], m["strain"], bonus=3.0),
}


def rollout(config: FlockConfig, gains: np.ndarray, seeds: list[int], steps: int):
    """Returns of every candidate, (C, G, S), and the time to flock, (G, S), -1 for never."""
    G, S = len(gains), len(seeds)
    batch = SwarmBatch(config, n_swarms=G * S)
    rngs = []
    for b in range(G * S):
        rng, _ = np_random(seeds[b % S])
        batch.reset_swarm(b, rng)
        rngs.append(rng)
    per_robot = batch.robot_gains(batch.check_action(np.repeat(gains, S, axis=0), (G * S, 3)))
    returns = np.zeros((len(CANDIDATES), G * S))
    alive = np.ones(G * S, bool)
    for _ in range(steps):
        m = batch.step(per_robot, rngs)
        unit = physics.per_swarm_mean(np.abs(batch._springs.unit_forces), G * S)
        metrics = {
            "force": m.global_force, "psi": m.alignment, "phi": m.polarisation,
            # a diverged swarm scores as the env scores it: strain 100, no order
            "strain": m.mean_strain, "flocked": m.flocked.astype(float),
            "unit_force": np.where(m.diverged, DIVERGED_FORCE, unit),
        }
        for c, reward in enumerate(CANDIDATES.values()):
            returns[c] += np.where(alive, reward(metrics), 0.0)
        alive &= ~m.diverged
    ttf = np.array([batch.time_to_flock(b) for b in range(G * S)])
    return returns.reshape(len(CANDIDATES), G, S), ttf.reshape(G, S)


def study(n: int, grid: np.ndarray, seeds: list[int], steps: int) -> list[str]:
    config = FlockConfig(n_robots=n, reward="flocking")
    with np.errstate(all="ignore"):
        returns, ttf = rollout(config, grid, seeds, steps)
    censored = np.where(ttf >= 0, ttf, steps + 1).mean(axis=1)
    frac = (ttf >= 0).mean(axis=1)
    fastest = int(np.argmin(censored))
    off = grid[:, 0] == 0.0
    lines = [
        f"N = {n}, {len(grid)} constant triples x {len(seeds)} seeds, {steps}-step episodes; "
        f"fastest triple {tuple(float(g) for g in grid[fastest])}: mean time {censored[fastest]:.0f} "
        f"(never = {steps + 1}), flocked {frac[fastest]:.0%}",
        "",
        "| candidate | rho | springs off | fastest | argmax (k, beta, alpha) | its time | its flocked |",
        "|---|---|---|---|---|---|---|",
    ]
    for c, name in enumerate(CANDIDATES):
        mean = returns[c].mean(axis=1)
        best = int(np.argmax(mean))
        lines.append(
            f"| {name} | {spearman(mean, -censored):.3f} | {mean[off].max() / steps:.3g} | "
            f"{mean[fastest] / steps:.3g} | "
            f"({grid[best, 0]:g}, {grid[best, 1]:g}, {grid[best, 2]:g}) | {censored[best]:.0f} | "
            f"{frac[best]:.0%} |"
        )
    return lines


#: The first line of docs/data/reward_study.md, which is this script's output.
LEGEND = ("Written by `examples/reward_study.py`; ρ: Spearman correlation of a triple's mean "
          "return with minus its mean time to flock; \"springs off\" and \"fastest\": per-step "
          "returns of the best springs-off triple and of the fastest-flocking triple.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a coarse grid, few seeds, short episodes")
    args = ap.parse_args()
    if args.quick:
        ks, betas, alphas = [0.0, 0.5, 2.0], [1.0, 3.0], [0.0, 0.0525]
        cases = [(25, 3, 800)]
    else:
        ks = [0.0, 0.1, 0.25, 0.5, 1.0, 1.5, 2.0]
        betas = [0.0, 0.5, 1.0, 1.5, 2.25, 3.0]
        alphas = [0.0, 0.0175, 0.035, 0.0525, 0.07]
        cases = [(25, 20, 1000), (100, 6, 1000), (100, 6, 3000)]
    grid = np.array(list(itertools.product(ks, betas, alphas)), dtype=np.float64)
    print(LEGEND + "\n")
    for n, n_seeds, steps in cases:
        seeds = [SEED_BASE + s for s in range(n_seeds)]
        print("\n".join(study(n, grid, seeds, steps)))
        print()


if __name__ == "__main__":
    main()
