"""The v1 envs' cost per simulated time unit against the v0 envs', measured in one run.

    .venv/bin/python benchmarks/bench_v1.py            # the table of docs/performance.md
    .venv/bin/python benchmarks/bench_v1.py --quick    # fewer repetitions

A v0 step is one time unit (one Euler step of dt = 1); a v1 step is a decision interval of
10 time units (40 Heun steps of dt = 0.25, fused in one call). Both carry the same ``info``
(the shape metrics included). The single env is ``gym.make``'s, unwrapped; the batch is an
``AESFlockVecEnv`` of 16 swarms. Middle-of-the-box gains; the median of the repetitions.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import sb3_flocking  # noqa: F401  (registers the ids)
from sb3_flocking.envs.actions import MID_GAINS
from sb3_flocking.envs.registry import ENV_KWARGS


def per_time_unit(env_id: str, n_envs: int | None, simulated: float, reps: int) -> float:
    """Microseconds of wall time per simulated time unit (per swarm-batch, not per swarm)."""
    kwargs = ENV_KWARGS[env_id]
    if n_envs is None:
        env = gym.make(env_id).unwrapped
        env.reset(seed=0)
        action = np.asarray(MID_GAINS, np.float32)
        step = lambda: env.step(action)  # noqa: E731
        interval = env.config.time_per_step
    else:
        from sb3_flocking.envs.vec_env import AESFlockVecEnv

        env = AESFlockVecEnv(n_envs, max_episode_steps=None, **kwargs)
        env.seed(0)
        env.reset()
        action = np.tile(np.asarray(MID_GAINS, np.float32), (n_envs, 1))
        step = lambda: env.step(action)  # noqa: E731
        interval = env.config.time_per_step
    steps = max(2, int(round(simulated / interval)))
    step()  # warm up
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        times.append((time.perf_counter() - t0) / (steps * interval) * 1e6)
    return float(np.median(times))


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = p.parse_args(argv)
    simulated, reps = (100.0, 2) if args.quick else (1000.0, 5)
    rows = []
    print("| env | swarms | v0 µs / time unit | v1 µs / time unit | v1 / v0 |")
    print("|---|---|---|---|---|")
    for name in ("AESFlock", "AESFlock100"):
        for n_envs in (None, 16):
            v0 = per_time_unit(f"{name}-v0", n_envs, simulated, reps)
            v1 = per_time_unit(f"{name}-v1", n_envs, simulated, reps)
            label = "1 (gym.make)" if n_envs is None else f"{n_envs} (AESFlockVecEnv)"
            rows.append({"env": name, "swarms": label, "v0": v0, "v1": v1, "ratio": v1 / v0})
            print(f"| {name}-v0 / -v1 | {label} | {v0:.0f} | {v1:.0f} | {v1 / v0:.2f} |",
                  flush=True)
    return rows


if __name__ == "__main__":
    main()
