"""rl-zoo3 hyperparameter files shipped with sb3-flocking (see ``docs/sweeps.md``).

``ddpg.yml`` is the paper's DDPG set-up for every registered env (with its reward's recipe). Give rl-zoo3 the file,
``-conf <path>`` (:data:`DDPG_FILE`; ``python -m sb3_flocking.zoo`` prints it), or this
package, ``-conf sb3_flocking.hyperparams``: rl-zoo3 then reads :data:`hyperparams`.

Both are built from :mod:`sb3_flocking.settings` (:func:`ddpg_hyperparams`): the file is
written by ``python -m sb3_flocking.hyperparams`` (:func:`ddpg_yaml`), so a default changed
in the settings is one command away from the file, and ``tests/test_zoo.py`` checks that the
shipped file is the one the settings give.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..envs.registry import ENV_IDS, ENV_KWARGS
from ..envs.config import FlockConfig
from ..recipes import recipe, with_recipe
from ..settings import TRAIN

#: The DDPG hyperparameter file.
DDPG_FILE = Path(__file__).resolve().with_name("ddpg.yml")
#: ``info`` keys that ``monitor_kwargs`` asks Monitor to log at each episode's end.
MONITOR_INFO_KEYWORDS: tuple[str, ...] = (
    "global_force", "alignment", "polarisation", "mean_strain", "time_to_flock", "flocked",
    "action_reward",
)
#: ... and those of the envs that track the shape criterion (the v1 ids).
SHAPE_INFO_KEYWORDS: tuple[str, ...] = ("flocked_shape", "time_to_flock_shape")
_NOISE = {"ou": "ornstein-uhlenbeck", "normal": "normal"}

_HEADER = """\
# rl-zoo3 hyperparameters of the paper's DDPG set-up (Bezcioglu et al. 2021, IV-D), the same
# as sb3_flocking.paper_ddpg and `sb3-flocking train`. Written from sb3_flocking/settings.py by
# `python -m sb3_flocking.hyperparams`: change a value there, not here. Train and replay with
# (docs/sweeps.md):
#
#   python -m rl_zoo3.train --algo ddpg --env AESFlock-v0 --gym-packages sb3_flocking \\
#       -conf "$(python -m sb3_flocking.zoo)"     # this file; or: -conf sb3_flocking.hyperparams
#   python -m rl_zoo3.enjoy --algo ddpg --env AESFlock-v0 --gym-packages sb3_flocking \\
#       -f logs/ --no-render -n 1000
#
# policy: FlockPolicy (paper CNN, paper init, SGD with momentum), loaded by its dotted path;
#   the v1 ids add the flocking recipe's policy_kwargs (Adam, the actor's own rate, ...).
# env_wrapper: sb3_flocking.zoo.action_mean_reward adds eq. 6's w_a * mean(a_norm) term *inside*
#   rl-zoo3's Monitor (a plain ActionMeanReward there would sit outside it, and the logged
#   returns would miss the term the agent trains on).
# env_kwargs: reward_weights = (w_F, w_psi) of eq. 6 (paper: w_F in [10, 20], w_psi = 1).
# noise: OU with rl-zoo3's and SB3's theta and dt (as paper_ddpg); noise_std in SB3's
#   normalised action space [-1, 1]. The v1 ids' recipe explores with noise="swarm", which
#   rl-zoo3 cannot name: the callback sb3_flocking.zoo.ExplorationNoise builds it at the start
#   of training as paper_ddpg does (one draw per swarm and decision). The v1 ids imitate
#   the package's law of their mode (the individual ids the local feedback law, with the fold
#   repair; the collective ids the best constant gains): the callback sb3_flocking.zoo.Imitate
#   clones the actor and attaches them at the start of training.
"""


def ddpg_hyperparams() -> dict[str, Any]:
    """The file's contents: every env id with the paper's set-up, from the settings, and the
    recipe of the id's reward (:mod:`sb3_flocking.recipes`: the v1 ids train on
    ``reward="flocking"`` with w_a 0, gradient clipping, four swarms, Adam at 1e-3 with the
    actor at 1e-4 and the saturation penalty, for 60,000 steps; rl-zoo3 has its own
    evaluation callback in place of the recipe's model selection)."""
    return {env_id: _hyperparams(FlockConfig(**ENV_KWARGS[env_id])) for env_id in ENV_IDS}


