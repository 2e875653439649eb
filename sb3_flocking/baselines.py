"""Honest baselines for the paper's claim: constant gains found without deep RL.

The paper tunes (k, beta, alpha) with DDPG and says conventional optimisation would not do
as well, but compares against nothing. These baselines hold one gain triple for a whole
episode and are scored by the very return DDPG maximises (eq. 6, action term included,
its weight the reward's recipe's unless given: 1 for ``reward="paper"``, 0 on v1):

- :func:`constant` : a fixed triple (the middle or the top of the action box);
- :func:`cma_es` : CMA-ES (the ``cma`` package) on the episode return;
- :func:`random_search` : uniform random triples in the box, the best one kept;
- :func:`cma_es_schedule` : CMA-ES over open-loop schedules of piecewise-constant gains.

Budgets count environment steps, as DDPG's do: one candidate is scored on one episode of up
to 1000 steps, so DDPG's 100,000 steps are a budget of 100 episodes. Candidates of one
generation run together in the batched core (numpy only; ``cma`` is imported on use).
A shared triple gives the same dynamics and the same reward in the individual mode as in the
collective mode, so one search serves both modes of a swarm size.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._deprecation import renamed
from .envs.actions import COLLECTIVE, action_term
from .envs.batch_rollout import RolloutResult, run_constant_gains, run_paired
from .envs.config import FlockConfig
from .envs.registry import episode_length
from .extras import import_extra
from .recipes import recipe
from .settings import EVAL
from .validation import finite, integer

# The box of a shared triple. The action space is float32: its bounds, not the decimal ones,
# normalise the action term, as ActionMeanReward sees them.
LOW, HIGH = (bound.astype(np.float64) for bound in COLLECTIVE.box(1, np.float32))
#: Search episodes use seeds from here on; evaluation uses others (evaluation.EVAL_SEED_BASE).
SEARCH_SEED_BASE = 0
#: Search seeds of one ``seed``: SEARCH_SEED_BASE + SEARCH_SEED_STRIDE * seed + k.
SEARCH_SEED_STRIDE = 100_000


def search_weight(config: FlockConfig, action_weight: float | None) -> float:
    """``w_a`` of the return that scores candidates: ``action_weight``, or where it is None
    that of ``config``'s reward's recipe, the one DDPG trains with (1 for ``"paper"``, 0 for
    ``"flocking"``: on v1 the action term would pay the top of the box).

    :raises ValueError: naming ``action_weight`` for no finite number.
    """
    if action_weight is None:
        return recipe(config.reward).action_weight
    return finite("action_weight", action_weight)


def check_search_seeds(seed: int, budget_episodes: int) -> None:
    """Refuse a search whose episodes' seeds would reach the held-out ones (``EVAL.seed`` on)
    or another search seed's range, on which the searched gains would then be judged.

    :raises ValueError: naming ``seed`` or ``budget_episodes`` and what is allowed.
    """
    integer("seed", seed, 0)
    integer("budget_episodes", budget_episodes, 1)
    if budget_episodes > SEARCH_SEED_STRIDE:
        raise ValueError(f"budget_episodes must be at most {SEARCH_SEED_STRIDE:,} (the seeds "
                         f"of one search seed), got {budget_episodes:,}")
    last = SEARCH_SEED_BASE + SEARCH_SEED_STRIDE * seed + budget_episodes - 1
    if last >= EVAL.seed:
        top = (EVAL.seed - SEARCH_SEED_BASE - budget_episodes) // SEARCH_SEED_STRIDE
        raise ValueError(f"seed must be at most {top} with budget_episodes={budget_episodes:,}: "
                         f"the search's seeds would reach the held-out ones from "
                         f"{EVAL.seed:,} (got seed={seed}, last search seed {last:,})")


@dataclass
class SearchResult:
    """The best constant gains a search found, and what it spent.

    :param gains: the best (k, beta, alpha).
    :param env_steps: environment steps spent searching.
    :param episodes: episodes spent searching.
    :param history: (episodes so far, best return so far) after each generation.
    """

    name: str
    gains: np.ndarray
    env_steps: int = 0
    episodes: int = 0
    history: list[tuple[int, float]] = field(default_factory=list)


@renamed(w_action="action_weight")
def with_action_term(
    r: RolloutResult, gains: np.ndarray, action_weight: float
) -> np.ndarray:
    """Eq. 6 returns: the env's return plus the ``ActionMeanReward`` term of constant gains.

    Each step adds :func:`~sb3_flocking.envs.actions.action_term` of its gains, as the wrapper
    does. For a schedule (G, P, 3) the term is averaged over its phases (exact for full
    episodes whose phases have equal lengths).

    :param r: the rollout of ``gains``, of shape (G,) or (G, S).
    :param gains: (G, 3) constant triples or (G, P, 3) schedules.
    :param action_weight: ``w_a`` of eq. 6 (formerly ``w_action``).
    """
    per_step = action_term(np.atleast_2d(np.asarray(gains, dtype=np.float64)), LOW, HIGH, action_weight)
    if per_step.ndim == 2:  # a schedule: one term per phase
        per_step = per_step.mean(axis=1)
    per_step = per_step.reshape(per_step.shape + (1,) * (r.length.ndim - 1))
    return r.episode_return + per_step * r.length


@renamed(w_action="action_weight")
def evaluate_gains(
    config: FlockConfig, gains: np.ndarray, seeds: list[int],
    action_weight: float | None = None,
    episode_steps: int | None = None,
) -> tuple[np.ndarray, RolloutResult]:
    """Returns (G, S) of constant gains on every seed, and the rollout (``action_weight``:
    :func:`search_weight`)."""
    r = run_constant_gains(config, gains, seeds, episode_steps)
    return with_action_term(r, gains, search_weight(config, action_weight)), r


def constant(name: str, gains: tuple[float, float, float]) -> SearchResult:
    """A fixed triple: no search, no steps spent.

    :raises ValueError: for ``gains`` that are not three finite numbers.
    """
    g = np.asarray(gains, dtype=np.float64)
    if g.shape != (3,) or not np.isfinite(g).all():
        raise ValueError(f"gains must be three finite numbers (k, beta, alpha), got {gains!r}")
    return SearchResult(name=name, gains=g)


@renamed(w_action="action_weight")
def random_search(
    config: FlockConfig, budget_episodes: int, seed: int = 0,
    action_weight: float | None = None,
    episode_steps: int | None = None, batch: int = 50,
) -> SearchResult:
    """Uniform random triples in the action box, each scored on one episode; keeps the best
    (``action_weight``: :func:`search_weight`; ``batch``: triples scored together)."""
    check_search_seeds(seed, budget_episodes)
    batch = integer("batch", batch, 1)
    action_weight = search_weight(config, action_weight)
    rng = np.random.default_rng(seed)
    res = SearchResult("random search", HIGH / 2)
    best = -np.inf
    while res.episodes < budget_episodes:
        g = rng.uniform(0.0, 1.0, size=(min(batch, budget_episodes - res.episodes), 3)) * HIGH
        ret, roll = _score(config, g, res, seed, action_weight, episode_steps)
        if ret.max() > best:
            best, res.gains = float(ret.max()), g[int(ret.argmax())]
        res.history.append((res.episodes, best))
    return res


@renamed(w_action="action_weight")
def cma_es(
    config: FlockConfig, budget_episodes: int, seed: int = 0,
    action_weight: float | None = None,
    episode_steps: int | None = None, popsize: int | None = None, sigma0: float = 0.3,
) -> SearchResult:
    """CMA-ES over the normalised box [0, 1]^3 from its centre, one episode per candidate.

    The returned gains are CMA-ES's best-ever candidate (by its one-episode return).

    :param config: the task.
    :param budget_episodes: episodes the search may spend, one per candidate, each on a fresh
        search seed (:func:`check_search_seeds`: apart from the held-out ones).
    :param seed: the search's seed, which also picks its episodes' seeds.
    :param action_weight: ``w_a`` of eq. 6 in the return that ranks the candidates; None:
        the reward's recipe's (:func:`search_weight`).
    :param episode_steps: episode length in env steps; None: the task's own.
    :param popsize: candidates per generation, at least 2 (default: cma's, 7 in three
        dimensions).
    :param sigma0: initial step size in the normalised box.
    """
    res = _cma_search("CMA-ES", config, budget_episodes, 1, seed, action_weight, episode_steps,
                      popsize, sigma0)
    res.gains = res.gains[0]  # the one phase: a constant triple
    return res


@renamed(w_action="action_weight")
def cma_es_schedule(
    config: FlockConfig, budget_episodes: int, phases: int = 4, seed: int = 0,
    action_weight: float | None = None, episode_steps: int | None = None,
    popsize: int | None = None,
    sigma0: float = 0.3,
) -> SearchResult:
    """CMA-ES over open-loop schedules: ``phases`` constant triples of equal length.

    The honest non-learning rival of a closed-loop policy: it may change the gains during
    the episode, but only at fixed times, whatever the swarm does. The search space is the
    normalised box [0, 1]^(3 * phases), started at its centre; each candidate is scored on
    one episode of a fresh search seed, as :func:`cma_es` does. ``gains`` of the result has
    shape (phases, 3).
    """
    episode_steps = episode_length(config, episode_steps)
    if not 1 <= integer("phases", phases) <= episode_steps:
        raise ValueError(f"phases must be an int in [1, episode_steps={episode_steps}], got {phases!r}")
    return _cma_search(f"CMA-ES schedule ({phases} phases)", config, budget_episodes, phases,
                       seed, action_weight, episode_steps, popsize, sigma0)


def _cma_search(
    name: str, config: FlockConfig, budget_episodes: int, phases: int, seed: int,
    action_weight: float | None, episode_steps: int, popsize: int | None, sigma0: float,
) -> SearchResult:
    """CMA-ES over schedules of ``phases`` triples in the normalised box, from its centre;
    ``gains`` of the result is the best-ever candidate, shape (phases, 3). A one-phase
    schedule is a constant triple (the batched core runs it exactly as one)."""
    check_search_seeds(seed, budget_episodes)
    action_weight = search_weight(config, action_weight)
    sigma0 = finite("sigma0", sigma0, positive=True)
    cma = import_extra("cma", "results", "CMA-ES searches")

    opts = {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9}
    if popsize is not None:
        opts["popsize"] = integer("popsize", popsize, 2)
    es = cma.CMAEvolutionStrategy([0.5] * (3 * phases), sigma0, opts)
    res = SearchResult(name, np.tile(HIGH / 2, (phases, 1)))
    best = -np.inf
    while res.episodes < budget_episodes and not es.stop():
        xs = es.ask()[: budget_episodes - res.episodes]
        g = np.clip(np.asarray(xs), 0.0, 1.0).reshape(len(xs), phases, 3) * HIGH
        ret, _ = _score(config, g, res, seed, action_weight, episode_steps)
        if len(xs) == es.popsize:
            es.tell(xs, list(-ret))  # cma minimises
        if ret.max() > best:
            best, res.gains = float(ret.max()), g[int(ret.argmax())]
        res.history.append((res.episodes, best))
    return res


def _score(config: FlockConfig, gains: np.ndarray, res: SearchResult, seed: int,
           action_weight: float, episode_steps: int | None) -> tuple[np.ndarray, RolloutResult]:
    """One episode per candidate, each on a fresh search seed; charges the steps to ``res``.

    :param config: the task.
    :param gains: the candidates, (C, 3) constant gains or (C, P, 3) schedules.
    :param res: the search's result, whose ``episodes`` and ``env_steps`` grow.
    :param seed: the search's seed, which picks its block of search seeds.
    :param action_weight: w_a of eq. 6's action term, added to the returns.
    :param episode_steps: episode length in env steps (None: the task's own).
    :return: each candidate's return and the rollout.
    """
    seeds = [SEARCH_SEED_BASE + SEARCH_SEED_STRIDE * seed + res.episodes + i
             for i in range(len(gains))]
    r = run_paired(config, gains, seeds, episode_steps)
    res.episodes += len(gains)
    res.env_steps += int(r.length.sum())
    return with_action_term(r, gains, action_weight), r
