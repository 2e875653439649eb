"""Does more data, with the sheet's symmetries, teach the paper's CNN the lookahead's choices?

    .venv/bin/python examples/v1_distill_scaling.py           # ~85 minutes on 2 cores
    .venv/bin/python examples/v1_distill_scaling.py --quick   # seconds, a smoke run in runs/

The distillation of ``examples/v1_fast_decisions.py`` (shared gains deciding every 2 time
units, N = 25) fitted the paper's CNN to 32,400 of the lookahead's choices and played it in
1.19 to 1.28 times the best constant gains' time. Two ways were left to a reactive policy:
far more data, and an architecture built on the sheet's symmetries. This script measures
both, on the grid in the mean heading's frame (the whole state up to the model's
rotations and translations):

- **Data.** The lookahead's choices in the first 60 decisions of 4,380 swarms (seeds
  5,000,000-, those of ``v1_fast_decisions`` first); the validation states are that
  script's (the 60 swarms of seeds 5,000,540-599). The CNN is fitted on the first 540,
  1,080, 2,160 and 4,320 of the other swarms (32,400 to 259,200 states), 40 epochs each.
- **Symmetries.** The sheet is triangular: odd rows shifted half a spacing, each robot
  linked to its six lattice neighbours. Relabelling the robots by a symmetry of the lattice
  that keeps its links gives a state of the same model, and so does a mirror image of the
  plane; the criterion's signed areas also need every cell's orientation kept. Of the 5 x 5
  sheet's relabellings only one keeps its links, its rows in reverse order, and it reverses
  the orientation, so the group is 2 elements: the identity, and that relabelling with a
  mirror of the plane. The augmented fits mirror each state of a minibatch with
  probability 1/2, and play the mean of the two predictions (an invariant policy). Before
  the fits, the validation states are mirrored and scored again on the rescoring's noise
  draws: if the symmetry is exact, their advantages correlate with the unmirrored states'
  as two scorings of one state do.

Two more tries on the largest invariant fit: one round of DAgger (the fit played on 1,000
other swarms, seeds 6,000,000-, every state it meets scored by the lookahead, its regret
there beside the best constant gains', and the fit made again on its data and these), and
a gate (its choice played only where its predicted advantage over the best constant gains
exceeds the margin of least regret on the validation states).

Each fit is judged as ``v1_fast_decisions`` judges it: explained variance and regret on the
validation states, and the candidate of the highest prediction played in the first 60
decisions of the 100 held-out swarms (seeds 1,000,000-), beside the best constant gains on
the same swarms at the same interval.

Writes results/v1/distill_scaling_n25.json (a row per fit, kept across runs, so a cut run
goes on where it stopped) and docs/data/v1_distill_scaling_n25.md; the demonstrations are
kept in runs/v1_distill_scaling/ with the largest invariant fit (``--quick``: runs/v1_quick/).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.envs.batch_rollout import run_closed_loop, seeded_batch
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.lookahead import Lookahead
from sb3_flocking.settings import EVAL
from sb3_flocking.cli.options import int_at_least
from v1_agents import HELD_OUT_EPISODES, IDS  # examples/ is on sys.path
from v1_agents_table import paired
from v1_baselines import best_constant
from v1_fast_decisions import (DEMO_DECISIONS, DEMO_SEED, EPISODE_TIME, EPOCHS, INTERVAL,
                               RESCORE_SEED, _demos, advantage_net,
                               constant_policy, demo_controller, env_config, fit_advantages,
                               heading_frame, judged, play, predictor, regret, row)

ROOT = Path(__file__).resolve().parents[1]
N = 25
OBS = "the grid in the mean heading's frame"
#: The swarms whose choices are collected (seeds DEMO_SEED-), those held for validation
#: (v1_fast_decisions' own), and the training sets' sizes (the first swarms of the rest).
SWARMS, VALIDATION = 4380, range(540, 600)
SIZES = (540, 1080, 2160, 4320)
#: DAgger's swarms: the states the largest invariant fit meets itself (seeds DAGGER_SEED-).
DAGGER_SEED, DAGGER_SWARMS = 6_000_000, 1000
#: The group's order: the triangular sheet of an odd number of rows (odd rows shifted half a
#: spacing) keeps its links under one relabelling, its rows in reverse order, and that
#: reverses every cell's orientation, which the plane's mirror restores (the criterion's
#: signed areas need it). Rotations of the lattice's labels change its links.
GROUP = 2


def transform(grid: np.ndarray, g: int) -> np.ndarray:
    """Element ``g`` of the group on (..., 3, rows, cols) grids in the mean heading's frame:
    0 the identity, 1 the robots relabelled by the lattice's rows in reverse order with the
    plane mirrored (y and the headings negated)."""
    if g == 0:
        return grid
    out = np.array(grid[..., ::-1, :], dtype=grid.dtype)
    out[..., 1:, :, :] *= -1
    return out


def transform_state(z: np.ndarray, h: np.ndarray, rows: int, cols: int, g: int):
    """The same element on (B, n) positions (complex) and headings of robots in row-major
    lattice order."""
    if g == 0:
        return z, h
    idx = np.arange(rows * cols).reshape(rows, cols)[::-1].ravel()
    return np.conj(z[:, idx]), -h[:, idx]


def augment(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A minibatch with each observation transformed by a random element of the group."""
    flip = rng.integers(GROUP, size=len(obs)) == 1
    out = obs.copy()
    out[flip] = transform(obs[flip], 1)
    return out


