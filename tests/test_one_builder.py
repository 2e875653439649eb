"""One way in: paper_ddpg, build_model(TrainConfig) and ``sb3-flocking train`` build the same
agent for the same settings; the actor's own learning rate holds through training, saving,
loading and resume."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_flocking.cli import build_parser
from sb3_flocking.cli.commands import _train_config
from sb3_flocking.ddpg import build_model, paper_ddpg
from sb3_flocking.envs import FlockConfig
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
from sb3_flocking.recipes import FLOCKING_RECIPE, PAPER_RECIPE
from sb3_flocking.runfiles import save_small_model
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.training import run_training

TINY = dict(buffer_size=200, learning_starts=20, batch_size=8)


def _noise(noise: Any) -> Any:
    if noise is None:
        return None
    inner = getattr(noise, "base_noise", noise)
    return (type(noise).__name__, type(inner).__name__, getattr(noise, "n_envs", 1),
            {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in vars(inner).items()
             if k != "noise_prev"})


def _chain(env: VecEnv) -> list[Any]:
    """The wrappers from the outside in, with their settings."""
    out: list[Any] = []
    while isinstance(env, VecEnvWrapper):
        out.append((type(env).__name__, vars(env).get("weight")))
        env = env.venv
    out.append((type(env).__name__, env.num_envs, getattr(env, "max_episode_steps", None)))
    if hasattr(env, "envs") and not hasattr(env, "_batch"):  # a DummyVecEnv
        sub = env.envs[0]
        while hasattr(sub, "env"):
            out.append((type(sub).__name__, vars(sub).get("weight"),
                        vars(sub).get("_max_episode_steps")))
            sub = sub.env
        out.append(type(sub).__name__)
    return out


def _optimiser(opt: th.optim.Optimizer) -> Any:
    groups = [{k: v for k, v in g.items() if k != "params"} for g in opt.param_groups]
    return type(opt).__name__, groups, opt.step.__name__


def agent(model: DDPG) -> dict[str, Any]:
    """Every hyper-parameter, wrapper and starting weight of a model."""
    pk = dict(model.policy_kwargs)
    return {
        "algorithm": type(model).__name__,
        "policy": type(model.policy).__name__,
        **{k: getattr(model, k) for k in (
            "learning_rate", "batch_size", "buffer_size", "learning_starts", "tau", "gamma",
            "gradient_steps", "n_steps", "policy_delay", "target_policy_noise",
            "target_noise_clip",
            "seed", "train_seeds", "action_weight", "max_episode_steps", "env_config")},
        "train_freq": (model.train_freq.frequency, str(model.train_freq.unit)),
        "device": str(model.device),
        "policy_kwargs": {k: getattr(v, "__name__", v) for k, v in pk.items()},
        "max_grad_norm": model.policy.max_grad_norm,
        "actor_learning_rate": model.policy.actor_learning_rate,
        "actor_optimizer": _optimiser(model.actor.optimizer),
        "critic_optimizer": _optimiser(model.critic.optimizer),
        "noise": _noise(model.action_noise),
        "env": _chain(model.get_env()),
        "num_envs": model.get_env().num_envs,
        "spec": FlockModelSpec.from_model(model),
        "weights": {k: v.numpy().tolist() for k, v in model.policy.state_dict().items()},
    }


def cli_config(*argv: str, out: Path) -> TrainConfig:
    args = build_parser().parse_args(["train", *argv, "--out", str(out)])
    return _train_config(args)[0]


@pytest.mark.parametrize("reward", ["flocking", "paper"])
def test_paper_ddpg_the_config_and_the_command_line_build_the_same_agent(
        reward: str, tmp_path: Path) -> None:
    """The same settings, three ways in: the same hyper-parameters, wrappers and weights."""
    one_liner = paper_ddpg(FlockConfig(reward=reward), seed=3, **TINY)
    config = TrainConfig(env=FlockConfig(reward=reward), seed=3, **TINY)
    command = cli_config("--reward", reward, "--seed", "3", "--buffer-size", "200",
                         "--learning-starts", "20", "--batch-size", "8", out=tmp_path)
    assert command == config
    ways = [agent(one_liner), agent(build_model(config)), agent(build_model(command))]
    assert ways[0] == ways[1] == ways[2]
    recipe = FLOCKING_RECIPE if reward == "flocking" else PAPER_RECIPE
    a = ways[0]
    assert a["action_weight"] == recipe.action_weight
    assert a["num_envs"] == recipe.n_envs
    assert a["max_grad_norm"] == recipe.max_grad_norm
    assert a["device"] == "cpu"


def test_the_v1_one_liner_is_the_v1_run_with_its_recipe() -> None:
    """paper_ddpg("AESFlock-v1") takes the flocking recipe: w_a 0, clipping at 10, four swarms
    (it used to train w_a 1, unclipped, on one swarm)."""
    changes = dict(optimizer="adam", learning_rate=1e-3, actor_learning_rate=1e-4, gamma=0.95,
                   clone_epochs=1, clone_swarms=2, **TINY)  # the recipe's imitation, small
    one_liner = paper_ddpg("AESFlock-v1", **changes)
    run = build_model(TrainConfig.for_env("AESFlock-v1", **changes))
    a, b = agent(one_liner), agent(run)
    assert a == b
    assert (a["action_weight"], a["max_grad_norm"], a["max_episode_steps"]) == (0.0, 10.0, 100)
    assert a["env"][:3] == [("VecMonitor", None), ("VecActionMeanReward", 0.0),
                            ("AESFlockVecEnv", FLOCKING_RECIPE.n_envs, 100)]
    assert a["actor_optimizer"][0] == a["critic_optimizer"][0] == "Adam"
    assert a["actor_optimizer"][1][0]["lr"] == 1e-4
    assert a["critic_optimizer"][1][0]["lr"] == 1e-3
    # Given values win over the recipe's, as in TrainConfig.
    given = paper_ddpg("AESFlock-v1", imitation=False, n_envs=1, action_weight=0.5,
                       max_grad_norm=0, **TINY)
    assert agent(given) == agent(build_model(TrainConfig.for_env(
        "AESFlock-v1", imitation=False, n_envs=1, action_weight=0.5, max_grad_norm=0, **TINY)))
    assert given.policy.max_grad_norm == 0 and given.get_env().num_envs == 1


def test_td3_options_on_ddpg_build_save_and_load_alike(tmp_path: Path) -> None:
    """TD3's delayed actor updates and target smoothing as DDPG options: the same agent from
    paper_ddpg and TrainConfig, trained as TD3 trains, kept by a saved model."""
    td3 = dict(policy_delay=2, target_policy_noise=0.2, target_noise_clip=0.5, **TINY)
    model = paper_ddpg("AESFlock-v1", n_envs=1, imitation=False, **td3)
    assert agent(model) == agent(build_model(TrainConfig.for_env("AESFlock-v1", n_envs=1,
                                                                  imitation=False, **td3)))
    assert (model.policy_delay, model.target_policy_noise, model.target_noise_clip) == (2, 0.2, 0.5)
    assert model.policy_kwargs["n_critics"] == 1  # still DDPG's one critic
    actor = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(21)  # learning starts at 20: one critic update, no actor update (2 needed)
    assert model._n_updates == 1
    assert all(th.equal(a, p) for a, p in zip(actor, model.actor.parameters()))
    model.save(tmp_path / "m.zip")
    loaded = load_flock_model(tmp_path / "m.zip")
    assert (loaded.policy_delay, loaded.target_policy_noise, loaded.target_noise_clip) == (2, 0.2, 0.5)
    assert DDPG.load(tmp_path / "m.zip").policy_delay == 2
    # The defaults are DDPG's: no delay, the target's noise clipped to nothing.
    plain = paper_ddpg("AESFlock-v1", imitation=False, **TINY)
    assert (plain.policy_delay, plain.target_noise_clip) == (1, 0.0)
    with pytest.raises(ValueError, match="policy_delay must be an int >= 1, got 0"):
        TrainConfig(policy_delay=0)
    with pytest.raises(ValueError, match="target_policy_noise must be >= 0, got -0.1"):
        paper_ddpg("AESFlock-v1", imitation=False, target_policy_noise=-0.1, **TINY)


def test_twin_critics_on_ddpg_build_save_and_load_alike(tmp_path: Path) -> None:
    """TD3's clipped double Q-learning as a DDPG option (``n_critics``): the same agent from
    paper_ddpg, TrainConfig and the command line, its target the lower critic's value, and
    kept by a saved model; DDPG's one critic by default."""
    from sb3_flocking.cli.commands import _train_config
    from sb3_flocking.cli import build_parser

    model = paper_ddpg("AESFlock-v1", n_envs=1, n_critics=2, imitation=False, **TINY)
    config = TrainConfig.for_env("AESFlock-v1", imitation=False, n_envs=1, n_critics=2, **TINY)
    assert agent(model) == agent(build_model(config))
    args = build_parser().parse_args(["train", "--env", "AESFlock-v1", "--n-critics", "2",
                                      "--out", str(tmp_path / "run")])
    assert _train_config(args)[0].n_critics == 2
    assert len(model.critic.q_networks) == 2 and model.policy_kwargs["n_critics"] == 2
    assert (model.policy_delay, model.target_noise_clip) == (1, 0.0)  # nothing else of TD3
    # Two critics of their own (different starting weights), both trained.
    first, second = (list(q.parameters()) for q in model.critic.q_networks)
    assert not all(th.equal(a, b) for a, b in zip(first, second))
    before = [p.detach().clone() for p in second]
    model.learn(21)
    assert model._n_updates == 1
    assert not all(th.equal(a, p) for a, p in zip(before, model.critic.q_networks[1].parameters()))
    model.save(tmp_path / "m.zip")
    loaded = load_flock_model(tmp_path / "m.zip")
    assert type(loaded) is DDPG and len(loaded.critic.q_networks) == 2
    assert paper_ddpg("AESFlock-v1", imitation=False, **TINY).policy_kwargs["n_critics"] == 1
    with pytest.raises(ValueError, match="n_critics must be an int >= 1, got 0"):
        TrainConfig(n_critics=0)
    with pytest.raises(ValueError, match="n_critics must be an int >= 1, got 0"):
        paper_ddpg("AESFlock-v1", imitation=False, n_critics=0, **TINY)


