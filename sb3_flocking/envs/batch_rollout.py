"""Many constant-gain episodes in one batch: parameter studies and constant-gain baselines.

Swarm g * S + s runs gains ``g`` on seed ``s``; each swarm's generator is seeded exactly as
``AESFlockEnv.reset(seed=s)`` seeds its own, so every row reproduces a single-env episode.
The results are arrays, one entry per episode; :meth:`RolloutResult.episodes` gives them as
the :class:`~sb3_flocking.envs.episodes.EpisodeResult` records that every runner reports.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np
from gymnasium.utils.seeding import np_random

from .._deprecation import REMOVAL
from ..validation import WrongTypeError, seed_list
from .actions import COLLECTIVE
from .config import FlockConfig
from .core import SwarmBatch
from .episodes import BatchEpisodes, EpisodeResult, run_batch
from .registry import episode_length


@dataclass(frozen=True)
class RolloutResult:
    """Per-episode arrays, all of one shape: (G, S) per (gains, seed), or (G,) per pair."""

    episode_return: np.ndarray  # sum of the env's rewards (no action term)
    final_global_force: np.ndarray
    final_alignment: np.ndarray
    final_polarisation: np.ndarray
    final_mean_strain: np.ndarray
    time_to_flock: np.ndarray  # -1 for never
    length: np.ndarray  # steps run (< max when the swarm diverged), EpisodeResult's length
    diverged: np.ndarray
    seeds: np.ndarray  # the reset seed of each episode
    time_to_flock_shape: np.ndarray  # by the shape criterion (v1's); -1 for never

    @property
    def flocked(self) -> np.ndarray:
        return self.time_to_flock >= 0

    @property
    def steps(self) -> np.ndarray:
        """Deprecated: :attr:`length`, the name of :class:`EpisodeResult` and the records."""
        warnings.warn("RolloutResult.steps is deprecated and will be removed in "
                      f"{REMOVAL}: use RolloutResult.length", DeprecationWarning, stacklevel=2)
        return self.length

    def episodes(self, returns: np.ndarray | None = None) -> tuple[EpisodeResult, ...]:
        """Every episode as an :class:`EpisodeResult`, in row-major order (gains, then seed).

        The records keep what every runner reports; the mean strain and the diverged flag
        stay in the arrays.

        :param returns: the returns to record instead of ``episode_return``, of its shape:
            eq. 6's, with the action term (:func:`sb3_flocking.baselines.with_action_term`).
        """
        total = self.episode_return if returns is None else np.asarray(returns, dtype=np.float64)
        if total.shape != self.episode_return.shape:
            raise ValueError(
                f"returns must have the results' shape {self.episode_return.shape}, "
                f"got {total.shape}"
            )
        columns = zip(
            self.seeds.ravel().tolist(), total.ravel().tolist(), self.length.ravel().tolist(),
            self.final_global_force.ravel().tolist(), self.final_alignment.ravel().tolist(),
            self.final_polarisation.ravel().tolist(), self.time_to_flock.ravel().tolist(),
            self.time_to_flock_shape.ravel().tolist(),
        )
        return tuple(EpisodeResult(*row) for row in columns)


def seeded_batch(config: FlockConfig, seeds: list[int] | np.ndarray,
                 track_shape: bool | None = None) -> tuple[SwarmBatch, list[np.random.Generator]]:
    """A batch whose swarm b starts as ``AESFlockEnv.reset(seed=seeds[b])`` starts, and the
    swarms' generators, which its steps then draw from."""
    config, seeds = _checked(config, seeds)
    batch = SwarmBatch(config, n_swarms=len(seeds), track_shape=track_shape)
    rngs = []
    for b, seed in enumerate(seeds):
        rng, _ = np_random(seed)
        batch.reset_swarm(b, rng)
        rngs.append(rng)
    return batch, rngs


def run_constant_gains(
    config: FlockConfig,
    gains: np.ndarray,
    seeds: list[int] | np.ndarray,
    episode_steps: int | None = None,
) -> RolloutResult:
    """Run every gain triple in ``gains`` (G, 3) on every seed for ``episode_steps`` steps.

    The gains are shared by the robots of a swarm: an individual-mode config runs in the
    collective mode. A diverged swarm stops there.

    :param config: the task; its ``action_mode`` is ignored.
    :param gains: (G, 3) constant ``(k, beta, alpha)``; clipped to the action box.
    :param seeds: the S reset seeds.
    :param episode_steps: episode length in env steps; None: the task's own
        (:func:`~sb3_flocking.envs.registry.default_episode_steps`: 100 decisions on v1, 1000
        steps on v0).
    """
    config, seeds = _checked(config, seeds)
    gains = _check_gains(gains)
    G, S = len(gains), len(seeds)
    flat = run_paired(config, np.repeat(gains, S, axis=0), seeds * G, episode_steps)
    return RolloutResult(*(getattr(flat, f.name).reshape(G, S) for f in fields(RolloutResult)))


