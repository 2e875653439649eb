"""The studies behind the v1 physics (docs/physics.md, "The v1 task"): time integration,
lattice, stability over the action box, and the decision interval.

    .venv/bin/python examples/v1_physics_study.py            # all parts, about 30 CPU-minutes
    .venv/bin/python examples/v1_physics_study.py --part convergence

Writes results/v1/physics_study.json and docs/data/v1_*.md (tables the docs include).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from gymnasium.utils.seeding import np_random

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking import FlockConfig
from sb3_flocking.envs.actions import ACTION_HIGH, MID_GAINS
from sb3_flocking.envs.batch_rollout import run_closed_loop, run_constant_gains
from sb3_flocking.envs.core import DIVERGED_FORCE_V1, SwarmBatch
from sb3_flocking.envs.episodes import wilson_interval

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "v1"
DATA = ROOT / "docs" / "data"
SEEDS = list(range(9_400_000, 9_400_100))  # held out: no training or search uses them


def base(n: int = 25, **kw) -> FlockConfig:
    """The v1 task's physics with ``kw`` changed (defaults: the registered v1 envs')."""
    from sb3_flocking.envs.registry import V1_PHYSICS

    return FlockConfig(n_robots=n, reward="flocking", **{**V1_PHYSICS, **kw})


def rollout(config: FlockConfig, gains, seeds, total_time: float):
    decisions = int(round(total_time / config.time_per_step))
    return run_constant_gains(config, np.atleast_2d(gains), seeds, decisions)


def summary(r) -> dict:
    f = r.flocked.ravel()
    t = r.time_to_flock.ravel()[f]
    return {"flocked": float(f.mean()), "time_to_flock": float(t.mean()) if f.any() else None,
            "diverged": float(r.diverged.mean()), "swarms": int(f.size)}


def fraction(share: float, swarms: int) -> str:
    """A flocked fraction with its 95 % Wilson interval, as the tables give it."""
    lo, hi = wilson_interval(round(share * swarms), swarms)
    return f"{share:.0%} ({lo:.0%}–{hi:.0%})"


# ------------------------------------------------------------------------- convergence


def trajectory(config: FlockConfig, seed: int, gains, total_time: float) -> np.ndarray:
    """Positions (n,) complex of one noise-free swarm after ``total_time``."""
    batch = SwarmBatch(config, 1)
    rng, _ = np_random(seed)
    batch.reset_swarm(0, rng)
    g = batch.robot_gains(np.asarray(gains, float)[None])
    for _ in range(int(round(total_time / config.time_per_step))):
        batch.step(g, [rng])
    return batch.z.copy(), batch.headings.copy()


def convergence(lattice: str) -> list[dict]:
    rows = []
    seeds = SEEDS[:5]
    ref_cfg = base(neighbours=lattice, d_theta=0.0, integrator="heun", dt=0.01,
                   decision_interval=5.0)
    # Pathwise error after 10 time units: the disordered start is chaotic, so later on
    # trajectories part ways at any step (the error saturates at the sheet's size).
    horizon = 10.0
    refs = [trajectory(ref_cfg, s, MID_GAINS, horizon) for s in seeds]
    stat_ref = summary(rollout(base(neighbours=lattice, integrator="heun", dt=0.05,
                                    decision_interval=10.0), MID_GAINS, SEEDS, 1000.0))
    print(lattice, "reference", stat_ref, flush=True)
    rows.append({"lattice": lattice, "integrator": "heun (reference)", "dt": 0.01,
                 "position_error": 0.0, "heading_error": 0.0, **stat_ref, "us_per_time": None, "note": "statistics: heun at dt = 0.05"})
    for integrator in ("euler", "semi_implicit", "heun"):
        for dt in (1.0, 0.5, 0.25, 0.125):
            cfg = base(neighbours=lattice, d_theta=0.0, integrator=integrator, dt=dt,
                       decision_interval=5.0)
            errs, herrs = [], []
            for s, (zr, hr) in zip(seeds, refs):
                z, h = trajectory(cfg, s, MID_GAINS, horizon)
                err = np.abs(z - zr) / cfg.spacing
                errs.append(float(np.nan_to_num(err, nan=1e9).max()))
                herrs.append(float(np.nan_to_num(np.abs(np.angle(np.exp(1j * (h - hr)))), nan=9).max()))
            noisy = replace(cfg, d_theta=base().d_theta)
            t0 = time.process_time()
            st = summary(rollout(noisy, MID_GAINS, SEEDS, 1000.0))
            cost = (time.process_time() - t0) / (len(SEEDS) * 1000.0) * 1e6
            rows.append({"lattice": lattice, "integrator": integrator, "dt": dt,
                         "position_error": float(np.median(errs)),
                         "heading_error": float(np.median(herrs)), **st,
                         "us_per_time": cost})
            print(rows[-1], flush=True)
    return rows


# ------------------------------------------------------------------------- lattices


def lattices() -> list[dict]:
    rows = []
    for n, total in ((25, 1000.0), (100, 1000.0), (100, 3000.0)):
        for lattice in ("lattice4", "lattice8", "triangular"):
            r = rollout(base(n, neighbours=lattice), MID_GAINS, SEEDS, total)
            rows.append({"n_robots": n, "lattice": lattice, "time": total, **summary(r)})
            print(rows[-1], flush=True)
    return rows


# ------------------------------------------------------------------------- stability


def corners() -> np.ndarray:
    high = np.asarray(ACTION_HIGH)
    return np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * high


def stability() -> dict:
    out = {}
    for n, total in ((25, 1000.0), (100, 3000.0)):
        cfg = base(n)
        r = rollout(cfg, corners(), SEEDS, total)
        out[f"n{n}_corners"] = {
            "diverged": int(r.diverged.sum()), "episodes": int(r.diverged.size),
            "max_final_global_force": float(np.nanmax(r.final_global_force)),
        }
        # Individual mode: per-robot gains drawn anew each decision, uniform over the box,
        # and per-robot corners held for the episode; at v1's dt and at twice it (Heun at
        # 0.5 follows the reference as well, docs/v1.md: is it stable over the box?).
        # And with the paper's spring gains, each robot's own k on its springs (eq. 3), which
        # break f_ij = -f_ji where the k differ: v1's link gains are the change it needed.
        icfg = replace(cfg, action_mode="individual")
        for key, c in ((f"n{n}_individual", icfg),
                       (f"n{n}_individual_dt2", replace(icfg, dt=2 * cfg.dt)),
                       (f"n{n}_individual_robotk", replace(icfg, spring_gain="robot"))):
            out[key] = {**per_robot_gains(c, total), "dt": c.dt, "spring_gain": c.spring_gain}
        print(n, out, flush=True)
    return out


def per_robot_gains(icfg: FlockConfig, total: float) -> dict:
    """Per-robot corners held for the episode (half the swarms) or per-robot gains drawn
    uniform over the box anew each decision (the other half): how many swarms diverge, and
    the largest mean spring force of a swarm that has not."""
    n = icfg.n_robots
    rng = np.random.default_rng(0)
    B = len(SEEDS)
    batch = SwarmBatch(icfg, B)
    rngs = []
    for b in range(B):
        g, _ = np_random(SEEDS[b])
        batch.reset_swarm(b, g)
        rngs.append(g)
    high = np.tile(np.asarray(ACTION_HIGH), n)
    fixed = rng.integers(0, 2, size=(B // 2, 3 * n)) * high
    worst, diverged = 0.0, np.zeros(B, bool)
    for _ in range(int(total / icfg.time_per_step)):
        act = rng.uniform(0, 1, size=(B, 3 * n)) * high
        act[: B // 2] = fixed
        m = batch.step(batch.robot_gains(batch.check_action(act, (B, 3 * n))), rngs)
        diverged |= m.diverged
        live = ~diverged  # a diverged swarm reports the limit, not a force
        if live.any():
            worst = max(worst, float(np.max(m.global_force[live])))
    return {"diverged": int(diverged.sum()), "episodes": B, "max_global_force": worst,
            "diverged_held": int(diverged[: B // 2].sum()),
            "diverged_threshold": DIVERGED_FORCE_V1}


# ------------------------------------------------------------------------- decision interval


def decision_interval() -> list[dict]:
    """The feedback law of results/flocking/feedback_n25.json (searched on v0) run with
    decisions every 1 to 50 time units: how coarse can a closed loop decide?"""
    from sb3_flocking.feedback import FeedbackLaw

    law = FeedbackLaw.from_dict(json.loads(
        (ROOT / "results" / "flocking" / "feedback_n25.json").read_text())["law"])
    rows = []
    for interval in (1.0, 2.0, 5.0, 10.0, 20.0, 50.0):
        cfg = base(decision_interval=interval)
        r = law.rollout(cfg, SEEDS[:100], int(round(1000.0 / interval)))
        t0 = time.process_time()
        rows.append({"decision_interval": interval, **summary(r),
                     "decisions_per_episode": int(round(1000.0 / interval))})
        print(rows[-1], time.process_time() - t0, flush=True)
    return rows


def defaults() -> list[dict]:
    """v0 (the speed) and D_theta (the heading noise) around the defaults, at N = 25 and 100:
    the middle of the box, and a 3 x 3 x 3 grid of gains inside the box (each gain at 1/3,
    2/3 and 3/3 of its range) plus k = 0, on 100 held-out swarms, 1000 time units. The spacing
    only sets the unit of length: what matters is v0 against it (0.004 / 0.2 = 2 % of a
    spacing per time unit), which the v0 axis varies."""
    import itertools

    grid = np.array(list(itertools.product(*[np.linspace(0, h, 4)[1:] for h in ACTION_HIGH])))
    off = np.array([[0.0, ACTION_HIGH[1] / 2, ACTION_HIGH[2] / 2]])
    rows = []
    for n in (25, 100):
        for v0 in (0.002, 0.004, 0.008):
            for d_theta in (0.0025, 0.005, 0.01):
                cfg = base(n, v0=v0, d_theta=d_theta)
                r = rollout(cfg, np.concatenate([np.asarray([MID_GAINS]), off, grid]),
                            SEEDS, 1000.0)
                f = r.flocked.mean(axis=1)
                rows.append({"n_robots": n, "v0": v0, "d_theta": d_theta, "middle": float(f[0]),
                             "springs_off": float(f[1]), "best": float(f[2:].max()),
                             "median": float(np.median(f[2:])),
                             "below_20": float((f[2:] < 0.2).mean()), "swarms": r.flocked.shape[1]})
                print(rows[-1], flush=True)
    return rows


PARTS = {"convergence": lambda: {l: convergence(l) for l in ("triangular", "lattice8")},
         "lattices": lattices, "stability": stability, "decision_interval": decision_interval,
         "defaults": defaults}


def write_tables(d: dict) -> None:
    """docs/data/v1_{convergence,lattices,decision_interval,stability}.md from the results."""
    if "convergence" in d:
        lines = ["| lattice | integrator | dt | position error after 10 time units (spacings) | "
                 "heading error (rad) | flocked (100 swarms, 95 % interval) | time to flock | "
                 "µs per time unit per swarm |", "|---|---|---|---|---|---|---|---|"]
        for lat in ("triangular", "lattice8"):
            for r in d["convergence"][lat]:
                ttf = "–" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
                us = "–" if r["us_per_time"] is None else f"{r['us_per_time']:.1f}"
                name = (r["integrator"] if "reference" not in r["integrator"]
                        else "Heun, reference (statistics: dt = 0.05)")
                lines.append(f"| {lat} | {name} | {r['dt']:g} | {r['position_error']:.4f} | "
                             f"{r['heading_error']:.3f} | {fraction(r['flocked'], r['swarms'])} | "
                             f"{ttf} | {us} |")
        (DATA / "v1_convergence.md").write_text("\n".join(lines) + "\n")
    if "lattices" in d:
        lines = ["| N | simulated time | lattice | flocked (100 swarms, 95 % interval) | "
                 "time to flock |", "|---|---|---|---|---|"]
        for r in d["lattices"]:
            ttf = "never" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
            lines.append(f"| {r['n_robots']} | {r['time']:g} | {r['lattice']} | "
                         f"{fraction(r['flocked'], r['swarms'])} | {ttf} |")
        (DATA / "v1_lattices.md").write_text("\n".join(lines) + "\n")
    if "decision_interval" in d:
        lines = ["| decision interval (time units) | decisions per 1000 time units | "
                 "flocked (100 swarms, 95 % interval) | time to flock |", "|---|---|---|---|"]
        for r in d["decision_interval"]:
            lines.append(f"| {r['decision_interval']:g} | {r['decisions_per_episode']} | "
                         f"{fraction(r['flocked'], r['swarms'])} | {r['time_to_flock']:.0f} |")
        (DATA / "v1_decision_interval.md").write_text("\n".join(lines) + "\n")
    if "defaults" in d:
        lines = ["| N | v0 | D_theta | middle of the box (95 % interval) | k = 0 | best of the "
                 "grid (95 % interval) | median of the grid | share of the grid's 27 triples that "
                 "flock under 20 % of the swarms |", "|---|---|---|---|---|---|---|---|"]
        for r in d["defaults"]:
            lines.append(f"| {r['n_robots']} | {r['v0']:g} | {r['d_theta']:g} | "
                         f"{fraction(r['middle'], r['swarms'])} | {r['springs_off']:.0%} | "
                         f"{fraction(r['best'], r['swarms'])} | "
                         f"{r['median']:.0%} | {r['below_20']:.0%} |")
        (DATA / "v1_defaults.md").write_text("\n".join(lines) + "\n")
    if "stability" in d:
        s = d["stability"]
        what = {"corners": "the 8 corners of the box (collective)",
                "individual": "per-robot gains: corners held, or uniform anew each decision "
                              "(individual)",
                "individual_dt2": "the same per-robot gains, Heun at dt = 0.5 (twice v1's)",
                "individual_robotk": "the same per-robot gains, each robot's k on its own "
                                     "springs (the paper's eq. 3, `spring_gain=\"robot\"`)"}
        lines = ["| N | actions | time | swarms | diverged (95 % interval) | largest mean spring "
                 "force (corners: at the end; per-robot gains: at any step) |",
                 "|---|---|---|---|---|---|"]
        for n, total in ((25, 1000), (100, 3000)):
            for kind in ("corners", "individual", "individual_dt2", "individual_robotk"):
                if f"n{n}_{kind}" not in s:  # a study run before that row was added
                    continue
                r = s[f"n{n}_{kind}"]
                force = r.get("max_final_global_force", r.get("max_global_force"))
                lo, hi = wilson_interval(r["diverged"], r["episodes"])
                lines.append(f"| {n} | {what[kind]} | {total} | {r['episodes']} | "
                             f"{r['diverged']} ({lo:.1%}–{hi:.1%}) | {force:.0f} |")
        (DATA / "v1_stability.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    p = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--part", choices=sorted(PARTS), action="append")
    p.add_argument("--tables", action="store_true", help="only write the tables from the json")
    args = p.parse_args()
    if args.tables:
        write_tables(json.loads((OUT / "physics_study.json").read_text()))
        return
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "physics_study.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    for part in args.part or sorted(PARTS):
        t0 = time.process_time()
        results[part] = PARTS[part]()
        results[part + "_cpu_s"] = time.process_time() - t0
        atomic_write_text(path, json.dumps(results, indent=1))  # a cache the next run reads
    write_tables(results)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
