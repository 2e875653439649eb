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
- ``optimizer="adam"``, ``learning_rate`` 1e-3 (the critic's) and ``actor_learning_rate``
  1e-4: Lillicrap et al.'s DDPG rates. With the paper's SGD at 1e-4 the v1 agents flock but
  take twice the best constant gains' time; with one Adam rate for both networks the actor's
  tanh runs into a corner of the box and some seeds never leave it (docs/training.md,
  "DDPG on v1").
- ``actor_saturation_penalty`` 1: a penalty on the actor's pre-tanh outputs beyond +-3,
  against the same saturation (the probes: 99, 84 % flocked over two seeds without it at
  30,000 steps, 99 and 97 % with it at 60,000).
- ``total_steps`` 60,000 and ``select_every`` 5,000: the v1 agents reach their best within
  60,000 steps and then drift (seed 0: 99 % flocked at 60,000, 94 % at 100,000), so the run
  is shorter and keeps the policy that did best on validation swarms
  (:mod:`sb3_flocking.selection`), as ``best_model.zip``.
- ``robot_head`` 64, in the individual mode: the robots share one actor head
  (:class:`~sb3_flocking.policies.RobotHeadActor`) instead of the paper's 3N separate outputs,
  each of which only that robot's small share of the swarm's return trains (100 held-out
  swarms, with the OU noise of the time: N = 25, seeds 0 / 1 / 2, 97 / 87 / 88 % flocked,
  against 3 / 13 / 0 % with the paper's outputs; N = 100, seeds 0 / 1, 90 / 77 % against
  0 / 0 %; docs/v1_agents.md).
- ``noise="swarm"``, ``noise_sigma`` 0.3, ``noise_robot_sigma`` 0.1: Gaussian exploration
  drawn afresh at every decision, one triple shared by the robots plus 0.1 per robot
  (:class:`~sb3_flocking.noise.SwarmActionNoise`; in the collective mode it is Gaussian noise
  of 0.3), in place of the paper's OU process. The OU process is close to one offset held
  for a whole episode, so it explores constant gains, and the agents learned the α corner of
  the box, where sheets that turn in place are never answered; noise at every decision lets
  the critic learn what each state calls for. The same seeds, 100 held-out swarms at
  N = 25, without imitation (the recipe of the time): 96 / 98 / 99 % flocked (collective)
  and 99 / 97 / 98 % (individual), against OU's
  93 / 95 / 92 % and 97 / 87 / 88 % (docs/v1_agents.md, "Exploration").
- ``imitation`` and ``fold_repair``, in the individual mode on the relative observation of a
  triangular sheet (where :data:`~sb3_flocking.local_feedback.V1_LOCAL_LAW` was searched):
  the actor is cloned from that local feedback law and held near it by an imitation term
  (:mod:`sb3_flocking.imitation`), and the corners of a turned-over cell of an aligned swarm
  get the repair's gains (:mod:`sb3_flocking.fold_repair`). Without them DDPG flocks the
  100 held-out swarms in 1.15 to 1.39 times the best constant gains' time at N = 25 and as
  often as they do at N = 100; with them, 99 / 100 / 100 % in 0.37 to 0.43 times at N = 25,
  and 100 / 99 % (the best constant gains: 97 %) in 0.25 and 0.24 times at N = 100
  (docs/v1_agents.md, "Fold repair"). The repair follows the imitation: on the slow agents
  trained without it, it helps some and harms others.
- ``imitation`` in the collective mode, on the same observation and sheet: the actor is cloned
  from the best constant gains (:data:`~sb3_flocking.local_feedback.V1_CONSTANT_LAW`) and held
  near them. Shared gains have no reactive law faster than those (docs/v1_agents.md, "How
  fast can a policy flock a swarm?"), and without the term DDPG leaves them for the corner
  of the box, where some sheets turn in place: at N = 100 85 / 89 % of the held-out swarms
  flocked against their 97 %, at N = 25 one seed of three at twice their time
  (docs/v1_agents.md, "DDPG that imitates the best constant gains").

:class:`~sb3_flocking.train_config.TrainConfig` takes each of these from the reward's recipe
unless it is given; ``config.json`` records the values used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .envs.config import OBSERVATION_OF_REWARD, REWARDS, FlockConfig
from .settings import TRAIN
from .validation import choice, only_names


#: The noises with a part per robot (:class:`~sb3_flocking.noise.SwarmActionNoise`).
SWARM_NOISES: tuple[str, ...] = ("swarm", "pink")


@dataclass(frozen=True)
class Recipe:
    """Training defaults that follow from the reward.

    :param action_weight: w_a of the action term (eq. 6).
    :param observation: ``"paper"`` or ``"relative"`` (see :class:`~sb3_flocking.AESFlockEnv`).
    :param max_grad_norm: clip each network's gradient to this norm; 0 clips nothing.
    :param n_envs: swarms stepped together in training.
    :param optimizer: ``"sgd"`` (with momentum) or ``"adam"``.
    :param learning_rate: both networks', or the critic's when ``actor_learning_rate`` is given.
    :param actor_learning_rate: the actor's; None: ``learning_rate``.
    :param actor_saturation_penalty: weight of the penalty on a saturated actor; 0: none.
    :param total_steps: training length in env steps.
    :param select_every: env steps between judgements on validation swarms; 0: none.
    :param robot_head: hidden units of the individual mode's per-robot head, shared by the
        robots (:class:`~sb3_flocking.policies.RobotHeadActor`); 0: the paper's flat 3N
        outputs. Only the individual mode on a grid observation has one.
    :param noise: the exploration noise (``"ou"``, ``"normal"``, ``"swarm"``, ``"pink"`` or
        ``"none"``).
    :param noise_sigma: its scale in the normalised action space [-1, 1].
    :param noise_robot_sigma: ``"swarm"`` (and ``"pink"``) noise's per-robot part, in the
        per-robot action modes only.
    :param imitation: whether the actor imitates a local feedback law, where one can
        (:func:`imitates_by_default`).
    :param fold_repair: whether the fold repair acts on the actor's gains, where the actor
        imitates gains per robot.
    """

    action_weight: float
    observation: str
    max_grad_norm: float
    n_envs: int
    optimizer: str = TRAIN.optimizer
    learning_rate: float = TRAIN.learning_rate
    actor_learning_rate: float | None = None
    actor_saturation_penalty: float = TRAIN.actor_saturation_penalty
    total_steps: int = TRAIN.total_steps
    select_every: int = TRAIN.select_every
    robot_head: int = 0
    noise: str = TRAIN.noise
    noise_sigma: float = TRAIN.noise_sigma
    noise_robot_sigma: float = TRAIN.noise_robot_sigma
    imitation: bool = TRAIN.imitation
    fold_repair: bool = TRAIN.fold_repair


#: The paper's set-up (section IV).
PAPER_RECIPE = Recipe(action_weight=1.0, observation=OBSERVATION_OF_REWARD["paper"],
                      max_grad_norm=0.0, n_envs=1)
#: This package's recipe for ``reward="flocking"`` (the module docstring says why).
FLOCKING_RECIPE = Recipe(action_weight=0.0, observation=OBSERVATION_OF_REWARD["flocking"],
                         max_grad_norm=10.0, n_envs=4, optimizer="adam", learning_rate=1e-3,
                         actor_learning_rate=1e-4, actor_saturation_penalty=1.0,
                         total_steps=60_000, select_every=5_000, robot_head=64,
                         noise="swarm", noise_sigma=0.3, noise_robot_sigma=0.1,
                         imitation=True, fold_repair=True)

RECIPES: dict[str, Recipe] = {"paper": PAPER_RECIPE, "flocking": FLOCKING_RECIPE}
assert tuple(RECIPES) == REWARDS
#: The training settings that the reward's recipe sets where they are None (the observation
#: is the env's, :class:`~sb3_flocking.FlockConfig`).
BY_REWARD: tuple[str, ...] = ("action_weight", "max_grad_norm", "n_envs", "optimizer",
                               "learning_rate", "actor_learning_rate",
                               "actor_saturation_penalty", "total_steps", "select_every",
                               "robot_head", "noise", "noise_sigma", "noise_robot_sigma",
                               "imitation", "fold_repair")
#: The noise's settings: the recipe's only where the noise is the recipe's, else their
#: defaults (``noise="ou"`` alone is the paper's OU process, sigma 0.2).
NOISE_SETTINGS: tuple[str, ...] = ("noise_sigma", "noise_robot_sigma")


def recipe(reward: str) -> Recipe:
    """The :class:`Recipe` of ``reward``; ``ValueError`` naming ``reward`` otherwise."""
    return RECIPES[choice("reward", reward, REWARDS)]


def has_robot_head(config: FlockConfig) -> bool:
    """Whether ``config``'s actor can have a per-robot head: one triple of gains per robot
    and a grid observation, whose cell i is robot i."""
    return config.actions.per_robot and config.observation != "order"


#: The lattice of the laws that an actor imitates by default
#: (:func:`~sb3_flocking.local_feedback.package_law`, searched on v1's triangular sheet).
LAW_NEIGHBOURS = "triangular"


def imitates_by_default(config: FlockConfig) -> bool:
    """Whether an actor on ``config`` imitates the package's law of its mode when the
    recipe says so (:func:`~sb3_flocking.local_feedback.package_law`: the local feedback
    law for gains per robot, the best constant gains for shared ones): on the relative
    observation (which shows each heading) of the lattice the laws were searched on
    (:data:`LAW_NEIGHBOURS`)."""
    return config.observation == "relative" and config.neighbours == LAW_NEIGHBOURS


def with_recipe(config: FlockConfig, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` with each :data:`BY_REWARD` setting that is None (or absent) taken from the
    recipe of ``config``'s reward (``robot_head`` 0 where :func:`has_robot_head` is false;
    ``imitation`` true where ``values`` gives an ``imitation_law``, false where
    :func:`imitates_by_default` is not, and ``ValueError`` for a law with ``imitation``
    false; ``fold_repair`` only with ``imitation`` of gains per robot):
    the one place where a training setting follows the reward, for
    :class:`~sb3_flocking.train_config.TrainConfig` and :func:`~sb3_flocking.paper_ddpg`
    alike.

    :raises ValueError: for a name in ``values`` that is neither :data:`BY_REWARD`'s nor
        ``imitation_law`` (a misspelt one would be passed over, and the recipe's taken).
    """
    only_names("with_recipe's values", values, (*BY_REWARD, "imitation_law"))
    defaults = recipe(config.reward)
    out = dict(values)
    for name in BY_REWARD:
        if out.get(name) is None:
            out[name] = getattr(defaults, name)
    if values.get("robot_head") is None and not has_robot_head(config):
        out["robot_head"] = 0
    if values.get("imitation") is False and values.get("imitation_law") is not None:
        raise ValueError(f"imitation_law is given ({values['imitation_law']!r}) but imitation "
                         "is false: give one or the other")
    if values.get("imitation") is None:
        if values.get("imitation_law") is not None:  # a law given: the actor imitates it
            out["imitation"] = True
        elif not imitates_by_default(config):
            out["imitation"] = False
    if values.get("fold_repair") is None:  # the repair belongs to an imitating actor of robots
        out["fold_repair"] = bool(out["fold_repair"] and out["imitation"]
                                  and config.actions.per_robot)
    if out["noise"] != defaults.noise:  # another noise: its own defaults, not the recipe's
        for name in NOISE_SETTINGS:
            if values.get(name) is None:
                out[name] = getattr(TRAIN, name)
    if values.get("noise_robot_sigma") is None and (
            out["noise"] not in SWARM_NOISES or not config.actions.per_robot):
        out["noise_robot_sigma"] = 0.0  # one triple, or a noise without robots
    return out
