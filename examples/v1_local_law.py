"""A local feedback law for the individual mode: gains per robot from its alignment, by CMA-ES.

    .venv/bin/python examples/v1_local_law.py           # about 9 CPU-minutes
    .venv/bin/python examples/v1_local_law.py --quick   # seconds, in runs/

:class:`~sb3_flocking.local_feedback.LocalFeedbackLaw` gives robot i the gains
``high * sigmoid(W f_i)`` of its alignment with the swarm and with its linked neighbours (15
numbers in W). :func:`~sb3_flocking.local_feedback.search_local_law` searches W by CMA-ES
(``GENERATIONS`` generations of ``POPSIZE``, step size 1) from the best constant gains of
``examples/v1_baselines.py``, on ``TRAIN_SWARMS`` swarms of AESFlockIndividual-v1 (seeds
``TRAIN_SEED``-, apart from every other set), each candidate scored as the collective
feedback law is (the mean time to flock, a swarm that does not flock counting 1.5 episodes).
The law found is judged, unchanged, on the agents' 100 held-out swarms at N = 25 and at
N = 100 (it was never searched there), beside the best constant gains on the same swarms and
the lookahead (results/v1/lookahead_n<N>.json).

Writes results/v1/local_law.json (the law, the search, every swarm's time),
docs/data/v1_local_law.md and docs/figures/v1_local_law_n25.png: frames of the held-out
swarm whose time the law cuts by the median amount, under both, with the polarisation.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.envs.actions import COLLECTIVE, INDIVIDUAL
from sb3_flocking.envs.batch_rollout import run_constant_gains, seeded_batch
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from sb3_flocking.envs.rendering import FrameRenderer
from sb3_flocking.local_feedback import LocalFeedbackLaw, search_local_law
from v1_agents import HELD_OUT_EPISODES, HELD_OUT_SEED, IDS  # examples/ is on sys.path
from v1_agents_table import paired
from v1_baselines import best_constant
from v1_lookahead import FRAME_SIZE, STRIP_EVERY, STRIP_FRAMES, _figure

ROOT = Path(__file__).resolve().parents[1]
TRAIN_SEED, TRAIN_SWARMS = 7_000_000, 50
GENERATIONS, POPSIZE = 40, 12


def config_of(n: int, mode: str) -> FlockConfig:
    return replace(FlockConfig(**ENV_KWARGS[IDS[n, "individual"]]), action_mode=mode)


def watch(config: FlockConfig, act, seeds: list[int], steps: int, shown: int
          ) -> tuple[list, np.ndarray, list]:
    """The episodes of ``act(batch) -> actions`` on ``seeds``: times to flock, the
    polarisation after every decision (steps, B), frames of swarm ``shown``."""
    B, n = len(seeds), config.n_robots
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    renderer = FrameRenderer(FRAME_SIZE, config)
    phi, frames = np.zeros((steps, B)), []
    for t in range(steps):
        if t % STRIP_EVERY == 0 and len(frames) < STRIP_FRAMES:
            sl = slice(shown * n, (shown + 1) * n)
            frames.append(renderer.draw(batch.positions[sl], batch.headings[sl],
                                        batch.swarm_links(shown)[0], batch.caption(shown)))
        a = act(batch)
        phi[t] = batch.step(batch.robot_gains(batch.check_action(a, a.shape)),
                            rngs).polarisation
    return [batch.time_to_flock(b) for b in range(B)], phi, frames


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    generations, popsize, swarms, held = GENERATIONS, POPSIZE, TRAIN_SWARMS, HELD_OUT_EPISODES
    out, data, figures = ROOT / "results" / "v1", ROOT / "docs" / "data", ROOT / "docs" / "figures"
    steps = {n: EPISODE_STEPS[IDS[n, "individual"]] for n in (25, 100)}
    if args.quick:
        generations, popsize, swarms, held = 1, 2, 2, 3
        steps = {25: 20, 100: 20}
        out = data = figures = ROOT / "runs" / "v1_quick"
        out.mkdir(parents=True, exist_ok=True)
    t0 = time.process_time()
    base25 = best_constant(25)
    search = search_local_law(
        config_of(25, INDIVIDUAL.name), range(TRAIN_SEED, TRAIN_SEED + swarms),
        LocalFeedbackLaw.constant(base25), generations, popsize, seed=0,
        episode_steps=steps[25], log=lambda line: print(line, file=sys.stderr, flush=True))
    law = search.law
    search_cpu = time.process_time() - t0
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + held))
    result = {"law": law.to_dict(), "start": LocalFeedbackLaw.constant(base25).to_dict(),
              "search": {"train_seeds": [TRAIN_SEED, TRAIN_SEED + swarms - 1],
                         "generations": generations, "popsize": popsize,
                         "costs": list(search.costs), "episodes": search.episodes,
                         "cpu_s": round(search_cpu, 1)}, "seeds": seeds}
    lines = ["The local feedback law searched at N = 25, judged unchanged on the 100 held-out "
             "swarms (seeds 1,000,000-) of each size in v1's registered episodes, flocked by "
             "v1's criterion; x: mean time over the best constant gains' on the swarms both "
             "flocked (their number).", "",
             "| N | policy | flocked | mean time to flock | x best constant |",
             "|---|---|---|---|---|"]
    for n in (25, 100):
        base = best_constant(n)
        t_base = run_constant_gains(config_of(n, COLLECTIVE.name), base[None], seeds,
                                    steps[n]).time_to_flock[0].astype(float)
        t_law = law.rollout(config_of(n, INDIVIDUAL.name), seeds, steps[n]).time_to_flock
        t_law = t_law.astype(float)
        rows = [(f"best constant gains {tuple(round(float(g), 3) for g in base)}", t_base),
                ("local feedback law (15 numbers, searched at N = 25)", t_law)]
        look = ROOT / "results" / "v1" / f"lookahead_n{n}.json"
        if look.is_file() and json.loads(look.read_text())["seeds"] == seeds:
            rows.append(("lookahead (simulates the swarm)",
                         np.array(json.loads(look.read_text())["time_to_flock"], float)))
        for name, t in rows:
            ok = t >= 0
            mean = f"{t[ok].mean():.0f}" if ok.any() else "-"
            lines.append(f"| {n} | {name} | {ok.sum()} of {len(t)} | {mean} | "
                         f"{paired(t, t_base)} |")
        result[f"n{n}"] = {"best_constant": t_base.tolist(), "local_law": t_law.tolist()}
        if n == 25:
            both = np.flatnonzero((t_law >= 0) & (t_base >= 0))
            cut = t_base[both] - t_law[both]
            shown = int(both[np.argsort(cut, kind="stable")[len(both) // 2]]) if len(both) else 0
            cfg = config_of(n, INDIVIDUAL.name)
            strips, curves = {}, {}
            for name, act, times in (
                    ("best constant gains",
                     lambda b: np.tile(base, (b.n_swarms, cfg.n_robots)), t_base),
                    ("local feedback law", law.act_batch, t_law)):
                got, curves[name], strips[name] = watch(cfg, act, seeds, steps[n], shown)
                if name == "local feedback law" and [float(x) for x in got] != list(times):
                    raise RuntimeError("the law's frames are not the episodes of its rollout")
            _figure(cfg, seeds, shown, strips, curves, figures / "v1_local_law_n25.png")
            result["shown"] = seeds[shown]
    result["cpu_s"] = round(time.process_time() - t0, 1)
    (out / "local_law.json").write_text(json.dumps(result) + "\n")
    table = "\n".join(lines) + "\n"
    (data / "v1_local_law.md").write_text(table)
    print(table)
    print(f"{result['cpu_s']:.0f} CPU-s; wrote {out / 'local_law.json'} and "
          f"{data / 'v1_local_law.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
