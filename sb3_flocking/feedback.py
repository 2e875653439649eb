"""Closed-loop gains without deep RL: a feedback law of the swarm's order, learned by CMA-ES.

The DDPG agents of this package learn nearly constant gains (docs/results.md, "Agents on the
flocking reward"). A :class:`FeedbackLaw` is the simplest policy that closes the loop: after
each step it reads what the env reports of the swarm as a whole (``info``: the polarisation
phi, the mean strain and the alignment psi, docs/physics.md, "Metrics") and sets the shared
gains

    (k, beta, alpha) = high * sigmoid(W @ [1, phi, min(strain / 0.05, 4), psi])

with ``high`` the top of the action box and W a 3 x 4 matrix: 12 numbers.
:func:`search_feedback_law` finds W by CMA-ES on training seeds, each candidate scored by
the mean time to flock of its episodes in the batched core, an episode that does not flock
counting :data:`UNFLOCKED_COST` episode lengths. It is evolution strategies rather than
DDPG, and the honest closed-loop rival of the agents: what a controller of the swarm's order
alone achieves.

Numpy only (``cma`` is imported on use, the ``results`` extra).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ._deprecation import retire
from .atomic import atomic_write_text
from .physics import order_features
from .envs.batch_rollout import RolloutResult, run_closed_loop
from .envs.actions import law_weights, sigmoid_gains
from .envs.config import FlockConfig
from .envs.registry import episode_length
from .extras import import_extra
from .validation import integer, seed_list

#: The law's inputs, in order (the strain as a fraction of the flocked threshold, capped).
FEATURES: tuple[str, ...] = ("bias", "polarisation", "strain", "alignment")
#: The search's cost of an episode that does not flock, in episode lengths.
UNFLOCKED_COST = 1.5


class WeightedLaw:
    """What both feedback laws share: W, 3 rows (k, beta, alpha) of weights over the law's
    ``FEATURE_NAMES``, checked on construction, and the law's file (``to_dict``, ``save``,
    ``load``). A subclass is a frozen dataclass of ``weights`` and ``env``."""

    FEATURE_NAMES: ClassVar[tuple[str, ...]] = ()
    weights: tuple[tuple[float, ...], ...]
    env: FlockConfig | None

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", law_weights(self.weights, self.FEATURE_NAMES))
        if isinstance(self.env, Mapping):  # a law file's record, read as config.json is
            object.__setattr__(self, "env", FlockConfig.from_dict(self.env))
        elif self.env is not None and not isinstance(self.env, FlockConfig):
            raise ValueError(f"env must be a FlockConfig (or its to_dict()) or None, got "
                             f"{type(self.env).__name__}")

    def squash(self, features: np.ndarray) -> np.ndarray:
        """(R, 3) gains (k, beta, alpha) inside the action box: high * sigmoid(W f) of each
        row f of the (R, len(FEATURE_NAMES)) ``features``."""
        return sigmoid_gains(features, self.weights)

    def to_dict(self) -> dict[str, Any]:
        return {"features": list(self.FEATURE_NAMES), "weights": [list(r) for r in self.weights],
                "env": None if self.env is None else self.env.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Any:
        """The law of :meth:`to_dict`, or of a search's results file that holds it under
        ``"law"`` (``examples/v1_local_law.py``'s ``results/v1/local_law.json``)."""
        if not isinstance(d, Mapping):
            raise ValueError(f"a law is a JSON object with its weights, got {type(d).__name__}")
        if "weights" not in d and isinstance(d.get("law"), Mapping):
            d = d["law"]
        names = list(cls.FEATURE_NAMES)
        if list(d.get("features", names)) != names:
            raise ValueError(f"a law of features {d.get('features')}; this version reads "
                             f"{names}")
        return cls(weights=tuple(tuple(r) for r in d["weights"]), env=d.get("env"))

    def save(self, path: str | os.PathLike[str]) -> Path:
        path = Path(path)
        atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Any:
        return cls.from_dict(json.loads(Path(path).read_text()))


@dataclass(frozen=True)
class FeedbackLaw(WeightedLaw):
    """Shared gains as a function of the swarm's order (see the module docstring).

    :param weights: W, 3 rows (k, beta, alpha) of :data:`FEATURES` weights.
    :param env: the env the law was searched on, if known (a law file holds its
        ``to_dict()``).
    """

    FEATURE_NAMES: ClassVar[tuple[str, ...]] = FEATURES
    weights: tuple[tuple[float, ...], ...]
    env: FlockConfig | None = field(default=None, compare=False)

    def gains(self, polarisation: np.ndarray, mean_strain: np.ndarray,
              alignment: np.ndarray) -> np.ndarray:
        """(B, 3) gains (k, beta, alpha) inside the action box."""
        return self.squash(order_features(polarisation, mean_strain, alignment))

    def act(self, info: Mapping[str, Any]) -> np.ndarray:
        """The collective action for an env's last ``info`` (reset's has no alignment: 0)."""
        g = self.gains(np.array([info["polarisation"]]), np.array([info["mean_strain"]]),
                       np.array([info.get("alignment", 0.0)]))
        return g[0].astype(np.float32)

    def rollout(self, config: FlockConfig, seeds: Sequence[int],
                episode_steps: int | None = None) -> RolloutResult:
        """The law's episodes on ``seeds``, all at once in the batched core: the very episodes
        of the env stepped with :meth:`act` (float32 actions, as the env's action space)."""
        return run_closed_loop(
            config, lambda t, phi, s, psi: self.gains(phi, s, psi).astype(np.float32), seeds,
            episode_steps)


def time_to_flock_cost(result: RolloutResult, episode_time: float) -> float:
    """The search's objective (minimised): the mean time to flock, an episode that did not
    flock counting :data:`UNFLOCKED_COST` ``* episode_time`` (the episode's simulated
    time: its steps times the decision interval)."""
    ttf = np.where(result.flocked, result.time_to_flock, UNFLOCKED_COST * episode_time)
    return float(np.mean(ttf))


@dataclass(frozen=True)
class LawSearch:
    """A :func:`search_feedback_law` result.

    :param law: the mean of the search's final distribution (it generalises better to new
        seeds than the best candidate seen, which the search's noise favours).
    :param best: the best candidate seen, and its cost.
    :param costs: the best cost of each generation.
    :param episodes: training episodes run.
    """

    law: Any  # a FeedbackLaw, or a LocalFeedbackLaw of search_local_law
    best: tuple[Any, float]
    costs: tuple[float, ...]
    episodes: int


def search_feedback_law(
    config: FlockConfig,
    seeds: Sequence[int],
    generations: int = 80,
    popsize: int = 12,
    seed: int = 0,
    episode_steps: int | None = None,
    log: Any = None,
) -> LawSearch:
    """CMA-ES over W, each candidate run on every seed of ``seeds`` (training seeds: keep the
    evaluation's apart). Starts at W = 0 (the middle of the box) with step size 1.

    :param config: the task the law is searched on (and saved with, as its ``env``).
    :param seeds: the episodes' seeds that score every candidate.
    :param generations: CMA-ES generations.
    :param popsize: candidates per generation.
    :param seed: CMA-ES's seed.
    :param episode_steps: episode length in env steps; None: the task's own (100 decisions
        on v1, 1000 steps on v0).
    :param log: called with one line per generation, if given.
    """
    return cma_search(lambda w, env=None: FeedbackLaw(w, env=env),
                      np.zeros((3, len(FEATURES))), config, seeds, generations, popsize, seed,
                      episode_steps, log)


def cma_search(make: Callable[..., Any], x0: np.ndarray, config: FlockConfig,
               seeds: Sequence[int], generations: int, popsize: int, seed: int,
               episode_steps: int | None, log: Any) -> LawSearch:
    """The CMA-ES loop of both laws' searches: ``make(W, env=...)`` builds a law of weights
    W (the shape of ``x0``, the start), scored by :func:`time_to_flock_cost` of its
    ``rollout`` on ``seeds`` of ``episode_steps`` (None: the task's own length).

    :raises ValueError: naming ``seeds``, ``generations``, ``popsize`` or ``seed`` (an int
        >= 0: cma would take -1 + 1 = 0 for a seed from the clock).
    """
    cma = import_extra("cma", "results", "CMA-ES searches")

    episode_steps = episode_length(config, episode_steps)
    seeds = seed_list(seeds)
    generations = integer("generations", generations, 1)
    popsize = integer("popsize", popsize, 2)
    seed = integer("seed", seed, 0)  # cma takes 0 (our -1 + 1) for "seed from the clock"
    shape = np.shape(x0)
    es = cma.CMAEvolutionStrategy(np.ravel(x0).tolist(), 1.0,
                                  {"popsize": popsize, "seed": seed + 1, "verbose": -9})
    best: tuple[np.ndarray, float] = (np.asarray(x0, dtype=float), float("inf"))
    costs = []
    for g in range(generations):
        xs = es.ask()
        vals = [time_to_flock_cost(make(np.reshape(x, shape)).rollout(
            config, seeds, episode_steps), episode_steps * config.time_per_step)
            for x in xs]
        es.tell(xs, vals)
        i = int(np.argmin(vals))
        if vals[i] < best[1]:
            best = (np.reshape(xs[i], shape), float(vals[i]))
        costs.append(float(vals[i]))
        if log is not None:
            log(f"generation {g + 1}/{generations}: best {vals[i]:.1f}, so far {best[1]:.1f}")
    return LawSearch(
        law=make(np.reshape(es.result.xfavorite, shape), env=config),
        best=(make(best[0], env=config), best[1]),
        costs=tuple(costs),
        episodes=generations * popsize * len(seeds),
    )


# Named here before; they belong to the physics, which the env shares.
retire(__name__, {name: f"sb3_flocking.physics:{name}" for name in ("STRAIN_CAP", "order_features")})