def test_n_step_returns_build_and_learn_alike(tmp_path: Path) -> None:
    """``n_steps``: SB3's n-step returns, the same agent from paper_ddpg and TrainConfig,
    whose critic's target sums n discounted rewards (SB3's NStepReplayBuffer)."""
    from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer

    model = paper_ddpg("AESFlock-v1", n_envs=1, n_steps=5, imitation=False, **TINY)
    assert agent(model) == agent(build_model(TrainConfig.for_env(
        "AESFlock-v1", n_envs=1, imitation=False, n_steps=5, **TINY)))
    assert isinstance(model.replay_buffer, NStepReplayBuffer)
    assert (model.replay_buffer.n_steps, model.replay_buffer.gamma) == (5, model.gamma)
    model.learn(30)
    batch = model.replay_buffer.sample(4)
    # the discount of the bootstrap is gamma ** (the rewards summed), 5 inside an episode
    assert th.allclose(batch.discounts, th.full_like(batch.discounts, model.gamma ** 5))
    plain = paper_ddpg("AESFlock-v1", imitation=False, **TINY)
    assert type(plain.replay_buffer) is ReplayBuffer  # 1: DDPG's
    with pytest.raises(ValueError, match="n_steps must be an int >= 1, got 0"):
        TrainConfig(n_steps=0)
    with pytest.raises(ValueError, match="n_steps must be an int >= 1, got 0"):
        paper_ddpg("AESFlock-v1", imitation=False, n_steps=0, **TINY)


