"""Model selection during training: judge the policy on fixed validation swarms, keep the best.

SB3's :class:`~stable_baselines3.common.callbacks.EvalCallback` keeps the model of the best
mean return over episodes of an env that it keeps resetting, so each judgement meets other
swarms. A flocking run is judged by what the package reports instead, on the same swarms
every time: every ``every`` env steps, :class:`SelectBest` runs the deterministic policy on
``episodes`` validation swarms (seeds from :data:`~sb3_flocking.settings.TrainDefaults.select_seed`,
apart from training's small seeds and from ``sb3-flocking evaluate``'s held-out range) and
scores it by its **mean time to flock, a swarm that never flocks counting the whole episode
plus one decision**, the cost by which ``examples/v1_baselines.py`` picks the best constant
gains. The policy of the lowest cost so far is saved to ``best_model.zip`` (small: no replay
buffer); one row per judgement goes to ``selection.csv`` and TensorBoard (``select/``).

Why: a DDPG policy on the v1 task reaches its best within 30,000 to 60,000 steps and may
then drift (docs/training.md, "DDPG on v1"); the judgement keeps the best one without
looking at the held-out swarms.
"""

from __future__ import annotations

import csv
import math
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .envs.episodes import selection_cost
from .runfiles import BEST_MODEL_FILE, SELECTION_FILE
from .settings import TRAIN
from .validation import boolean, integer

#: Where a resumed run keeps a ``best_model.zip`` judged after its checkpoint.
BEST_MODEL_ASIDE_FILE = "best_model.before-resume.zip"
#: Columns of ``selection.csv``.
SELECTION_FIELDS: tuple[str, ...] = ("timesteps", "flocked", "mean_time_to_flock", "cost",
                                     "best_cost")


def read_best_cost(csv_path: Path) -> float:
    """The lowest cost in ``selection.csv`` (a resumed run keeps its best); inf if none."""
    if not csv_path.is_file():
        return math.inf
    with open(csv_path, newline="") as f:
        return min((float(r["cost"]) for r in csv.DictReader(f)), default=math.inf)


class SelectBest(BaseCallback):
    """Judge the policy on fixed validation swarms every ``every`` env steps; keep the best.

    :param every: env steps (all swarms together) between judgements, > 0.
    :param episodes: validation swarms, one episode each, all run at once.
    :param run_dir: where ``best_model.zip`` and ``selection.csv`` go.
    :param seed: the first validation seed.
    :param judge_start: judge the policy before its first step too (a run from step 0
        only): a policy that starts as a clone of a law (:mod:`sb3_flocking.imitation`) may
        be the best of its run.
    :param verbose: SB3's callback verbosity.
    :param log: where a note goes (a resumed run's best model kept aside); None: a warning.
    :raises ValueError: naming the argument, for an ``every`` or ``episodes`` below 1 or a
        negative ``seed``.
    """

    def __init__(self, every: int, episodes: int, run_dir: str | os.PathLike[str],
                 seed: int = TRAIN.select_seed, verbose: int = 0,
                 judge_start: bool = False, log: Callable[[str], None] | None = None) -> None:
        super().__init__(verbose)
        self.log = log
        self.every, self.episodes = integer("every", every, 1), integer("episodes", episodes, 1)
        self.seed = integer("seed", seed, 0)
        self.judge_start = boolean("judge_start", judge_start)
        self.run_dir = Path(run_dir)
        self.csv_path = self.run_dir / SELECTION_FILE
        self.best_path = self.run_dir / BEST_MODEL_FILE
        self.best_cost = math.inf
        self._next = 0

    def _on_training_start(self) -> None:
        from .callbacks import truncate_csv_after

        t = self.num_timesteps
        # A resumed run drops the judgements after its checkpoint, as the episodes' CSV does.
        judged = read_best_cost(self.csv_path)
        truncate_csv_after(self.csv_path, t, SELECTION_FIELDS)
        self.best_cost = read_best_cost(self.csv_path)
        judge_now = self.judge_start and t == 0
        if judge_now and self.best_cost < math.inf:  # a run from step 0 that judged step 0
            if judged == self.best_cost and self.best_path.is_file():
                judge_now = False  # best_model.zip is that judgement's policy: it stands
            else:  # made again, not written twice
                truncate_csv_after(self.csv_path, -1, SELECTION_FIELDS)
                self.best_cost = math.inf
        if judged < self.best_cost and self.best_path.is_file():
            # best_model.zip is a dropped judgement's policy, which no row names any more:
            # kept aside, so that best_model.zip is only ever the best of selection.csv.
            aside = self.best_path.with_name(BEST_MODEL_ASIDE_FILE)
            n = 1
            while aside.exists():  # an earlier resume's kept too
                n += 1
                aside = self.best_path.with_name(BEST_MODEL_ASIDE_FILE.replace(".zip", f"-{n}.zip"))
            os.replace(self.best_path, aside)
            msg = (f"note: {self.best_path} was judged after step {t}, where this run "
                   f"continues; it is now {aside}")
            if self.log is not None:
                self.log(msg)
            else:
                warnings.warn(msg, stacklevel=2)
        self._next = (t // self.every + 1) * self.every
        if judge_now:
            self.judge()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = (self.num_timesteps // self.every + 1) * self.every
            self.judge()
        return True

    def judge(self) -> dict[str, Any]:
        """Run the validation swarms now; save the model if it is the best so far."""
        from .callbacks import tensorboard_writer
        from .evaluation import evaluate_model
        from .runfiles import save_small_model

        ev = evaluate_model(self.model, episodes=self.episodes, seed=self.seed, baseline=False)
        spec = ev.spec.config
        never = (ev.episode_steps + 1) * spec.time_per_step
        times = np.array([e.time_to_flock for e in ev.policy], dtype=np.float64)
        flocked = times >= 0
        row = {
            "timesteps": int(self.num_timesteps),
            "flocked": float(flocked.mean()),
            "mean_time_to_flock": float(times[flocked].mean()) if flocked.any() else math.nan,
            "cost": selection_cost(times, never),
        }
        if row["cost"] < self.best_cost:
            self.best_cost = row["cost"]
            save_small_model(self.model, self.best_path)
        row["best_cost"] = self.best_cost
        self._write(row)
        writer = tensorboard_writer(self.logger)
        for key in ("flocked", "mean_time_to_flock", "cost"):
            # TensorBoard at once, at the judgement's step (SB3's logger would hold it until
            # its next dump at an episode's end, which may never come); its other outputs
            # (progress.csv, stdout) as SB3 writes them.
            if writer is not None:
                writer.add_scalar(f"select/{key}", row[key], row["timesteps"])
            self.logger.record(f"select/{key}", row[key], exclude="tensorboard")
        if writer is not None:
            writer.flush()
        if self.verbose:
            print(f"select at {row['timesteps']}: flocked {row['flocked']:.0%}, "
                  f"cost {row['cost']:.1f} (best {self.best_cost:.1f})")
        return row

    def _write(self, row: dict[str, Any]) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        new = not self.csv_path.is_file() or self.csv_path.stat().st_size == 0
        with open(self.csv_path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(SELECTION_FIELDS))
            if new:
                w.writeheader()
            w.writerow(row)
