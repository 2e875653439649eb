"""Exploration noise of the agent, in SB3's normalised action space [-1, 1]: the paper's
Ornstein-Uhlenbeck process, Gaussian noise, and :class:`SwarmActionNoise`, Gaussian noise that
the robots share (the flocking recipe's, :mod:`sb3_flocking.recipes`). SB3 glue (layer 4), so
that both :func:`~sb3_flocking.paper_ddpg` and rl-zoo3's callback
(:class:`~sb3_flocking.zoo.ExplorationNoise`) build the same noise.
"""

from __future__ import annotations

from typing import Literal

import colorednoise
import numpy as np
from stable_baselines3.common.noise import (
    ActionNoise,
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
    VectorizedActionNoise,
)

from .recipes import SWARM_NOISES
from .settings import TRAIN
from .train_config import NOISE_TYPES, check_noise_robot_sigma
from .validation import choice, integer
from .validation import finite as _finite

NoiseType = Literal["ou", "normal", "swarm", "pink", "none"]


class SwarmActionNoise(ActionNoise):
    """Gaussian exploration noise drawn afresh at every decision, one triple that every robot
    shares plus each robot's own: robot i's noise on (k, beta, alpha) is eps + eta_i, with
    eps ~ N(0, sigma^2) once per decision and eta_i ~ N(0, robot_sigma^2) per robot.

    Independent per-robot noise (``"normal"`` in the individual mode) moves the swarm's mean
    gains by only sigma / sqrt(N), so the swarm explores sqrt(N) times less than the
    collective mode does at the same sigma; the shared draw gives the swarm the collective mode's
    exploration and ``robot_sigma`` the robots' differences. With one triple (the collective
    mode) it is ``NormalActionNoise(sigma)``. Drawn from numpy's global RNG, as SB3's
    ``NormalActionNoise`` is (seeded by the model's seed).

    With ``colour`` > 0 the shared draw is coloured instead (``"pink"``: colour 1): each
    episode's ``horizon`` draws are one Gaussian series of unit variance whose power falls
    as 1 / f^colour (Eberhard et al., "Pink noise is all you need", ICLR 2023; drawn by the
    ``colorednoise`` package), between white noise (0) and a random walk (2), so that a
    change of the gains is held for a while but not for the whole episode as the OU process
    holds it.

    :param action_dim: size of the action, 3 per robot (robot-major: k, beta, alpha).
    :param sigma: scale of the shared draw.
    :param robot_sigma: scale of each robot's own draw (ignored with one triple).
    :param colour: exponent of the shared draw's power spectrum; 0: white.
    :param horizon: decisions per episode, the coloured series' length.
    """

    def __init__(self, action_dim: int, sigma: float, robot_sigma: float = 0.0,
                 colour: float = 0.0, horizon: int = TRAIN.episode_steps) -> None:
        if action_dim % 3:
            raise ValueError(f"action_dim must be 3 per robot, got {action_dim!r}")
        self.n_robots = action_dim // 3
        self.sigma = _finite("noise_sigma", sigma, non_negative=True)
        self.robot_sigma = _finite("noise_robot_sigma", robot_sigma, non_negative=True)
        self.colour = _finite("colour", colour, non_negative=True)
        self.horizon = integer("horizon", horizon, 1)
        if self.colour > 0 and self.horizon < 2:
            raise ValueError("pink noise needs a horizon of at least 2 steps (the episode "
                             f"length, episode_steps), got horizon={horizon!r}")
        self._series = np.zeros((3, 0))
        self._next = 0
        super().__init__()

    def reset(self) -> None:
        """A new episode: a new coloured series (SB3 calls it at each episode's end)."""
        self._next = self._series.shape[1]

    def _shared(self) -> np.ndarray:
        if not self.colour:
            return np.random.normal(0.0, self.sigma, size=3)
        if self._next >= self._series.shape[1]:
            # seeded from numpy's global RNG, as the white draws are (the model's seed)
            self._series = colorednoise.powerlaw_psd_gaussian(
                self.colour, (3, self.horizon), random_state=np.random.randint(2**31))
            self._next = 0
        self._next += 1
        return self.sigma * self._series[:, self._next - 1]

    def __call__(self) -> np.ndarray:
        shared = self._shared()
        if self.n_robots == 1:  # float32, as SB3's noises: NormalActionNoise's very draws
            return shared.astype(np.float32)
        own = np.random.normal(0.0, self.robot_sigma, size=(self.n_robots, 3))
        return (own + shared).reshape(-1).astype(np.float32)

    def __repr__(self) -> str:
        return (f"SwarmActionNoise(sigma={self.sigma}, robot_sigma={self.robot_sigma}, "
                f"colour={self.colour})")


def make_action_noise(
    noise: NoiseType,
    action_dim: int,
    sigma: float = TRAIN.noise_sigma,
    n_envs: int = 1,
    theta: float = TRAIN.ou_theta,
    robot_sigma: float = TRAIN.noise_robot_sigma,
    horizon: int = TRAIN.episode_steps,
) -> ActionNoise | None:
    """Exploration noise in SB3's normalised action space [-1, 1].

    :param noise: ``"ou"`` (Ornstein-Uhlenbeck, theta 0.15, dt 1e-2), ``"normal"`` (Gaussian,
        independent in every action), ``"swarm"`` (Gaussian, a draw shared by the robots plus
        each robot's own: :class:`SwarmActionNoise`), ``"pink"`` (the same with a pink shared
        draw over each episode) or ``"none"``.
    :param action_dim: size of the action.
    :param sigma: noise scale (default 0.2, i.e. 10 % of each gain's range); of the shared
        draw for ``"swarm"``.
    :param n_envs: wraps the noise in ``VectorizedActionNoise`` when > 1.
    :param theta: OU mean reversion.
    :param robot_sigma: the per-robot scale of ``"swarm"`` and ``"pink"``; 0 for the others.
    :param horizon: decisions per episode (``"pink"``'s series).
    """
    noise = choice("noise", noise, NOISE_TYPES)
    sigma = _finite("noise_sigma", sigma, non_negative=True)
    robot_sigma = check_noise_robot_sigma(noise, robot_sigma)
    if noise == "none":
        return None
    mean, scale = np.zeros(action_dim), np.full(action_dim, sigma)
    base: ActionNoise
    if noise == "ou":
        base = OrnsteinUhlenbeckActionNoise(mean, scale, theta=_finite("theta", theta),
                                            dt=TRAIN.ou_dt)
    elif noise in SWARM_NOISES:
        base = SwarmActionNoise(action_dim, sigma, robot_sigma, colour=float(noise == "pink"),
                                horizon=horizon)
    else:
        base = NormalActionNoise(mean, scale)
    return VectorizedActionNoise(base, n_envs) if n_envs > 1 else base