def test_the_saturation_penalty_pulls_a_saturated_actor_back(tmp_path: Path) -> None:
    """The penalty adds the gradient of w * mean(relu(|pre-tanh| - 3) ** 2) to the actor's,
    and nothing below the bound; the same agent from paper_ddpg and TrainConfig; kept by a
    saved model."""
    from sb3_flocking.policies import SATURATION_BOUND, SaturationPenalty

    x = th.tensor([[5.0, -4.0, 1.0, 0.0]], requires_grad=True)  # 0: no sign, no NaN
    SaturationPenalty(0.5)(x).sum().backward()
    expected = th.ones(1, 4) + 2 * 0.5 * th.tensor([[2.0, -1.0, 0.0, 0.0]]) / 4
    assert th.allclose(x.grad, expected) and SATURATION_BOUND == 3.0
    model = paper_ddpg("AESFlock-v1", actor_saturation_penalty=0.5, imitation=False, **TINY)
    assert agent(model) == agent(build_model(TrainConfig.for_env(
        "AESFlock-v1", imitation=False, actor_saturation_penalty=0.5, **TINY)))
    assert isinstance(model.actor.mu[-2], SaturationPenalty) and model.actor.mu[-2].weight == 0.5
    save_small_model(model, tmp_path / "m.zip")
    loaded = load_flock_model(tmp_path / "m.zip")
    assert isinstance(loaded.actor.mu[-2], SaturationPenalty) and loaded.actor.mu[-2].weight == 0.5
    assert th.equal(loaded.actor.mu[2].weight, model.actor.mu[2].weight)
    # The paper's reward has none; the flocking recipe (the v1 envs) brings one of weight 1.
    assert not any(isinstance(m, SaturationPenalty)
                   for m in paper_ddpg("AESFlock-v0", **TINY).actor.modules())
    assert paper_ddpg("AESFlock-v1", imitation=False, **TINY).actor.mu[-2].weight == 1.0
    assert not any(isinstance(m, SaturationPenalty) for m in paper_ddpg(
        "AESFlock-v1", imitation=False, actor_saturation_penalty=0, **TINY).actor.modules())
    with pytest.raises(ValueError, match="actor_saturation_penalty must be >= 0, got -1"):
        TrainConfig(actor_saturation_penalty=-1)


