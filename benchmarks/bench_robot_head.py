"""The cost of the individual mode's shared robot head: DDPG gradient steps with and without it.

For N in {25, 100} on the v1 individual ids it builds :func:`paper_ddpg` twice, with the
recipe's ``robot_head`` (:class:`~sb3_flocking.policies.RobotHeadActor`) and with
``robot_head=0`` (the paper's Linear layer to the 3N gains), both without imitation, fills
the replay buffer with
``--learning-starts`` random steps (not timed), then times ``--gradient-steps`` gradient steps
(critic and actor, batch 32) of each, alternating the two in rounds so that both see the same
machine. Prints a markdown table with each head's time per gradient step and its ratio to the
paper's head measured in the same run.

    .venv/bin/python benchmarks/bench_robot_head.py              # 300 gradient steps per case
    .venv/bin/python benchmarks/bench_robot_head.py --quick      # a smoke run (seconds)
"""

from __future__ import annotations

import argparse
import platform
import time

import torch as th

from sb3_flocking import paper_ddpg
from sb3_flocking.recipes import FLOCKING_RECIPE
from sb3_flocking.cli.options import int_at_least

CASES = (("AESFlockIndividual-v1", 25), ("AESFlock100Individual-v1", 100))


def time_heads(env_id: str, heads: tuple[int, ...], gradient_steps: int, learning_starts: int,
               rounds: int, seed: int) -> dict[int, float]:
    """Seconds per gradient step of each head, the best of ``rounds`` alternating rounds."""
    models = {}
    for head in heads:
        # the actors alone: no imitation term, whose cost is the same for both heads
        model = paper_ddpg(env_id, seed=seed, robot_head=head, learning_starts=learning_starts,
                           buffer_size=max(1000, 4 * learning_starts), imitation=False)
        model.learn(learning_starts)  # random actions fill the buffer; no gradient step yet
        models[head] = model
    best = {head: float("inf") for head in heads}
    per_round = max(1, gradient_steps // rounds)
    for _ in range(rounds):
        for head, model in models.items():
            t = time.perf_counter()
            model.train(gradient_steps=per_round, batch_size=model.batch_size)
            best[head] = min(best[head], (time.perf_counter() - t) / per_round)
    return best


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gradient-steps", type=int_at_least(1), default=300,
                   help="timed gradient steps per head")
    p.add_argument("--rounds", type=int_at_least(1), default=3,
                   help="alternating rounds (the best is kept)")
    p.add_argument("--learning-starts", type=int_at_least(0), default=400)
    p.add_argument("--seed", type=int_at_least(0), default=0)
    p.add_argument("--quick", action="store_true", help="a smoke run: 6 gradient steps, 40 warm-up")
    args = p.parse_args(argv)
    if args.quick:
        args.gradient_steps, args.rounds, args.learning_starts = 6, 2, 40
    th.set_num_threads(1)
    heads = (0, FLOCKING_RECIPE.robot_head)
    print(f"DDPG gradient steps (batch 32, critic and actor), torch {th.__version__} on 1 CPU "
          f"thread, {platform.processor() or platform.machine()}, the best of {args.rounds} "
          f"rounds of {max(1, args.gradient_steps // args.rounds)} steps\n")
    print("| case | actor | ms per gradient step | ratio to the paper's head |")
    print("|---|---|---|---|")
    for env_id, n in CASES:
        t = time_heads(env_id, heads, args.gradient_steps, args.learning_starts, args.rounds,
                       args.seed)
        for head in heads:
            name = "the paper's: Linear to 3N" if head == 0 else f"shared robot head ({head})"
            print(f"| N={n} individual | {name} | {1e3 * t[head]:.2f} | {t[head] / t[0]:.2f}x |")


if __name__ == "__main__":
    main()
