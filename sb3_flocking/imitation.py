"""The actor imitates a local feedback law: cloned from it before training, and held near it
by an imitation term in every actor step.

The local feedback law (:mod:`sb3_flocking.local_feedback`) flocks in half the time of the
best constant gains, and the paper's individual actor can hold it, but DDPG alone neither
finds it nor keeps it when started from it (docs/v1_agents.md, "A local feedback law").
TD3+BC (Fujimoto & Gu, 2021) adds ``W * mean((pi(s) - a) ** 2)`` to the actor's loss; here
``a`` is not a dataset's action but the law's action in the same state ``s``, the replay
minibatch's, so the term needs no stored demonstrations and holds wherever the agent goes.

The law reads each robot's heading relative to the swarm's mean heading and the sheet's
links (:func:`~sb3_flocking.physics.local_features`, whose features do not change when the
swarm turns): the relative observation shows the first in its theta channel (heading minus
the mean heading, over pi; cell i is robot i), and the links are the lattice's, fixed. So
:meth:`Imitation.targets` computes the law's actions from a minibatch of observations alone.
An actor of the collective mode, one triple for every robot, imitates the robots' mean gains
(``Imitation(shared=True)``); the recipe's collective law is the best constant gains
(:data:`~sb3_flocking.local_feedback.V1_CONSTANT_LAW`), a law of its bias alone, which DDPG
alone leaves for a corner of the box that loses sheets turning in place
(docs/v1_agents.md, "DDPG that imitates the best constant gains").

:class:`Imitation` is an argument of :class:`~sb3_flocking.FlockPolicy` (saved with the
policy's arguments, so a loaded or resumed model keeps the term); :func:`clone_actor` is
the behaviour cloning that :func:`~sb3_flocking.paper_ddpg` runs before training.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from torch import nn

from .envs.actions import ACTION_HIGH, law_weights, sigmoid_gains
from .physics import LOCAL_FEATURES, local_features
from .settings import TRAIN
from .validation import boolean, finite, integer


@dataclass(frozen=True)
class Imitation:
    """A local feedback law for the actor to imitate, and the term's weight.

    :param weights: the law's W, 3 rows (k, beta, alpha) of
        :data:`~sb3_flocking.physics.LOCAL_FEATURES` weights
        (:attr:`LocalFeedbackLaw.weights <sb3_flocking.local_feedback.LocalFeedbackLaw>`).
    :param links: the sheet's (M, 2) links on the robots' indices (the training env's, which
        may be larger than the swarm the law was searched on).
    :param weight: W, the term's weight (:data:`~sb3_flocking.settings.TRAIN`'s
        ``imitation_weight``); 0 keeps the cloning and drops the term.
    :param shared: the collective mode's actor, one triple for every robot: its target is
        the robots' mean of the law's gains (for a law of constant gains, those gains).
    """

    weights: tuple[tuple[float, ...], ...]
    links: tuple[tuple[int, int], ...]
    weight: float = TRAIN.imitation_weight
    shared: bool = False

    def __post_init__(self) -> None:
        weights = law_weights(self.weights, LOCAL_FEATURES, "imitation weights")
        links = np.asarray(self.links)
        if links.size == 0 or links.ndim != 2 or links.shape[1] != 2 or links.min() < 0:
            raise ValueError(f"imitation links must be (M, 2) robot indices, got {links.shape}")
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "links", tuple((int(i), int(j)) for i, j in links))
        object.__setattr__(self, "weight", finite("imitation_weight", self.weight,
                                                  non_negative=True))
        boolean("imitation shared", self.shared)

    def targets(self, observations: np.ndarray) -> np.ndarray:
        """(B, 3n) the law's actions, robot-major, in the normalised action space [-1, 1],
        for a (B, 3, rows, cols) minibatch of relative observations of n = rows * cols
        robots; (B, 3), the robots' mean gains, where ``shared``."""
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 4 or obs.shape[1] != 3:
            raise ValueError(f"imitation needs (B, 3, rows, cols) relative observations, got "
                             f"{obs.shape}")
        b, n = obs.shape[0], obs.shape[2] * obs.shape[3]
        links = np.asarray(self.links)
        if links.max() >= n:
            raise ValueError(f"imitation links index {links.max() + 1} robots, the "
                             f"observation shows {n}")
        headings = math.pi * obs[:, 2].reshape(-1)  # relative to the mean: as good as absolute
        flat = (links[None] + n * np.arange(b)[:, None, None]).reshape(-1, 2)
        gains = sigmoid_gains(local_features(headings, flat, b), self.weights).reshape(b, n, 3)
        if self.shared:
            gains = gains.mean(axis=1, keepdims=True)
        return (2.0 * gains / np.asarray(ACTION_HIGH) - 1.0).reshape(b, -1)  # the box is [0, high]


