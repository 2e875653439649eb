"""The v1 baselines and the reward study on v1 (docs/v1.md, "Baselines" and "The reward").

    .venv/bin/python examples/v1_baselines.py --robots 25     # about 20 CPU-minutes
    .venv/bin/python examples/v1_baselines.py --robots 100    # about 25 CPU-minutes
    .venv/bin/python examples/v1_baselines.py --quick         # seconds, a smoke run in runs/

Every searched policy is searched on training seeds (0-19, or the searches' own seeds) and
then judged on 100 held-out swarms, seeds 1,000,000-1,000,099 (``sb3-flocking evaluate``'s
default seeds, so an agent evaluated there meets the very same swarms), in the registered
``AESFlock-v1`` (``AESFlock100-v1``) episodes, flocked by the shape criterion. Each flocked
fraction comes with its 95 % Wilson interval; the time to flock is in time units, over the
flocked episodes; "x best constant" is the mean ratio of this row's time to the best
constant gains' on the swarms where both flocked.

The reward study runs a grid of constant gains over the whole box on the same 100 held-out
seeds (it judged the first 20 until 2026-12-25; a cache of another size is run again): the
episode return must rank the gains by their time to flock (Spearman >= 0.8; a swarm that
never flocks counts the episode's time plus one decision) and no springs-off episode (k = 0)
may score above any episode that flocked.

Writes results/v1/baselines_n<N>.json (searches cached: a search already there is not run
again) and docs/data/v1_baselines_n<N>.md, docs/data/v1_reward_n<N>.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking import FlockConfig, baselines
from sb3_flocking.envs.actions import ACTION_HIGH, MID_GAINS
from sb3_flocking.envs.batch_rollout import run_constant_gains, run_paired
from sb3_flocking.envs.episodes import selection_cost, spearman, wilson_interval
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from sb3_flocking.feedback import FeedbackLaw, search_feedback_law
from sb3_flocking.settings import EVAL

ROOT = Path(__file__).resolve().parents[1]
HELD_OUT = list(range(EVAL.seed, EVAL.seed + 100))
TRAIN_SEEDS = list(range(20))
PHASES = 4
#: DDPG's budget in the v0 tables: the paper's 100 training episodes (the v1 recipe's agents
#: train for 600 and are judged on 650 more in model selection).
BUDGET = 100
#: The searches' sizes, the same for both swarm sizes: the large budget in units of
#: :data:`BUDGET`, grid points per gain, the feedback law's CMA-ES generations and training
#: seeds, the grid's training seeds. (Smaller N = 100 searches, a 4-point grid on 10 seeds,
#: picked the top corner of the box, 88 % flocked, where alpha 0.047 flocks 95 %.)
SEARCH_SIZES = (100, 6, 42, 20, 20)


def summary(r, ref=None) -> dict:
    f = r.flocked.ravel()
    t = r.time_to_flock.ravel()
    lo, hi = wilson_interval(int(f.sum()), f.size)
    out = {"flocked": float(f.mean()), "interval": [lo, hi],
           "time_to_flock": float(t[f].mean()) if f.any() else None,
           "diverged": int(r.diverged.sum()), "episodes": int(f.size),
           "mean_return": float(r.episode_return.mean())}
    if ref is not None:
        both = f & ref.flocked.ravel()
        out["x_best_constant"] = (float(np.mean(t[both] / ref.time_to_flock.ravel()[both]))
                                  if both.any() else None)
        out["paired_swarms"] = int(both.sum())
    return out


def grid(points: int) -> np.ndarray:
    axes = [np.linspace(0.0, h, points) for h in ACTION_HIGH]
    return np.array(list(itertools.product(*axes)))


def chunks(config, gains, seeds, steps, size=2000):
    """run_constant_gains in chunks of ``size`` episodes (memory)."""
    per = max(1, size // len(seeds))
    parts = [run_constant_gains(config, gains[i: i + per], seeds, steps)
             for i in range(0, len(gains), per)]
    return {k: np.concatenate([getattr(p, k) for p in parts]) for k in
            ("episode_return", "time_to_flock", "diverged")}


#: The names of the rows that the other rows are measured against.
BEST, LAW = "best constant (grid, training seeds)", "feedback law (CMA-ES, searched on v1)"
TOP = "top of the box"


def best_constant(n: int) -> np.ndarray:
    """The best constant gains of N = ``n`` as this script's grid found and stored them in
    results/v1/baselines_n<n>.json (alpha the grid's float, an ulp from 0.028: the triple of
    the agent tables; sb3_flocking.local_feedback.V1_BEST_CONSTANT rounds it)."""
    found = json.loads((ROOT / "results" / "v1" / f"baselines_n{n}.json").read_text())
    return np.array(found["searches"]["grid"]["gains"], dtype=np.float64)


def baseline_rows(found: dict) -> dict[str, tuple[str, object]]:
    """Every baseline row of the held-out table, name -> (kind, value), from the searches'
    cache (``baselines_n<N>.json``'s ``searches``): the middle of the box, the best constant
    of the grid, the top of the box (every gain at its maximum), each
    search's gains (a schedule's phases for a schedule) and the law."""
    rows: dict[str, tuple[str, object]] = {"middle of the box": ("constant", list(MID_GAINS)),
                                           BEST: ("constant", found["grid"]["gains"]),
                                           TOP: ("constant", list(ACTION_HIGH))}
    for name, value in found.items():
        if name not in ("grid", "feedback law"):
            rows[name] = ("schedule" if "schedule" in name else "constant", value["gains"])
    rows[LAW] = ("law", found["feedback law"]["law"])
    return rows


def rollout(config: FlockConfig, kind: str, value, seeds: list[int], steps: int):
    """The episodes of one row of :func:`baseline_rows` on ``seeds``."""
    if kind == "constant":
        return run_constant_gains(config, np.atleast_2d(value), seeds, steps)
    if kind == "schedule":
        return run_paired(config, np.repeat(np.asarray(value)[None], len(seeds), 0), seeds,
                          steps)
    return FeedbackLaw.from_dict(value).rollout(config, seeds, steps)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, choices=(25, 100), default=25)
    ap.add_argument("--quick", action="store_true", help="tiny budgets, into runs/v1_quick")
    args = ap.parse_args(argv)
    n = args.robots
    env_id = "AESFlock-v1" if n == 25 else "AESFlock100-v1"
    config = FlockConfig(**ENV_KWARGS[env_id])
    steps = EPISODE_STEPS[env_id]
    held, train = HELD_OUT, TRAIN_SEEDS
    large, points, law_gens, law_seeds, grid_seeds = SEARCH_SIZES
    out_dir, data = ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        held, train, large, points, law_gens, law_seeds, grid_seeds = (
            held[:4], train[:2], 2, 2, 2, 2, 2)
        steps = 6
        out_dir = data = ROOT / "runs" / "v1_quick"
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = out_dir / f"baselines_n{n}.json"
    stored = json.loads(cache.read_text()) if cache.is_file() else {}
    found = stored.setdefault("searches", {})

    def save():
        atomic_write_text(cache, json.dumps(stored, indent=1) + "\n")  # read by the next run

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    # ---- searches, on training seeds
    G = grid(points)
    if "grid" not in found:
        t0 = time.process_time()
        g = chunks(config, G, train[:grid_seeds], steps)
        cost = selection_cost(g["time_to_flock"], (steps + 1) * config.time_per_step, axis=1)
        found["grid"] = {"gains": G[int(np.argmin(cost))].tolist(),
                         "episodes": int(g["time_to_flock"].size),
                         "cpu_s": time.process_time() - t0}
        save()
        log(f"grid: {found['grid']}")
    searches = {
        "CMA-ES, DDPG's budget": lambda: baselines.cma_es(config, BUDGET, action_weight=0.0,
                                                           episode_steps=steps),
        f"CMA-ES, {large}x budget": lambda: baselines.cma_es(
            config, large * BUDGET, action_weight=0.0, episode_steps=steps, popsize=12),
        "random search, DDPG's budget": lambda: baselines.random_search(
            config, BUDGET, action_weight=0.0, episode_steps=steps),
        f"CMA-ES schedule ({PHASES} phases), {large}x budget": lambda: baselines.cma_es_schedule(
            config, large * BUDGET, phases=PHASES, action_weight=0.0, episode_steps=steps,
            popsize=12),
    }
    for name, search in searches.items():
        if name in found:
            continue
        t0 = time.process_time()
        r = search()
        found[name] = {"gains": np.asarray(r.gains).round(6).tolist(), "episodes": r.episodes,
                       "cpu_s": time.process_time() - t0}
        save()
        log(f"{name}: {found[name]}")
    if "feedback law" not in found:
        t0 = time.process_time()
        s = search_feedback_law(config, train[:law_seeds], generations=law_gens, popsize=12,
                                episode_steps=steps, log=log)
        found["feedback law"] = {"law": s.law.to_dict(), "episodes": s.episodes,
                                 "cpu_s": time.process_time() - t0}
        save()

    # ---- every row on the held-out swarms
    rows = baseline_rows(found)
    results = {}
    best = rollout(config, *rows[BEST], held, steps)
    for name, (kind, value) in rows.items():
        key = {BEST: "grid", LAW: "feedback law"}.get(name, name)
        results[name] = {"gains": value if kind != "law" else "closed loop",
                         "search_episodes": found.get(key, {}).get("episodes"),
                         **summary(rollout(config, kind, value, held, steps), best)}
        log(f"{name}: {results[name]}")
    stored["held_out"] = {"seeds": [held[0], held[-1]], "rows": results}
    save()

    lines = [f"{env_id}, {len(held)} held-out swarms (seeds {held[0]:,}-{held[-1]:,}), "
             f"{steps} decisions of {config.time_per_step:g} time units:", "",
             "| policy | search episodes | flocked (95 % interval) | time to flock | "
             "x best constant (mean of per-swarm ratios, same swarms) |", "|---|---|---|---|---|"]
    for name, r in results.items():
        lo, hi = r["interval"]
        ttf = "never" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
        ratio = "" if r.get("x_best_constant") is None else f"{r['x_best_constant']:.2f}"
        eps = "" if r["search_episodes"] is None else f"{r['search_episodes']:,}"
        lines.append(f"| {name} | {eps} | {r['flocked']:.0%} ({lo:.0%}-{hi:.0%}) | {ttf} | "
                     f"{ratio} |")
    (data / f"v1_baselines_n{n}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    # ---- the reward study, on held-out seeds
    if stored.get("reward", {}).get("seeds") != len(held):
        t0 = time.process_time()
        g = chunks(config, G, held, steps)
        T = (steps + 1) * config.time_per_step
        ttf = np.where(g["time_to_flock"] >= 0, g["time_to_flock"], T)
        ret = g["episode_return"]
        rho = spearman(ret.mean(axis=1), -ttf.mean(axis=1))
        off = G[:, 0] == 0
        flocked = g["time_to_flock"] >= 0
        stored["reward"] = {
            "grid_points": points, "triples": len(G), "seeds": len(held),
            "spearman": rho,
            "springs_off_best_return": float(ret[off].max()),
            "flocked_worst_return": float(ret[flocked].min()) if flocked.any() else None,
            "argmax_gains": G[int(np.argmax(ret.mean(axis=1)))].tolist(),
            "fastest_gains": G[int(np.argmin(ttf.mean(axis=1)))].tolist(),
            "flocked_fraction_of_triples": float((flocked.mean(axis=1) >= 0.5).mean()),
            "cpu_s": time.process_time() - t0,
        }
        save()
    r = stored["reward"]
    text = (f"| env | triples x seeds | Spearman (return vs -time to flock) | best springs-off "
            f"episode return | worst return of a flocked episode | argmax of the return | "
            f"fastest triple |\n|---|---|---|---|---|---|---|\n"
            f"| {env_id} | {r['triples']} x {r['seeds']} | {r['spearman']:.3f} | "
            f"{r['springs_off_best_return']:.1f} | "
            f"{'n/a' if r['flocked_worst_return'] is None else round(r['flocked_worst_return'], 1)}"
            f" | {tuple(round(x, 3) for x in r['argmax_gains'])} | "
            f"{tuple(round(x, 3) for x in r['fastest_gains'])} |\n")
    (data / f"v1_reward_n{n}.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
