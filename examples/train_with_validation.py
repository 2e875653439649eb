"""Train on reward="flocking" and keep the checkpoint that flocks best on validation seeds.

    python examples/train_with_validation.py --out runs/validated --seed 0
    python examples/train_with_validation.py --out runs/validated-quick --quick

The run is ``sb3-flocking train --reward flocking`` (the flocking recipe, docs/training.md)
with SB3's :class:`~stable_baselines3.common.callbacks.EvalCallback` beside it: every
``--eval-every`` transitions the deterministic policy plays ``--val-episodes`` 1000-step
episodes on validation swarms (seeds from 2,000,000: neither training seeds nor the held-out
test seeds from 1,000,000), and the policy with the best mean flocking return so far is saved
as ``OUT/best_model.zip``. The flocking return ranks gains by their time to flock
(docs/environment.md), so its best is the one that flocks most and soonest. Why: the held-out
flocking of these agents peaks early in training and then falls back (docs/results.md).

Since 0.3.0 a run does this itself, on the flocking criterion instead of the return and on
the same validation swarms at every judgement: ``TrainConfig.select_every``
(``sb3-flocking train --select-every``, on by default for ``reward="flocking"``;
:mod:`sb3_flocking.selection`). This script stays as the example of SB3's own callback.

Writes ``OUT/model.zip`` (the last policy), ``OUT/best_model.zip``, ``OUT/evaluations.npz``
(SB3's validation log: steps, returns), ``OUT/episodes.csv`` and ``OUT/config.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecMonitor

from sb3_flocking import AESFlockVecEnv, __version__
from sb3_flocking.callbacks import FlockMetricsCallback
from sb3_flocking.envs import FlockConfig
from sb3_flocking.ddpg import build_model
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.cli.options import int_at_least

#: Validation swarms start here: far from training seeds (0, 1, ...) and from the held-out
#: test seeds of evaluation (1,000,000 on).
VALIDATION_SEED_BASE = 2_000_000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--robots", type=int, default=25)
    ap.add_argument("--mode", choices=("collective", "individual"), default="collective")
    ap.add_argument("--seed", type=int_at_least(0), default=0)
    ap.add_argument("--steps", type=int_at_least(1), default=100_000)
    ap.add_argument("--eval-every", type=int_at_least(1), default=5000,
                    help="transitions between validations")
    ap.add_argument("--val-episodes", type=int_at_least(1), default=10)
    ap.add_argument("--quick", action="store_true", help="a tiny run, for the docs tests")
    args = ap.parse_args()
    episode_steps = 1000
    if args.quick:
        args.steps, args.eval_every, args.val_episodes, episode_steps = 400, 200, 2, 50
    th.set_num_threads(1)
    config = TrainConfig(
        env=FlockConfig(n_robots=args.robots, action_mode=args.mode, reward="flocking"),
        seed=args.seed, total_steps=args.steps, episode_steps=episode_steps,
        learning_starts=min(1000, args.steps // 4), checkpoint_every=0)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "config.json").write_text(json.dumps({
        "train": config.to_dict(), "version": __version__,
        "validation": {"seed_base": VALIDATION_SEED_BASE, "episodes": args.val_episodes,
                       "every": args.eval_every},
    }, indent=2) + "\n")
    model = build_model(config)
    val = AESFlockVecEnv(args.val_episodes, max_episode_steps=episode_steps, **config.env.to_dict())
    val.seed(VALIDATION_SEED_BASE)
    validation = EvalCallback(
        VecMonitor(val), n_eval_episodes=args.val_episodes,
        eval_freq=max(args.eval_every // config.n_envs, 1), deterministic=True,
        best_model_save_path=str(args.out), log_path=str(args.out), verbose=0,
    )
    metrics = FlockMetricsCallback(csv_path=args.out / "episodes.csv")
    model.learn(args.steps, callback=[metrics, validation], progress_bar=False)
    model.save(args.out / "model.zip")
    print(f"best validation return {validation.best_mean_reward:.1f}; "
          f"models in {args.out}/ (best_model.zip, model.zip)")


if __name__ == "__main__":
    main()