def test_bad_builder_arguments_name_the_parameter() -> None:
    with pytest.raises(ValueError, match="optimizer must be one of 'sgd', 'adam', got 'rmsprop'"):
        paper_ddpg("AESFlock-v1", optimizer="rmsprop")
    with pytest.raises(ValueError, match="actor_learning_rate must be > 0, got -0.001"):
        paper_ddpg("AESFlock-v1", imitation=False, actor_learning_rate=-1e-3, **TINY)
    with pytest.raises(ValueError, match="max_grad_norm must be >= 0, got -1"):
        paper_ddpg("AESFlock-v1", imitation=False, max_grad_norm=-1, **TINY)
    with pytest.raises(ValueError, match="actor_learning_rate must be > 0, got 0"):
        TrainConfig(actor_learning_rate=0)
    with pytest.raises(ValueError, match="actor_learning_rate must be a finite number"):
        TrainConfig(actor_learning_rate=float("nan"))
    with pytest.raises(ValueError, match="actor_saturation_penalty must be >= 0, got -1"):
        paper_ddpg("AESFlock-v1", imitation=False, actor_saturation_penalty=-1, **TINY)
    with pytest.raises(ValueError, match="clone_swarms must be an int >= 1, got 0"):
        paper_ddpg("AESFlock-v1", clone_swarms=0, **TINY)
    with pytest.raises(ValueError, match="episode_steps must be an int >= 1, got 0"):
        paper_ddpg("AESFlock-v1", imitation=False, episode_steps=0, **TINY)


