"""Fold repair: choose its gate and gains on swarms of their own, then judge it held out.

    .venv/bin/python examples/v1_fold_repair.py            # about 12 CPU-minutes
    .venv/bin/python examples/v1_fold_repair.py --quick    # seconds, in runs/

:class:`~sb3_flocking.fold_repair.FoldRepair` gives the corners of a turned-over cell other
gains once the swarm is aligned. This script

0. takes the swarms of the selection set (below) that the law leaves aligned with a cell
   turned over at decision ``HOLD_FROM`` and runs each of ``CONSTANT_GRID`` constant gains
   (a grid over the box) from that state for ``HOLD`` decisions: does any unfold them?
1. runs the local feedback law (results/v1/local_law.json) with each candidate repair
   (``GATES`` x ``GAINS``, the gains as fractions of the action box) on ``SELECT_SWARMS``
   swarms of AESFlock100Individual-v1 from seed ``SELECT_SEED``, apart from every other set,
   and picks the one that flocks the most of them, then the fastest; the package's
   defaults (``TRAIN.fold_repair_gate``, ``TRAIN.fold_repair_gains``) are that choice;
2. judges the law with and without the chosen repair on the agents' 100 held-out swarms at
   N = 25 and N = 100 (paired: the same swarms, the same noise).

Writes results/v1/fold_repair.json, docs/data/v1_fold_repair.md and
docs/data/v1_fold_repair_constant.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from sb3_flocking.envs.actions import ACTION_HIGH
from sb3_flocking.envs.batch_rollout import run_state_feedback, seeded_batch
from sb3_flocking.fold_repair import FoldRepair
from sb3_flocking.local_feedback import LocalFeedbackLaw
from sb3_flocking.settings import TRAIN
from v1_agents import HELD_OUT_EPISODES, HELD_OUT_SEED  # examples/ is on sys.path
from v1_local_law import config_of

ROOT = Path(__file__).resolve().parents[1]
SELECT_SEED, SELECT_SWARMS = 9_000_000, 200
GATES = (0.8, 0.9, 0.95)
GAINS = ((0.0, 0.02, 0.5), (0.0, 0.02, 1.0), (0.02, 0.02, 1.0), (0.1, 0.5, 1.0))
HOLD_FROM, HOLD = 60, 40
CONSTANT_GRID = (0.02, 0.5, 1.0)  # fractions of the box, for each of k, beta and alpha


def constant_gains_from_folds(law: LocalFeedbackLaw, seeds: list[int], repair: FoldRepair
                              ) -> dict:
    """Step 0: from the state at decision ``HOLD_FROM`` of each swarm of ``seeds`` that is
    then aligned with a cell turned over (``repair.robots``), every constant gains of the
    grid for ``HOLD`` decisions, and the law with ``repair``: which unfold it (the smallest
    cell area positive at the end)."""
    config = config_of(100, "individual")
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    for _ in range(HOLD_FROM):
        a = law.act_batch(batch)
        batch.step(batch.robot_gains(batch.check_action(a, a.shape)), rngs)
    keep = np.flatnonzero(repair.robots_of(batch).any(axis=1))
    if not len(keep):
        return {"swarms": [], "constant": [], "law_repaired": []}
    shape = (len(seeds), batch.n)
    z = batch.z.reshape(shape)[keep].ravel()
    theta = batch.headings.reshape(shape)[keep].ravel()
    high = np.asarray(ACTION_HIGH)

    def unfolded(act) -> list[bool]:
        b, r = seeded_batch(config, [seeds[i] for i in keep], track_shape=True)
        b.load_states(z, theta)
        for _ in range(HOLD):
            a = act(b)
            m = b.step(b.robot_gains(b.check_action(a, a.shape)), r)
        return (m.min_cell_area > 0).tolist()

    constant = []
    for frac in itertools.product(CONSTANT_GRID, repeat=3):
        g = np.tile(np.asarray(frac) * high, (len(keep), batch.n))
        constant.append({"gains": (np.asarray(frac) * high).tolist(),
                         "unfolded": unfolded(lambda b, g=g: g)})

    return {"swarms": [seeds[i] for i in keep], "constant": constant,
            "law_repaired": unfolded(lambda b: repair.apply_batch(law.act_batch(b), b))}


def times(law: LocalFeedbackLaw, repair: FoldRepair | None, n: int, seeds: list[int],
          watch: FoldRepair | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Time to flock of each swarm under the law (and the repair): -1 for never; and
    whether ``watch`` (a repair with the lowest gate) would ever have acted in it."""
    config = config_of(n, "individual")
    acted = np.zeros(len(seeds), dtype=bool)

    def act(t: int, batch) -> np.ndarray:
        a = law.act_batch(batch)
        if watch is not None:
            acted[:] |= watch.robots_of(batch).any(axis=1)
        if repair is not None:
            a = repair.apply_batch(a, batch)
        return a.astype(np.float32)

    t = np.asarray(run_state_feedback(config, act, seeds).time_to_flock, float).ravel()
    return t, acted


