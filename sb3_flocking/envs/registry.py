"""The registered environment ids: the paper's task (``-v0``) and the real-flock task
(``-v1``), each for N in {25, 100} x action mode.

Declared here, below everything that names them (the package's ``__init__`` registers them,
the rl-zoo3 file lists them). Gymnasium's convention: a new version of a task is a new id,
and the old id keeps its behaviour. ``-v0`` is the paper's set-up, bit for bit: the
4-neighbour lattice, one explicit Euler step of dt = 1 per decision, the order criterion
(polarisation and strain), 1000-step episodes. ``-v1`` is a flock that keeps its shape: the
triangular lattice, Heun's method at dt = 0.25, a decision every 10 time units, the
shape criterion and ``reward="flocking"`` (docs/v1.md, "The v1 task").
"""

from __future__ import annotations

from typing import Any

from ..settings import TRAIN
from ..validation import integer

#: The physics and criterion of every ``-v1`` env (docs/v1.md, "The v1 task").
V1_PHYSICS: dict[str, Any] = dict(
    neighbours="triangular", integrator="heun", dt=0.25, decision_interval=10.0,
    criterion="shape", spring_gain="link",
)
#: The same settings of every ``-v0`` env: the paper's (FlockConfig's defaults).
V0_PHYSICS: dict[str, Any] = dict(
    neighbours="lattice4", integrator="euler", dt=1.0, decision_interval=None,
    criterion="order", spring_gain="robot",
)
#: Simulated time of a ``-v1`` episode, per swarm size: a larger sheet takes longer to order.
V1_EPISODE_TIME: dict[int, float] = {25: 1000.0, 100: 1000.0}

_CASES = {"AESFlock": (25, "collective"), "AESFlockIndividual": (25, "individual"),
          "AESFlock100": (100, "collective"), "AESFlock100Individual": (100, "individual")}

#: id -> the :class:`~sb3_flocking.FlockConfig` arguments it stands for.
ENV_KWARGS: dict[str, dict[str, Any]] = {
    **{f"{name}-v0": dict(n_robots=n, action_mode=mode) for name, (n, mode) in _CASES.items()},
    **{f"{name}-v1": dict(n_robots=n, action_mode=mode, reward="flocking", **V1_PHYSICS)
       for name, (n, mode) in _CASES.items()},
}
#: The registered environment ids.
ENV_IDS: tuple[str, ...] = tuple(ENV_KWARGS)
#: The paper's ids.
V0_IDS: tuple[str, ...] = tuple(i for i in ENV_IDS if i.endswith("-v0"))
#: The real-flock ids.
V1_IDS: tuple[str, ...] = tuple(i for i in ENV_IDS if i.endswith("-v1"))
#: Episode length of the registered v0 envs, in steps (= time units at dt = 1).
MAX_EPISODE_STEPS: int = TRAIN.episode_steps
#: Episode length of each registered env, in env steps (decisions).
EPISODE_STEPS: dict[str, int] = {
    env_id: MAX_EPISODE_STEPS if env_id in V0_IDS else round(
        V1_EPISODE_TIME[kw["n_robots"]] / kw["decision_interval"])
    for env_id, kw in ENV_KWARGS.items()
}
#: Where Gymnasium finds the env class.
ENTRY_POINT = "sb3_flocking.envs:AESFlockEnv"


def registered_id(config: Any) -> str | None:
    """The registered id of the task that ``config`` (a FlockConfig) is, None if none: a
    config that differs from an id's only in the reward, its weights, the observation or
    their strengths belongs to the id of its physics, swarm and mode (a ``-v0`` id: the
    paper's physics, :data:`V0_PHYSICS`)."""
    for env_id, kw in ENV_KWARGS.items():
        task = {k: v for k, v in kw.items() if k != "reward"}  # the reward is not the task
        physics = {} if env_id in V1_IDS else V0_PHYSICS
        if all(getattr(config, k) == v for k, v in {**task, **physics}.items()):
            return env_id
    return None


def default_episode_steps(config: Any) -> int:
    """The episode length of ``config``'s task, in env steps: its registered id's
    (:data:`EPISODE_STEPS`: 1000 on v0, 100 on v1), else as many steps as last the paper's
    1000 time units (``FlockConfig.time_per_step`` each)."""
    env_id = registered_id(config)
    if env_id is not None:
        return EPISODE_STEPS[env_id]
    return max(1, round(MAX_EPISODE_STEPS / config.time_per_step))


def episode_length(config: Any, episode_steps: int | None) -> int:
    """``episode_steps`` (an int of at least 1), or where it is None the length of
    ``config``'s task (:func:`default_episode_steps`: 100 decisions on v1, 1000 on v0)."""
    if episode_steps is None:
        return default_episode_steps(config)
    return integer("episode_steps", episode_steps, 1)


def env_kwargs(env_id: str) -> dict[str, Any]:
    """The arguments of a registered id (a copy); ``ValueError`` naming the ids otherwise."""
    if env_id not in ENV_KWARGS:
        raise ValueError(f"env_id must be one of {list(ENV_IDS)}, got {env_id!r}")
    return dict(ENV_KWARGS[env_id])
