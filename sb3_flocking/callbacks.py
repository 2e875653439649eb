"""Per-episode flocking metrics during training: the data of the paper's Figure 3 (a)-(c).

:class:`FlockMetricsCallback` follows every training env and, when one of its episodes ends,
writes one row: the return (every reward term that trained the agent, the action-mean term
included), the episode means of global force, alignment, polarisation and strain, their final
values, the time to flock, and a Q-value estimate. The same row goes to TensorBoard (tags
``episode/<name>``, x-axis: episode number, as in Figure 3) and to a CSV file.
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import CSVOutputFormat, TensorBoardOutputFormat

from .atomic import atomic_write_text
from .envs.episodes import as_time
from .validation import boolean, integer

#: Step metrics of ``info`` that are averaged over the episode (and reported at its end).
STEP_METRICS: tuple[str, ...] = ("global_force", "alignment", "polarisation", "mean_strain")

#: Columns of the CSV file, in order. ``time_to_flock`` is -1 when the swarm did not flock
#: (as in the env's ``info``); ``flocked`` is 1 when it did; ``q_value`` is the mean over the
#: episode's visited states s of critic(s, actor(s)).
CSV_FIELDS: tuple[str, ...] = (
    "episode",
    "timesteps",
    "env_index",
    "length",
    "return",
    "action_reward",
    *(f"mean_{m}" for m in STEP_METRICS),
    *(f"final_{m}" for m in STEP_METRICS),
    "time_to_flock",
    "flocked",
    "q_value",
)
#: The columns that also go to TensorBoard, as ``episode/<column>``.
SCALAR_FIELDS: tuple[str, ...] = CSV_FIELDS[3:]
#: Columns renamed since 0.2, ``{former name: name}``: the episode mean of the step metric
#: ``mean_strain`` is ``mean_mean_strain``, as every other step metric's is ``mean_<metric>``.
#: A resumed run appends to its file under the file's header; the columns keep their places.
OLD_CSV_FIELDS: dict[str, str] = {"mean_strain": "mean_mean_strain"}


@dataclass
class _Episode:
    length: int = 0
    ret: float = 0.0
    action_reward: float = 0.0
    sums: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STEP_METRICS, 0.0))
    last: dict[str, Any] = field(default_factory=dict)
    observations: list[np.ndarray] = field(default_factory=list)


def count_csv_rows(path: str | os.PathLike[str]) -> int:
    """Number of data rows of a metrics CSV (0 if it does not exist)."""
    path = Path(path)
    if not path.is_file():
        return 0
    with open(path, newline="") as f:
        return max(sum(1 for _ in csv.reader(f)) - 1, 0)


def read_episodes_csv(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The rows of an ``episodes.csv``, by :data:`CSV_FIELDS`' names: the columns of files
    written before 0.3 are renamed (:data:`OLD_CSV_FIELDS`)."""
    with open(path, newline="") as f:
        return [{OLD_CSV_FIELDS.get(k, k): v for k, v in row.items()} for row in csv.DictReader(f)]


def _timesteps(row: dict[str, Any], column: str = "timesteps") -> int | None:
    """A row's ``column`` (its timesteps); None for a row that a hard kill cut off while it
    was written (short of the header's columns, or with more: a torn rewrite)."""
    if None in row or None in row.values():
        return None
    try:
        return int(float(row[column]))
    except (KeyError, TypeError, ValueError):
        return None


def last_csv_timesteps(path: str | os.PathLike[str]) -> int:
    """The ``timesteps`` of the last whole row of an episode log; 0 without one."""
    path = Path(path)
    if not path.is_file():
        return 0
    with open(path, newline="") as f:
        steps = [t for t in map(_timesteps, csv.DictReader(f)) if t is not None]
    return max(steps, default=0)


def truncate_csv_after(path: str | os.PathLike[str], timesteps: int,
                       fieldnames: tuple[str, ...] | None = None) -> int:
    """Drop the rows of episodes that ended after ``timesteps`` (for a resumed run).

    :param fieldnames: the file's columns (a ``timesteps`` one among them; default: the
        file's own header, so that a file of an earlier version keeps its column names).

    :return: the number of rows kept.
    """
    header, kept, total = _rows_until(path, timesteps, "timesteps")
    if len(kept) != total:
        _rewrite_csv(path, fieldnames or header or CSV_FIELDS, kept)
    return len(kept)


def _rows_until(path: str | os.PathLike[str], timesteps: int, column: str
                ) -> tuple[tuple[str, ...], list[dict[str, str]], int]:
    """A CSV log's header, its whole rows whose ``column`` is at most ``timesteps``, and its
    number of rows (no file: none)."""
    if not Path(path).is_file():
        return (), [], 0
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        header = tuple(reader.fieldnames or ())
    kept = [r for r in rows if (t := _timesteps(r, column)) is not None and t <= timesteps]
    return header, kept, len(rows)


