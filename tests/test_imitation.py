"""Imitation of a local feedback law by the DDPG actor: the law's actions read from the
observation, the term's gradient, the cloning, and one agent from every way in, kept by a
saved and a resumed model."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pytest
import torch as th

import sb3_flocking  # noqa: F401 (the env ids)
from sb3_flocking.cli.options import train_command
from sb3_flocking.ddpg import build_model, paper_ddpg
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.actions import ACTION_HIGH
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.imitation import Imitation, clone_actor, paused
from sb3_flocking.local_feedback import LocalFeedbackLaw
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.runfiles import save_small_model
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.training import run_training

from test_one_builder import TINY, agent, cli_config

#: Misaligned robots turn hard, aligned ones hold their heading (test_local_feedback's law).
LAW = LocalFeedbackLaw(((5.5, -0.4, 3.2, -0.8, -1.6), (3.4, -0.2, -0.5, -6.2, 0.1),
                        (-0.5, 1.2, -1.3, -1.7, -0.2)))
ENV = "AESFlockIndividual-v1"
#: A cloning small enough for a test.
SMALL = dict(clone_epochs=2, clone_swarms=3)


@pytest.fixture(scope="module")
def law_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return LAW.save(tmp_path_factory.mktemp("law") / "law.json")


@pytest.mark.parametrize("n_robots", [16, 100])
def test_the_law_read_from_the_observation_is_the_law_of_the_state(n_robots: int) -> None:
    """Headings relative to the mean heading, over pi, and the lattice's links are all the
    law needs: its actions from a relative observation are those of ``act(env)``."""
    config = FlockConfig(**{**ENV_KWARGS[ENV], "n_robots": n_robots, "grid_shape": None})
    env = sb3_flocking.AESFlockEnv(config)
    imitation = Imitation(LAW.weights, tuple(map(tuple, env.links)))
    obs, _ = env.reset(seed=11)
    low, high = env.action_space.low, env.action_space.high
    for _ in range(5):
        a = LAW.act(env)
        np.testing.assert_allclose(imitation.targets(obs[None])[0],
                                   2 * (a - low) / (high - low) - 1, atol=1e-5)
        obs, *_ = env.step(a)
    # A minibatch is swarm by swarm: each row the law of its own swarm.
    other, _ = env.reset(seed=12)
    batch = imitation.targets(np.stack([obs, other]))
    np.testing.assert_allclose(batch[1], imitation.targets(other[None])[0])
    assert not np.allclose(batch[0], batch[1])


def test_a_shared_actor_imitates_the_robots_mean_gains() -> None:
    """The collective mode's target is the mean over the robots of the law's gains (each
    robot's gains in the box, then averaged: not the law of the mean features), and a law of
    constant gains is those gains in every state."""
    config = FlockConfig(**ENV_KWARGS[ENV])
    env = sb3_flocking.AESFlockEnv(config)
    links = tuple(map(tuple, env.links))
    each, shared = Imitation(LAW.weights, links), Imitation(LAW.weights, links, shared=True)
    obs = np.stack([env.reset(seed=s)[0] for s in (3, 4)])
    assert shared.targets(obs).shape == (2, 3)
    high = np.asarray(ACTION_HIGH)
    gains = (each.targets(obs).reshape(2, -1, 3) + 1) / 2 * high  # back to gains
    np.testing.assert_allclose((shared.targets(obs) + 1) / 2 * high, gains.mean(axis=1),
                               rtol=1e-6)
    constant = Imitation(LocalFeedbackLaw.constant((2.0, 3.0, 0.028), margin=0.005).weights,
                         links, shared=True)
    np.testing.assert_allclose((constant.targets(obs) + 1) / 2 * high,
                               [[1.99, 2.985, 0.028]] * 2, rtol=1e-9)
    with pytest.raises(TypeError, match="imitation shared must be true or false, got 1"):
        Imitation(LAW.weights, links, shared=1)


def test_the_term_adds_the_gradient_of_w_times_the_distance_to_the_law(law_file: Path) -> None:
    model = paper_ddpg(ENV, imitation_law=law_file, imitation_weight=3.0, clone_epochs=0,
                       **TINY)
    actor, imitation = model.actor, model.policy.imitation
    obs = th.as_tensor(LAW.demonstrations(model.get_env().get_attr("config")[0], [5], 4))
    target = th.as_tensor(imitation.targets(obs.numpy()), dtype=th.float32)

    def grads(loss_of) -> list[th.Tensor]:
        actor.zero_grad()
        loss_of(actor(obs)).backward()
        return [p.grad.clone() for p in actor.parameters()]

    with_term = grads(lambda a: a.sum())
    with paused(actor):
        by_hand = grads(lambda a: a.sum() + 3.0 * ((a - target) ** 2).mean())
        without = grads(lambda a: a.sum())
    for g, h, w in zip(with_term, by_hand, without):
        th.testing.assert_close(g, h, rtol=1e-5, atol=1e-7)
    assert any(not th.allclose(g, w) for g, w in zip(with_term, without))
    # Acting is untouched: no gradient, no term.
    with th.no_grad():
        before = actor(obs)
    with paused(actor), th.no_grad():
        assert th.equal(actor(obs), before)


def test_cloning_brings_the_actor_to_the_law(law_file: Path) -> None:
    fresh = paper_ddpg(ENV, imitation_law=law_file, clone_epochs=0, **TINY)
    config = fresh.get_env().get_attr("config")[0]
    obs = LAW.demonstrations(config, range(900, 910), 20)
    target = fresh.policy.imitation.targets(obs)

    def distance(model) -> float:
        with th.no_grad():
            return float(((model.actor(th.as_tensor(obs)) - th.as_tensor(target)) ** 2).mean())

    losses = clone_actor(fresh.actor, obs, target, epochs=4, seed=1)
    assert losses[-1] < 0.5 * losses[0] and distance(fresh) < 0.5 * losses[0]
    # paper_ddpg clones the same way, from the law's own episodes, and its target actor
    # starts as the clone.
    cloned = paper_ddpg(ENV, imitation_law=law_file, clone_epochs=4, clone_swarms=10, **TINY)
    assert distance(cloned) < 0.5 * losses[0]
    for p, q in zip(cloned.actor.parameters(), cloned.actor_target.parameters()):
        assert th.equal(p, q)
    with pytest.raises(ValueError, match="as many targets as observations"):
        clone_actor(fresh.actor, obs, target[:3])


def test_paper_ddpg_the_config_and_the_command_line_build_the_same_imitating_agent(
        law_file: Path, tmp_path: Path) -> None:
    one_liner = paper_ddpg(ENV, seed=2, imitation_law=str(law_file), imitation_weight=4.0,
                           **SMALL, **TINY)
    config = TrainConfig.for_env(ENV, seed=2, imitation_law=str(law_file),
                                 imitation_weight=4.0, **SMALL, **TINY)
    base = cli_config("--env", ENV, out=tmp_path)
    words = shlex.split(train_command(config, "sb3-flocking", str(tmp_path)))[2:-2]
    command = cli_config("--env", ENV, *words, out=tmp_path)
    assert command == config and base.imitation_law is None
    ways = [agent(one_liner), agent(build_model(config)), agent(build_model(command))]
    assert ways[0] == ways[1] == ways[2]
    assert ways[0]["policy_kwargs"]["imitation"].weight == 4.0
    # The same settings without cloning: another actor (the clone moved it).
    assert agent(paper_ddpg(ENV, seed=2, imitation_law=str(law_file), imitation_weight=4.0,
                            clone_epochs=0, **TINY))["weights"] != ways[0]["weights"]
    d = json.loads(json.dumps(config.to_dict()))
    assert TrainConfig.from_dict(d) == config
    d.pop("imitation_law")  # a config.json written before the field: no imitation
    assert TrainConfig.from_dict(d).imitation_law is None


def test_a_saved_and_a_resumed_model_keep_the_term(law_file: Path, tmp_path: Path) -> None:
    config = TrainConfig.for_env(ENV, imitation_law=str(law_file), total_steps=120,
                                 checkpoint_every=60, select_every=60, select_episodes=2,
                                 n_envs=1, **SMALL, **TINY)
    run_training(config, tmp_path / "run", progress_bar=False, log=lambda m: None)
    rows = (tmp_path / "run" / "selection.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["0", "60", "120"]  # the clone is judged
    model = load_flock_model(tmp_path / "run" / "model.zip")
    assert model.policy.imitation == Imitation(LAW.weights, model.policy.imitation.links)
    assert len(model.actor._forward_hooks) == 1 and not model.actor_target._forward_hooks
    save_small_model(model, tmp_path / "small.zip")
    assert load_flock_model(tmp_path / "small.zip").policy.imitation == model.policy.imitation
    resumed = run_training(config.replace(total_steps=180), tmp_path / "run", resume=True,
                           progress_bar=False, log=lambda m: None)
    again = load_flock_model(resumed.model_path)
    assert again.num_timesteps == 180 and again.policy.imitation == model.policy.imitation
    assert len(again.actor._forward_hooks) == 1


def test_bad_imitation_settings_name_the_parameter(law_file: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="imitation_law needs observation='relative' and "
                       r"lattice links \(not 'radius'\), as every -v1 id has; got "
                       ".*neighbours='radius'"):
        TrainConfig(env=FlockConfig(**{**ENV_KWARGS[ENV], "neighbours": "radius"}),
                    imitation_law=str(law_file))
    with pytest.raises(ValueError, match="imitation_law needs .* got .*observation='order'"):
        paper_ddpg(FlockConfig(**{**ENV_KWARGS[ENV], "observation": "order"}),
                   imitation_law=LAW, **TINY)
    with pytest.raises(ValueError, match="imitation_law: no law file"):
        paper_ddpg(ENV, imitation_law=tmp_path / "missing.json", **TINY)
    (tmp_path / "bad.json").write_text('{"weights": [[1, 2]]}')
    with pytest.raises(ValueError, match="imitation_law: .* is not a local feedback law"):
        paper_ddpg(ENV, imitation_law=tmp_path / "bad.json", **TINY)
    (tmp_path / "list.json").write_text("[1, 2]")  # JSON, but not a law's object
    with pytest.raises(ValueError, match=r"imitation_law: .*list.json is not a local feedback "
                       r"law's file \(a law is a JSON object with its weights, got list\)"):
        paper_ddpg(ENV, imitation_law=tmp_path / "list.json", **TINY)
    with pytest.raises(ValueError, match=r"imitation_law: cannot read .* \(Is a directory\)"):
        paper_ddpg(ENV, imitation_law=tmp_path, **TINY)
    with pytest.raises(ValueError, match="imitation_weight must be >= 0, got -1"):
        TrainConfig.for_env(ENV, imitation_law=str(law_file), imitation_weight=-1)
    with pytest.raises(ValueError, match="clone_epochs must be an int >= 0"):
        TrainConfig.for_env(ENV, clone_epochs=-1)
    with pytest.raises(TypeError, match="imitation_law must be a law's file name, got 3"):
        TrainConfig.for_env(ENV, imitation_law=3)
    with pytest.raises(ValueError, match="imitation_law must be a law's file name, got ''"):
        TrainConfig.for_env(ENV, imitation_law="")  # not the current folder
    with pytest.raises(ValueError, match="imitation links must be"):
        Imitation(LAW.weights, ())
    with pytest.raises(ValueError, match="imitation links index 30 robots, the observation "
                                         "shows 25"):
        Imitation(LAW.weights, ((0, 29),)).targets(np.zeros((1, 3, 5, 5)))


def test_a_search_results_file_reads_as_its_law(tmp_path: Path) -> None:
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"law": LAW.to_dict(), "n25": {"flocked": 99}}))
    assert LocalFeedbackLaw.load(path) == LAW
