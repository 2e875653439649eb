"""Vectorised-env speed: AESFlockVecEnv against B separate AESFlockEnv, in the same run.

    python benchmarks/bench_vec.py                 # throughput table, N=100 (a few minutes)
    python benchmarks/bench_vec.py --quick         # shorter timings, B up to 256
    python benchmarks/bench_vec.py --no-throughput --time-to-flock --budget 1800
                                                   # DDPG, n_envs in {1, 4, 16}, hours of CPU
    python benchmarks/bench_vec.py --summarise results/time_to_flock/*.csv
                                                   # the table of those runs' --log files
    python benchmarks/bench_vec.py --no-throughput --numba-probe
                                                   # a numba step kernel against numpy (needs numba)

Throughput: robot-steps per second (B * N * steps / s) of random in-box actions, for
``AESFlockVecEnv(B)``, for SB3's ``DummyVecEnv`` of B ``gym.make("AESFlock100-v0")`` and for
SB3's ``SubprocVecEnv`` with 2 worker processes. SubprocVecEnv runs one env per process; to
give it 2 workers for any B, each worker runs B/2 envs in its own DummyVecEnv (``Chunk``),
and the observations, rewards, dones and infos of all B come back each step. Each number is
the best of ``--repeats`` timings, all in one process tree on one machine.

Time to a flocking policy: ``paper_ddpg`` on the N=25 collective case with n_envs sub-envs,
``train_freq=1`` and ``gradient_steps=-1`` (SB3's advice for several envs: as many gradient
steps as transitions collected, so every n_envs trains on the same number of updates per
transition as one env). Every ``--eval-every`` transitions the clock stops and the
deterministic policy runs one 1000-step episode on each held-out seed; the first time every
held-out swarm flocks (docs/physics.md, "Metrics") ends that run. Training wall-clock excludes evaluation.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

import sb3_flocking  # noqa: F401  (registers the env IDs)
from sb3_flocking import ACTION_HIGH, AESFlockVecEnv
from sb3_flocking.cli.options import int_at_least

N_ROBOTS = 100
ENV_ID = "sb3_flocking:AESFlock100-v0"  # the prefix imports the package in a worker
BATCHES = (1, 16, 256, 1024)
WORKERS = 2


class Chunk(gym.Env):
    """One SubprocVecEnv worker's share: ``k`` registered envs in a DummyVecEnv.

    SubprocVecEnv expects a single env per worker; this one steps ``k`` of them and returns
    their stacked observations as its observation, and their rewards, dones and infos in its
    info, so that everything a VecEnv returns crosses the process boundary.

    :param k: envs in this worker.
    """

    def __init__(self, k: int) -> None:
        self.k = k
        self.venv = DummyVecEnv([lambda: gym.make(ENV_ID)] * k)
        space = self.venv.observation_space
        self.observation_space = gym.spaces.Box(
            np.broadcast_to(space.low, (k, *space.shape)),
            np.broadcast_to(space.high, (k, *space.shape)),
            dtype=space.dtype,
        )
        inner = self.venv.action_space
        self.action_space = gym.spaces.Box(
            np.broadcast_to(inner.low, (k, *inner.shape)),
            np.broadcast_to(inner.high, (k, *inner.shape)),
            dtype=inner.dtype,
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self.venv.seed(None if seed is None else seed * self.k)  # worker w: seeds w*k ...
        return self.venv.reset(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, rewards, dones, infos = self.venv.step(action)
        return obs, 0.0, False, False, {"rewards": rewards, "dones": dones, "infos": infos}


def make_backend(name: str, batch: int) -> VecEnv:
    """The VecEnv of ``name`` with ``batch`` sub-envs of N=100 robots."""
    if name == "AESFlockVecEnv":
        return AESFlockVecEnv(batch, n_robots=N_ROBOTS)
    if name == "DummyVecEnv":
        return DummyVecEnv([lambda: gym.make(ENV_ID)] * batch)
    workers = min(WORKERS, batch)
    share = [batch // workers + (w < batch % workers) for w in range(workers)]
    if len(set(share)) != 1:
        raise ValueError(f"B={batch} does not split evenly over {workers} workers")
    return SubprocVecEnv([lambda k=k: Chunk(k) for k in share])


def timed_steps(venv: VecEnv, actions: np.ndarray, min_seconds: float, repeats: int) -> float:
    """Seconds per ``venv.step``: best of ``repeats`` timings of at least ``min_seconds``."""
    venv.seed(0)
    venv.reset()
    venv.step(actions[0])  # warm-up
    start = time.perf_counter()
    venv.step(actions[1])
    per_step = time.perf_counter() - start
    steps = int(np.clip(min_seconds / max(per_step, 1e-9), 3, 5000))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for t in range(steps):
            venv.step(actions[t % len(actions)])
        best = min(best, (time.perf_counter() - start) / steps)
    return best


def throughput_table(batches: tuple[int, ...], min_seconds: float, repeats: int) -> str:
    rng = np.random.default_rng(0)
    high = np.float32(ACTION_HIGH)
    names = ("AESFlockVecEnv", "DummyVecEnv", "SubprocVecEnv")
    rows = []
    for batch in batches:
        actions = (rng.uniform(0, 1, (16, batch, 3)) * high).astype(np.float32)
        rate = {}
        for name in names:
            venv = make_backend(name, batch)
            if name == "SubprocVecEnv":  # worker w gets actions[b] for its share of the batch
                k = batch // min(WORKERS, batch)
                feed = actions.reshape(16, -1, k, 3)
            else:
                feed = actions
            seconds = timed_steps(venv, feed, min_seconds, repeats)
            venv.close()
            rate[name] = batch * N_ROBOTS / seconds
            print(f"  B={batch:5d} {name:15s} {seconds * 1e3:9.2f} ms/step", flush=True)
        rows.append(
            f"| {batch} | {rate['AESFlockVecEnv']:.3g} | {rate['DummyVecEnv']:.3g} | "
            f"{rate['SubprocVecEnv']:.3g} | {rate['AESFlockVecEnv'] / rate['DummyVecEnv']:.1f}x | "
            f"{rate['AESFlockVecEnv'] / rate['SubprocVecEnv']:.1f}x |"
        )
    head = (
        f"robot-steps/s at N={N_ROBOTS} (B sub-envs; SubprocVecEnv: {WORKERS} workers)\n\n"
        "| B | AESFlockVecEnv | DummyVecEnv | SubprocVecEnv | vs Dummy | vs Subproc |\n"
        "|---:|---:|---:|---:|---:|---:|"
    )
    return "\n".join([head, *rows])


# ---------------------------------------------------------------------------- numba probe


def numba_probe(batches: tuple[int, ...] = (16, 256, 1024)) -> str:
    """A fused numba kernel of one batched step (springs, Euler, metrics, observation) against
    ``SwarmBatch.step`` (numpy), same noise draws, same run: the evidence behind not using
    numba (docs/performance.md). Benchmark-only code; the package has no numba path."""
    import math

    import numba

    from sb3_flocking.envs import FlockConfig
    from sb3_flocking.envs.core import SwarmBatch, step_noise

    @numba.njit(cache=False)
    def springs(x, y, li, lj, rest, fx, fy, length):  # noqa: ANN001
        fx[:] = 0.0
        fy[:] = 0.0
        for m in range(li.size):
            i, j = li[m], lj[m]
            rx, ry = x[i] - x[j], y[i] - y[j]
            d = math.sqrt(rx * rx + ry * ry)
            length[m] = d
            c = (rest[m] - d) / (rest[m] * d) if d > 0.0 else 0.0
            fx[i] += c * rx
            fy[i] += c * ry
            fx[j] -= c * rx
            fy[j] -= c * ry

    @numba.njit(cache=False)
    def step(x, y, th, li, lj, rest, owner, k, beta, alpha, p, angle, xi, fx, fy, length, n, out, obs):  # noqa: ANN001
        v0, dt, d_r, d_th = p
        for r in range(x.size):
            c, s = math.cos(th[r]), math.sin(th[r])
            gx, gy = k[r] * fx[r], k[r] * fy[r]
            if d_r != 0.0:
                gx += d_r * math.cos(angle[r])
                gy += d_r * math.sin(angle[r])
            speed = dt * (v0 + alpha[r] * (gx * c + gy * s))
            x[r] += speed * c
            y[r] += speed * s
            a = th[r] + dt * beta[r] * (gy * c - gx * s) + d_th * math.sqrt(dt) * xi[r] + math.pi
            th[r] = a - 2.0 * math.pi * math.floor(a / (2.0 * math.pi)) - math.pi
        springs(x, y, li, lj, rest, fx, fy, length)
        out[:] = 0.0
        for m in range(li.size):
            out[owner[m], 3] += abs(length[m] - rest[m]) / rest[m]
        for b in range(out.shape[0]):
            lo, hi = b * n, (b + 1) * n
            cx = cy = mx = my = mt = 0.0
            for r in range(lo, hi):
                f1, f2 = k[r] * fx[r], k[r] * fy[r]
                norm = math.sqrt(f1 * f1 + f2 * f2)
                c, s = math.cos(th[r]), math.sin(th[r])
                out[b, 0] += norm / n
                out[b, 1] += (min(abs(f1 * c + f2 * s) / norm, 1.0) if norm >= 1e-12 else 1.0) / n
                cx, cy, mx, my, mt = cx + c, cy + s, mx + x[r], my + y[r], mt + th[r]
            out[b, 2] = math.sqrt(cx * cx + cy * cy) / n
            for ch, (v, mean) in enumerate(((x, mx / n), (y, my / n), (th, mt / n))):
                var = 0.0
                for r in range(lo, hi):
                    var += (v[r] - mean) ** 2
                std = max(math.sqrt(var / n), 1e-8)
                for r in range(lo, hi):
                    obs[b, ch, r - lo] = (v[r] - mean) / std

    rows = []
    n = N_ROBOTS
    for batch in batches:
        cfg = FlockConfig(n_robots=n, d_r=0.01)  # d_r > 0: the full eq. 1-2
        core = SwarmBatch(cfg, batch)
        rngs = [np.random.default_rng(s) for s in range(batch)]
        for b in range(batch):
            core.reset_swarm(b, rngs[b])
        gains = core.robot_gains(core.check_action(np.tile([1.0, 1.5, 0.035], (batch, 1)), (batch, 3)))
        k, beta, alpha = (np.ascontiguousarray(np.broadcast_to(g, batch * n)) for g in gains)
        x, y, th = core.positions[:, 0].copy(), core.positions[:, 1].copy(), core.headings.copy()
        topo = core.topology
        li, lj = topo.links[:, 0].copy(), topo.links[:, 1].copy()
        fx, fy, length = np.zeros(batch * n), np.zeros(batch * n), np.zeros(len(li))
        springs(x, y, li, lj, topo.rest_lengths, fx, fy, length)
        out, obs = np.zeros((batch, 4)), np.zeros((batch, 3, n))
        p = cfg.params
        params = np.array([p.v0, p.dt, p.d_r, p.d_theta])
        krngs = [np.random.default_rng(s) for s in range(batch)]
        for rng in krngs:  # the draws of reset_swarm, so both streams are at the same point
            rng.normal(0.0, cfg.position_noise, size=(n, 2))
            rng.uniform(-math.pi, math.pi, size=n)
        args = (li, lj, topo.rest_lengths, topo.owner, k, beta, alpha, params)

        def kernel_step() -> None:
            a, xi = step_noise(krngs, n)
            step(x, y, th, *args, a, xi, fx, fy, length, n, out, obs)

        for _ in range(10):  # also compiles
            kernel_step()
            core.step(gains, rngs)
        err = max(np.abs(x - core.positions[:, 0]).max(), np.abs(th - core.headings).max())
        steps = max(5, 3000 // batch)
        timing = {}
        for name, fn in (
            ("numpy", lambda: core.step(gains, rngs)),
            ("numba", kernel_step),
            ("noise", lambda: step_noise(krngs, n)),
        ):
            start = time.perf_counter()
            for _ in range(steps):
                fn()
            timing[name] = (time.perf_counter() - start) / steps * 1e3
        rows.append(
            f"| {batch} | {timing['numpy']:.2f} | {timing['numba']:.2f} | "
            f"{timing['numpy'] / timing['numba']:.1f}x | {timing['noise']:.2f} | {err:.0e} |"
        )
    head = (
        f"numba probe, N={n}, d_r=0.01: ms per batched step (numba {numba.__version__})\n\n"
        "| B | numpy SwarmBatch.step | numba kernel | speed-up | of which noise draws | "
        "max abs diff after 10 steps |\n|---:|---:|---:|---:|---:|---:|"
    )
    return "\n".join([head, *rows])


# ---------------------------------------------------------------------------- time to flock


def evaluate(model: Any, seeds: list[int], steps: int = 1000) -> tuple[bool, list[int], float]:
    """One deterministic episode per held-out seed, by ``sb3-flocking evaluate``'s runner.

    :return: whether every swarm flocked, each one's time to flock (-1 for never), and the
        mean episode return (as the env rewards: eq. 6 without its action term, or the
        flocking score).
    """
    from dataclasses import replace

    from sb3_flocking.envs.episodes import summarise
    from sb3_flocking.evaluation import run_episodes
    from sb3_flocking.modelspec import FlockModelSpec

    # the reward and observation it trained on; no action term in the return
    spec = replace(FlockModelSpec.from_model(model), action_weight=0.0)
    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    episodes = run_episodes(act, spec, seeds, steps)
    ttf = [e.time_to_flock for e in episodes]
    return all(e.flocked for e in episodes), ttf, summarise(episodes)["return"]["mean"]


LOG_FIELDS = (
    "n_envs", "seed", "train_s", "train_cpu_s", "transitions", "gradient_steps",
    "flocked", "eval_seeds", "mean_return",
)


def time_to_flock(
    n_envs: int, budget: float, eval_every: int, eval_seeds: int, seed: int,
    log: str | None = None, reward: str = "paper", flocked_fraction: float = 1.0,
    **overrides: Any,
) -> dict[str, Any]:
    """Train ``paper_ddpg`` with ``n_envs`` until at least ``flocked_fraction`` of the held-out
    swarms flock or ``budget`` seconds of training pass; returns the first success (or the
    last evaluation). With ``reward="flocking"`` the env, w_a and gradient clipping are the
    flocking recipe's (:mod:`sb3_flocking.recipes`). Every evaluation is appended to the CSV
    file ``log`` when given."""
    import csv

    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_flocking import paper_ddpg

    seeds = list(range(10_000, 10_000 + eval_seeds))  # training uses seed .. seed + n_envs - 1
    from sb3_flocking.recipes import recipe

    r = recipe(reward)
    if r.max_grad_norm:
        overrides.setdefault("policy_kwargs", {"max_grad_norm": r.max_grad_norm})
    model = paper_ddpg(
        "AESFlock-v0", seed=seed, n_envs=n_envs, train_freq=1, gradient_steps=-1,
        device="cpu", verbose=0, action_weight=r.action_weight,
        env_kwargs={"reward": reward, "observation": r.observation}, **overrides,
    )
    result: dict[str, Any] = {"n_envs": n_envs, "flocked": False}
    if log is not None:
        new = not os.path.exists(log) or os.path.getsize(log) == 0
        with open(log, "a", newline="") as f:
            if new:
                csv.writer(f).writerow(LOG_FIELDS)

    class Check(BaseCallback):
        def _on_training_start(self) -> None:
            self.paused = self.paused_cpu = 0.0
            self.last = -eval_every
            self.start, self.start_cpu = time.perf_counter(), time.process_time()

        def _on_step(self) -> bool:
            train_s = time.perf_counter() - self.start - self.paused
            if self.num_timesteps - self.last >= eval_every or train_s >= budget:
                self.last = self.num_timesteps
                train_cpu = time.process_time() - self.start_cpu - self.paused_cpu
                t0, c0 = time.perf_counter(), time.process_time()
                _, ttf, mean_return = evaluate(self.model, seeds)
                ok = sum(t >= 0 for t in ttf) >= flocked_fraction * len(ttf)
                self.paused += time.perf_counter() - t0
                self.paused_cpu += time.process_time() - c0
                n_flocked = sum(t >= 0 for t in ttf)
                result.setdefault("initial", n_flocked)  # the untrained actor
                result.update(
                    flocked=ok, train_s=train_s, train_cpu_s=train_cpu,
                    transitions=self.num_timesteps, updates=self.model._n_updates,
                    time_to_flock=ttf, eval_s=self.paused, mean_return=mean_return,
                )
                if log is not None:
                    with open(log, "a", newline="") as f:
                        csv.writer(f).writerow([
                            n_envs, seed, f"{train_s:.1f}", f"{train_cpu:.1f}",
                            self.num_timesteps, self.model._n_updates, n_flocked, len(ttf),
                            f"{mean_return:.1f}",
                        ])
                print(f"  n_envs={n_envs:2d} {train_s:7.1f} s {self.num_timesteps:7d} "
                      f"transitions: flocked {n_flocked}/{len(ttf)}, return {mean_return:.0f}",
                      flush=True)
                return not ok and train_s < budget
            return True

    model.learn(total_timesteps=10**9, callback=Check())
    return result


def time_to_flock_table(args: argparse.Namespace) -> str:
    rows = []
    first_rate = None  # transitions per training second of the first n_envs, this run's baseline
    for n in args.n_envs:
        r = time_to_flock(
            n, args.budget, args.eval_every, args.eval_seeds, args.seed, log=args.log,
            reward=args.reward, flocked_fraction=args.flocked_fraction,
            **({"learning_starts": args.learning_starts} if args.learning_starts is not None else {}),
        )
        flocked = sum(t >= 0 for t in r["time_to_flock"])
        rate = r["transitions"] / max(r["train_s"], 1e-9)
        first_rate = rate if first_rate is None else first_rate
        rows.append(
            f"| {n} | {r['initial']}/{args.eval_seeds} | {'yes' if r['flocked'] else 'no'} | "
            f"{r['train_s']:.0f} | {r['train_cpu_s']:.0f} | {r['transitions']} | "
            f"{rate / first_rate:.2f}x | {r['updates']} | "
            f"{flocked}/{args.eval_seeds} | {r['mean_return']:.0f} | {r['eval_s']:.0f} |"
        )
    head = (
        f"DDPG (paper_ddpg), N=25 collective, reward={args.reward!r}, budget "
        f"{args.budget:.0f} s of training each, target: {args.flocked_fraction:.0%} flocked, "
        f"{args.eval_seeds} held-out seeds, evaluation every {args.eval_every} transitions\n\n"
        "| n_envs | flocked untrained | target reached | training s | training CPU s | "
        f"transitions | transitions/s x n_envs={args.n_envs[0]} | gradient steps | "
        "flocked at the end | return at the end | evaluation s |\n"
        "|---:|---:|:---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    return "\n".join([head, *rows])


def summarise_logs(paths: list[str], return_level: float = 400.0,
                   flocked_fraction: float = 1.0) -> str:
    """A table of ``--log`` files: what each run (n_envs, seed) reached and when, with the
    training time at which the held-out mean return first reached ``return_level``."""
    import csv

    runs: dict[tuple[str, str], list[dict[str, str]]] = {}
    for path in paths:
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                runs.setdefault((r["n_envs"], r["seed"]), []).append(r)
    rows = []
    for _, log in sorted(runs.items(), key=lambda kv: (int(kv[0][0]), int(kv[0][1]))):
        first, last = log[0], log[-1]
        seeds = int(first["eval_seeds"])
        flocked = [int(r["flocked"]) for r in log]
        best = max(range(len(log)), key=lambda i: (flocked[i], -i))
        all_flocked = next((r for r in log if int(r["flocked"]) >= flocked_fraction * seeds), None)
        top = max(log, key=lambda r: float(r["mean_return"]))
        level = next((r for r in log if float(r["mean_return"]) >= return_level), None)
        rows.append(
            f"| {first['n_envs']} | {flocked[0]}/{seeds} | "
            + ("never" if all_flocked is None else f"{float(all_flocked['train_s']):.0f} s") + " | "
            f"{flocked[best]}/{seeds} at {float(log[best]['train_s']):.0f} s | {flocked[-1]}/{seeds} | "
            f"{float(first['mean_return']):.0f} | {float(top['mean_return']):.0f} at "
            f"{float(top['train_s']):.0f} s | {float(last['mean_return']):.0f} | "
            + ("never" if level is None else
               f"{float(level['train_s']):.0f} s ({int(level['transitions']):,})") + " | "
            f"{int(last['transitions']):,} | {int(last['gradient_steps']):,} | "
            f"{float(last['train_s']):.0f} | {float(last['train_cpu_s']):.0f} | {len(log)} |"
        )
    head = (
        "| n_envs | flocked untrained | "
        + ("all flocked at" if flocked_fraction >= 1 else f"{flocked_fraction:.0%} flocked at")
        + " | most flocked | flocked at the end | "
        f"return untrained | best return | return at the end | return >= {return_level:g} at "
        "(transitions) | transitions | gradient steps | training s | training CPU s | "
        "evaluations |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    return "\n".join([head, *rows])


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="short timings, B up to 256")
    p.add_argument("--repeats", type=int_at_least(1), default=3)
    p.add_argument("--time-to-flock", action="store_true", help="also time DDPG to a flock")
    p.add_argument("--no-throughput", action="store_true", help="skip the throughput table")
    p.add_argument("--budget", type=float, default=1800.0, help="training seconds per n_envs")
    p.add_argument("--n-envs", type=int_at_least(1), nargs="+", default=[1, 4, 16])
    p.add_argument("--eval-every", type=int_at_least(1), default=5000,
                   help="transitions between checks")
    p.add_argument("--eval-seeds", type=int_at_least(1), default=20,
                   help="held-out seeds 10000, ...")
    p.add_argument("--learning-starts", type=int_at_least(0), default=None)
    p.add_argument("--seed", type=int_at_least(0), default=0)
    p.add_argument("--log", default=None,
                   help="write every evaluation to this new CSV file (one run's, all its n_envs)")
    p.add_argument("--summarise", nargs="+", metavar="LOG", default=None,
                   help="print the table of these --log files and exit")
    p.add_argument("--return-level", type=float, default=400.0,
                   help="with --summarise: report when the held-out return first reached this")
    p.add_argument("--numba-probe", action="store_true", help="time a numba kernel (needs numba)")
    p.add_argument("--reward", choices=("paper", "flocking"), default="paper",
                   help="--time-to-flock: the reward (flocking: with the flocking recipe)")
    p.add_argument("--flocked-fraction", type=float, default=1.0,
                   help="--time-to-flock: stop once this fraction of held-out swarms flocks")
    args = p.parse_args(argv)
    if args.summarise:
        missing = [f for f in args.summarise if not os.path.isfile(f)]
        if missing:
            p.error(f"--summarise: no such log file: {', '.join(missing)}")
        print(summarise_logs(args.summarise, args.return_level, args.flocked_fraction))
        return
    if args.log is not None and os.path.exists(args.log) and os.path.getsize(args.log) > 0:
        p.error(f"--log {args.log} holds another run's rows: this run would append to them and "
                "--summarise would merge the two; give a new file (or move that one away)")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"numpy {np.__version__}")
    if not args.no_throughput:
        batches = BATCHES[:3] if args.quick else BATCHES
        table = throughput_table(batches, 0.3 if args.quick else 1.0, args.repeats)
        print("\n" + table + "\n")
    if args.numba_probe:
        print("\n" + numba_probe() + "\n")
    if args.time_to_flock:
        print("\n" + time_to_flock_table(args) + "\n")


if __name__ == "__main__":
    main()
