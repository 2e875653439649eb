"""The score of a trained policy (maximised by a sweep): :func:`flock_score`.

For ``E`` evaluation episodes of ``T`` steps, on seeds from
:data:`~sb3_flocking.sweep_settings.SWEEP_SEED_BASE`:

* ``F``: the flocked fraction (episodes whose swarm flocked, docs/physics.md, "Metrics");
* ``S``: mean over the flocked episodes of ``1 - time_to_flock / (T dt)`` (0 if none
  flocked), ``dt`` the simulated time of one step (1 on v0, a decision's 10 on v1): the
  time to flock is in time units, the episode's length in steps;
* ``q = 1/2 + atan(r) / pi`` with ``r`` the mean reward per step under the *reference*
  weights :data:`REFERENCE_REWARD_WEIGHTS` and no action term.

``score = F + S / (E + 1) + q / (E (E + 1) T)`` orders trials lexicographically: more flocked
episodes first, then faster flocking, then a higher reference return. The return is measured
with fixed weights because the trials' own weights differ: under its own weights, a trial
would score higher just by choosing a larger ``w_psi`` or ``w_a``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from ..envs.episodes import EpisodeResult
from ..evaluation import baseline_episodes, evaluation_seeds, run_episodes
from ..modelspec import FlockModelSpec
from ..settings import TRAIN
from ..sweep_settings import SweepSettings

#: (w_F, w_psi) of the reference return in the score: the env's defaults, the paper's w_F = 10
#: and w_psi = 1. The action term is left out (it rewards large gains, not a flock).
REFERENCE_REWARD_WEIGHTS = TRAIN.reward_weights
@dataclass(frozen=True)
class Score:
    """:func:`flock_score` and its parts."""

    value: float
    flocked: float
    time_to_flock: float | None
    reference_return: float
    episodes: int

    def attrs(self) -> dict[str, Any]:
        return {"flocked": self.flocked, "time_to_flock": self.time_to_flock,
                "reference_return": self.reference_return, "eval_episodes": self.episodes}


def flock_score(episodes: Sequence[EpisodeResult], episode_steps: int,
                time_per_step: float = 1.0) -> Score:
    """The sweep's objective (see the module docstring): flocked fraction, then speed of
    flocking, then the reference return, folded into one float that orders them
    lexicographically. ``episodes`` must have been run under the reference weights.

    :param episodes: the evaluation episodes.
    :param episode_steps: their length in env steps (T).
    :param time_per_step: simulated time of one env step (``FlockConfig.time_per_step``):
        ``time_to_flock`` is in time units, so S compares it with the episode's duration.
    """
    e, t = len(episodes), int(episode_steps)
    if e < 1 or t < 1:
        raise ValueError("flock_score needs at least one episode of at least one step")
    if not (math.isfinite(time_per_step) and time_per_step > 0):
        raise ValueError(f"time_per_step must be a finite number > 0, got {time_per_step!r}")
    flocked = [ep for ep in episodes if ep.flocked]
    f = len(flocked) / e
    ttf = sum(ep.time_to_flock for ep in flocked) / len(flocked) if flocked else None
    s = 1.0 - ttf / (t * time_per_step) if ttf is not None else 0.0
    ret = sum(ep.episode_return for ep in episodes) / e
    per_step = ret / t
    q = 0.5 + math.atan(per_step) / math.pi if math.isfinite(per_step) else 0.0
    value = f + s / (e + 1) + q / (e * (e + 1) * t)
    return Score(value=value, flocked=f, time_to_flock=ttf, reference_return=ret, episodes=e)


def score_model(model: Any, episodes: int, settings: SweepSettings) -> Score:
    """Score ``model`` on ``episodes`` held-out seeds under the reference weights."""
    spec = FlockModelSpec.from_model(model)
    seeds = evaluation_seeds(spec, episodes, settings.eval_seed)
    ref = replace(spec, config=replace(spec.config, reward_weights=REFERENCE_REWARD_WEIGHTS),
                  action_weight=0.0)

    def act(obs: Any) -> Any:
        return model.predict(obs, deterministic=True)[0]

    results = run_episodes(act, ref, seeds, settings.eval_episode_steps)
    return flock_score(results, settings.eval_episode_steps, spec.config.time_per_step)


def baseline_score(settings: SweepSettings) -> Score:
    """The score of the constant mid-box gains (evaluate's baseline) on the sweep's seeds."""
    config = replace(settings.train.env, reward_weights=REFERENCE_REWARD_WEIGHTS)
    spec = FlockModelSpec(config=config, action_weight=0.0)
    seeds = range(settings.eval_seed, settings.eval_seed + settings.eval_episodes)
    results = baseline_episodes(spec, list(seeds), settings.eval_episode_steps)
    return flock_score(results, settings.eval_episode_steps, config.time_per_step)