def _rewrite_csv(path: str | os.PathLike[str], header: tuple[str, ...],
                 rows: list[dict[str, str]], lineterminator: str = "\r\n") -> None:
    """Write a CSV log anew: the rows a user made stay the old file until the new one is whole."""
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=list(header), lineterminator=lineterminator)
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, text.getvalue())


def tensorboard_writer(logger: Any) -> Any:
    """The TensorBoard ``SummaryWriter`` of an SB3 logger, None without one: scalars written
    to it appear at once, at their own step (what a callback records in the logger waits
    for SB3's next dump, at an episode's end, and is lost if none comes)."""
    return next((f.writer for f in logger.output_formats
                 if isinstance(f, TensorBoardOutputFormat)), None)


#: The column of SB3's ``progress.csv`` that gives a row's step.
PROGRESS_STEPS = "time/total_timesteps"


class ContinuedCSVOutputFormat(CSVOutputFormat):
    """SB3's ``progress.csv``, continued by a resumed run: its rows up to ``timesteps`` (the
    checkpoint's step; later ones are from after it, of a run killed without a checkpoint)
    are kept and the new rows follow them. SB3's own format opens the file anew and loses
    them. Columns that appear later are added as SB3 adds them, in sorted order.

    :param filename: the ``progress.csv`` to continue (or start, if it has no row to keep).
    :param timesteps: the step the run continues from.
    """

    def __init__(self, filename: str, timesteps: int) -> None:
        header, kept, _ = _rows_until(filename, timesteps, PROGRESS_STEPS)
        if not kept:
            super().__init__(filename)
            self.keys = _SortedNewKeys(self.keys)
            return
        _rewrite_csv(filename, header, kept, lineterminator="\n")  # SB3's line ends
        self.file = open(filename, "r+")  # SB3's attributes, as its __init__ sets them
        self.file.seek(0, os.SEEK_END)
        self.keys = _SortedNewKeys(header)
        self.separator = ","
        self.quotechar = '"'


class _SortedNewKeys(list):  # type: ignore[type-arg]
    """``progress.csv``'s columns. SB3 adds a row's new ones as ``keys.extend(row.keys() -
    keys)``: a set, whose order follows Python's string hashing, so that two runs of one
    seed wrote their columns in other orders (``PYTHONHASHSEED``). They go in sorted."""

    def extend(self, keys: Any) -> None:
        super().extend(sorted(keys))


