"""Is there room for a closed-loop policy beyond the best constant gains? A lookahead controller.

    .venv/bin/python examples/v1_lookahead.py --robots 25     # about 15 CPU-minutes
    .venv/bin/python examples/v1_lookahead.py --robots 100    # about 60 CPU-minutes
    .venv/bin/python examples/v1_lookahead.py --robots 25 --decisions 0 6    # the start only
    .venv/bin/python examples/v1_lookahead.py --quick         # seconds, a smoke run in runs/

The oracles of ``examples/v1_speed_limit.py`` know each swarm's future noise; no policy does.
This controller does not: it is a policy that sees the whole state (every robot's position
and heading) and owns the model, but not the noise to come. Every ``HOLD`` decisions it
tries each candidate triple of ``CANDIDATES`` (and the best constant gains) on copies of the
swarm (:meth:`SwarmBatch.load_states`): the candidate for ``HOLD`` decisions, then the best
constant gains up to ``HORIZON`` decisions, on ``SAMPLES`` fresh noise draws that every
candidate shares (common random numbers). It plays the candidate with the highest mean
flocking reward over the horizon (the reward of v1, whose return ranks constant gains as
their time to flock does: Spearman 0.95). This is one step of policy improvement over the
best constant gains (a rollout algorithm, Bertsekas 1997): were its estimates exact it
would flock at least as well as they do.

It runs on the held-out swarms that the agents and the baselines are judged on (seeds
1,000,000-...), in v1's registered episodes, beside the best constant gains of
``examples/v1_baselines.py`` on the same swarms. Writes
results/v1/lookahead_n<N>[_d<LO>-<HI>].json, docs/data/v1_lookahead_n<N>[_d<LO>-<HI>].md
and docs/data/v1_alpha_landscape_n<N>.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from gymnasium.utils.seeding import np_random

from sb3_flocking import FlockConfig
from sb3_flocking.envs.actions import COLLECTIVE
from sb3_flocking.envs.batch_rollout import run_constant_gains
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from sb3_flocking.settings import EVAL

ROOT = Path(__file__).resolve().parents[1]
ENV_OF = {25: "AESFlock-v1", 100: "AESFlock100-v1"}
#: The triples tried at each choice: k and beta in the box's upper half (a sheet with weak
#: springs or no turning orders slowly at any alpha), alpha over the whole box.
CANDIDATES = np.array(list(itertools.product((1.0, 2.0), (1.5, 3.0),
                                             (0.0, 0.014, 0.028, 0.042, 0.056, 0.07))))
HOLD = 2  # decisions a choice is held (and the controller's decision interval)
HORIZON = 20  # decisions looked ahead: 200 time units
SAMPLES = 4  # noise draws per candidate
SWARMS = 100
#: The alpha grid (first, last, points) and the swarms of the landscape table.
LANDSCAPE_ALPHA = (0.02, 0.05, 16)
LANDSCAPE_SWARMS = 6
#: Real swarms whose candidates share one batch of branches.
CHUNK = 4


def alpha_landscape(config: FlockConfig, base: np.ndarray, seeds: list[int], steps: int) -> str:
    """A table of the time to flock of each swarm at constant (k, beta) of ``base`` and alpha
    on a fine grid around it (-: not flocked in the episode)."""
    alphas = np.round(np.linspace(*LANDSCAPE_ALPHA), 4)
    gains = np.array([[base[0], base[1], a] for a in alphas])
    t = run_constant_gains(config, gains, seeds, steps).time_to_flock
    lines = ["| swarm | " + " | ".join(f"{a:g}" for a in alphas) + " |",
             "|---" * (len(alphas) + 1) + "|"]
    for s, row in zip(seeds, t.T):
        lines.append(f"| {s:,} | " + " | ".join("-" if v < 0 else f"{v:.0f}" for v in row) + " |")
    return "\n".join(lines) + "\n"


def lookahead_gains(real: SwarmBatch, active: np.ndarray, t: int, seeds: list[int],
                    candidates: np.ndarray, base: np.ndarray, hold: int, horizon: int,
                    samples: int) -> np.ndarray:
    """The chosen triple of each active swarm (index array into ``real``), (len(active), 3)."""
    n, K, M = real.n, len(candidates), samples
    chosen = np.empty((len(active), 3))
    z = real.z.reshape(real.n_swarms, n)
    h = real.headings.reshape(real.n_swarms, n)
    for start in range(0, len(active), CHUNK):
        idx = active[start:start + CHUNK]
        C = len(idx)
        branches = SwarmBatch(real.config, n_swarms=C * K * M, track_shape=True)
        # Branch (c, k, m): swarm idx[c], candidate k, noise draw m.
        branches.load_states(np.repeat(z[idx], K * M, axis=0).ravel(),
                             np.repeat(h[idx], K * M, axis=0).ravel())
        rngs = [np.random.default_rng((seeds[i], t, m, 7)) for i in idx for _ in range(K)
                for m in range(M)]
        first = np.repeat(np.tile(candidates, (C, 1)), M, axis=0)
        then = np.broadcast_to(base, first.shape)
        total = np.zeros(C * K * M)
        for d in range(horizon):
            gains = branches.robot_gains(branches.check_action(first if d < hold else then,
                                                               first.shape))
            total += branches.step(gains, rngs).reward
        score = total.reshape(C, K, M).mean(axis=2)
        chosen[start:start + C] = candidates[np.argmax(score, axis=1)]
    return chosen


def run(config: FlockConfig, seeds: list[int], steps: int, candidates: np.ndarray,
        base: np.ndarray, hold: int, horizon: int, samples: int,
        window: tuple[int, int]) -> dict:
    B = len(seeds)
    real = SwarmBatch(config, n_swarms=B, track_shape=True)
    rngs = []
    for b, seed in enumerate(seeds):
        rng, _ = np_random(seed)  # as AESFlockEnv.reset(seed=seed) seeds its own
        real.reset_swarm(b, rng)
        rngs.append(rng)
    gains = np.tile(base, (B, 1))
    trace = np.zeros((B, steps, 3))
    alive = np.ones(B, dtype=bool)
    for t in range(steps):
        settled = np.array([real.clocks[b].time is not None for b in range(B)])
        active = np.flatnonzero(alive & ~settled)
        if t % hold == 0 and len(active) and window[0] <= t < window[1]:
            gains[active] = lookahead_gains(real, active, t, seeds, candidates, base, hold,
                                            horizon, samples)
        if t >= window[1]:
            gains[:] = base
        gains[settled] = base  # a flock whose time is known keeps the constant gains
        trace[:, t] = gains
        m = real.step(real.robot_gains(real.check_action(gains, gains.shape)), rngs)
        alive &= ~m.diverged
        if t % 10 == 9:
            print(f"decision {t + 1}: {int(settled.sum())} of {B} flocked", file=sys.stderr,
                  flush=True)
    times = np.array([real.time_to_flock(b) for b in range(B)], dtype=float)
    return {"time_to_flock": times.tolist(), "gains": trace.tolist()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, choices=sorted(ENV_OF), default=25)
    ap.add_argument("--swarms", type=int, default=SWARMS)
    ap.add_argument("--decisions", type=int, nargs=2, metavar=("LO", "HI"), default=None,
                    help="choose only in decisions [LO, HI) (default: all)")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    env_id = ENV_OF[args.robots]
    config = replace(FlockConfig(**ENV_KWARGS[env_id]), action_mode=COLLECTIVE.name)
    steps = EPISODE_STEPS[env_id]
    swarms, horizon, samples, candidates = args.swarms, HORIZON, SAMPLES, CANDIDATES
    out_dir, data = ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        swarms, horizon, samples, candidates, steps = 2, 3, 2, CANDIDATES[::6], 20
        out_dir = data = ROOT / "runs" / "v1_quick"
    out_dir.mkdir(parents=True, exist_ok=True)
    seeds = list(range(EVAL.seed, EVAL.seed + swarms))
    base = np.array(json.loads((ROOT / "results" / "v1" / f"baselines_n{args.robots}.json")
                               .read_text())["searches"]["grid"]["gains"])
    candidates = np.unique(np.vstack([candidates, base]), axis=0)
    t0 = time.process_time()
    constant = run_constant_gains(config, base[None], seeds, steps).time_to_flock[0]
    window = (0, steps) if args.decisions is None else tuple(args.decisions)
    if not 0 <= window[0] < window[1] or window[0] % HOLD:
        ap.error(f"--decisions LO HI needs 0 <= LO < HI with LO a multiple of {HOLD}, got "
                 f"{window}")
    result = run(config, seeds, steps, candidates, base, HOLD, horizon, samples, window)
    cpu = time.process_time() - t0
    look = np.array(result["time_to_flock"])

    def row(name: str, t: np.ndarray) -> dict:
        ok = (t >= 0) & (constant >= 0)
        return {"name": name, "flocked": int((t >= 0).sum()), "swarms": swarms,
                "time_to_flock": float(t[t >= 0].mean()) if (t >= 0).any() else None,
                "x_best_constant": float(t[ok].mean() / constant[ok].mean()) if ok.any()
                else None, "both": int(ok.sum())}

    bc = tuple(round(float(v), 3) for v in base)
    where = ("" if args.decisions is None else
             f", choosing in decisions {window[0]}-{window[1] - 1} only")
    rows = [row(f"best constant gains {bc}", constant),
            row(f"lookahead ({len(candidates)} candidates held {HOLD} decisions, then "
                f"{bc}; {horizon} decisions ahead, {samples} noise draws{where})", look)]
    result.update({"env": env_id, "seeds": seeds, "candidates": candidates.tolist(),
                   "hold": HOLD, "window": list(window), "horizon": horizon, "samples": samples, "rows": rows,
                   "cpu_s": cpu, "best_constant_time_to_flock": constant.tolist()})
    name = f"lookahead_n{args.robots}" + ("" if args.decisions is None
                                          else f"_d{window[0]}-{window[1]}")
    (out_dir / f"{name}.json").write_text(json.dumps(result) + "\n")
    lines = [f"{env_id}, {swarms} held-out swarms (seeds {seeds[0]:,}-), {steps} decisions "
             "of 10 time units; x: mean time over the best constant gains' on the swarms "
             "both flocked (their number).", "",
             "| policy | flocked | mean time to flock | x best constant |", "|---|---|---|---|"]
    for r in rows:
        t = "-" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
        x = "-" if r["x_best_constant"] is None else f"{r['x_best_constant']:.2f} ({r['both']})"
        lines.append(f"| {r['name']} | {r['flocked']} of {r['swarms']} | {t} | {x} |")
    (data / f"v1_{name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    landscape = alpha_landscape(config, base, seeds[:LANDSCAPE_SWARMS], steps)
    (data / f"v1_alpha_landscape_n{args.robots}.md").write_text(landscape)
    print(landscape)
    print(f"{cpu:.0f} CPU-s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
