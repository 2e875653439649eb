"""``AESFlockVecEnv``: B flocking envs in one process, stepped as one batch of swarms.

It is an SB3 :class:`~stable_baselines3.common.vec_env.VecEnv` over
:class:`~sb3_flocking.envs.core.SwarmBatch`, the core that :class:`AESFlockEnv` runs with
B = 1, so the physics, the metrics and the ``info`` are the same code. Each sub-env keeps its
own random generator, seeded as Gymnasium's ``Env.reset(seed=...)`` seeds one, so that after
``seed(s)`` sub-env i follows ``gym.make("AESFlock-v0", ...)`` reset with seed ``s + i``, step
for step, as SB3's ``DummyVecEnv`` of such envs would: the same observations, rewards and
dones to the last bit, and the same infos (to the last bit with lattice links; with radius
links, whose swarms own different numbers of links, the batch sums the mean strain in another
order than a lone swarm: tests allow 1e-12 there).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from ..validation import integer
from .core import SwarmBatch
from .flock_env import AESFlockEnv, _state_options, reset_info, step_infos
from .registry import default_episode_steps, env_kwargs
from .rendering import close_window, show_frame


class FlockSubEnv(gym.Env):
    """Sub-env ``index`` of an :class:`AESFlockVecEnv`, as ``get_attr``, ``set_attr`` and
    ``env_method`` see it (SB3's ``DummyVecEnv`` calls these on its envs).

    It reads and resets its own swarm of the batch and has the state attributes of
    :class:`AESFlockEnv` (docs/environment.md, "Options and state") and its own ``np_random``. It cannot step alone:
    the swarms of a batch step together, through the VecEnv's ``step``.

    :param owner: the vectorised env it belongs to.
    :param index: its position in the batch.
    """

    metadata = AESFlockEnv.metadata

    def __init__(self, owner: AESFlockVecEnv, index: int) -> None:
        self._owner = owner
        self._batch = owner._batch
        self.index = index
        self.config = owner.config
        self.render_mode = owner.render_mode
        self.observation_space = owner.observation_space
        self.action_space = owner.action_space
        n = self.config.n_robots
        self._robots = slice(index * n, (index + 1) * n)

    # ------------------------------------------------------------------ state (docs/environment.md)

    @property
    def positions(self) -> np.ndarray:
        """(N, 2) float64 robot positions (a copy)."""
        return self._batch.positions[self._robots].copy()

    @property
    def headings(self) -> np.ndarray:
        """(N,) float64 headings in [-pi, pi) (a copy)."""
        return self._batch.headings[self._robots].copy()

    @property
    def links(self) -> np.ndarray:
        """(M, 2) int links (i, j), i < j, in this swarm's own robot indices."""
        return self._batch.swarm_links(self.index)[0]

    @property
    def rest_lengths(self) -> np.ndarray:
        """(M,) float64 rest lengths l_ij."""
        return self._batch.swarm_links(self.index)[1]

    @property
    def gains(self) -> np.ndarray:
        """(N, 3) float64 (k, beta, alpha) applied at the last step, after clipping (a copy)."""
        total = self._batch.n_swarms * self.config.n_robots  # B = 1 keeps shared gains as (1,)
        return np.stack([np.broadcast_to(g, total)[self._robots] for g in self._batch.gains], axis=1)

    @property
    def elapsed_steps(self) -> int:
        """Steps taken since this sub-env's last reset."""
        return int(self._owner._elapsed[self.index])

    # ------------------------------------------------------------------ gym API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset this swarm only, as :meth:`AESFlockEnv.reset` does; the others are untouched.

        :param seed: seeds this sub-env's generator (as ``gymnasium.Env.reset`` does).
        :param options: ``{"positions": (N, 2), "headings": (N,)}``, either optional.
        :return: this sub-env's observation and reset info.
        """
        self._reset_state(seed, options)
        info = reset_info(*self._batch.order_and_strain(), self.index, self._batch.track_shape)
        return self._batch.observation()[self.index], info

    def _reset_state(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """Reset the swarm and its step count; the caller computes observation and info."""
        super().reset(seed=seed)
        positions, headings = _state_options(options, self.config.n_robots)
        self._batch.reset_swarm(self.index, self.np_random, positions, headings)
        self._owner._elapsed[self.index] = 0

    def step(self, action: Any) -> Any:
        raise NotImplementedError(
            "the swarms of an AESFlockVecEnv step together: call the VecEnv's step(actions)"
        )

    def render(self) -> np.ndarray | None:
        """This swarm's frame (HxWx3 uint8) when ``render_mode="rgb_array"``, else ``None``."""
        if self.render_mode != "rgb_array":
            gym.logger.warn(
                f"render() needs render_mode='rgb_array', this sub-env has {self.render_mode!r}"
            )
            return None
        if self._batch.topology is None:  # as AESFlockEnv says it (no links to draw yet)
            raise RuntimeError("render() called before reset(): reset the vec env first")
        return self._owner._renderer.draw(self.positions, self.headings, self.links,
                                          self._batch.caption(self.index))


class AESFlockVecEnv(VecEnv):
    """``num_envs`` :class:`AESFlockEnv` swarms stepped in one numpy call per step.

    A drop-in for ``DummyVecEnv([lambda: gym.make("AESFlock-v0", **env_kwargs)] * num_envs)``
    that gives the same observations, rewards (float32), dones and infos, 5 to 7x faster
    from B = 16 on (``benchmarks/bench_vec.py``, ``docs/performance.md``). One difference:
    ``gym.make`` keeps the id's registered length (1000 steps on v0, 100 on v1) whatever
    ``env_kwargs`` say, while ``max_episode_steps="task"`` follows the config's time step
    (v0 at ``dt=0.5``: 2000 steps, the task's 1000 time units); pass ``max_episode_steps``
    to have the id's.

    * ``seed(s)`` then ``reset()``: sub-env i starts as ``AESFlockEnv(**env_kwargs)`` reset
      with ``seed=s + i``; ``set_options`` passes reset options (``positions``, ``headings``)
      per sub-env. Seeds and options are used by the next ``reset()`` only.
    * A sub-env whose swarm diverged (``terminated``) or that reached ``max_episode_steps``
      (``truncated``) is reset at once, without a seed (its generator goes on). Its info then
      holds ``terminal_observation`` (the last observation of the episode) and
      ``TimeLimit.truncated`` (truncated and not terminated, as SB3 expects) is in every info.
    * ``get_attr``, ``set_attr`` and ``env_method`` act on :class:`FlockSubEnv` objects, one per
      sub-env, with the state attributes of :class:`AESFlockEnv` (``positions``, ``headings``,
      ``links``, ``rest_lengths``, ``gains``, ``config``, ``np_random``, ...) and its ``reset``
      and ``render`` (not ``step``: the swarms step together).

    :param num_envs: number of sub-envs (swarms) B.
    :param max_episode_steps: truncate episodes after this many steps; ``"task"`` (the
        default): the length of the config's task (100 decisions on v1, 1000 steps on v0:
        :func:`~sb3_flocking.envs.registry.default_episode_steps`); ``None`` never truncates.
    :param track_shape: follow the shape criterion (``info["flocked_shape"]``,
        ``info["time_to_flock_shape"]``) in a v0 env too (v1 envs always do; see
        :class:`~sb3_flocking.envs.core.SwarmBatch`).
    :param env_kwargs: the arguments of :class:`AESFlockEnv`: ``config``, a
        :class:`FlockConfig` (held as it is), or its fields (``n_robots``, ``action_mode``,
        ``reward_weights``, ...); ``render_mode`` may be ``None`` or ``"rgb_array"``
        (``render(mode="human")`` then shows the tiled frames in a matplotlib window).
    """

    def __init__(
        self, num_envs: int, max_episode_steps: int | Literal["task"] | None = "task",
        track_shape: bool | None = None, **env_kwargs: Any
    ) -> None:
        num_envs = integer("num_envs", num_envs, 1)
        if max_episode_steps is not None and max_episode_steps != "task":
            if isinstance(max_episode_steps, str):
                raise ValueError("max_episode_steps must be an int >= 1, \"task\" (the task's "
                                 f"length) or None (no limit), got {max_episode_steps!r}")
            max_episode_steps = integer("max_episode_steps", max_episode_steps, 1)
        if env_kwargs.get("render_mode") == "human":
            raise ValueError(
                "AESFlockVecEnv supports render_mode=None or 'rgb_array'; with 'rgb_array', "
                "render(mode='human') shows the tiled frames of all sub-envs"
            )
        template = AESFlockEnv(**env_kwargs)  # validates every argument as the single env does
        self.config = template.config
        if max_episode_steps == "task":
            max_episode_steps = default_episode_steps(self.config)
        self.max_episode_steps: int | None = max_episode_steps
        self.render_mode = template.render_mode
        self.observation_space = template.observation_space
        self.action_space = template.action_space
        self._renderer = template._renderer
        self._window: Any = None
        self._batch = SwarmBatch(self.config, n_swarms=num_envs, track_shape=track_shape)
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._action_shape = (num_envs, *self.action_space.shape)
        self._actions: np.ndarray | None = None
        self.envs = [FlockSubEnv(self, b) for b in range(num_envs)]
        super().__init__(num_envs, template.observation_space, template.action_space)
        self.metadata = AESFlockEnv.metadata  # as DummyVecEnv takes its envs' metadata

    @classmethod
    def make(cls, env_id: str, num_envs: int, **overrides: Any) -> AESFlockVecEnv:
        """``num_envs`` swarms of a registered id (``"AESFlock-v0"``, ``"AESFlock-v1"``, ...)
        with its episode length; ``overrides`` change its :class:`FlockConfig` arguments (and
        the length, where they make another task:
        :func:`~sb3_flocking.envs.registry.default_episode_steps`)."""
        # the length: the task's, the default; a config= is checked against the id's arguments
        return cls(num_envs, **{**env_kwargs(env_id), **overrides})

    # ------------------------------------------------------------------ VecEnv API

    def reset(self) -> VecEnvObs:
        """Reset every sub-env, with the seeds and options set since the last reset."""
        for env, seed, options in zip(self.envs, self._seeds, self._options):
            env._reset_state(seed, options or None)
        self._reset_seeds()
        self._reset_options()
        self._set_reset_infos(range(self.num_envs))
        return self._batch.observation()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions)")
        batch = self._batch
        actions = batch.check_action(self._actions, self._action_shape)
        self._actions = None
        m = batch.step(batch.robot_gains(actions), [env.np_random for env in self.envs])
        obs = m.observation
        self._elapsed += 1
        terminated = m.diverged
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=bool)
        else:
            truncated = self._elapsed >= self.max_episode_steps
        dones = terminated | truncated
        infos = step_infos(m, batch)
        for info, time_limit in zip(infos, (truncated & ~terminated).tolist()):
            info["TimeLimit.truncated"] = time_limit
        if dones.any():
            ended = np.flatnonzero(dones).tolist()
            for b in ended:
                infos[b]["terminal_observation"] = obs[b].copy()
                self.envs[b]._reset_state(None, None)
            self._set_reset_infos(ended)
            obs[ended] = batch.observation()[ended]
        return obs, m.reward.astype(np.float32), dones, infos

    def _set_reset_infos(self, swarms: Sequence[int]) -> None:
        """``reset_infos`` of the swarms just reset, from one batch evaluation."""
        phi, strain = self._batch.order_and_strain()
        for b in swarms:
            self.reset_infos[b] = reset_info(phi, strain, b, self._batch.track_shape)

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The sub-envs' frames tiled into one (``render_mode="rgb_array"``); with
        ``mode="human"``, shown in a matplotlib window as :class:`AESFlockEnv` shows its own
        (SB3's VecEnv would need OpenCV for that)."""
        if mode != "human" or self.render_mode != "rgb_array":
            return super().render(mode)
        frame = super().render("rgb_array")
        self._window = show_frame(self._window, frame, self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Close the ``render(mode="human")`` window, if one is open; nothing else to release."""
        if self._window is not None:
            close_window(self._window)
            self._window = None

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but this method assumes it is "
                "`rgb_array` to obtain images."
            )
            return [None for _ in self.envs]
        return [env.render() for env in self.envs]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """``attr_name`` of each :class:`FlockSubEnv` in ``indices`` (all by default)."""
        return [env.get_wrapper_attr(attr_name) for env in self._get_target_envs(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` on each :class:`FlockSubEnv` in ``indices`` (all by default)."""
        for env in self._get_target_envs(indices):
            setattr(env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call ``method_name`` of each :class:`FlockSubEnv` in ``indices`` (all by default)."""
        return [
            env.get_wrapper_attr(method_name)(*method_args, **method_kwargs)
            for env in self._get_target_envs(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """Whether each sub-env is wrapped in ``wrapper_class`` (SB3's ``is_wrapped`` of each):
        the sub-envs are bare, the time limit being the VecEnv's own, so it is False unless
        a caller wrapped one."""
        from stable_baselines3.common.env_util import is_wrapped

        return [is_wrapped(env, wrapper_class) for env in self._get_target_envs(indices)]

    def _get_target_envs(self, indices: VecEnvIndices) -> list[FlockSubEnv]:
        return [self.envs[i] for i in self._get_indices(indices)]