def invariant(predict):
    """The mean of ``predict`` over the group: a function invariant under it."""
    return lambda o: np.mean([predict(transform(o, g)) for g in range(GROUP)], axis=0)


def collect(path: Path, swarms: int, decisions: int, jobs: int) -> dict[str, np.ndarray]:
    if path.is_file():
        with np.load(path) as f:
            return dict(f)
    t0 = time.time()
    seeds = list(range(DEMO_SEED, DEMO_SEED + swarms))
    chunks = [seeds[i:i + 25] for i in range(0, swarms, 25)]
    with ProcessPoolExecutor(jobs) as pool:
        done = list(pool.map(_demos, [(N, c, decisions) for c in chunks]))
    d = {k: np.concatenate([x[k] for x in done]) for k in ("scores", "seed", "z", "h", OBS)}
    d["collect_wall_s"] = np.array(time.time() - t0)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **d)
    return d


def symmetry_check(d: dict, val: np.ndarray, config, controller: Lookahead, ib: int) -> dict:
    """The validation states scored on the rescoring's draws, as they are and transformed by
    the group's other element: how the two scorings' advantages correlate, beside the
    correlation of two scorings of the very same states."""
    seeds = list(range(RESCORE_SEED, RESCORE_SEED + len(val)))
    states = SwarmBatch(config, n_swarms=len(val), track_shape=True)

    def advantages(z, h):
        states.load_states(z.ravel(), h.ravel())
        s = controller.scores(states, np.arange(len(val)), 0, seeds)
        return s - s[:, [ib]]

    z, h = d["z"][val], d["h"][val]
    plain = advantages(z, h)
    zt, ht = transform_state(z, h, config.rows, config.cols, 1)
    # The grid of a transformed state is the transformed grid: the two actions agree.
    states.load_states(zt.ravel(), ht.ravel())
    image = heading_frame(states)
    states.load_states(z.ravel(), h.ravel())
    if not np.allclose(transform(heading_frame(states), 1), image, atol=1e-5):
        raise AssertionError("the grid of a transformed state is not the transformed grid")
    moved = advantages(zt, ht)
    first = d["scores"][val] - d["scores"][val][:, [ib]]
    return {"states": len(val),
            "transformed_vs_plain_same_draws": float(np.corrcoef(plain.ravel(),
                                                                 moved.ravel())[0, 1]),
            "transformed_vs_first_scoring": float(np.corrcoef(first.ravel(),
                                                              moved.ravel())[0, 1]),
            "plain_vs_first_scoring": float(np.corrcoef(first.ravel(), plain.ravel())[0, 1])}


def _fit(args: tuple) -> dict:
    """One fit, judged: a worker's job (one torch thread)."""
    import gymnasium as gym
    import torch as th

    import sb3_flocking  # noqa: F401  (registers the ids)

    th.set_num_threads(1)
    path, size, sym, epochs, steps, decisions, validation, seeds, constant = args
    with np.load(path) as f:
        d = dict(f)
    config, base = env_config(N), best_constant(N)
    _, cands, ib = demo_controller(base)
    train, va = split(d, size, validation)
    adv = d["scores"] - d["scores"][:, [ib]]
    space = gym.make(IDS[N, "collective"]).observation_space
    t0 = time.process_time()
    predict = fit_advantages(d[OBS], adv, train, space, epochs, augment if sym else None)
    fit_s = time.process_time() - t0
    if sym:
        predict = invariant(predict)
    times = play(config, seeds, steps, base, cands, lambda b: predict(heading_frame(b)),
                 decisions)
    name = (f"{len(train):,} states of {size:,} swarms"
            + (", and their mirror images (augmented, invariant)" if sym else ""))
    return row(name, times, constant, size=size, symmetry=sym, train_states=len(train),
               **judged(predict(d[OBS][va]), adv[va], d["scores"][va], ib), fit_cpu_s=fit_s,
               time_to_flock_all=times.tolist())