def test_the_least_builder_arguments_allowed_and_what_verbose_prints(capsys) -> None:
    from stable_baselines3.common.logger import HumanOutputFormat

    model = paper_ddpg("AESFlock-v1", clone_swarms=1, clone_epochs=0, episode_steps=1,
                       **TINY)
    assert model.max_episode_steps == 1
    quiet, loud = (paper_ddpg("AESFlock-v1", imitation=False, verbose=v, **TINY)
                   for v in (0, 1))
    assert quiet.logger.output_formats == []
    assert [type(f) for f in loud.logger.output_formats] == [HumanOutputFormat]


def test_actor_learning_rate_round_trips_and_old_configs_load() -> None:
    c = TrainConfig.for_env("AESFlock-v1", actor_learning_rate=1e-4, learning_rate=1e-3,
                            imitation=False)
    d = json.loads(json.dumps(c.to_dict()))
    assert d["actor_learning_rate"] == 1e-4
    assert TrainConfig.from_dict(d) == c
    d.pop("actor_learning_rate")  # a config.json written before the field existed
    old = TrainConfig.from_dict(d)
    assert old.actor_learning_rate == old.learning_rate == 1e-3
    assert old == c.replace(actor_learning_rate=1e-3)
    # One rate for both builds the agent of before: no patched actor optimiser.
    assert agent(build_model(old.replace(**TINY)))["actor_learning_rate"] is None
    # The actor's rate follows a new learning rate while the two are equal, not once apart.
    assert TrainConfig().replace(learning_rate=1e-3).actor_learning_rate == 1e-3
    assert c.replace(learning_rate=3e-3).actor_learning_rate == 1e-4
    assert TrainConfig().replace(learning_rate=1e-3, actor_learning_rate=2e-4
                                 ).actor_learning_rate == 2e-4


def test_the_command_line_option_sets_the_actors_rate(tmp_path: Path) -> None:
    c = cli_config("--reward", "flocking", "--lr", "1e-3", "--actor-learning-rate", "1e-4",
                   out=tmp_path)
    assert (c.learning_rate, c.actor_learning_rate) == (1e-3, 1e-4)
    # Unless given, the actor's rate is the learning rate, whichever it is.
    assert cli_config(out=tmp_path).actor_learning_rate == TrainConfig().learning_rate
    assert cli_config("--lr", "3e-4", out=tmp_path).actor_learning_rate == 3e-4
    # train_command (the command that repeats a run) parses back to the run.
    from sb3_flocking.cli.options import train_command
    import shlex
    words = shlex.split(train_command(c, "sb3-flocking", str(tmp_path)))
    assert cli_config(*words[2:-2], out=tmp_path) == c


@pytest.mark.parametrize("base, changes", [
    ("AESFlock-v1", dict(n_robots=36)), ("AESFlockIndividual-v1", dict(n_robots=49)),
    ("AESFlock100-v1", dict(action_mode="individual", n_robots=64)),
    (None, dict(n_robots=36)), ("AESFlock100-v0", {}), ("AESFlock-v1", {})])
def test_the_train_command_of_a_run_parses_back_to_it(
        base: str | None, changes: dict[str, Any], tmp_path: Path) -> None:
    """A v1 task of another swarm size is no registered id; its command still says the v1
    id, so that it trains on v1's physics (it said no --env: v0's)."""
    from sb3_flocking.cli.options import base_config, train_command
    import shlex

    config = base_config(base).replace(seed=4, **changes)
    words = shlex.split(train_command(config, "sb3-flocking", str(tmp_path)))
    assert cli_config(*words[2:-2], out=tmp_path) == config