def run_paired(
    config: FlockConfig,
    gains: np.ndarray,
    seeds: list[int] | np.ndarray,
    episode_steps: int | None = None,
) -> RolloutResult:
    """Episode i runs ``gains[i]`` on ``seeds[i]``; results have shape (G,).

    ``gains`` of shape (G, 3) holds each triple for the whole episode; (G, P, 3) is an
    open-loop schedule of P phases of (nearly) equal length: step t plays phase
    ``t * P // episode_steps``, so phase p covers the steps t with
    ``p * episode_steps <= t * P < (p + 1) * episode_steps``; ``episode_steps`` None is
    the task's own length, as in :func:`run_constant_gains`.
    """
    config, seeds = _checked(config, seeds)
    episode_steps = episode_length(config, episode_steps)
    schedule = _check_schedule(gains)
    P = schedule.shape[1]
    if len(seeds) != len(schedule):
        raise ValueError(f"need one seed per gain triple, got {len(seeds)} for {len(schedule)}")
    if P > episode_steps:  # some phases would never be played
        raise ValueError(f"gains: a schedule of {P} phases needs episode_steps >= {P}, got "
                         f"{episode_steps}")
    return run_closed_loop(config, lambda t, *order: schedule[:, t * P // episode_steps], seeds,
                           episode_steps)


#: Gains that look at the swarm: ``policy(t, polarisation, mean_strain, alignment)`` gives the
#: (B, 3) gains of step t from each swarm's order after step t - 1 (at t = 0: the start
#: state's, with alignment 0, which needs forces: as the env's reset info, which has none).
GainPolicy = Callable[[int, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def run_closed_loop(
    config: FlockConfig,
    policy: GainPolicy,
    seeds: list[int] | np.ndarray,
    episode_steps: int | None = None,
) -> RolloutResult:
    """Episode b runs on ``seeds[b]`` with the gains ``policy`` gives at each step (shared by
    a swarm's robots, clipped to the box); results have shape (B,). :func:`run_paired` is the
    open-loop case. ``episode_steps`` None is the task's own length."""
    config, seeds = _checked(config, seeds)
    episode_steps = episode_length(config, episode_steps)
    B = len(seeds)
    batch, rngs = seeded_batch(replace(config, action_mode=COLLECTIVE.name), seeds,
                               track_shape=True)
    order = [*batch.order_and_strain(), np.zeros(B)]  # phi, strain, psi (0: no forces yet)

    def step(t: int, running: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        gains = batch.robot_gains(batch.check_action(policy(t, *order), (B, 3)))
        m = batch.step(gains, rngs)
        order[:] = m.polarisation, m.mean_strain, m.alignment
        return m.reward, m.diverged, {key: getattr(m, key) for key in _FINAL_KEYS}

    return _result(batch, seeds, run_batch(step, B, episode_steps))


#: Actions that look at the whole state: ``policy(t, batch)`` gives the (B, action size)
#: actions of step t, in ``config``'s action mode, from the batch as it stands.
StatePolicy = Callable[[int, SwarmBatch], np.ndarray]


def run_state_feedback(
    config: FlockConfig,
    policy: StatePolicy,
    seeds: list[int] | np.ndarray,
    episode_steps: int | None = None,
) -> RolloutResult:
    """As :func:`run_closed_loop`, with actions (per robot in the individual mode) from every
    robot's state: ``policy`` reads the batch (headings, positions, links) before each step.
    ``episode_steps`` None is the task's own length."""
    config, seeds = _checked(config, seeds)
    episode_steps = episode_length(config, episode_steps)
    B = len(seeds)
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    shape = (B, config.actions.size(config.n_robots))

    def step(t: int, running: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        m = batch.step(batch.robot_gains(batch.check_action(policy(t, batch), shape)), rngs)
        return m.reward, m.diverged, {key: getattr(m, key) for key in _FINAL_KEYS}

    return _result(batch, seeds, run_batch(step, B, episode_steps))


def _result(batch: SwarmBatch, seeds: list[int], done: BatchEpisodes) -> RolloutResult:
    B, last = len(seeds), done.last
    return RolloutResult(
        episode_return=done.returns,
        final_global_force=last["global_force"],
        final_alignment=last["alignment"],
        final_polarisation=last["polarisation"],
        final_mean_strain=last["mean_strain"],
        time_to_flock=np.array([batch.time_to_flock(b) for b in range(B)]),
        length=done.length,
        diverged=last["diverged"],
        seeds=np.array(seeds, dtype=np.int64),
        time_to_flock_shape=np.array([batch.time_to_flock(b, shape=True) for b in range(B)]),
    )


#: The step values a rollout keeps from each episode's last step.
_FINAL_KEYS = ("global_force", "alignment", "polarisation", "mean_strain", "diverged")


def _checked(config: FlockConfig, seeds: list[int] | np.ndarray
             ) -> tuple[FlockConfig, list[int]]:
    if not isinstance(config, FlockConfig):
        raise WrongTypeError(f"config must be a FlockConfig, got {config!r}")
    return config, seed_list(seeds)


def _check_schedule(gains: np.ndarray) -> np.ndarray:
    """(G, 3) or (G, P, 3) -> (G, P, 3) float64."""
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim == 3 and g.shape[2] == 3 and g.shape[1] >= 1:
        return g
    return _check_gains(g)[:, None, :]


def _check_gains(gains: np.ndarray) -> np.ndarray:
    gains = np.atleast_2d(np.asarray(gains, dtype=np.float64))
    if gains.ndim != 2 or gains.shape[1] != 3:
        raise ValueError(f"gains must have shape (G, 3) or (G, phases, 3), got {gains.shape}")
    return gains
