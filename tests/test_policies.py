"""FlockCNN and FlockPolicy: the paper's architecture, initialisation and optimiser (paper IV)."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG, SAC, TD3
from torch import nn

from sb3_flocking import AESFlockEnv, FlockCNN, FlockPolicy, paper_ddpg
from sb3_flocking.policies import fan_in

th.set_num_threads(1)

CASES = [(25, "collective"), (25, "individual"), (100, "collective"), (100, "individual")]


def _model(n: int, mode: str, **kw) -> DDPG:
    env = AESFlockEnv(n_robots=n, action_mode=mode)
    return paper_ddpg(env, seed=0, buffer_size=64, device="cpu", **kw)


def _layers(module: nn.Module, kind: type) -> list[nn.Module]:
    return [m for m in module.modules() if isinstance(m, kind)]


@pytest.mark.parametrize("n,mode", CASES)
def test_architecture(n: int, mode: str) -> None:
    model = _model(n, mode)
    policy = model.policy
    assert isinstance(policy, FlockPolicy)
    side = math.isqrt(n)
    a = 3 if mode == "collective" else 3 * n
    conv_out = side - 4  # 3x3, 2x2, 2x2 without padding
    for net in (policy.actor, policy.critic, policy.actor_target, policy.critic_target):
        fe = net.features_extractor
        assert isinstance(fe, FlockCNN)
        convs = _layers(fe, nn.Conv2d)
        assert [c.kernel_size for c in convs] == [(3, 3), (2, 2), (2, 2)]
        assert [c.stride for c in convs] == [(1, 1)] * 3
        assert [c.padding for c in convs] == [(0, 0)] * 3
        assert convs[0].in_channels == 3
        assert not _layers(fe, nn.ZeroPad2d)
        lin = _layers(fe, nn.Linear)
        assert len(lin) == 1
        assert lin[0].in_features == convs[-1].out_channels * conv_out * conv_out
        assert lin[0].out_features == 200
        # ReLU after each conv and after the Linear.
        assert len(_layers(fe, nn.ReLU)) == 4
        x = th.zeros(2, 3, side, side)
        h = fe.cnn[:-1](x)  # before Flatten
        assert h.shape[-2:] == (conv_out, conv_out)
        assert fe(x).shape == (2, 200)

    actor_lin = _layers(policy.actor.mu, nn.Linear)
    assert [(m.in_features, m.out_features) for m in actor_lin] == [(200, 200), (200, a)]
    assert isinstance(policy.actor.mu[-1], nn.Tanh)
    assert isinstance(policy.actor.mu[1], nn.ReLU)
    # DDPG: one critic; the action enters at the 5th layer (the first after the extractor).
    assert len(policy.critic.q_networks) == 1
    q_lin = _layers(policy.critic.q_networks[0], nn.Linear)
    assert [(m.in_features, m.out_features) for m in q_lin] == [(200 + a, 200), (200, 1)]
    assert isinstance(policy.critic.q_networks[0][1], nn.ReLU)
    # Separate extractors, not sharing a single parameter.
    assert policy.actor.features_extractor is not policy.critic.features_extractor
    actor_ptrs = {p.data_ptr() for p in policy.actor.parameters()}
    assert not actor_ptrs & {p.data_ptr() for p in policy.critic.parameters()}
    assert policy.normalize_images is False
    assert policy.actor.normalize_images is False


@pytest.mark.parametrize("n,mode", CASES)
def test_init_bounds_and_target_copies(n: int, mode: str) -> None:
    policy = _model(n, mode).policy

    def check(net: nn.Module, final: nn.Linear, final_bound: float) -> None:
        for layer in _layers(net, nn.Conv2d) + _layers(net, nn.Linear):
            bound = final_bound if layer is final else 1.0 / math.sqrt(fan_in(layer))
            for p in (layer.weight, layer.bias):
                assert p.abs().max().item() <= bound * (1 + 1e-6), (layer, bound)
            if layer.weight.numel() >= 100:  # uniform on the whole interval, not narrower
                assert layer.weight.abs().max().item() > 0.9 * bound, (layer, bound)
                assert abs(layer.weight.mean().item()) < 0.2 * bound
            if layer.bias is not None and layer.bias.numel() >= 16:  # both signs: (-b, b)
                assert layer.bias.min().item() < 0 < layer.bias.max().item(), (layer, bound)

    check(policy.actor, _layers(policy.actor.mu, nn.Linear)[-1], 3e-3)
    check(policy.critic, _layers(policy.critic.q_networks[0], nn.Linear)[-1], 3e-4)
    for net, target in ((policy.actor, policy.actor_target), (policy.critic, policy.critic_target)):
        s, t = net.state_dict(), target.state_dict()
        assert s.keys() == t.keys()
        assert all(th.equal(s[k], t[k]) for k in s)
        assert {p.data_ptr() for p in net.parameters()}.isdisjoint(
            p.data_ptr() for p in target.parameters()
        )


@pytest.mark.parametrize("n,mode", CASES)
def test_optimiser_and_hyperparameters(n: int, mode: str) -> None:
    model = _model(n, mode)
    assert model.learning_rate == pytest.approx(1e-4)
    assert model.batch_size == 32
    for net in (model.policy.actor, model.policy.critic):
        opt = net.optimizer
        assert type(opt) is th.optim.SGD
        (group,) = opt.param_groups
        assert group["momentum"] == pytest.approx(0.3)
        assert group["lr"] == pytest.approx(1e-4)
        assert {id(p) for p in group["params"]} == {id(p) for p in net.parameters()}


@pytest.mark.parametrize("n,mode", CASES)
def test_actor_output_stays_in_action_box(n: int, mode: str) -> None:
    model = _model(n, mode)
    space = model.action_space
    side = math.isqrt(n)
    rng = np.random.default_rng(0)
    obs = [rng.normal(size=(3, side, side)) * s for s in (1.0, 100.0, 1e4)]
    obs += [np.full((3, side, side), v) for v in (-1e6, 0.0, 1e6)]
    batch = np.stack(obs).astype(np.float32)
    # Push the last layer hard so that tanh saturates: the action must still be in the box.
    with th.no_grad():
        for p in model.policy.actor.mu[-2].parameters():
            p.mul_(1e4)
    actions, _ = model.predict(batch, deterministic=True)
    assert actions.shape == (len(obs), *space.shape)
    assert np.all(actions >= space.low) and np.all(actions <= space.high)
    raw = model.policy.actor(th.as_tensor(batch))
    assert raw.abs().max().item() <= 1.0


def test_small_grid_is_padded_or_rejected() -> None:
    env = AESFlockEnv(n_robots=4)  # 2x2 grid: too small for kernels 3, 2, 2
    fe = FlockCNN(env.observation_space)
    assert fe.padded_grid == (5, 5)
    assert len(_layers(fe, nn.ZeroPad2d)) == 1
    assert fe(th.zeros(1, 3, 2, 2)).shape == (1, 200)
    with pytest.raises(ValueError, match=r"2x2 grid is smaller than the 5x5.*pad_small_grids"):
        FlockCNN(env.observation_space, pad_small_grids=False)
    wide = AESFlockEnv(n_robots=12, grid_shape=(2, 6))
    fe = FlockCNN(wide.observation_space)
    assert fe.padded_grid == (5, 6)
    assert fe(th.zeros(3, 3, 2, 6)).shape == (3, 200)
    # The grid sits in the middle of the padding (the extra row, where odd, at the end).
    pad = _layers(FlockCNN(env.observation_space), nn.ZeroPad2d)[0]
    assert th.equal(pad(th.ones(1, 1, 2, 2))[0, 0].nonzero().unique(dim=0),
                    th.tensor([[1, 1], [1, 2], [2, 1], [2, 2]]))
    pad = _layers(FlockCNN(wide.observation_space), nn.ZeroPad2d)[0]
    padded = pad(th.ones(1, 1, 2, 6))[0, 0]
    assert padded.shape == (5, 6)  # no column added where there were enough
    assert th.equal(padded.sum(dim=1), th.tensor([0., 6, 6, 0, 0]))
    tall = AESFlockEnv(n_robots=12, grid_shape=(6, 2)).observation_space
    padded = _layers(FlockCNN(tall), nn.ZeroPad2d)[0](th.ones(1, 1, 6, 2))[0, 0]
    assert padded.shape == (6, 5) and th.equal(padded.sum(dim=0), th.tensor([0., 6, 6, 0, 0]))
    model = paper_ddpg(AESFlockEnv(n_robots=4), seed=0, buffer_size=64, device="cpu")
    action, _ = model.predict(model.env.reset(), deterministic=True)
    assert action.shape == (1, 3)


def test_bad_extractor_arguments() -> None:
    with pytest.raises(ValueError, match="channels, rows, cols"):
        FlockCNN(gym.spaces.Box(-1, 1, shape=(75,)))
    space = AESFlockEnv().observation_space
    with pytest.raises(ValueError, match="same non-zero length"):
        FlockCNN(space, channels=(8, 8), kernel_sizes=(3, 2, 2))
    with pytest.raises(ValueError, match="features_dim"):
        FlockCNN(space, features_dim=0)
    with pytest.raises(ValueError, match="actor_final_init"):
        DDPG(FlockPolicy, AESFlockEnv(), buffer_size=10,
             policy_kwargs={"actor_final_init": -1.0})



def test_flock_policys_rates_and_bounds_must_be_positive_and_its_defaults_are_the_papers():
    for name in ("actor_final_init", "critic_final_init", "actor_learning_rate"):
        with pytest.raises(ValueError, match=f"^{name} must be > 0, got 0.0$"):
            DDPG(FlockPolicy, AESFlockEnv(), buffer_size=10, policy_kwargs={name: 0.0})
    for name in ("max_grad_norm", "actor_saturation_penalty"):
        with pytest.raises(ValueError, match=f"^{name} must be >= 0, got -0.5$"):
            DDPG(FlockPolicy, AESFlockEnv(), buffer_size=10, policy_kwargs={name: -0.5})
    plain = DDPG(FlockPolicy, AESFlockEnv(), buffer_size=10).policy
    # the paper's: no clipping, no penalty, one rate (SB3's), SGD with momentum 0.3
    assert (plain.max_grad_norm, plain.actor_saturation_penalty, plain.actor_learning_rate) == (
        0.0, 0.0, None)
    assert type(plain.actor.optimizer) is th.optim.SGD
    unclipped = DDPG(FlockPolicy, AESFlockEnv(), buffer_size=10,
                     policy_kwargs={"max_grad_norm": None}).policy
    assert unclipped.max_grad_norm == 0.0  # None: no clipping, as 0
    assert plain.actor.optimizer.defaults["momentum"] == 0.3


def test_plain_sb3_ddpg_td3_and_sac_accept_the_extractor() -> None:
    env = AESFlockEnv(n_robots=25)
    env = gym.wrappers.TimeLimit(env, 30)
    ddpg = DDPG(FlockPolicy, env, learning_starts=10, batch_size=8, buffer_size=100, seed=0)
    ddpg.learn(40)
    td3 = TD3(FlockPolicy, env, learning_starts=10, batch_size=8, buffer_size=100, seed=0)
    assert len(td3.policy.critic.q_networks) == 2
    td3.learn(40)
    assert type(td3.policy.actor.optimizer) is th.optim.SGD
    sac = SAC(
        "MlpPolicy", env, learning_starts=10, batch_size=8, buffer_size=100, seed=0,
        policy_kwargs=dict(features_extractor_class=FlockCNN, net_arch=[200],
                           normalize_images=False),
    )
    sac.learn(40)
    assert isinstance(sac.policy.actor.features_extractor, FlockCNN)
    assert isinstance(sac.policy.critic.features_extractor, FlockCNN)
    for m in (ddpg, td3, sac):
        a, _ = m.predict(env.reset(seed=1)[0], deterministic=True)
        assert env.action_space.contains(a)


def test_lazy_imports_load_torch_on_first_use() -> None:
    code = (
        "import sys\n"
        "import sb3_flocking\n"
        "assert 'torch' not in sys.modules, 'import sb3_flocking loaded torch'\n"
        "assert 'sb3_flocking.modelspec' not in sys.modules and 'env_for' in sb3_flocking.__all__\n"
        "from sb3_flocking import ActionMeanReward\n"
        "assert 'torch' not in sys.modules\n"
        "from sb3_flocking import FlockCNN, FlockPolicy, FlockMetricsCallback, paper_ddpg\n"
        "assert 'torch' in sys.modules\n"
        "assert callable(sb3_flocking.env_for)\n"
        "import stable_baselines3.td3.policies as p, stable_baselines3.common.torch_layers as t\n"
        "assert issubclass(FlockPolicy, p.TD3Policy)\n"
        "assert issubclass(FlockCNN, t.BaseFeaturesExtractor)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@pytest.mark.parametrize("algo", ["SAC", "PPO"])
def test_flock_policy_with_other_algorithms_says_what_to_use(algo: str) -> None:
    """Issue 13 item 15: a bare "unexpected keyword argument 'use_sde'" before."""
    import stable_baselines3

    cls = getattr(stable_baselines3, algo)
    with pytest.raises(TypeError, match=r"FlockPolicy is a TD3Policy, for DDPG and TD3; it does "
                       r"not take use_sde.*features_extractor_class=FlockCNN"):
        cls(FlockPolicy, "AESFlock-v0")