def load_fit(path: Path, space):
    """The prediction function of a fit saved by :func:`dagger` (the invariant one)."""
    import torch as th

    saved = th.load(path)
    net = advantage_net(space, saved["candidates"])
    net.load_state_dict(saved["state"])
    return invariant(predictor(net, saved["scale"]))


def _own_states(args: tuple) -> dict[str, np.ndarray]:
    """A worker's DAgger data: the saved fit played on ``seeds`` in the first ``decisions``
    decisions, every state it meets there scored by the lookahead (as its demonstrations
    were), with the fit's choice."""
    import gymnasium as gym
    import torch as th

    import sb3_flocking  # noqa: F401  (registers the ids)

    th.set_num_threads(1)
    model, seeds, decisions = args
    predict = load_fit(model, gym.make(IDS[N, "collective"]).observation_space)
    config, base = env_config(N), best_constant(N)
    controller, cands, _ = demo_controller(base)
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    got: dict[str, list] = {"scores": [], "seed": [], "z": [], "h": [], OBS: [], "choice": []}
    for t in range(decisions):
        settled = np.array([c.time is not None for c in batch.clocks])
        active = np.flatnonzero(~settled)
        gains = np.tile(base, (len(seeds), 1))
        if len(active):
            obs = heading_frame(batch)[active]
            choice = predict(obs).argmax(1)
            got["scores"].append(controller.scores(batch, active, t, seeds))
            got[OBS].append(obs)
            got["z"].append(batch.z.reshape(batch.n_swarms, -1)[active])
            got["h"].append(batch.headings.reshape(batch.n_swarms, -1)[active])
            got["seed"].append(np.asarray(seeds)[active])
            got["choice"].append(choice)
            gains[active] = cands[choice]
        batch.step(batch.robot_gains(batch.check_action(gains, gains.shape)), rngs)
    return {k: np.concatenate(v) for k, v in got.items()}


def dagger(d: dict, cache: Path, result: dict, size: int, swarms: int,
           epochs: int, steps: int, decisions: int, validation: range, jobs: int) -> dict:
    """One round of DAgger (Ross, Gordon and Bagnell, 2011) from the invariant fit on
    ``size`` swarms: that fit played on ``swarms`` other swarms (seeds DAGGER_SEED-), the
    states it meets scored by the lookahead, the fit's regret there beside the best
    constant gains', then the fit again on its data and these, judged as every row."""
    import gymnasium as gym
    import torch as th

    import sb3_flocking  # noqa: F401  (registers the ids)

    th.set_num_threads(1)
    model = cache / f"fit_{size}_mirror.pt"
    config, base = env_config(N), best_constant(N)
    _, cands, ib = demo_controller(base)
    adv = d["scores"] - d["scores"][:, [ib]]
    space = gym.make(IDS[N, "collective"]).observation_space
    train, va = split(d, size, validation)
    if not model.is_file():  # the same fit as the row's (the fits are deterministic)
        fit = fit_advantages(d[OBS], adv, train, space, epochs, augment)
        th.save({"state": fit.net.state_dict(), "scale": fit.scale,
                 "candidates": len(cands)}, model)
    seeds = list(range(DAGGER_SEED, DAGGER_SEED + swarms))
    with ProcessPoolExecutor(jobs) as pool:
        done = list(pool.map(_own_states, [(model, seeds[i:i + 25], decisions)
                                           for i in range(0, swarms, 25)]))
    own = {k: np.concatenate([x[k] for x in done]) for k in done[0]}
    open_ = np.ptp(own["scores"], axis=1) > 0
    s = own["scores"][open_]
    obs = np.concatenate([d[OBS], own[OBS]])
    adv_all = np.concatenate([adv, own["scores"] - own["scores"][:, [ib]]])
    train_all = np.concatenate([train, len(d[OBS]) + np.arange(len(own[OBS]))])
    t0 = time.process_time()
    predict = invariant(fit_advantages(obs, adv_all, train_all, space, epochs, augment))
    fit_s = time.process_time() - t0
    times = play(config, held_out(result), steps, base, cands,
                 lambda b: predict(heading_frame(b)), decisions)
    return row(f"the same and {len(own[OBS]):,} states that it meets itself on {swarms:,} "
               "other swarms, scored by the lookahead (one round of DAgger)", times,
               result["best_constant_time_to_flock"], size=size, symmetry=True, dagger=True,
               train_states=len(train_all), own_states=int(open_.sum()),
               regret_own=regret(s, own["choice"][open_]), regret_base_own=regret(s, ib),
               **judged(predict(d[OBS][va]), adv[va], d["scores"][va], ib), fit_cpu_s=fit_s,
               time_to_flock_all=times.tolist())