def _hyperparams(config: FlockConfig) -> dict[str, Any]:
    r = recipe(config.reward)
    shape = config.criterion == "shape"
    own = with_recipe(config, {})
    robot_head = own["robot_head"]
    keywords = MONITOR_INFO_KEYWORDS + (SHAPE_INFO_KEYWORDS if shape else ())
    hp: dict[str, Any] = {
        "n_timesteps": float(r.total_steps),
        "policy": "sb3_flocking.policies.FlockPolicy",
        "learning_rate": r.learning_rate,
        "batch_size": TRAIN.batch_size,
        "buffer_size": TRAIN.buffer_size,
        "learning_starts": TRAIN.learning_starts,
        "tau": TRAIN.tau,
        "gamma": TRAIN.gamma,
        "env_wrapper": [{"sb3_flocking.zoo.action_mean_reward": {"weight": r.action_weight}}],
        "env_kwargs": {"reward_weights": list(TRAIN.reward_weights)},
        "monitor_kwargs": f"dict(info_keywords={keywords!r})",
        "callback": ["sb3_flocking.zoo.FlockSpecCallback"],
    }
    if own["noise"] in _NOISE:  # one that rl-zoo3 names
        hp["noise_type"], hp["noise_std"] = _NOISE[own["noise"]], own["noise_sigma"]
    elif own["noise"] != "none":  # built as paper_ddpg builds it, by a callback
        hp["callback"].append({"sb3_flocking.zoo.ExplorationNoise": {
            "noise": own["noise"], "sigma": own["noise_sigma"],
            "robot_sigma": own["noise_robot_sigma"]}})
    if own["imitation"]:  # the package's law, cloned and attached by a callback
        hp["callback"].append({"sb3_flocking.zoo.Imitate": {
            "weight": TRAIN.imitation_weight, "clone_epochs": TRAIN.clone_epochs,
            "clone_swarms": TRAIN.clone_swarms, "fold_repair": own["fold_repair"]}})
    if r.n_envs != 1:
        hp["n_envs"] = r.n_envs
    # FlockPolicy's arguments for the recipe's deviations (rl-zoo3 evaluates the text with
    # torch as ``th``), as sb3_flocking.ddpg.flock_policy_kwargs gives them to paper_ddpg.
    policy = []
    if r.optimizer == "adam":
        policy.append("optimizer_class=th.optim.Adam")
    if r.max_grad_norm:
        policy.append(f"max_grad_norm={r.max_grad_norm!r}")
    if r.actor_learning_rate is not None and r.actor_learning_rate != r.learning_rate:
        policy.append(f"actor_learning_rate={r.actor_learning_rate!r}")
    if r.actor_saturation_penalty:
        policy.append(f"actor_saturation_penalty={r.actor_saturation_penalty!r}")
    if robot_head:
        policy.append(f"robot_head={robot_head!r}")
    if policy:
        hp["policy_kwargs"] = f"dict({', '.join(policy)})"
    return hp


def ddpg_yaml() -> str:
    """The text of ``ddpg.yml``: the header, then each env id with one line per key, each
    value written as JSON (which YAML reads as it is)."""
    lines = []
    for env_id, hp in ddpg_hyperparams().items():
        lines += ["", f"{env_id}:", *(f"  {key}: {json.dumps(value)}" for key, value in hp.items())]
    return _HEADER + "\n".join(lines) + "\n"


def __getattr__(name: str) -> Any:
    if name == "hyperparams":  # what ``-conf sb3_flocking.hyperparams`` reads
        return ddpg_hyperparams()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
