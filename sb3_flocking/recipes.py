"""What the choice of reward implies for training, declared once (numpy-free, torch-free).

``reward="paper"`` trains as Bezcioglu et al. (2021) did: eq. 6 with the action term, the
z-scored observation, no gradient clipping, one swarm. ``reward="flocking"`` is this package's
recipe for swarms that flock, each deviation from the paper chosen by a measurement:

- ``action_weight`` 0: the action term pays up to 1 per step for large gains, which outweighs
  the flocking score and drives every gain to the top of the box (docs/environment.md).
- ``observation="relative"``: the paper's z-scores hide how aligned and how stretched the
  swarm is, the very quantities the flocking score rewards (docs/environment.md). The env
  itself takes it as the default of this reward (``FlockConfig.observation``).
- ``max_grad_norm`` 10: the gradient clipping that keeps the individual mode finite
  (docs/training.md, "A stable individual mode").
- ``n_envs`` 4: four swarms per step and one gradient step per four transitions, a 100,000-step
  run in a quarter of the paper's gradient steps (docs/performance.md).

:class:`~sb3_flocking.training.TrainConfig` takes each of these from the reward's recipe
unless it is given; ``config.json`` records the values used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .envs.config import OBSERVATION_OF_REWARD, REWARDS
from .validation import choice


@dataclass(frozen=True)
class Recipe:
    """Training defaults that follow from the reward.

    :param action_weight: w_a of the action term (eq. 6).
    :param observation: ``"paper"`` or ``"relative"`` (see :class:`~sb3_flocking.AESFlockEnv`).
    :param max_grad_norm: clip each network's gradient to this norm; 0 clips nothing.
    :param n_envs: swarms stepped together in training.
    """

    action_weight: float
    observation: str
    max_grad_norm: float
    n_envs: int


#: The paper's set-up (section IV).
PAPER_RECIPE = Recipe(action_weight=1.0, observation=OBSERVATION_OF_REWARD["paper"],
                      max_grad_norm=0.0, n_envs=1)
#: This package's recipe for ``reward="flocking"`` (the module docstring says why).
FLOCKING_RECIPE = Recipe(action_weight=0.0, observation=OBSERVATION_OF_REWARD["flocking"],
                         max_grad_norm=10.0, n_envs=4)

RECIPES: dict[str, Recipe] = {"paper": PAPER_RECIPE, "flocking": FLOCKING_RECIPE}
assert tuple(RECIPES) == REWARDS
#: The training settings that the reward's recipe sets where they are None (the observation
#: is the env's, :class:`~sb3_flocking.FlockConfig`).
BY_REWARD: tuple[str, ...] = ("action_weight", "max_grad_norm", "n_envs")


def recipe(reward: str) -> Recipe:
    """The :class:`Recipe` of ``reward``; ``ValueError`` naming ``reward`` otherwise."""
    return RECIPES[choice("reward", reward, REWARDS)]


def with_recipe(reward: str, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` with each :data:`BY_REWARD` setting that is None (or absent) taken from
    ``reward``'s recipe: the one place where a training setting follows the reward, for
    :class:`~sb3_flocking.train_config.TrainConfig` and :func:`~sb3_flocking.paper_ddpg`
    alike."""
    defaults = recipe(reward)
    out = dict(values)
    for name in BY_REWARD:
        if out.get(name) is None:
            out[name] = getattr(defaults, name)
    return out
