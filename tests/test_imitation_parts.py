"""The imitation's parts without a DDPG: what an :class:`Imitation` refuses, that it is
frozen, and the cloning's per-epoch loss (the mean over every observation, whatever the
minibatches)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch as th

from sb3_flocking.imitation import Imitation, clone_actor
from sb3_flocking.local_feedback import V1_CONSTANT_LAW

LINKS = ((0, 1), (1, 2))


def test_an_imitation_is_frozen():
    imitation = Imitation(V1_CONSTANT_LAW.weights, LINKS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        imitation.weight = 2.0


def test_an_imitation_refuses_links_and_observations_that_do_not_fit():
    with pytest.raises(ValueError, match=r"imitation links must be \(M, 2\) robot indices, "
                                         r"got \(0, 2\)"):
        Imitation(V1_CONSTANT_LAW.weights, np.zeros((0, 2), np.int64))
    fits = Imitation(V1_CONSTANT_LAW.weights, ((0, 8),))  # the last of 9 robots
    assert fits.targets(np.zeros((2, 3, 3, 3))).shape == (2, 27)
    with pytest.raises(ValueError, match="imitation links index 10 robots, the observation "
                                         "shows 9"):
        Imitation(V1_CONSTANT_LAW.weights, ((0, 9),)).targets(np.zeros((1, 3, 3, 3)))
    for shape in ((1, 2, 3, 3), (3, 3, 3)):  # two channels; no batch axis
        with pytest.raises(ValueError, match=r"imitation needs \(B, 3, rows, cols\) relative "
                                             r"observations, got \(" + ", ".join(map(str, shape))):
            fits.targets(np.zeros(shape))


def test_each_epochs_loss_is_the_mean_over_every_observation():
    """With a learning rate too small to move the actor, every epoch's loss is the mean
    squared error over all the observations, whatever the minibatches (here 4, 4 and 2)."""
    th.manual_seed(0)
    actor = th.nn.Linear(4, 2)
    x, y = np.random.default_rng(0).normal(size=(2, 10, 4))
    y = y[:, :2]
    with th.no_grad():
        mse = float(((actor(th.as_tensor(x, dtype=th.float32))
                      - th.as_tensor(y, dtype=th.float32)) ** 2).mean())
    losses = clone_actor(actor, x, y, epochs=2, learning_rate=1e-30, batch_size=4, seed=3)
    assert losses == pytest.approx([mse, mse], rel=1e-6)
    assert clone_actor(actor, x, y, epochs=0) == []
