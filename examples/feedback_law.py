"""A closed-loop feedback law of the swarm's order, learned by CMA-ES, on held-out seeds.

    python examples/feedback_law.py                 # N=25 and N=100: search, then evaluate
    python examples/feedback_law.py --robots 25     # one size
    python examples/feedback_law.py --quick         # a tiny version (a temporary folder
                                                    # removed at the end, unless --out)

The law (:class:`sb3_flocking.feedback.FeedbackLaw`) sets the shared gains from the swarm's
polarisation, strain and alignment after each step. It is searched on training seeds
0, 1, ... (:func:`~sb3_flocking.feedback.search_feedback_law`, each candidate scored by its
mean time to flock over them) with a budget of about 100 of DDPG's runs in episodes (the
budget of the table's "CMA-ES, 100x" row at N=25), then evaluated on the 20 held-out seeds
of every other row of ``results/flocking/table.md`` (1,000,000 to 1,000,019, 1000-step
episodes). In the individual mode every robot gets the law's gains: the same episodes.
Output: ``results/flocking/feedback_n<N>.json`` (the law, its search and its held-out
episodes), read by ``examples/flocking_results.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.episodes import json_safe, summarise
from sb3_flocking.settings import EVAL
from sb3_flocking.feedback import FeedbackLaw, search_feedback_law

from _quick import run_quick  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "flocking"
#: (training seeds, generations) of each size: 20 x 12 x 42 = 10,080 episodes, about 100 of
#: DDPG's 100,000-step runs.
SEARCH = {25: (20, 42), 100: (20, 42)}
POPSIZE = 12


def evaluate(law: FeedbackLaw, n: int, seeds: list[int], steps: int) -> dict:
    """The law's held-out episodes (the batched rollout is the env's episode:
    tests/test_feedback.py). In the individual mode every robot gets the law's gains, which
    are the very episodes of the collective mode, so they are run once."""
    config = FlockConfig(n_robots=n, reward="flocking")
    episodes = law.rollout(config, seeds, steps).episodes()
    return {"summary": json_safe(summarise(episodes)),
            "episodes": [e.to_dict() for e in episodes]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", choices=sorted(SEARCH), default=list(SEARCH),
                    help="swarm sizes, each with its search budget (default: both)")
    ap.add_argument("--out", type=Path, default=None,
                    help=f"results folder (default: {RESULTS.relative_to(ROOT)}; with --quick a "
                         "temporary folder, removed at the end)")
    ap.add_argument("--quick", action="store_true", help="2 seeds, 2 generations, 60 steps")
    args = ap.parse_args(argv)
    if args.quick:  # a smoke test leaves nothing, and never overwrites the committed files
        return run_quick(ap, args.out, "--out", "feedback-law-quick-", lambda d: run(args, d))
    return run(args, RESULTS if args.out is None else args.out)


def run(args: argparse.Namespace, out: Path) -> int:
    """Search and evaluate a law for every ``--robots``, writing into ``out``."""
    steps, n_eval = (60, 2) if args.quick else (1000, 20)
    out.mkdir(parents=True, exist_ok=True)
    held_out = list(range(EVAL.seed, EVAL.seed + n_eval))
    for n in args.robots:
        n_seeds, generations = (2, 2) if args.quick else SEARCH[n]
        config = FlockConfig(n_robots=n, reward="flocking")
        t0 = time.process_time()
        search = search_feedback_law(
            config, list(range(n_seeds)), generations=generations, popsize=POPSIZE,
            episode_steps=steps, log=lambda msg: print(f"N={n} {msg}", file=sys.stderr, flush=True))
        cpu = time.process_time() - t0
        result = {
            "law": search.law.to_dict(),
            "search": {"training_seeds": n_seeds, "generations": generations,
                       "popsize": POPSIZE, "episodes": search.episodes,
                       "env_steps": search.episodes * steps, "cpu_seconds": round(cpu, 1),
                       "best_cost": search.best[1], "costs": list(search.costs)},
            "held_out": {"seeds": held_out, "episode_steps": steps,
                         **evaluate(search.law, n, held_out, steps)},
        }
        path = out / f"feedback_n{n}.json"
        path.write_text(json.dumps(result, indent=2) + "\n")
        s = result["held_out"]["summary"]
        ttf = s["time_to_flock"]["mean"]
        print(f"N={n}: held-out flocked {s['flocked']['mean']:.0%}, time to flock "
              f"{'never' if ttf is None else f'{ttf:.0f}'} ({search.episodes:,} search episodes, "
              f"{cpu:.0f} CPU-s) -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
