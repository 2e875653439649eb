"""Gains per robot without deep RL: a local feedback law of each robot's alignment, by CMA-ES.

The individual mode's counterpart of :class:`~sb3_flocking.feedback.FeedbackLaw`. Robot i's
gains are

    (k_i, beta_i, alpha_i) = high * sigmoid(W @ f_i),
    f_i = [1, phi, phi_i, cos(theta_i - Theta), cos(theta_i - Theta_i)]

with phi the swarm's polarisation and Theta its mean heading, phi_i and Theta_i the
polarisation and mean heading of robot i with its linked neighbours (the sheet's springs),
``high`` the top of the action box and W a 3 x 5 matrix: 15 numbers, the same for every
robot (docs/v1_agents.md, "A local feedback law"). It reads every robot's heading and the
links, all of which the observation grid shows; it does not simulate the swarm.
:func:`search_local_law` finds W by CMA-ES on training seeds, each candidate scored as the
collective law is (:func:`~sb3_flocking.feedback.time_to_flock_cost`).

Numpy only (``cma`` is imported on use, the ``results`` extra).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from .envs.actions import ACTION_HIGH, INDIVIDUAL
from .envs.batch_rollout import RolloutResult, run_state_feedback
from .envs.config import FlockConfig
from .envs.core import SwarmBatch
from .envs.flock_env import AESFlockEnv
from .feedback import LawSearch, WeightedLaw, cma_search
from .physics import LOCAL_FEATURES, local_features
from .settings import TRAIN

@dataclass(frozen=True)
class LocalFeedbackLaw(WeightedLaw):
    """Gains per robot as a function of its alignment (see the module docstring).

    :param weights: W, 3 rows (k, beta, alpha) of :data:`LOCAL_FEATURES` weights.
    :param env: the env the law was searched on, if known (a law file holds its
        ``to_dict()``).
    """

    FEATURE_NAMES: ClassVar[tuple[str, ...]] = LOCAL_FEATURES
    weights: tuple[tuple[float, ...], ...]
    env: FlockConfig | None = field(default=None, compare=False)

    @classmethod
    def constant(cls, gains: Sequence[float], margin: float = 0.02) -> LocalFeedbackLaw:
        """The law that gives every robot ``gains`` (each moved ``margin`` of the box inside
        it, where a sigmoid reaches): a search's start."""
        high = np.asarray(ACTION_HIGH)
        frac = np.clip(np.asarray(gains, dtype=np.float64) / high, margin, 1 - margin)
        w = np.zeros((3, len(LOCAL_FEATURES)))
        w[:, 0] = np.log(frac / (1 - frac))
        return cls(w)

    def gains(self, features: np.ndarray) -> np.ndarray:
        """(R, 3) gains (k, beta, alpha) inside the action box, from (R, 5) features."""
        return self.squash(features)

    def act_batch(self, batch: SwarmBatch) -> np.ndarray:
        """(B, 3n) individual actions (robot-major) of every swarm of ``batch``."""
        f = local_features(batch.headings, batch.topology.links, batch.n_swarms)
        return self.gains(f).reshape(batch.n_swarms, -1)

    def act(self, env: Any) -> np.ndarray:
        """The individual action for an env's swarm as it stands (``env.unwrapped``'s
        ``headings`` and ``links``), float32 as its action space."""
        e = getattr(env, "unwrapped", env)
        return self.gains(local_features(e.headings, e.links, 1)).ravel().astype(np.float32)

    def demonstrations(self, config: FlockConfig, seeds: Sequence[int],
                       decisions: int = TRAIN.clone_decisions) -> np.ndarray:
        """The observations of the law's episodes on ``seeds`` in the individual mode of
        ``config``: each episode's first ``decisions`` states (fewer if it ends), seed by
        seed, stacked; what an actor is cloned on (:mod:`sb3_flocking.imitation`)."""
        env = AESFlockEnv(replace(config, action_mode=INDIVIDUAL.name))
        out = []
        for s in seeds:
            obs, _ = env.reset(seed=int(s))
            for _ in range(int(decisions)):
                out.append(obs)
                obs, _, terminated, truncated, _ = env.step(self.act(env))
                if terminated or truncated:
                    break
        return np.array(out, dtype=np.float32)

    def rollout(self, config: FlockConfig, seeds: Sequence[int],
                episode_steps: int | None = None) -> RolloutResult:
        """The law's episodes on ``seeds`` in the individual mode of ``config``, all at once
        in the batched core (float32 actions, as the env's action space)."""
        config = replace(config, action_mode=INDIVIDUAL.name)
        return run_state_feedback(
            config, lambda t, batch: self.act_batch(batch).astype(np.float32), seeds,
            episode_steps)