def test_a_run_of_physics_no_option_gives_has_no_train_command(tmp_path: Path) -> None:
    from sb3_flocking.cli.options import train_command

    v1 = TrainConfig.for_env("AESFlock-v1")
    config = v1.replace(env=v1.env.replace(dt=0.5))
    with pytest.raises(ValueError, match="no train command trains this run"):
        train_command(config, "sb3-flocking", str(tmp_path))


def _rates(model: DDPG) -> tuple[float, float]:
    return (model.actor.optimizer.param_groups[0]["lr"],
            model.critic.optimizer.param_groups[0]["lr"])


def test_the_actors_rate_holds_through_learning_saving_and_loading(tmp_path: Path) -> None:
    """SB3 sets its one learning rate on both optimisers before each update; the actor's
    step uses its own, and a saved (full or small) model keeps it."""
    model = paper_ddpg("AESFlock-v1", optimizer="adam", learning_rate=1e-3, imitation=False,
                       actor_learning_rate=1e-4, n_envs=1, **TINY)
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(60)
    assert model.logger.name_to_value["train/learning_rate"] == 1e-3  # SB3's: the critic's
    assert _rates(model) == (1e-4, 1e-3)
    # An Adam step moves a weight by about the learning rate: the actor's by 1e-4 (at 1e-3,
    # the critic's, its weights would have moved ten times as far).
    moved = max(float((p.detach() - b).abs().max())
                for p, b in zip(model.actor.parameters(), before))
    assert model._n_updates == 40 and 1e-4 < moved < 2 * 40 * 1e-4
    model.save(tmp_path / "full.zip")
    save_small_model(model, tmp_path / "small.zip")
    for name in ("full.zip", "small.zip"):
        loaded = load_flock_model(tmp_path / name)
        assert loaded.policy.actor_saturation_penalty == 1.0  # the v1 recipe's
        assert loaded.policy.actor_learning_rate == 1e-4
        assert _rates(loaded) == (1e-4, 1e-3)
        loaded.set_env(model.get_env())
        loaded.learn(30, reset_num_timesteps=False)
        assert _rates(loaded) == (1e-4, 1e-3)


def test_a_resumed_run_keeps_the_actors_rate(tmp_path: Path) -> None:
    config = TrainConfig.for_env("AESFlock-v1", total_steps=80, checkpoint_every=40,
                                 optimizer="adam", learning_rate=1e-3, actor_learning_rate=2e-4,
                                 imitation=False, **TINY)
    run_training(config.replace(total_steps=40), tmp_path / "run", progress_bar=False,
                 handle_signals=False)
    saved = json.loads((tmp_path / "run" / "config.json").read_text())["train"]
    assert saved["actor_learning_rate"] == 2e-4
    result = run_training(config, tmp_path / "run", resume=True, progress_bar=False,
                          handle_signals=False)
    model = load_flock_model(result.model_path)
    assert model.num_timesteps == 80
    assert _rates(model) == (2e-4, 1e-3)
    np.testing.assert_equal(model.policy.actor_learning_rate, 2e-4)


def test_env_kwargs_that_change_the_reward_change_the_recipe() -> None:
    """The recipe follows the env that will be built: a FlockConfig's reward replaced by
    env_kwargs is the one whose recipe the agent gets (and the model's env has)."""
    from sb3_flocking.envs.registry import env_kwargs

    v1 = FlockConfig.from_dict(env_kwargs("AESFlock-v1"))
    as_v1 = paper_ddpg(v1, imitation=False, **TINY)
    paper = v1.replace(reward="paper")
    switched = paper_ddpg(paper, env_kwargs={"reward": "flocking"}, imitation=False, **TINY)
    assert switched.n_envs == as_v1.n_envs == 4  # the flocking recipe's, not the paper's 1
    assert type(switched.actor.optimizer) is type(as_v1.actor.optimizer) is th.optim.Adam
    assert paper_ddpg(paper, **TINY).n_envs == 1
