"""DDPG training throughput with FlockPolicy for the paper's four cases, and the env's share.

For each case (N in {25, 100} x {collective, individual}) it builds :func:`paper_ddpg`, fills
the replay buffer for ``--learning-starts`` steps (not timed), then times ``--steps`` training
steps (one gradient step each, batch 32, as in the paper). In the same run it times every call
of the training VecEnv's ``step`` (Monitor, ActionMeanReward, TimeLimit and the physics, plus
SB3's buffer copies) and, inside it, the bare ``AESFlockEnv.step``. Prints a markdown table.

    .venv/bin/python benchmarks/bench_train.py                 # 1000 timed steps per case
    .venv/bin/python benchmarks/bench_train.py --steps 300     # quicker
    .venv/bin/python benchmarks/bench_train.py --quick         # a smoke run (seconds)
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Any

import gymnasium as gym
import torch as th

from sb3_flocking import AESFlockEnv, paper_ddpg
from sb3_flocking.cli.options import int_at_least

CASES = (("AESFlock-v0", 25, "collective"), ("AESFlockIndividual-v0", 25, "individual"),
         ("AESFlock100-v0", 100, "collective"), ("AESFlock100Individual-v0", 100, "individual"))


class _TimedEnv(gym.Wrapper):
    """Accumulates the time spent in the wrapped env's ``step``."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seconds = 0.0
        self.calls = 0

    def step(self, action: Any) -> Any:
        t = time.perf_counter()
        out = self.env.step(action)
        self.seconds += time.perf_counter() - t
        self.calls += 1
        return out


def bench_case(n: int, mode: str, steps: int, learning_starts: int, seed: int) -> dict[str, Any]:
    raw = _TimedEnv(AESFlockEnv(n_robots=n, action_mode=mode))
    model = paper_ddpg(raw, seed=seed, learning_starts=learning_starts, device="cpu",
                       buffer_size=max(10_000, steps + learning_starts))
    venv = model.get_env()
    vec_time = {"seconds": 0.0}
    step = venv.step

    def timed_step(actions: Any) -> Any:
        t = time.perf_counter()
        out = step(actions)
        vec_time["seconds"] += time.perf_counter() - t
        return out

    venv.step = timed_step  # type: ignore[method-assign]
    model.learn(learning_starts)  # warm-up: random actions, no gradient steps
    raw.seconds, raw.calls, vec_time["seconds"] = 0.0, 0, 0.0
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    return {
        "n": n, "mode": mode, "action": model.action_space.shape[0], "steps": raw.calls,
        "wall": wall, "sps": raw.calls / wall, "vec_share": vec_time["seconds"] / wall,
        "env_share": raw.seconds / wall, "env_us": 1e6 * raw.seconds / raw.calls,
        "train_ms": 1e3 * (wall - vec_time["seconds"]) / raw.calls,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int_at_least(1), default=1000,
                   help="timed training steps per case")
    p.add_argument("--learning-starts", type=int_at_least(0), default=200)
    p.add_argument("--threads", type=int_at_least(1), default=1, help="torch CPU threads")
    p.add_argument("--seed", type=int_at_least(0), default=0)
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: 30 timed steps after 40 warm-up steps per case")
    args = p.parse_args()
    if args.quick:
        args.steps, args.learning_starts = 30, 40
    th.set_num_threads(args.threads)
    rows = [bench_case(n, mode, args.steps, args.learning_starts, args.seed)
            for _, n, mode in CASES]
    print(f"DDPG + FlockPolicy (batch 32, one gradient step per env step), torch "
          f"{th.__version__} on {args.threads} CPU thread(s), {platform.processor() or platform.machine()}, "
          f"{args.steps} timed steps per case after {args.learning_starts} warm-up steps\n")
    print("| case | action size | env steps/s | wall s | env.step share (VecEnv) "
          "| AESFlockEnv.step share | AESFlockEnv.step µs | rest of training ms/step |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| N={r['n']} {r['mode']} | {r['action']} | {r['sps']:.0f} | {r['wall']:.1f} | "
              f"{100 * r['vec_share']:.1f} % | {100 * r['env_share']:.1f} % | {r['env_us']:.0f} | "
              f"{r['train_ms']:.2f} |")
    worst = max(r["vec_share"] for r in rows)
    print(f"\nlargest env share: {100 * worst:.1f} % (target: at most 5 %) -> "
          f"{'met' if worst <= 0.05 else 'NOT met'}")


if __name__ == "__main__":
    main()