class FlockMetricsCallback(BaseCallback):
    """Logs one row of flocking metrics per finished training episode.

    Works with one env or a VecEnv of flocking envs (Monitor or VecMonitor outside
    :class:`~sb3_flocking.ActionMeanReward`, as :func:`~sb3_flocking.paper_ddpg` builds it, so
    that the reward it sums is the one the agent trained on). Rows go to TensorBoard if the
    model's logger has a TensorBoard output (``tensorboard_log=...``), to ``csv_path`` if
    given, and to :attr:`episodes` (a list of dicts) always.

    The Q-value estimate is the mean of ``critic(s, actor(s))`` over the states s in which the
    episode's actions were taken, computed in one batch at the episode's end (the first critic
    for TD3 and SAC; SAC's actor in deterministic mode). It is NaN for a model without a
    continuous critic.

    :param csv_path: CSV file for the rows (appended to if it exists; see :data:`CSV_FIELDS`).
    :param q_value: compute the Q-value estimate (keeps the episode's observations in memory).
    :param start_episode: number of the first episode minus one (to continue a resumed run).
    :param verbose: 1 prints one line per episode.
    """

    def __init__(
        self,
        csv_path: str | os.PathLike[str] | None = None,
        q_value: bool = True,
        start_episode: int = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.csv_path = Path(csv_path) if csv_path is not None else None
        self.q_value = boolean("q_value", q_value)
        self.episode_count = integer("start_episode", start_episode, 0)
        #: Every row logged by this callback, as a dict keyed by :data:`CSV_FIELDS`.
        self.episodes: list[dict[str, float | int]] = []
        self._running: list[_Episode] = []
        self._writer: Any = None
        self._csv_file: Any = None
        self._csv: csv.DictWriter | None = None

    # ---------------------------------------------------------------- SB3 hooks

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        # learn() resets the env unless told to go on (reset_num_timesteps=False, as a resumed
        # run does, which hands its episodes in progress over): a half episode is over then.
        if len(self._running) != n or self.locals.get("reset_num_timesteps", False):
            self._running = [_Episode() for _ in range(n)]
        self._writer = tensorboard_writer(self.logger)
        if self.csv_path is not None and self._csv is None:
            self.csv_path.parent.mkdir(parents=True, exist_ok=True)
            new = not self.csv_path.is_file() or self.csv_path.stat().st_size == 0
            self._csv_file = open(self.csv_path, "a", newline="")
            self._csv = csv.DictWriter(self._csv_file, fieldnames=list(CSV_FIELDS))
            if new:
                self._csv.writeheader()
                self._csv_file.flush()

    def _on_step(self) -> bool:
        rewards = self.locals["rewards"]
        dones = self.locals["dones"]
        infos = self.locals["infos"]
        last_obs = self.model._last_obs if self.q_value else None
        for i, ep in enumerate(self._running):
            info = infos[i]
            ep.length += 1
            ep.ret += float(rewards[i])
            ep.action_reward += float(info.get("action_reward", 0.0))
            for m in STEP_METRICS:
                ep.sums[m] += float(info.get(m, math.nan))
            ep.last = info
            if last_obs is not None:
                ep.observations.append(np.array(last_obs[i], copy=True))
            if dones[i]:
                self._finish(i, ep)
                self._running[i] = _Episode()
        return True

    def _on_rollout_end(self) -> None:
        # SB3 logs train/learning_rate, the one rate it knows; an actor with its own
        # (FlockPolicy's actor_learning_rate) keeps it through a step pre-hook: say so beside it.
        actor_rate = getattr(self.model.policy, "actor_learning_rate", None)
        if actor_rate is not None:
            self.logger.record("train/actor_learning_rate", actor_rate)

    def _on_training_end(self) -> None:
        if self._writer is not None:
            self._writer.flush()
        if self._csv_file is not None:
            self._csv_file.close()
            self._csv_file, self._csv = None, None

    # ---------------------------------------------------------------- rows

    def _finish(self, env_index: int, ep: _Episode) -> None:
        self.episode_count += 1
        # As the env reports it: an int where whole, else a float (dt = 0.5: t = 488.5).
        ttf = as_time(ep.last.get("time_to_flock", -1))
        row: dict[str, float | int] = {
            "episode": self.episode_count,
            "timesteps": int(self.num_timesteps),
            "env_index": env_index,
            "length": ep.length,
            "return": ep.ret,
            "action_reward": ep.action_reward,
        }
        for m in STEP_METRICS:
            row[f"mean_{m}"] = ep.sums[m] / ep.length
        for m in STEP_METRICS:
            row[f"final_{m}"] = float(ep.last.get(m, math.nan))
        row["time_to_flock"] = ttf
        row["flocked"] = int(ttf >= 0)
        row["q_value"] = self._q_estimate(ep.observations) if self.q_value else math.nan
        self.episodes.append(row)
        if self._writer is not None:
            for name in SCALAR_FIELDS:
                self._writer.add_scalar(f"episode/{name}", row[name], self.episode_count)
            self._writer.flush()
        if self._csv is not None:
            self._csv.writerow(row)
            self._csv_file.flush()
        if self.verbose >= 1:
            print(
                f"episode {self.episode_count} (t={self.num_timesteps}): return {ep.ret:.2f}, "
                f"mean F_g {row['mean_global_force']:.4f}, Q {row['q_value']:.3f}, "
                f"time to flock {ttf if ttf >= 0 else 'never'}"
            )

    def _q_estimate(self, observations: list[np.ndarray]) -> float:
        policy = self.model.policy
        actor, critic = getattr(policy, "actor", None), getattr(policy, "critic", None)
        if not observations or actor is None or not hasattr(critic, "q1_forward"):
            return math.nan
        return q_value_estimate(self.model, np.stack(observations))


def q_value_estimate(model: Any, observations: np.ndarray, batch: int = 1024) -> float:
    """Mean of ``critic(s, actor(s))`` over a batch of observations (no noise, no grad)."""
    from stable_baselines3.sac.policies import SACPolicy

    policy = model.policy
    was_training = policy.training
    policy.set_training_mode(False)
    total, count = 0.0, 0
    try:
        with th.no_grad():
            for start in range(0, len(observations), batch):
                obs = th.as_tensor(observations[start:start + batch], device=model.device)
                if isinstance(policy, SACPolicy):
                    actions = policy.actor(obs, deterministic=True)
                else:
                    actions = policy.actor(obs)
                q = policy.critic.q1_forward(obs, actions)
                total += float(q.sum())
                count += len(obs)
    finally:
        policy.set_training_mode(was_training)
    return total / count