#: The local feedback law of the recipe's individual mode: what a DDPG actor of
#: ``reward="flocking"`` with gains per robot imitates unless given another (``imitation_law`` None,
#: :mod:`sb3_flocking.recipes`). It is the search of ``examples/v1_local_law.py`` on
#: AESFlockIndividual-v1 (50 training seeds from 7,000,000; 4 CPU-minutes of CMA-ES), whose
#: file, ``results/v1/local_law.json``, holds these weights (a test checks it). On the 100
#: held-out swarms it flocks 99 % at N = 25 and 97 % at N = 100, in 51 and 55 time units
#: (docs/v1_agents.md, "A local feedback law").
V1_LOCAL_LAW = LocalFeedbackLaw(weights=(
    (6.609486704344136, 2.286496532533195, 3.8111781933406714, 3.472872599319547,
     4.343697759013524),
    (7.415239029504186, 6.597386305725874, -2.362931197187038, -9.00114472880049,
     -4.6909614873724),
    (3.0236336740994973, 0.49870775337071854, -0.3170307020376427, 1.520468109501466,
     -5.431859612696793)))


#: The best constant gains of v1, (k, beta, alpha), at both swarm sizes: the grid of the box
#: searched on training seeds (``examples/v1_baselines.py``; results/v1/baselines_n25.json
#: and baselines_n100.json, ``"grid"``, hold them, alpha as the grid's float
#: 0.028000000000000004; a test checks it). On the 100 held-out swarms the grid's triple
#: flocks 99 % in 117 time units at N = 25 and 97 % in 169 at N = 100; this one, an ulp of
#: alpha away, in 114 at N = 25 (the chaos of docs/v1_agents.md).
V1_BEST_CONSTANT: tuple[float, float, float] = (2.0, 3.0, 0.028)

#: What a DDPG actor of the collective mode imitates unless given another law: the best
#: constant gains as a law (:meth:`LocalFeedbackLaw.constant`, its margin small enough that
#: the actor's tanh reaches it short of the saturation penalty's +-3: (1.99, 2.985, 0.028)).
#: Shared gains have no reactive law faster than these (docs/v1_agents.md, "How fast can a
#: policy flock a swarm?"); imitated, they keep DDPG from the corner of the box where sheets
#: turn in place. results/v1/constant_law.json holds its weights (a test checks it).
V1_CONSTANT_LAW = LocalFeedbackLaw.constant(V1_BEST_CONSTANT, margin=0.005)


#: The package's laws by whether the gains are per robot: the law's name and the law.
PACKAGE_LAWS: dict[bool, tuple[str, LocalFeedbackLaw]] = {
    True: ("V1_LOCAL_LAW", V1_LOCAL_LAW), False: ("V1_CONSTANT_LAW", V1_CONSTANT_LAW)}


def package_law(per_robot: bool) -> LocalFeedbackLaw:
    """The law that a DDPG actor imitates unless given another: :data:`V1_LOCAL_LAW` for
    gains per robot, :data:`V1_CONSTANT_LAW` for gains that the robots share
    (:data:`PACKAGE_LAWS`, which also names them)."""
    return PACKAGE_LAWS[bool(per_robot)][1]


def search_local_law(
    config: FlockConfig,
    seeds: Sequence[int],
    start: LocalFeedbackLaw | None = None,
    generations: int = 40,
    popsize: int = 12,
    seed: int = 0,
    episode_steps: int | None = None,
    log: Any = None,
) -> LawSearch:
    """CMA-ES over W (step size 1) from ``start`` (None: W = 0, the middle of the box), each
    candidate run on every seed of ``seeds`` (training seeds: keep the evaluation's apart);
    a :class:`~sb3_flocking.feedback.LawSearch` of local laws.

    :param config: the task the law is searched on (and saved with, as its ``env``).
    :param seeds: the episodes' seeds that score every candidate.
    :param start: the law the search starts from; None: W = 0.
    :param generations: CMA-ES generations.
    :param popsize: candidates per generation.
    :param seed: CMA-ES's seed.
    :param episode_steps: episode length in env steps; None: the task's own (100 decisions
        on v1, 1000 steps on v0).
    :param log: called with one line per generation, if given.
    """
    x0 = np.zeros((3, len(LOCAL_FEATURES))) if start is None else np.asarray(start.weights)
    return cma_search(lambda w, env=None: LocalFeedbackLaw(w, env=env), x0, config, seeds,
                      generations, popsize, seed, episode_steps, log)