def summary(t: np.ndarray, seeds: list[int]) -> dict:
    ok = t >= 0
    return {"flocked": int(ok.sum()), "swarms": len(t),
            "mean_time": float(t[ok].mean()) if ok.any() else None,
            "unflocked": [seeds[i] for i in np.flatnonzero(~ok)],
            "time_to_flock": t.astype(int).tolist()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    select, held = SELECT_SWARMS, HELD_OUT_EPISODES
    gates, gains = GATES, GAINS
    out, data = ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        select, held, gates, gains = 3, 3, GATES[:1], GAINS[:2]
        out = data = ROOT / "runs" / "fold_repair_quick"
        out.mkdir(parents=True, exist_ok=True)
    start = time.process_time()
    law = LocalFeedbackLaw.load(ROOT / "results" / "v1" / "local_law.json")
    high = np.asarray(ACTION_HIGH)
    seeds = list(range(SELECT_SEED, SELECT_SEED + select))
    # A swarm where no repair of the lowest gate ever acts runs as under the law alone, to
    # the bit: the candidates run only on the others.
    watch = FoldRepair.for_config(config_of(100, "individual"), gate=min(gates))
    t_law, acted = times(law, None, 100, seeds, watch)
    base = summary(t_law, seeds)
    touched = [s for s, a in zip(seeds, acted) if a]
    print(f"selection, N = 100, the law alone: {base['flocked']}/{select} in "
          f"{base['mean_time']:.1f}; a repair of gate {min(gates)} would act in "
          f"{len(touched)}", flush=True)
    if touched:  # a swarm runs the same alone as in a batch: check it on these
        assert np.array_equal(times(law, None, 100, touched)[0], t_law[acted])
    from_folds = constant_gains_from_folds(law, touched, FoldRepair.for_config(
        config_of(100, "individual")))
    n_unfold = [sum(c["unfolded"]) for c in from_folds['constant']]
    print(f"{len(from_folds['swarms'])} swarms aligned and folded at decision {HOLD_FROM}: "
          f"{len(from_folds['constant'])} constant gains unfold at most {max(n_unfold, default=0)} "
          f"of them in {HOLD} decisions, the law with the repair "
          f"{sum(from_folds['law_repaired'])}", flush=True)
    rows = []
    for gate, frac in itertools.product(gates, gains):
        g = tuple(float(v) for v in np.asarray(frac) * high)
        repair = FoldRepair.for_config(config_of(100, "individual"), gate=gate, gains=g)
        t = t_law.copy()
        if touched:
            t[acted] = times(law, repair, 100, touched)[0]
        s = summary(t, seeds)
        rows.append({"gate": gate, "gains": g, **s})
        print(f"gate {gate}, gains {np.round(g, 4).tolist()}: {s['flocked']}/{select} in "
              f"{s['mean_time']:.1f}", flush=True)
    best = min(rows, key=lambda r: (-r["flocked"], r["mean_time"]))
    chosen = {"gate": best["gate"], "gains": list(best["gains"])}
    defaults = {"gate": TRAIN.fold_repair_gate, "gains": list(TRAIN.fold_repair_gains)}
    print(f"chosen: {chosen}; the package's defaults: {defaults}", flush=True)

    held_seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + held))
    judged = {}
    for n in (25, 100):
        repair = FoldRepair.for_config(config_of(n, "individual"), gate=chosen["gate"],
                                       gains=tuple(chosen["gains"]))
        alone, fixed = (summary(times(law, r, n, held_seeds)[0], held_seeds)
                        for r in (None, repair))
        t0, t1 = np.asarray(alone["time_to_flock"]), np.asarray(fixed["time_to_flock"])
        judged[f"n{n}"] = {"law": alone, "law_repaired": fixed,
                           "changed": [held_seeds[i] for i in np.flatnonzero(t0 != t1)]}
        print(f"held out, N = {n}: the law {alone['flocked']}/{held} in "
              f"{alone['mean_time']:.1f}, with the repair {fixed['flocked']}/{held} in "
              f"{fixed['mean_time']:.1f}; changed {judged[f'n{n}']['changed']}", flush=True)
    result = {"select_seed": SELECT_SEED, "select_swarms": select, "selection_law": base,
              "selection_touched": touched, "constant_gains_from_folds": from_folds,
              "candidates": rows, "chosen": chosen, "defaults": defaults,
              "held_out_seed": HELD_OUT_SEED, "held_out": judged,
              "cpu_s": round(time.process_time() - start, 1)}
    (out / "fold_repair.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = ["| repair | swarms | flocked | mean time to flock |", "|---|---|---|---|",
             f"| none (the law alone) | {select} selection | {base['flocked']} | "
             f"{base['mean_time']:.1f} |"]
    for r in rows:
        mark = " (chosen)" if r is best else ""
        lines.append(f"| gate {r['gate']}, gains {tuple(round(v, 4) for v in r['gains'])}{mark}"
                     f" | {select} selection | {r['flocked']} | {r['mean_time']:.1f} |")
    for n in (25, 100):
        j = judged[f"n{n}"]
        for name, key in (("none (the law alone)", "law"), ("the chosen", "law_repaired")):
            s = j[key]
            lines.append(f"| {name} | {held} held out, N = {n} | {s['flocked']} | "
                         f"{s['mean_time']:.1f} |")
    (data / "v1_fold_repair.md").write_text("\n".join(lines) + "\n")
    (data / "v1_fold_repair_constant.md").write_text(
        f"Of the {len(from_folds['swarms'])} selection swarms aligned with a cell turned over at "
        f"decision {HOLD_FROM} under the law, the most that any of the "
        f"{len(from_folds['constant'])} constant gains (each of k, beta and alpha at "
        f"{', '.join(f'{v:.0%}' for v in CONSTANT_GRID)} of the box) unfolds in {HOLD} "
        f"decisions is {max(n_unfold, default=0)}; the law with the repair unfolds "
        f"{sum(from_folds['law_repaired'])}.\n")
    print(f"{out / 'fold_repair.json'}, {data / 'v1_fold_repair.md'}; "
          f"{result['cpu_s']:.0f} CPU-s")
    return 0 if chosen == defaults or args.quick else 1


if __name__ == "__main__":
    sys.exit(main())