class _ImitationGradient(th.autograd.Function):
    """Identity forward; backward adds the gradient of ``weight * mean((a - target) ** 2)``."""

    @staticmethod
    def forward(ctx: Any, a: th.Tensor, target: th.Tensor, weight: float) -> th.Tensor:
        ctx.save_for_backward(a, target)
        ctx.weight = weight
        return a.view_as(a)

    @staticmethod
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor, None, None]:
        a, target = ctx.saved_tensors
        return grad + 2.0 * ctx.weight * (a - target) / a.numel(), None, None


def attach(actor: nn.Module, imitation: Imitation) -> Any:
    """Make every differentiable call of ``actor`` (the actor's loss, which SB3's DDPG and
    TD3 compute on the replay minibatch) add the imitation term's gradient: a forward hook
    whose output is the actor's, and whose backward adds ``W * mean((a - law(s)) ** 2)``'s.
    Calls without gradient (acting, the target actor) are untouched. Returns the hook's
    handle."""

    def hook(module: nn.Module, args: tuple[Any, ...], output: th.Tensor) -> th.Tensor | None:
        if not output.requires_grad or not imitation.weight or getattr(module, "_paused", False):
            return None
        target = imitation.targets(args[0].detach().cpu().numpy())
        return _ImitationGradient.apply(output, th.as_tensor(target, dtype=output.dtype,
                                                             device=output.device),
                                        imitation.weight)

    return actor.register_forward_hook(hook)


@contextmanager
def paused(actor: nn.Module) -> Iterator[None]:
    """The actor without its imitation term (for cloning, whose loss is the term itself)."""
    before = getattr(actor, "_paused", False)
    actor._paused = True
    try:
        yield
    finally:
        actor._paused = before


def clone_actor(actor: nn.Module, observations: np.ndarray, targets: np.ndarray,
                epochs: int = TRAIN.clone_epochs,
                learning_rate: float = TRAIN.clone_learning_rate,
                batch_size: int = TRAIN.clone_batch_size, seed: int = 0) -> list[float]:
    """Behaviour cloning: fit ``actor`` to ``targets`` (normalised actions) on
    ``observations`` by the mean squared error, with an Adam of its own, minibatches drawn by
    a generator of ``seed``. Returns each epoch's mean loss."""
    epochs = integer("clone_epochs", epochs, 0)
    batch_size = integer("clone_batch_size", batch_size, 1)
    device = next(actor.parameters()).device
    x = th.as_tensor(np.asarray(observations), dtype=th.float32, device=device)
    y = th.as_tensor(np.asarray(targets), dtype=th.float32, device=device)
    if len(x) != len(y) or not len(x):
        raise ValueError(f"clone_actor needs as many targets as observations, at least one; "
                         f"got {len(y)} and {len(x)}")
    opt = th.optim.Adam(actor.parameters(), finite("clone_learning_rate", learning_rate,
                                                   positive=True))
    gen = th.Generator().manual_seed(int(seed))
    losses = []
    with paused(actor):
        for _ in range(epochs):
            order, total = th.randperm(len(x), generator=gen), 0.0
            for i in range(0, len(x), batch_size):
                b = order[i:i + batch_size].to(device)
                loss = ((actor(x[b]) - y[b]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(b)
            losses.append(total / len(x))
    return losses

