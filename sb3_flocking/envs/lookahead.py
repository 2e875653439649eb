"""A controller that looks ahead on copies of the swarm: closed loop, with the model in the loop.

Every ``hold`` decisions :class:`Lookahead` copies each swarm as it stands (every robot's
position and heading, :meth:`SwarmBatch.load_states`) into branches, plays each candidate
triple there for ``hold`` decisions and then the ``base`` gains up to ``horizon`` decisions,
on ``samples`` fresh noise draws that every candidate shares (common random numbers), and
plays the candidate with the highest mean reward over the horizon. It is one step of policy
improvement over the constant ``base`` gains (a rollout algorithm, Bertsekas, *Rollout
algorithms for combinatorial optimization*, 1997): with exact estimates it would do at least
as well as they do. It sees the state and owns the model, but never the swarm's own noise to
come: its branches draw their noise from generators of their own.

It is the strongest baseline of docs/v1_agents.md ("How fast can a policy flock a swarm?"),
and the reason given there why the speed left beyond the best constant gains needs a model.
numpy only; shared gains, as in the collective mode.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..validation import integer, seed_list
from .actions import ACTION_HIGH, COLLECTIVE
from .batch_rollout import seeded_batch
from .config import FlockConfig
from .core import SwarmBatch

#: The triples tried at each choice: k and beta in the box's upper half (a sheet with weak
#: springs or no turning orders slowly at any alpha), alpha over the whole box in steps of 0.014.
DEFAULT_CANDIDATES: tuple[tuple[float, float, float], ...] = tuple(
    itertools.product((1.0, 2.0), (1.5, 3.0), (0.0, 0.014, 0.028, 0.042, 0.056, 0.07))
)
#: The branches' noise stream: branch m of the swarm of seed s at decision t draws from
#: ``default_rng((s, t, m, BRANCH_STREAM))``, apart from every env's generator.
BRANCH_STREAM = 7


@dataclass(frozen=True)
class LookaheadRun:
    """The episodes of :meth:`Lookahead.rollout`: each swarm's time to flock (-1: never) and
    the gains it played at every decision, (B, steps, 3)."""

    time_to_flock: np.ndarray
    gains: np.ndarray


@dataclass(frozen=True)
class Lookahead:
    """See the module docstring.

    :param base: the gains after a candidate's ``hold`` decisions, in the branches, and of a
        swarm outside the controller's window or already flocked; a candidate too.
    :param candidates: the triples tried, each inside the action box.
    :param hold: decisions a choice is held (the controller's decision interval).
    :param horizon: decisions each branch looks ahead (at least ``hold``).
    :param samples: noise draws per candidate.
    :param chunk: swarms whose branches are stepped as one batch (memory, not results).
    """

    base: tuple[float, float, float]
    candidates: tuple[tuple[float, float, float], ...] = DEFAULT_CANDIDATES
    hold: int = 2
    horizon: int = 20
    samples: int = 4
    chunk: int = 4

    def __post_init__(self) -> None:
        base = np.asarray(self.base, dtype=np.float64)
        cands = np.asarray(self.candidates, dtype=np.float64)
        high = np.asarray(ACTION_HIGH, dtype=np.float64)
        for name, g in (("base", np.atleast_2d(base)), ("candidates", cands)):
            if g.ndim != 2 or g.shape[1] != 3 or not len(g) or not np.isfinite(g).all() \
                    or (g < 0).any() or (g > high).any():
                raise ValueError(f"{name} must be (k, beta, alpha) triples inside the action "
                                 f"box [0, {tuple(float(h) for h in high)}], got {g.tolist()}")
        for name in ("hold", "samples", "chunk", "horizon"):
            object.__setattr__(self, name, integer(name, getattr(self, name),
                                                   None if name == "horizon" else 1))
        if self.horizon < self.hold:
            raise ValueError(f"horizon must be an int >= hold ({self.hold}), got {self.horizon!r}")
        object.__setattr__(self, "base", tuple(float(x) for x in base))
        # The base gains are always a candidate: the controller can keep them.
        every = np.unique(np.vstack([cands, base[None]]), axis=0)
        object.__setattr__(self, "candidates", tuple(tuple(float(x) for x in c) for c in every))

    def choose(self, batch: SwarmBatch, swarms: np.ndarray, t: int,
               seeds: list[int]) -> np.ndarray:
        """The chosen triple of each of ``swarms`` (indices into ``batch``) at decision ``t``,
        (len(swarms), 3); ``seeds[b]`` names swarm b's branch noise."""
        return self._best(self.scores(batch, swarms, t, seeds))

    def _best(self, scores: np.ndarray) -> np.ndarray:
        """The candidate of the highest score in each row of ``scores``."""
        return np.asarray(self.candidates)[np.argmax(scores, axis=1)]

    def scores(self, batch: SwarmBatch, swarms: np.ndarray, t: int, seeds: list[int],
               discount: float = 1.0) -> np.ndarray:
        """Each candidate's mean return over its branches, (len(swarms), len(candidates)):
        the reward summed over the horizon, each decision d weighted by ``discount ** d``
        (1: the controller's score; a learner's discount gives its Q of the candidate held
        ``hold`` decisions, then the base gains)."""
        cands = np.asarray(self.candidates)
        base = np.asarray(self.base)
        n, K, M = batch.n, len(cands), self.samples
        config = replace(batch.config, action_mode=COLLECTIVE.name)
        out = np.empty((len(swarms), K))
        z = batch.z.reshape(batch.n_swarms, n)
        h = batch.headings.reshape(batch.n_swarms, n)
        for start in range(0, len(swarms), self.chunk):
            idx = np.asarray(swarms[start:start + self.chunk])
            C = len(idx)
            branches = SwarmBatch(config, n_swarms=C * K * M, track_shape=True)
            # Branch (c, k, m): swarm idx[c], candidate k, noise draw m.
            branches.load_states(np.repeat(z[idx], K * M, axis=0).ravel(),
                                 np.repeat(h[idx], K * M, axis=0).ravel())
            rngs = [np.random.default_rng((seeds[i], t, m, BRANCH_STREAM)) for i in idx
                    for _ in range(K) for m in range(M)]
            first = np.repeat(np.tile(cands, (C, 1)), M, axis=0)
            then = np.broadcast_to(base, first.shape)
            total = np.zeros(C * K * M)
            for d in range(self.horizon):
                g = first if d < self.hold else then
                total += discount ** d * branches.step(
                    branches.robot_gains(branches.check_action(g, g.shape)), rngs).reward
            out[start:start + C] = total.reshape(C, K, M).mean(axis=2)
        return out

    def rollout(self, config: FlockConfig, seeds: list[int] | np.ndarray, episode_steps: int,
                window: tuple[int, int] | None = None,
                progress: Callable[[int, int], None] | None = None,
                record: Callable[[int, SwarmBatch, np.ndarray, np.ndarray], None] | None = None,
                ) -> LookaheadRun:
        """The controller's episodes on ``seeds`` (reset as ``AESFlockEnv.reset(seed=s)``).

        :param window: choose only in decisions [lo, hi) (lo a multiple of ``hold``), and play
            the base gains elsewhere; None: every decision.
        :param progress: called as ``progress(decisions_done, swarms_flocked)`` every 10.
        :param record: called at every choice as ``record(t, batch, swarms, scores)``, before
            the chosen gains are played: the swarms' batch at decision t, the indices of the
            swarms choosing and their :meth:`scores` (a demonstration's data).
        """
        seeds = seed_list(seeds)
        episode_steps = integer("episode_steps", episode_steps, 1)
        lo, hi = (0, episode_steps) if window is None else window
        if not 0 <= lo < hi or lo % self.hold:
            raise ValueError(f"window must be (lo, hi) with 0 <= lo < hi and lo a multiple of "
                             f"hold ({self.hold}), got {window}")
        config = replace(config, action_mode=COLLECTIVE.name)
        B = len(seeds)
        real, rngs = seeded_batch(config, seeds, track_shape=True)
        base = np.asarray(self.base)
        gains = np.tile(base, (B, 1))
        trace = np.zeros((B, episode_steps, 3))
        alive = np.ones(B, dtype=bool)
        for t in range(episode_steps):
            settled = np.array([real.clocks[b].time is not None for b in range(B)])
            active = np.flatnonzero(alive & ~settled)
            if t % self.hold == 0 and len(active) and lo <= t < hi:
                scores = self.scores(real, active, t, seeds)
                if record is not None:
                    record(t, real, active, scores)
                gains[active] = self._best(scores)
            if t >= hi:
                gains[:] = base
            gains[settled] = base  # a flock whose time is known keeps the base gains
            trace[:, t] = gains
            m = real.step(real.robot_gains(real.check_action(gains, gains.shape)), rngs)
            alive &= ~m.diverged
            if progress is not None and t % 10 == 9:
                progress(t + 1, int(settled.sum()))
        times = np.array([real.time_to_flock(b) for b in range(B)], dtype=float)
        return LookaheadRun(time_to_flock=times, gains=trace)