def gated(d: dict, cache: Path, result: dict, size: int, steps: int, decisions: int,
          validation: range) -> dict:
    """The saved invariant fit on ``size`` swarms, played only where its best candidate's
    predicted advantage over the best constant gains' exceeds a margin, chosen to minimise
    the regret on the validation states (the best constant gains elsewhere)."""
    import gymnasium as gym

    import sb3_flocking  # noqa: F401  (registers the ids)

    config, base = env_config(N), best_constant(N)
    _, cands, ib = demo_controller(base)
    predict = load_fit(cache / f"fit_{size}_mirror.pt",
                       gym.make(IDS[N, "collective"]).observation_space)
    _, va = split(d, size, validation)
    s, pred = d["scores"][va], predict(d[OBS][va])
    margin = pred.max(1) - pred[:, ib]
    best = pred.argmax(1)

    def gated_regret(tau: float) -> float:
        return regret(s, np.where(margin > tau, best, ib))

    taus = np.unique(np.quantile(margin, np.linspace(0, 1, 101)))
    tau = float(min(taus, key=gated_regret))

    def choose(batch: SwarmBatch) -> np.ndarray:
        p = predict(heading_frame(batch))
        gate = p.max(1) - p[:, ib] > tau
        out = np.zeros_like(p)
        out[np.arange(len(p)), np.where(gate, p.argmax(1), ib)] = 1.0
        return out

    times = play(config, held_out(result), steps, base, cands, choose, decisions)
    return row(f"the invariant fit on {size:,} swarms where its best candidate's predicted "
               f"advantage exceeds {tau:.3f} (the margin of least regret on the validation "
               "states; the best constant gains elsewhere)", times,
               result["best_constant_time_to_flock"], size=size, symmetry=True, gate=tau,
               gated_val=float((margin > tau).mean()), explained_variance_val=None,
               regret_val=gated_regret(tau), regret_base_val=regret(s, ib),
               time_to_flock_all=times.tolist())


def held_out(result: dict) -> list[int]:
    """The seeds of the held-out swarms every row is played on."""
    return list(range(EVAL.seed, EVAL.seed + result["swarms"]))


def split(d: dict, size: int, validation: range) -> tuple[np.ndarray, np.ndarray]:
    """The training states (of the first ``size`` swarms not in ``validation``, numbered
    from DEMO_SEED) and the validation states where the choice matters (a flocked swarm's
    candidates all score the same)."""
    k = d["seed"] - DEMO_SEED
    val = (k >= validation.start) & (k < validation.stop)
    order = np.unique(k[~val])
    train = np.flatnonzero(~val & np.isin(k, order[:size]))
    return train, np.flatnonzero(val & (np.ptp(d["scores"], axis=1) > 0))


