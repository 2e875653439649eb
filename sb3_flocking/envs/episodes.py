"""One record of an episode and one summary of many: the result schema of every episode runner.

``sb3-flocking evaluate`` (:func:`sb3_flocking.evaluation.run_episodes`), the batched
constant-gain core (:meth:`~sb3_flocking.envs.batch_rollout.RolloutResult.episodes`), the
sweep's score, the benchmarks and the examples all report :class:`EpisodeResult` records and
summarise them with :func:`summarise`, so that "time to flock" or "flocked fraction" means one
thing everywhere. numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..validation import integer

#: Summary metrics, in table order: (key, label).
METRICS: tuple[tuple[str, str], ...] = (
    ("return", "return"),
    ("final_global_force", "final global force"),
    ("final_alignment", "final alignment"),
    ("final_polarisation", "final polarisation"),
    ("time_to_flock", "time to flock, time units (flocked episodes)"),
    ("flocked", "flocked fraction"),
    ("time_to_flock_shape", "time to flock, shape criterion, time units (flocked episodes)"),
    ("flocked_shape", "flocked fraction, shape criterion (a real flock)"),
)


@dataclass(frozen=True)
class EpisodeResult:
    """One episode.

    :param seed: the env seed.
    :param episode_return: sum of rewards (with eq. 6's action term where the runner adds it).
    :param length: steps (shorter than the limit only if the swarm diverged); None where the
        source did not record it.
    :param final_global_force: F_g after the last step.
    :param final_alignment: psi after the last step.
    :param final_polarisation: phi after the last step.
    :param time_to_flock: the time to flock by the env's criterion, in time units (the
        start of the first run of ``flock_hold`` flocked time; at dt = 1 the step), -1 for
        never.
    :param time_to_flock_shape: the same by the shape criterion (v1's: a flock that keeps
        its shape; the same as ``time_to_flock`` on v1), -1 for never; None where the
        source did not record it (files written before 0.3).
    """

    seed: int
    episode_return: float
    length: int | None
    final_global_force: float
    final_alignment: float
    final_polarisation: float
    time_to_flock: float
    time_to_flock_shape: float | None = None

    @property
    def flocked(self) -> bool:
        return self.time_to_flock >= 0

    @property
    def flocked_shape(self) -> bool | None:
        """Flocked by the shape criterion; None where it was not recorded."""
        return None if self.time_to_flock_shape is None else self.time_to_flock_shape >= 0

    def to_dict(self) -> dict[str, Any]:
        """The episode as ``evaluation.json`` lists it: ``return`` for the return, the flocked
        flag, and ``time_to_flock`` None for "never" (as in the summaries; -1 is the env's);
        the shape criterion's ``time_to_flock_shape`` and ``flocked_shape`` where recorded
        (not in files of 0.2, which so read back as they were)."""
        return {
            "seed": self.seed,
            "length": self.length,
            "final_global_force": self.final_global_force,
            "final_alignment": self.final_alignment,
            "final_polarisation": self.final_polarisation,
            "time_to_flock": self.time_to_flock if self.flocked else None,
            "return": self.episode_return,
            "flocked": self.flocked,
        } | ({} if self.flocked_shape is None else {
            "time_to_flock_shape": self.time_to_flock_shape if self.flocked_shape else None,
            "flocked_shape": self.flocked_shape,
        })

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EpisodeResult:
        """The inverse of :meth:`to_dict` (its ``flocked`` follows from ``time_to_flock``).

        :raises ValueError: if ``d`` lacks a key of :meth:`to_dict`, or its ``flocked``
            contradicts its ``time_to_flock``.
        """
        missing = [k for k in _DICT_KEYS if k not in d]
        if missing:
            raise ValueError(
                f"an episode needs the keys {list(_DICT_KEYS)}, this one lacks {missing}"
            )
        ttf = d["time_to_flock"]
        episode = cls(
            seed=int(d["seed"]),
            episode_return=_float(d["return"]),
            length=None if d["length"] is None else int(d["length"]),
            final_global_force=_float(d["final_global_force"]),
            final_alignment=_float(d["final_alignment"]),
            final_polarisation=_float(d["final_polarisation"]),
            time_to_flock=-1 if ttf is None else as_time(ttf),
            time_to_flock_shape=(None if "flocked_shape" not in d or d["flocked_shape"] is None
                                 else -1 if d.get("time_to_flock_shape") is None
                                 else as_time(d["time_to_flock_shape"])),
        )
        if "flocked" in d and bool(d["flocked"]) != episode.flocked:
            raise ValueError(
                f"an episode with time_to_flock={ttf!r} cannot have flocked={d['flocked']!r}"
            )
        return episode


@dataclass(frozen=True)
class BatchEpisodes:
    """What :func:`run_batch` kept of each of ``B`` episodes.

    :param returns: (B,) float64 sums of the rewards of each episode's steps.
    :param length: (B,) int64 steps each episode ran (its length, as :class:`EpisodeResult`'s).
    :param last: each value of the steps, ``{name: (B,) array}``, as after the episode's
        last step.
    """

    returns: np.ndarray
    length: np.ndarray
    last: dict[str, np.ndarray]


#: One step of every episode of a batch: ``step(t, running)`` steps the batch for the t-th time
#: (0-based; ``running``: the episodes not yet over, read-only) and gives each episode's
#: reward, whether the episode ended there, and the values to keep of the step
#: ``{name: (B,) array}``.
BatchStep = Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray, Mapping[str, np.ndarray]]]


def run_batch(step: BatchStep, n: int, episode_steps: int) -> BatchEpisodes:
    """The loop of every batched episode runner: ``n`` episodes stepped together for at most
    ``episode_steps`` steps, each one's return, length and last values frozen at its end;
    stops once every episode has ended. What the steps are (an
    :class:`~sb3_flocking.envs.vec_env.AESFlockVecEnv` with a policy,
    :func:`~sb3_flocking.envs.batch_rollout.run_closed_loop`'s batched core) is ``step``'s.

    :param step: see :data:`BatchStep`.
    :param n: the number of episodes ``B``.
    :param episode_steps: the episode length.
    """
    returns = np.zeros(n)
    steps = np.zeros(n, dtype=np.int64)
    running = np.ones(n, dtype=bool)
    last: dict[str, np.ndarray] = {}
    for t in range(episode_steps):
        rewards, dones, values = step(t, running)
        returns[running] += rewards[running]
        steps[running] += 1
        for key, value in values.items():
            if key not in last:
                last[key] = np.array(value, copy=True)
            last[key][running] = value[running]
        running &= ~np.asarray(dones, dtype=bool)
        if not running.any():
            break
    return BatchEpisodes(returns=returns, length=steps, last=last)


_DICT_KEYS = ("seed", "length", "final_global_force", "final_alignment", "final_polarisation",
              "time_to_flock", "return")


def selection_cost(times: Any, never: float, axis: int | None = None) -> Any:
    """The mean time to flock, ``never`` for each episode that did not flock (a time < 0):
    the cost by which a policy is chosen (the best constant gains of a grid,
    :class:`~sb3_flocking.selection.SelectBest`'s best checkpoint). ``never`` is the episode's
    time plus one decision. A float, or an array of the means along ``axis``."""
    t = np.asarray(times, dtype=np.float64)
    cost = np.where(t >= 0, t, never).mean(axis=axis)
    return float(cost) if axis is None else cost


def as_time(t: float) -> float | int:
    """A simulated time as an int where it is whole (every time of the v0 envs), else a float:
    how the envs report times and how the records read them back from JSON."""
    t = float(t)
    r = round(t)
    return int(r) if abs(t - r) < 1e-9 * max(1.0, abs(t)) else t


def time_units(t: float) -> str:
    """A span of simulated time as text, in the singular for one: ``"1 time unit"`` (a v0
    step), ``"10 time units"`` (a v1 decision)."""
    return f"{t:g} time unit{'' if t == 1 else 's'}"


def _float(x: Any) -> float:
    """A JSON number, or None for a value that was not finite (:func:`json_safe`)."""
    return math.nan if x is None else float(x)


def summarise(episodes: Sequence[EpisodeResult]) -> dict[str, dict[str, float]]:
    """Mean and (population) std of each metric of :data:`METRICS`.

    Time to flock is averaged over the episodes that flocked (NaN if none did, None once
    through :func:`json_safe`); the flocked fraction's "std" is that of the 0/1 indicator.
    """
    def stats(values: Sequence[float]) -> dict[str, float]:
        if not values:
            return {"mean": math.nan, "std": math.nan}
        a = np.asarray(values, dtype=np.float64)
        return {"mean": float(a.mean()), "std": float(a.std())}

    out = {
        "return": stats([e.episode_return for e in episodes]),
        "final_global_force": stats([e.final_global_force for e in episodes]),
        "final_alignment": stats([e.final_alignment for e in episodes]),
        "final_polarisation": stats([e.final_polarisation for e in episodes]),
        "time_to_flock": stats([e.time_to_flock for e in episodes if e.flocked]),
        "flocked": stats([float(e.flocked) for e in episodes]),
    }
    shaped = [e for e in episodes if e.flocked_shape is not None]
    if shaped:  # the shape criterion, where it was tracked (not in files of 0.2)
        out["time_to_flock_shape"] = stats([e.time_to_flock_shape for e in shaped
                                            if e.flocked_shape])
        out["flocked_shape"] = stats([float(e.flocked_shape) for e in shaped])
    return out


#: The z of a two-sided 95 % interval.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default).

    ``successes`` of ``n`` trials (episodes that flocked of those run); unlike the normal
    approximation it stays inside [0, 1] and is not empty at 0 or ``n`` successes.

    :raises ValueError: unless ``0 <= successes <= n`` and ``n >= 1`` are ints.
    """
    integer("successes", successes)
    integer("n", n)
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"wilson_interval needs 0 <= successes <= n and n >= 1, got "
                         f"successes={successes}, n={n}")
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    if successes == 0:
        lo = 0.0
    if successes == n:
        hi = 1.0
    return lo, hi


def spearman(a: Any, b: Any) -> float:
    """Spearman's rank correlation of two equal-length samples: Pearson's correlation of
    their ranks, ties given their mean rank; NaN where either sample is constant (it has no
    ranking to correlate)."""
    def ranks(x: np.ndarray) -> np.ndarray:
        _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
        first = np.cumsum(counts) - counts  # rank of each distinct value's first copy
        return (first + (counts - 1) / 2.0)[inverse.ravel()]

    x, y = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    if x.shape != y.shape or x.size < 2:
        raise ValueError(f"spearman needs two samples of one length >= 2, got {x.size} and "
                         f"{y.size} values")
    rx, ry = ranks(x), ranks(y)
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


def flocked_interval(episodes: Sequence[EpisodeResult]) -> tuple[float, float]:
    """The 95 % Wilson interval of the flocked fraction of ``episodes``.

    :raises ValueError: if there are no episodes.
    """
    if not episodes:
        raise ValueError("flocked_interval needs at least one episode")
    return wilson_interval(sum(e.flocked for e in episodes), len(episodes))


def json_safe(x: Any) -> Any:
    """``x`` with every non-finite float as None, tuples as lists: what JSON can hold, and how
    the summaries write "never flocked"."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
