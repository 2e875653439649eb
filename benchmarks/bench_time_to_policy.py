"""Time to a flocking policy on v1: CPU-minutes of DDPG training until 95 % of the held-out
swarms flock, for n_envs in {1, 4, 16} (docs/performance.md).

    .venv/bin/python benchmarks/bench_time_to_policy.py              # up to 45 CPU-minutes
    .venv/bin/python benchmarks/bench_time_to_policy.py --observation order --budget 300
    .venv/bin/python benchmarks/bench_time_to_policy.py --quick      # seconds: the logic only
    .venv/bin/python benchmarks/bench_time_to_policy.py --env AESFlockIndividual-v1
        # the recipe's individual mode: the actor imitates the package's law, with the repair

Each run is the recipe's (``TrainConfig.for_env("AESFlock-v1", n_envs=n, seed=s)``, built by
:func:`sb3_flocking.training.build_model`: Adam, critic 1e-3, actor 1e-4, the saturation
penalty, one gradient step per step of the n swarms) with one torch thread. Every
``--check-every`` env steps the clock stops and the deterministic policy runs the 100
held-out swarms of ``sb3-flocking evaluate`` (seeds 1,000,000-1,000,099, v1's episodes and
criterion); the first check at or above ``--target`` ends the run. The table gives the
CPU time (the process's, evaluations excluded) from building the agent to that check, and its
ratio to n_envs = 4's, the recipe's, measured in the same run. Where the run imitates a law
(the recipe's, or ``--imitation-law``) the build clones the actor from it
(:mod:`sb3_flocking.imitation`), and the clone is checked before the first step.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_flocking.cli.options import int_at_least
from sb3_flocking.envs.registry import V1_IDS
from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.local_feedback import PACKAGE_LAWS
from sb3_flocking.settings import EVAL
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.ddpg import build_model

ENV_ID = "AESFlock-v1"


def time_to_policy(n_envs: int, seed: int, target: float, check_every: int, budget_s: float,
                   episodes: int, env_id: str = ENV_ID, **changes: Any) -> dict[str, Any]:
    """Train until ``target`` of ``episodes`` held-out swarms flock or ``budget_s`` CPU
    seconds of training pass; the checks, and the first one that met the target."""
    config = TrainConfig.for_env(env_id, n_envs=n_envs, seed=seed, total_steps=10**9,
                                 **changes)
    th.set_num_threads(config.threads)
    cpu0 = time.process_time()
    model = build_model(config)  # the clone, when imitating, is part of the training
    checks: list[dict[str, Any]] = []

    class Check(BaseCallback):
        def _on_training_start(self) -> None:
            self.cpu0, self.paused, self.next = cpu0, 0.0, check_every
            self.stop = config.imitation and not self._check()

        def _on_step(self) -> bool:
            if self.stop or self.num_timesteps < self.next:
                return not self.stop
            self.next += check_every
            return self._check()

        def _check(self) -> bool:
            train_cpu = time.process_time() - self.cpu0 - self.paused
            c0 = time.process_time()
            ev = evaluate_model(self.model, episodes=episodes, seed=EVAL.seed, baseline=False)
            self.paused += time.process_time() - c0
            flocked = sum(e.flocked for e in ev.policy) / episodes
            times = [e.time_to_flock for e in ev.policy if e.flocked]
            checks.append({"env_steps": self.num_timesteps, "train_cpu_s": round(train_cpu, 1),
                           "gradient_steps": int(self.model._n_updates), "flocked": flocked,
                           "time_to_flock": sum(times) / len(times) if times else None})
            print(f"  n_envs={n_envs:2d} {train_cpu:6.0f} CPU-s {self.num_timesteps:6d} steps: "
                  f"flocked {flocked:.0%}", file=sys.stderr, flush=True)
            return flocked < target and train_cpu < budget_s

    model.learn(total_timesteps=config.total_steps, callback=Check())
    met = next((c for c in checks if c["flocked"] >= target), None)
    return {"n_envs": n_envs, "seed": seed, "met": met, "checks": checks}


def table(rows: list[dict[str, Any]], target: float, episodes: int,
          observation: str = "relative", env_id: str = ENV_ID, imitating: str = "") -> str:
    base = next((r for r in rows if r["n_envs"] == 4 and r["met"]), None)
    out = [f"DDPG on {env_id} (the flocking recipe, observation={observation!r}{imitating}), "
           f"one torch thread; target: {target:.0%} of {episodes} held-out swarms flocked\n",
           "| n_envs | seed | CPU-min to target | env steps | gradient steps | flocked | "
           "mean time to flock | x n_envs = 4 |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        m = r["met"]
        if m is None:
            last = r["checks"][-1]
            out.append(f"| {r['n_envs']} | {r['seed']} | not within {last['train_cpu_s'] / 60:.1f} "
                       f"| {last['env_steps']} | {last['gradient_steps']} | "
                       f"{last['flocked']:.0%} | - | - |")
            continue
        ratio = (f"{m['train_cpu_s'] / base['met']['train_cpu_s']:.2f}"
                 if base and r["seed"] == base["seed"] else "-")
        ttf = "-" if m["time_to_flock"] is None else f"{m['time_to_flock']:.0f}"
        out.append(f"| {r['n_envs']} | {r['seed']} | {m['train_cpu_s'] / 60:.1f} | "
                   f"{m['env_steps']} | {m['gradient_steps']} | {m['flocked']:.0%} | {ttf} | "
                   f"{ratio} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--n-envs", type=int_at_least(1), nargs="+", default=[1, 4, 16])
    ap.add_argument("--seed", type=int_at_least(0), default=0)
    ap.add_argument("--target", type=float, default=0.95)
    ap.add_argument("--check-every", type=int_at_least(1), default=2500,
                    help="env steps between checks")
    ap.add_argument("--budget", type=float, default=900.0, help="CPU seconds per run")
    ap.add_argument("--episodes", type=int_at_least(1), default=100,
                    help="held-out swarms per check")
    ap.add_argument("--json", type=Path, default=None, help="also write the checks here")
    ap.add_argument("--observation", choices=("relative", "order"), default="relative",
                    help="the env's observation (relative: the recipe's grid and CNN)")
    ap.add_argument("--env", default=ENV_ID, choices=V1_IDS, help="the v1 id to train on")
    ap.add_argument("--imitation-law", default=None,
                    help="a local feedback law's file for the actor to imitate")
    ap.add_argument("--no-imitation", action="store_true",
                    help="the recipe without imitation (the collective recipe before 0.3.0)")
    ap.add_argument("--quick", action="store_true", help="tiny runs: the logic, no timing (its own --n-envs, "
                    "--check-every, --budget and --episodes, whatever is given)")
    args = ap.parse_args(argv)
    changes: dict[str, Any] = {"observation": args.observation}
    if args.imitation_law:
        changes["imitation_law"] = args.imitation_law
    if args.no_imitation:
        changes["imitation"] = False
    if args.quick:
        args.n_envs, args.check_every, args.budget, args.episodes = [1, 4], 40, 1.0, 2
        changes.update(learning_starts=20, batch_size=8, buffer_size=500, episode_steps=4,
                       clone_epochs=1, clone_swarms=2)
    print(f"# {platform.processor() or platform.machine()}, torch {th.__version__}",
          file=sys.stderr)
    rows = [time_to_policy(n, args.seed, args.target, args.check_every, args.budget,
                           args.episodes, args.env, **changes) for n in args.n_envs]
    config = TrainConfig.for_env(args.env, **changes)
    imitating = "" if not config.imitation else (
        f", the actor imitating "
        f"{config.imitation_law or PACKAGE_LAWS[config.env.actions.per_robot][0]}"
        + (", the fold repair" if config.fold_repair else ""))
    print(table(rows, args.target, args.episodes, args.observation, args.env, imitating))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
