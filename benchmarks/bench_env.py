"""Single-env speed: AESFlockEnv.step against a naive all-pairs numpy step, same run.

    python benchmarks/bench_env.py            # full table (about a minute)
    python benchmarks/bench_env.py --quick    # fewer repetitions

The naive step is the same model written the obvious way: an N x N distance matrix (and
N x N x 2 differences) every step, links as an N x N adjacency mask, then the same Euler
update, metrics and observation. Both are timed on the same machine in the same process.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from sb3_flocking import AESFlockEnv
from sb3_flocking.envs import ACTION_MODES
from sb3_flocking import physics as m

SIZES = (25, 100, 400, 1600, 10000)
NAIVE_MAX_N = 1600  # N x N x 2 float64 at N = 10000 is 1.6 GB per temporary


class NaiveSwarm:
    """The AES step with all-pairs matrices, as a first implementation would write it."""

    def __init__(self, env: AESFlockEnv) -> None:
        n = env.config.n_robots
        self.adj = np.zeros((n, n), bool)
        self.rest = np.ones((n, n))
        i, j = env.links.T
        self.adj[i, j] = self.adj[j, i] = True
        self.rest[i, j] = self.rest[j, i] = env.rest_lengths
        self.pos, self.th = env.positions.copy(), env.headings.copy()
        self.p, self.cfg = env.config.params, env.config
        self.rng = np.random.default_rng(0)

    def forces(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        diff = self.pos[:, None, :] - self.pos[None, :, :]
        dist = np.sqrt((diff**2).sum(axis=-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            coef = np.where(self.adj, -(dist - self.rest) / (self.rest * dist), 0.0)
        return k[:, None] * (coef[:, :, None] * diff).sum(axis=1), dist

    def step(self, gains: np.ndarray) -> tuple[np.ndarray, float]:
        n, p = len(self.th), self.p
        k, beta, alpha = (np.full(n, g) for g in gains)
        f, _ = self.forces(k)
        ang = self.rng.uniform(-math.pi, math.pi, n)
        g = f + p.d_r * np.stack((np.cos(ang), np.sin(ang)), axis=1)
        head = np.stack((np.cos(self.th), np.sin(self.th)), axis=1)
        perp = np.stack((-np.sin(self.th), np.cos(self.th)), axis=1)
        self.pos = self.pos + (p.dt * (p.v0 + alpha * (g * head).sum(1)))[:, None] * head
        self.th = m.wrap_angle(
            self.th + p.dt * beta * (g * perp).sum(1)
            + p.d_theta * math.sqrt(p.dt) * self.rng.standard_normal(n)
        )
        f, dist = self.forces(k)
        norm = np.linalg.norm(f, axis=1)
        head = np.stack((np.cos(self.th), np.sin(self.th)), axis=1)
        psi = np.where(norm < 1e-12, 1.0, np.abs((f * head).sum(1)) / np.maximum(norm, 1e-300))
        strain = (np.abs(dist - self.rest) / self.rest)[np.triu(self.adj)].mean()
        reward = -self.cfg.reward_weights[0] * norm.mean() + self.cfg.reward_weights[1] * psi.mean()
        _ = np.linalg.norm(head.mean(0)), strain
        ch = np.stack((self.pos[:, 0], self.pos[:, 1], self.th))
        obs = (ch - ch.mean(1, keepdims=True)) / np.maximum(ch.std(1, keepdims=True), 1e-8)
        return obs.reshape(3, self.cfg.rows, self.cfg.cols).astype(np.float32), reward


def timed(fn, reps: int) -> float:
    """Best of three: seconds per call."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    budget = 0.05 if args.quick else 0.3  # seconds per measurement
    mid = np.array([1.0, 1.5, 0.035])
    print("| N | mode | env.step (us) | env steps/s | naive step (us) | speed-up | us per robot |")
    print("|---|---|---|---|---|---|---|")
    per_robot = {}
    for n in SIZES:
        for mode in ACTION_MODES:
            env = AESFlockEnv(n_robots=n, action_mode=mode)
            env.reset(seed=0)
            action = env.config.actions.action(mid, n).astype(np.float32)
            env.step(action)
            t1 = timed(lambda: env.step(action), 1)
            reps = max(3, int(budget / max(t1, 1e-7)))
            t = timed(lambda: env.step(action), reps)
            per_robot[(n, mode)] = t / n
            naive_cell, ratio = "n/a (memory)", "n/a"
            if n <= NAIVE_MAX_N:
                naive = NaiveSwarm(env)
                tn1 = timed(lambda: naive.step(mid), 1)
                tn = timed(lambda: naive.step(mid), max(2, int(budget / tn1)))
                naive_cell, ratio = f"{tn * 1e6:.1f}", f"{tn / t:.1f}x"
            print(f"| {n} | {mode} | {t * 1e6:.1f} | {1 / t:,.0f} | {naive_cell} | {ratio} "
                  f"| {t / n * 1e6:.3f} |")
    for mode in ACTION_MODES:
        print(f"\nper-robot cost N=10000 / N=1600 ({mode}): "
              f"{per_robot[(10000, mode)] / per_robot[(1600, mode)]:.2f}")

    # Each against an env step of the same N, timed above in this run.
    step_10000 = per_robot[(10000, "collective")] * 10000
    for neighbours in ("lattice4", "radius"):
        env = AESFlockEnv(n_robots=10000, neighbours=neighbours)
        t = timed(lambda: env.reset(seed=1), 1 if args.quick else 3)
        print(f"reset, N=10000, neighbours={neighbours!r}: {t * 1e3:.1f} ms ({len(env.links)} "
              f"links) = {t / step_10000:.1f} lattice4 steps")

    env = AESFlockEnv(n_robots=100, render_mode="rgb_array", render_size=400)
    env.reset(seed=0)
    for _ in range(300):
        env.step(mid.astype(np.float32))
    t = timed(env.render, max(10, int(budget / 1e-3)))
    step_100 = per_robot[(100, "collective")] * 100
    print(f"render rgb_array, N=100, 400x400: {t * 1e3:.3f} ms per frame = {1 / t:,.0f} "
          f"frames/s = {t / step_100:.1f} env steps")


if __name__ == "__main__":
    main()
