"""The paper's actor-critic networks as Stable-Baselines3 parts (Bezcioglu et al. 2021, IV-B, IV-C).

:class:`FlockCNN` is the convolutional front of both networks: conv 3x3, conv 2x2, conv 2x2
(ReLU after each), flatten, Linear to 200, ReLU. :class:`FlockPolicy` is SB3's
:class:`~stable_baselines3.td3.policies.TD3Policy` with that extractor, one hidden layer of
200 after it (so the critic receives the action at its 5th layer, as in the paper), separate
extractors for actor and critic, the paper's uniform initialisation and SGD with momentum 0.3.

Usable as ``DDPG(FlockPolicy, env, learning_rate=1e-4, batch_size=32)`` or through
:func:`sb3_flocking.paper_ddpg`. The extractor alone also works with TD3 and SAC::

    SAC("MlpPolicy", env, policy_kwargs=dict(features_extractor_class=FlockCNN,
                                              net_arch=[200], normalize_images=False))
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.torch_layers import (BaseFeaturesExtractor, FlattenExtractor,
                                                   create_mlp)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.td3.policies import Actor, TD3Policy
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn

from .fold_repair import FoldRepair
from .imitation import Imitation, attach
from .settings import TRAIN
from .validation import finite, integer

#: Kernel sizes of the three convolutions (paper IV-B: "a filter size of 3 for the first
#: convolution layer and 2 for the following").
PAPER_KERNEL_SIZES: tuple[int, int, int] = (3, 2, 2)
#: Width of the extractor's output and of the hidden layer after it (paper IV-B: 200 neurons).
PAPER_FEATURES_DIM = 200
#: Output channels of the three convolutions. The paper does not give them; these are the
#: widths of the Nature-DQN CNN, small enough for a 5x5 grid.
DEFAULT_CHANNELS: tuple[int, int, int] = (32, 64, 64)
#: Half-width of the uniform init of the actor's last layer (paper IV-C).
PAPER_ACTOR_FINAL_INIT = 3e-3
#: Half-width of the uniform init of the critic's last layer (paper IV-C).
PAPER_CRITIC_FINAL_INIT = 3e-4
#: SGD momentum for both networks (paper IV-D; :data:`sb3_flocking.settings.TRAIN`'s).
PAPER_MOMENTUM = TRAIN.momentum
#: Hidden layers of :class:`FlockMlpPolicy`: SB3's default for DDPG and TD3 (Lillicrap et
#: al.'s low-dimensional DDPG).
MLP_NET_ARCH: tuple[int, ...] = (400, 300)


def min_grid_size(kernel_sizes: Sequence[int]) -> int:
    """Smallest side that a stack of unpadded, stride-1 convolutions maps to at least 1."""
    return 1 + sum(int(k) - 1 for k in kernel_sizes)


def fan_in(layer: nn.Module) -> int:
    """Number of inputs to one output unit of a ``Linear`` or ``Conv2d``."""
    if isinstance(layer, nn.Linear):
        return layer.in_features
    if isinstance(layer, nn.Conv2d):
        kh, kw = layer.kernel_size
        return (layer.in_channels // layer.groups) * kh * kw
    raise TypeError(f"fan_in needs an nn.Linear or nn.Conv2d, got {type(layer).__name__}")


def uniform_init_(layer: nn.Module, bound: float | None = None) -> None:
    """Weights and biases of ``layer`` uniform in ``[-bound, bound]``, default ``1/sqrt(fan_in)``.

    This is the paper's initialisation (IV-C; it says "standard deviation" but means the
    half-width of the uniform, as in Lillicrap et al.'s DDPG, which it follows).
    """
    if bound is None:
        bound = 1.0 / math.sqrt(fan_in(layer))
    with th.no_grad():
        layer.weight.uniform_(-bound, bound)
        if layer.bias is not None:
            layer.bias.uniform_(-bound, bound)


def _paper_init_mlp(layers: nn.Module, final_bound: float) -> None:
    """Hidden ``Linear`` layers of ``layers`` at +-1/sqrt(fan_in), the last at +-final_bound."""
    linears = [m for m in layers.modules() if isinstance(m, nn.Linear)]
    for layer in linears[:-1]:
        uniform_init_(layer)
    if linears:
        uniform_init_(linears[-1], final_bound)


def clip_gradients(optimizer: th.optim.Optimizer, max_norm: float) -> None:
    """Make every ``optimizer.step()`` first clip the global norm of its parameters'
    gradients to ``max_norm``: a step pre-hook of this one optimiser (torch's own hook,
    whatever its class), so that its state dict, learning-rate updates and saving are those
    of the optimiser itself."""
    params = [p for group in optimizer.param_groups for p in group["params"]]

    def clip(opt: th.optim.Optimizer, args: Any, kwargs: Any) -> None:
        th.nn.utils.clip_grad_norm_(params, max_norm)

    optimizer.register_step_pre_hook(clip)


def fix_learning_rate(optimizer: th.optim.Optimizer, learning_rate: float) -> None:
    """Make every ``optimizer.step()`` use ``learning_rate``, whatever the algorithm set.

    SB3's DDPG and TD3 have one learning rate: before each round of gradient steps they set
    it on both optimisers (``_update_learning_rate``). A step pre-hook of the one optimiser,
    as in :func:`clip_gradients`, sets it back before each step.
    """

    def set_rate(opt: th.optim.Optimizer, args: Any = None, kwargs: Any = None) -> None:
        for group in opt.param_groups:
            group["lr"] = learning_rate

    set_rate(optimizer)
    optimizer.register_step_pre_hook(set_rate)


#: Pre-tanh magnitude beyond which ``actor_saturation_penalty`` acts: tanh(3) = 0.995, so
#: the actor can still reach within half a per cent of each bound of the box.
SATURATION_BOUND = 3.0


class _PenaltyGradient(th.autograd.Function):
    """Identity forward; backward adds the gradient of
    ``weight * mean(relu(|x| - bound) ** 2)``."""

    @staticmethod
    def forward(ctx: Any, x: th.Tensor, weight: float, bound: float) -> th.Tensor:
        ctx.save_for_backward(x)
        ctx.weight, ctx.bound = weight, bound
        return x.view_as(x)

    @staticmethod
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor, None, None]:
        (x,) = ctx.saved_tensors
        excess = (x.abs() - ctx.bound).clamp(min=0.0) * x.sign()
        return grad + 2.0 * ctx.weight * excess / x.numel(), None, None


class SaturationPenalty(nn.Module):
    """Sits before the actor's tanh: the identity going forward, and going backward the
    gradient of ``weight * mean(relu(|pre-tanh| - bound) ** 2)`` added to the actor's loss,
    which pulls a saturated output (where tanh's gradient vanishes) back into the range where
    the critic's gradient reaches it. No parameters, so the state dict is unchanged.

    :param weight: the penalty's weight.
    :param bound: the pre-tanh magnitude it starts at (:data:`SATURATION_BOUND`).
    """

    def __init__(self, weight: float, bound: float = SATURATION_BOUND) -> None:
        super().__init__()
        self.weight, self.bound = float(weight), float(bound)

    def forward(self, x: th.Tensor) -> th.Tensor:
        if not x.requires_grad:
            return x
        return _PenaltyGradient.apply(x, self.weight, self.bound)

    def extra_repr(self) -> str:
        return f"weight={self.weight:g}, bound={self.bound:g}"


class FlockCNN(BaseFeaturesExtractor):
    """The paper's convolutional feature extractor for the ``(C, rows, cols)`` swarm image.

    ``Conv2d(C, c1, k1) - ReLU - Conv2d(c1, c2, k2) - ReLU - Conv2d(c2, c3, k3) - ReLU -
    Flatten - Linear(c3 * h * w, features_dim) - ReLU``, stride 1 and no padding, every layer
    initialised uniform in +-1/sqrt(fan_in) (paper IV-C). A 5x5 grid (N=25) maps to 1x1 after
    the three convolutions, a 10x10 grid (N=100) to 6x6.

    A grid smaller than ``min_grid_size(kernel_sizes)`` (5 for the paper's kernels) in either
    dimension cannot pass the unpadded convolutions. With ``pad_small_grids=True`` (the
    default) the input is zero-padded (zero is the channel mean after the env's normalisation)
    symmetrically up to that size, extra row or column at the bottom or right; with ``False``
    such a grid raises ``ValueError``.

    :param observation_space: a ``Box`` of shape ``(C, rows, cols)``.
    :param features_dim: width of the output (paper: 200).
    :param channels: output channels of the three convolutions (not given by the paper;
        default ``(32, 64, 64)``).
    :param kernel_sizes: kernel sizes of the three convolutions (paper: ``(3, 2, 2)``).
    :param pad_small_grids: zero-pad grids too small for the kernels instead of raising.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        features_dim: int = PAPER_FEATURES_DIM,
        channels: Sequence[int] = DEFAULT_CHANNELS,
        kernel_sizes: Sequence[int] = PAPER_KERNEL_SIZES,
        pad_small_grids: bool = True,
    ) -> None:
        if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 3:
            raise ValueError(
                "FlockCNN needs a Box observation space of shape (channels, rows, cols), "
                f"got {observation_space}"
            )
        channels = tuple(int(c) for c in channels)
        kernel_sizes = tuple(int(k) for k in kernel_sizes)
        if len(channels) != len(kernel_sizes) or not channels:
            raise ValueError(
                f"channels and kernel_sizes must have the same non-zero length, got "
                f"channels={channels}, kernel_sizes={kernel_sizes}"
            )
        if min(channels) < 1 or min(kernel_sizes) < 1:
            raise ValueError(
                f"channels and kernel_sizes must be >= 1, got {channels}, {kernel_sizes}"
            )
        if isinstance(features_dim, bool) or int(features_dim) != features_dim or features_dim < 1:
            raise ValueError(f"features_dim must be an int >= 1, got {features_dim!r}")
        super().__init__(observation_space, int(features_dim))
        in_channels, rows, cols = observation_space.shape
        need = min_grid_size(kernel_sizes)
        layers: list[nn.Module] = []
        if rows < need or cols < need:
            if not pad_small_grids:
                raise ValueError(
                    f"FlockCNN: a {rows}x{cols} grid is smaller than the {need}x{need} that "
                    f"kernels {kernel_sizes} need without padding; use a grid of at least "
                    f"{need}x{need} or pad_small_grids=True"
                )
            pr, pc = max(need - rows, 0), max(need - cols, 0)
            layers.append(nn.ZeroPad2d((pc // 2, pc - pc // 2, pr // 2, pr - pr // 2)))
            rows, cols = max(rows, need), max(cols, need)
        #: Side lengths the convolutions see, after any padding.
        self.padded_grid: tuple[int, int] = (rows, cols)
        prev = in_channels
        for c, k in zip(channels, kernel_sizes):
            layers += [nn.Conv2d(prev, c, kernel_size=k, stride=1, padding=0), nn.ReLU()]
            prev = c
        layers.append(nn.Flatten())
        self.cnn = nn.Sequential(*layers)
        out_h, out_w = rows - need + 1, cols - need + 1
        self.linear = nn.Sequential(nn.Linear(prev * out_h * out_w, self.features_dim), nn.ReLU())
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                uniform_init_(m)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.linear(self.cnn(observations))


class RobotHeadActor(Actor):
    """The individual mode's actor with one head that every robot shares.

    The paper's individual actor ends in one Linear layer to 3N outputs, a separate weight
    row for each robot's gains, which a critic's gradient reaches only through that robot's
    share of the swarm's return, a signal N times weaker than the swarm's. Here the robots
    share their parameters: the hidden layers after the extractor (as :class:`FlockPolicy`'s)
    give the swarm's latent ``h``, and robot i's pre-tanh gains are

        ``collective(h) + robot([h, x_i, y_i, theta_i])``

    with ``collective`` a Linear layer to one shared triple and ``robot`` an MLP (one hidden
    layer of ``robot_head`` units) of the swarm's latent and robot i's own cell of the
    observation grid, the same weights for every robot. The gradient of each shared weight
    sums over the robots, so the swarm-wide part learns as the collective mode's actor does,
    and the per-robot part from what the robots' cells show. Both last layers start in
    +-``final_init``, so the untrained actor gives every robot nearly the same gains.

    :param observation_space: the ``(C, rows, cols)`` grid; robot i is cell i, row-major.
    :param action_space: the per-robot box, ``(3 * rows * cols,)``, robot-major.
    :param net_arch: hidden layers after the extractor.
    :param features_extractor: the extractor (:class:`FlockCNN`).
    :param features_dim: its output width.
    :param robot_head: hidden units of the shared per-robot MLP (>= 1).
    :param activation_fn: activation of every hidden layer.
    :param normalize_images: as SB3's ``Actor``.
    :param final_init: half-width of the uniform init of both last layers.
    :param saturation_penalty: weight of :class:`SaturationPenalty` before the tanh; 0: none.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        net_arch: list[int],
        features_extractor: nn.Module,
        features_dim: int,
        robot_head: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        final_init: float = PAPER_ACTOR_FINAL_INIT,
        saturation_penalty: float = 0.0,
    ) -> None:
        super().__init__(observation_space, action_space, net_arch, features_extractor,
                         features_dim, activation_fn, normalize_images)
        shape = observation_space.shape
        cells = math.prod(shape[1:]) if len(shape) == 3 else 0
        if not cells or action_space.shape != (3 * cells,):
            raise ValueError(
                "robot_head needs the individual mode's actions, 3 per cell of a (C, rows, "
                f"cols) observation grid; got observations {shape} and actions "
                f"{action_space.shape}: use robot_head=0 for the collective mode or a 1-D "
                "observation")
        latent = net_arch[-1] if net_arch else features_dim
        # mu is the shared trunk here: the extractor's features to the swarm's latent.
        self.mu = nn.Sequential(*create_mlp(features_dim, -1, net_arch, activation_fn))
        self.collective = nn.Linear(latent, 3)
        self.robot = nn.Sequential(nn.Linear(latent + shape[0], robot_head), activation_fn(),
                                   nn.Linear(robot_head, 3))
        squash: list[nn.Module] = [nn.Tanh()]
        if saturation_penalty > 0:
            squash.insert(0, SaturationPenalty(saturation_penalty))
        self.squash = nn.Sequential(*squash)
        for layer in self.mu:
            if isinstance(layer, nn.Linear):
                uniform_init_(layer)
        uniform_init_(self.robot[0])
        uniform_init_(self.collective, final_init)
        uniform_init_(self.robot[-1], final_init)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        h = self.mu(self.extract_features(obs, self.features_extractor))
        cells = obs.float().flatten(2).transpose(1, 2)  # (B, N, C): robot i's x, y, theta
        swarm = h.unsqueeze(1).expand(-1, cells.shape[1], -1)
        pre = self.collective(h).unsqueeze(1) + self.robot(th.cat([swarm, cells], dim=2))
        return self.squash(pre.flatten(1))  # robot-major (k, beta, alpha) per robot


class FlockPolicy(TD3Policy):
    """The paper's DDPG actor and critic (IV-B, IV-C, IV-D), for SB3's DDPG and TD3.

    Actor: :class:`FlockCNN` (3 convolutions, Linear 200) - Linear 200 - ReLU - Linear to the
    action size - tanh. Critic: its own :class:`FlockCNN`, then the action is concatenated to
    the 200 features (the input of its 5th layer), Linear(200 + action size, 200) - ReLU -
    Linear 1. Hidden layers and every extractor layer are initialised uniform in
    +-1/sqrt(fan_in), the actor's last layer in +-3e-3, the critic's in +-3e-4; the target
    networks start as copies (TD3Policy). Both optimisers are SGD with momentum 0.3; the
    learning rate (paper: 1e-4) and batch size (paper: 32) belong to the algorithm, see
    :func:`sb3_flocking.paper_ddpg`.

    SB3 maps the tanh output ``a`` in [-1, 1] to ``low + (a + 1) / 2 * (high - low)``: the
    paper's shifted tanh scaled by <2.0, 3.0, 0.07>.

    :param observation_space: observation space, ``(3, rows, cols)``.
    :param action_space: action space (a bounded ``Box``).
    :param lr_schedule: learning rate schedule.
    :param net_arch: hidden layers after the extractor (paper: ``[200]`` for both networks).
    :param activation_fn: activation function (paper: ReLU).
    :param features_extractor_class: features extractor (default :class:`FlockCNN`).
    :param features_extractor_kwargs: keyword arguments for the extractor.
    :param normalize_images: off: the observation is already normalised by the env.
    :param optimizer_class: optimiser of both networks (paper: SGD).
    :param optimizer_kwargs: extra optimiser arguments (default ``{"momentum": 0.3}``, the
        paper's, when ``optimizer_class`` is SGD).
    :param n_critics: number of critics (DDPG sets 1, TD3 uses 2).
    :param share_features_extractor: share the extractor between actor and critic (paper:
        no, each network has its own).
    :param actor_final_init: half-width of the uniform init of the actor's last layer.
    :param critic_final_init: half-width of the uniform init of the critic's last layer.
    :param max_grad_norm: clip the gradient of each network to this global norm before every
        optimiser step (``torch.nn.utils.clip_grad_norm_``); 0 (the paper) clips nothing, as
        ``TrainConfig.max_grad_norm``. ``None``, its former spelling, is still read (model
        files saved before hold it). The individual mode needs it: docs/training.md, "A
        stable individual mode".
    :param actor_learning_rate: the actor's learning rate, apart from the critic's (which is
        the algorithm's ``learning_rate``, as in Lillicrap et al.'s DDPG: 1e-4 for the
        actor, 1e-3 for the critic); ``None`` (the paper) gives both networks the
        algorithm's rate (:func:`fix_learning_rate`). Saved with the policy's arguments, so
        a loaded or resumed model keeps it.
    :param actor_saturation_penalty: weight of a penalty on the actor's pre-tanh outputs
        beyond +-3 (:class:`SaturationPenalty`), added to the actor's loss; 0 (the paper)
        adds none.
    :param robot_head: hidden units of a per-robot head that every robot shares
        (:class:`RobotHeadActor`), for the individual mode on the grid; 0 (the paper) ends
        the actor in one Linear layer to the 3N gains.
    :param imitation: a local feedback law that the actor imitates, and the weight of the
        imitation term added to its loss (:class:`~sb3_flocking.imitation.Imitation`);
        None (the paper): none. Saved with the policy's arguments, so a loaded or resumed
        model keeps the term.
    :param fold_repair: gains for the corners of a turned-over cell once the swarm is
        aligned, set over the actor's actions whenever the policy acts (its ``predict``:
        evaluating, and collecting before SB3 adds the exploration noise; the critic and
        the actor's updates see the actions as the env received them)
        (:class:`~sb3_flocking.fold_repair.FoldRepair`); None (the paper): none. Saved with
        the policy's arguments.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Space,
        action_space: gym.spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlockCNN,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = False,
        optimizer_class: type[th.optim.Optimizer] = th.optim.SGD,
        optimizer_kwargs: dict[str, Any] | None = None,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        actor_final_init: float = PAPER_ACTOR_FINAL_INIT,
        critic_final_init: float = PAPER_CRITIC_FINAL_INIT,
        max_grad_norm: float | None = 0.0,
        actor_learning_rate: float | None = None,
        actor_saturation_penalty: float = 0.0,
        robot_head: int = 0,
        imitation: Imitation | None = None,
        fold_repair: FoldRepair | None = None,
        **unsupported: Any,
    ) -> None:
        if unsupported:  # e.g. SAC's and PPO's use_sde
            raise TypeError(
                f"FlockPolicy is a TD3Policy, for DDPG and TD3; it does not take "
                f"{', '.join(sorted(unsupported))}, which this algorithm passes. For SAC, PPO "
                "and the others use their own policy with the paper's extractor: \"MlpPolicy\", "
                "policy_kwargs=dict(features_extractor_class=FlockCNN, net_arch=[200], "
                "normalize_images=False)"
            )
        self.max_grad_norm = (0.0 if max_grad_norm is None else
                              finite("max_grad_norm", max_grad_norm, non_negative=True))
        self.actor_saturation_penalty = finite("actor_saturation_penalty",
                                               actor_saturation_penalty, non_negative=True)
        self.actor_learning_rate = (None if actor_learning_rate is None else
                                    finite("actor_learning_rate", actor_learning_rate,
                                           positive=True))
        self.actor_final_init = finite("actor_final_init", actor_final_init, positive=True)
        self.robot_head = integer("robot_head", robot_head, 0)
        if imitation is not None and not isinstance(imitation, Imitation):
            raise TypeError(f"imitation must be an Imitation or None, got {imitation!r}")
        self.imitation = imitation
        if fold_repair is not None and not isinstance(fold_repair, FoldRepair):
            raise TypeError(f"fold_repair must be a FoldRepair or None, got {fold_repair!r}")
        self.fold_repair = fold_repair
        self.critic_final_init = finite("critic_final_init", critic_final_init, positive=True)
        if net_arch is None:
            net_arch = [PAPER_FEATURES_DIM]
        if optimizer_kwargs is None and optimizer_class is th.optim.SGD:
            optimizer_kwargs = {"momentum": PAPER_MOMENTUM}
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=net_arch,
            activation_fn=activation_fn,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            n_critics=n_critics,
            share_features_extractor=share_features_extractor,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        if self.max_grad_norm > 0:
            clip_gradients(self.actor.optimizer, self.max_grad_norm)
            clip_gradients(self.critic.optimizer, self.max_grad_norm)
        if self.actor_learning_rate is not None:
            fix_learning_rate(self.actor.optimizer, self.actor_learning_rate)
        if self.imitation is not None:  # the actor only: the target actor acts without grad
            attach(self.actor, self.imitation)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        actions = super()._predict(observation, deterministic)
        if self.fold_repair is None:
            return actions
        fixed = self.fold_repair.apply_observation(actions.cpu().numpy(),
                                                   th.as_tensor(observation).cpu().numpy())
        return th.as_tensor(fixed, dtype=actions.dtype, device=actions.device)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        if self.robot_head:
            kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
            return RobotHeadActor(**kwargs, robot_head=self.robot_head,
                                  final_init=self.actor_final_init,
                                  saturation_penalty=self.actor_saturation_penalty
                                  ).to(self.device)
        actor = super().make_actor(features_extractor)
        _paper_init_mlp(actor.mu, self.actor_final_init)
        if self.actor_saturation_penalty > 0:
            *layers, tanh = actor.mu
            actor.mu = nn.Sequential(*layers, SaturationPenalty(self.actor_saturation_penalty),
                                     tanh)
        return actor

    def make_critic(
        self, features_extractor: BaseFeaturesExtractor | None = None
    ) -> ContinuousCritic:
        critic = super().make_critic(features_extractor)
        for q_net in critic.q_networks:
            _paper_init_mlp(q_net, self.critic_final_init)
        return critic

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            actor_final_init=self.actor_final_init,
            critic_final_init=self.critic_final_init,
            max_grad_norm=self.max_grad_norm,
            actor_learning_rate=self.actor_learning_rate,
            actor_saturation_penalty=self.actor_saturation_penalty,
            robot_head=self.robot_head,
            imitation=self.imitation,
            fold_repair=self.fold_repair,
            normalize_images=self.normalize_images,
        )
        return data


class FlockMlpPolicy(FlockPolicy):
    """:class:`FlockPolicy` with an MLP in place of the CNN, for a 1-D observation
    (``observation="order"``, shape ``(3,)``), which no convolution can take.

    Actor: the observation - Linear 400 - ReLU - Linear 300 - ReLU - Linear to the action size
    - tanh; critic: the observation and the action concatenated - Linear 400 - ReLU - Linear
    300 - ReLU - Linear 1 (SB3's default layers for DDPG, ``net_arch=[400, 300]``). The rest
    is :class:`FlockPolicy`'s, so that a run's ``optimizer`` and ``max_grad_norm`` mean the
    same for both: SGD with the paper's momentum 0.3 (Adam with
    ``optimizer_class=th.optim.Adam``), gradient clipping by ``max_grad_norm``, the uniform
    initialisation (the last layers in +-3e-3 and +-3e-4, as Lillicrap et al.'s DDPG) and
    separate actor and critic. :func:`sb3_flocking.paper_ddpg` chooses it when the env's
    observation is 1-D.

    :param net_arch: hidden layers (default ``[400, 300]``).
    :param features_extractor_class: default ``FlattenExtractor`` (the observation as is).
    :param kwargs: any other :class:`FlockPolicy` argument.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Space,
        action_space: gym.spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=list(MLP_NET_ARCH) if net_arch is None else net_arch,
            features_extractor_class=features_extractor_class,
            **kwargs,
        )