def table(result: dict) -> str:
    sc = result.get("symmetry_check", {})
    lines = [f"{IDS[N, 'collective']}'s physics deciding every {INTERVAL:g} time units; the "
             "paper's CNN on the grid in the mean heading's frame, fitted to the lookahead's "
             "advantages, its choice played in the first "
             f"{result['decisions']} decisions of {result['swarms']} held-out swarms (seeds "
             "1,000,000-); validation: "
             f"{result['validation_states']:,} states of 60 other swarms; x: mean time over "
             "the best constant gains' on the swarms both flocked, with its 95 % paired "
             "bootstrap interval (and their number).", "",
             "| fitted on | explained variance (validation) | regret (constant's) | flocked "
             "| mean time to flock | x best constant |", "|---|---|---|---|---|---|"]
    for r in sorted(result["rows"], key=lambda r: (r["symmetry"], r.get("dagger", False),
                                                   "gate" in r, r["size"])):
        lo, hi = r["interval"]
        t = "-" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
        x = paired(np.asarray(r["time_to_flock_all"], float),
                   np.asarray(result["best_constant_time_to_flock"], float), interval=True)
        ev = r["explained_variance_val"]
        ev = "-" if ev is None else f"{ev:.3f}"
        lines.append(f"| {r['name']} | {ev} | "
                     f"{r['regret_val']:.3f} ({r['regret_base_val']:.3f}) | {r['flocked']} of "
                     f"{r['swarms']} ({lo:.0%}-{hi:.0%}) | {t} | {x} |")
    for r in result["rows"]:
        if r.get("dagger"):
            lines += ["", f"On the {r['own_states']:,} states where the choice matters that "
                      f"the fit on {r['size']:,} swarms (invariant) meets itself, its choices "
                      f"regret {r['regret_own']:.3f}, the best constant gains "
                      f"{r['regret_base_own']:.3f}."]
    if sc:
        lines += ["", f"Symmetry check on the {sc['states']:,} validation states: advantages "
                  "of the states mirrored against the same states "
                  f"untransformed, on the same noise draws: correlation "
                  f"{sc['transformed_vs_plain_same_draws']:.2f}; against the first scoring: "
                  f"{sc['transformed_vs_first_scoring']:.2f}, where the untransformed states "
                  f"give {sc['plain_vs_first_scoring']:.2f}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int_at_least(1), default=2,
                    help="processes (collection and fits)")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    global SWARMS, VALIDATION, SIZES, DAGGER_SWARMS
    steps, decisions, epochs = round(EPISODE_TIME / INTERVAL), DEMO_DECISIONS, EPOCHS
    out_dir, data, cache = (ROOT / "results" / "v1", ROOT / "docs" / "data",
                            ROOT / "runs" / "v1_distill_scaling")
    if args.quick:
        SWARMS, VALIDATION, SIZES = 50, range(0, 25), (25,)
        DAGGER_SWARMS = 25
        steps, decisions, epochs = 40, 4, 1
        out_dir = data = cache = ROOT / "runs" / "v1_quick"
    out_dir.mkdir(parents=True, exist_ok=True)
    demos = cache / f"distill_scaling_demos_n{N}.npz"
    d = collect(demos, SWARMS, decisions, args.jobs)
    path = out_dir / f"distill_scaling_n{N}.json"
    result = json.loads(path.read_text()) if path.is_file() else {"rows": []}
    config, base = env_config(N), best_constant(N)
    controller, _, ib = demo_controller(base)
    _, va = split(d, SIZES[0], VALIDATION)
    result.update(env=IDS[N, "collective"], decision_interval=INTERVAL, decisions=decisions,
                  swarms=3 if args.quick else HELD_OUT_EPISODES, states=len(d["scores"]),
                  validation_states=len(va), collect_wall_s=float(d["collect_wall_s"]))
    if "best_constant_time_to_flock" not in result:  # every row's reference
        result["best_constant_time_to_flock"] = run_closed_loop(
            config, constant_policy(base), held_out(result), steps).time_to_flock.tolist()
        atomic_write_text(path, json.dumps(result, indent=1) + "\n")
    if "symmetry_check" not in result:
        result["symmetry_check"] = symmetry_check(d, va, config, controller, ib)
        atomic_write_text(path, json.dumps(result, indent=1) + "\n")
    print(table(result), flush=True)
    done = {(r["size"], r["symmetry"]) for r in result["rows"]}
    # The largest fits first, so that the two processes finish near each other.
    jobs = [(demos, size, sym, epochs, steps, decisions, VALIDATION, held_out(result),
             result["best_constant_time_to_flock"])
            for size in reversed(SIZES) for sym in (True, False) if (size, sym) not in done]
    with ProcessPoolExecutor(args.jobs) as pool:
        for r in pool.map(_fit, jobs):
            result["rows"].append(r)
            atomic_write_text(path, json.dumps(result, indent=1) + "\n")
            print(r["name"], r["explained_variance_val"], r["x_best_constant"], flush=True)
    if not any(r.get("dagger") for r in result["rows"]):
        r = dagger(d, cache, result, SIZES[-1], DAGGER_SWARMS, epochs, steps,
                   decisions, VALIDATION, args.jobs)
        result["rows"].append(r)
        atomic_write_text(path, json.dumps(result, indent=1) + "\n")
        print(r["name"], r["regret_own"], r["regret_base_own"], r["x_best_constant"],
              flush=True)
    if not any("gate" in r for r in result["rows"]):
        r = gated(d, cache, result, SIZES[-1], steps, decisions, VALIDATION)
        result["rows"].append(r)
        atomic_write_text(path, json.dumps(result, indent=1) + "\n")
        print(r["name"], r["regret_val"], r["x_best_constant"], flush=True)
    text = table(result)
    atomic_write_text(data / f"v1_distill_scaling_n{N}.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
