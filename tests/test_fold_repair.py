"""Fold repair: which robots it takes over, that it undoes a fold that constant gains keep,
that it reads the same robots from the relative observation as from the state, and one
agent with it from every way in, kept by a saved model."""

from __future__ import annotations

import json
import math
import shlex
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import sb3_flocking  # noqa: F401 (the env ids)
from sb3_flocking import physics, sheet
from sb3_flocking.cli.options import train_command
from sb3_flocking.ddpg import build_model, paper_ddpg
from sb3_flocking.envs import FlockConfig
from sb3_flocking.envs.actions import ACTION_HIGH
from sb3_flocking.envs.batch_rollout import seeded_batch
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.fold_repair import FoldRepair
from sb3_flocking.local_feedback import LocalFeedbackLaw
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.runfiles import save_small_model
from sb3_flocking.settings import TRAIN
from sb3_flocking.train_config import TrainConfig

from test_one_builder import TINY, agent, cli_config

ROOT = Path(__file__).resolve().parents[1]
ENV = "AESFlockIndividual-v1"
CONFIG = FlockConfig(**ENV_KWARGS[ENV])


def folded_sheet(config: FlockConfig = CONFIG, robot: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """The sheet at rest, aligned (heading 0.3), with ``robot`` pushed across the line of
    two of its neighbours, which turns the cells on both sides over."""
    z = physics.to_complex(sheet.triangular_positions(config.rows, config.cols, config.spacing))
    a, b = robot + 1, robot + config.cols  # a neighbour in its row and one in the next row
    mid = 0.5 * (z[a] + z[b])
    z = z.copy()
    z[robot] = z[robot] + 2.2 * (mid - z[robot])
    return z, np.full(config.n_robots, 0.3)


def test_the_repair_takes_the_corners_of_a_turned_over_cell_of_an_aligned_swarm() -> None:
    repair = FoldRepair.for_config(CONFIG)
    z, theta = folded_sheet()
    cells = np.asarray(repair.cells)
    folded = sheet.signed_triangle_areas(z, cells) < 0
    assert folded.any() and not folded.all()
    take = repair.robots(z[None], theta[None])[0]
    assert set(np.flatnonzero(take)) == set(cells[folded].ravel())
    rest = z.copy()
    rest[12] = physics.to_complex(sheet.triangular_positions(5, 5, CONFIG.spacing))[12]
    assert not repair.robots(rest[None], theta[None]).any()  # no fold: nobody
    spread = np.random.default_rng(0).uniform(-math.pi, math.pi, CONFIG.n_robots)
    assert not repair.robots(z[None], spread[None]).any()  # not aligned: nobody
    gains = np.random.default_rng(1).uniform(0, 1, (1, 3 * CONFIG.n_robots)) * np.tile(
        ACTION_HIGH, CONFIG.n_robots)
    out = repair.apply(gains, z[None], theta[None]).reshape(CONFIG.n_robots, 3)
    np.testing.assert_array_equal(out[take], np.tile(repair.gains, (take.sum(), 1)))
    np.testing.assert_array_equal(out[~take], gains.reshape(-1, 3)[~take])  # the rest: as is


def test_the_repair_reads_the_same_robots_from_the_relative_observation() -> None:
    repair = FoldRepair.for_config(CONFIG)
    z, theta = folded_sheet()
    # the swarm moved and turned: the observation is relative to both, the fold the same
    z2, theta2 = z * np.exp(1j * 2.0) + (3 - 1j), physics.wrap_angle(theta + 2.0)
    obs = physics.relative_observation(z2, theta2, 1, CONFIG.rows, CONFIG.cols,
                                       CONFIG.spacing, 100.0)
    actions = np.zeros((1, 3 * CONFIG.n_robots), np.float32)
    out = repair.apply_observation(actions, obs).reshape(CONFIG.n_robots, 3)
    take = repair.robots(z[None], theta[None])[0]
    normalised = 2 * np.asarray(repair.gains) / np.asarray(ACTION_HIGH) - 1
    np.testing.assert_allclose(out[take], np.tile(normalised, (take.sum(), 1)), rtol=1e-6)
    assert (out[~take] == 0).all() and out.dtype == np.float32
    assert (actions == 0).all()  # a copy: the policy's own actions are left as they were


def test_a_flattened_cell_is_not_turned_over() -> None:
    """A cell of zero area (its corners in a line) has not folded: the repair leaves it."""
    repair = FoldRepair.for_config(CONFIG)
    z = physics.to_complex(sheet.triangular_positions(CONFIG.rows, CONFIG.cols,
                                                      CONFIG.spacing))
    a, b, c = repair.cells[0]
    z[c] = 0.5 * (z[a] + z[b])  # the third corner onto the line of the other two
    areas = sheet.signed_triangle_areas(z, np.asarray(repair.cells))
    assert areas[0] == 0.0 and (areas[1:] >= 0).all()
    assert not repair.robots(z[None], np.full((1, CONFIG.n_robots), 0.3)).any()


def test_constant_gains_keep_a_fold_and_the_repair_undoes_it() -> None:
    """Held-out swarm 1,000,004 at N = 100 under the committed local law: aligned at
    t = 600 with cells turned over. From that state the best constant gains keep the fold;
    the law with the repair undoes it."""
    law = LocalFeedbackLaw.load(ROOT / "results" / "v1" / "local_law.json")
    config = FlockConfig(**ENV_KWARGS["AESFlock100Individual-v1"])
    repair = FoldRepair.for_config(config)
    batch, rngs = seeded_batch(config, [1_000_004], track_shape=True)
    for _ in range(60):
        a = law.act_batch(batch)
        batch.step(batch.robot_gains(batch.check_action(a, a.shape)), rngs)
    z, theta = batch.z.copy(), batch.headings.copy()
    assert repair.robots_of(batch).any()
    best = np.tile(np.array([2.0, 3.0, 0.028]), (1, config.n_robots))
    areas = {}
    for name in ("constant", "repaired"):
        batch.load_states(z, theta)
        for _ in range(40):
            a = best if name == "constant" else repair.apply_batch(law.act_batch(batch), batch)
            m = batch.step(batch.robot_gains(batch.check_action(a, a.shape)), rngs)
        areas[name] = float(m.min_cell_area[0])
    assert areas["constant"] < 0 < areas["repaired"], areas


def test_paper_ddpg_the_config_and_the_command_line_build_the_same_repairing_agent(
        tmp_path: Path) -> None:
    # the repair alone, on an actor that does not imitate (the recipe's imitates: that
    # agent's three ways in are tests/test_recipe_imitation.py's)
    one_liner = paper_ddpg(ENV, seed=3, imitation=False, fold_repair=True, **TINY)
    config = TrainConfig.for_env(ENV, seed=3, imitation=False, fold_repair=True, **TINY)
    words = shlex.split(train_command(config, "sb3-flocking", str(tmp_path)))[2:-2]
    assert "--fold-repair" in words and "--no-imitation" in words
    command = cli_config("--env", ENV, *words, out=tmp_path)
    assert command == config
    assert not cli_config("--env", ENV, "--no-imitation", out=tmp_path).fold_repair
    ways = [agent(one_liner), agent(build_model(config)), agent(build_model(command))]
    assert ways[0] == ways[1] == ways[2]
    assert ways[0]["policy_kwargs"]["fold_repair"] == FoldRepair.for_config(CONFIG)
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    # The repair acts in predict: a folded, aligned swarm's corners get its gains.
    z, theta = folded_sheet()
    obs = physics.relative_observation(z, theta, 1, 5, 5, CONFIG.spacing, 100.0)
    action, _ = one_liner.predict(obs.astype(np.float32), deterministic=True)
    take = one_liner.policy.fold_repair.robots(z[None], theta[None])[0]
    np.testing.assert_allclose(action.reshape(-1, 3)[take],
                               np.tile(TRAIN.fold_repair_gains, (take.sum(), 1)), atol=1e-6)
    plain = paper_ddpg(ENV, seed=3, imitation=False, fold_repair=False, **TINY)
    plain.policy.load_state_dict(one_liner.policy.state_dict())
    bare, _ = plain.predict(obs.astype(np.float32), deterministic=True)
    np.testing.assert_array_equal(bare.reshape(-1, 3)[~take], action.reshape(-1, 3)[~take])
    one_liner.save(tmp_path / "m.zip")
    save_small_model(one_liner, tmp_path / "small.zip")
    for path in ("m.zip", "small.zip"):
        assert load_flock_model(tmp_path / path).policy.fold_repair == \
            one_liner.policy.fold_repair


def test_bad_fold_repair_settings_name_the_parameter() -> None:
    with pytest.raises(ValueError, match="fold_repair needs action_mode='individual'"):
        TrainConfig.for_env("AESFlock-v1", fold_repair=True)
    with pytest.raises(ValueError, match="fold_repair needs .* got .*observation='order'"):
        paper_ddpg(replace(CONFIG, observation="order"), fold_repair=True, **TINY)
    with pytest.raises(TypeError, match="fold_repair must be true or false, got 'yes'"):
        TrainConfig.for_env(ENV, fold_repair="yes")
    with pytest.raises(TypeError, match="fold_repair must be True, False or None, got 1"):
        paper_ddpg(ENV, fold_repair=1, **TINY)
    with pytest.raises(ValueError, match=r"fold_repair_gate must be in \[0, 1\), got 1.5"):
        FoldRepair.for_config(CONFIG, gate=1.5)
    with pytest.raises(ValueError, match=r"fold_repair_gate must be in \[0, 1\), got 1.0"):
        FoldRepair.for_config(CONFIG, gate=1.0)
    assert FoldRepair.for_config(CONFIG, gate=0.0).gate == 0.0  # repair whatever the order
    with pytest.raises(ValueError, match="fold_repair_gains must be .* inside the action box"):
        FoldRepair.for_config(CONFIG, gains=(3.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="fold_repair_gains must be .*, got -0.1"):
        FoldRepair.for_config(CONFIG, gains=(-0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="fold repair cells must be"):
        FoldRepair(())
    with pytest.raises(ValueError, match="fold repair needs"):
        FoldRepair.for_config(CONFIG).robots(np.zeros((1, 9), complex), np.zeros((1, 9)))
    # A repair of 25 robots on a sheet of 100: it took 21 robots of an unfolded sheet.
    big = FlockConfig(**ENV_KWARGS["AESFlock100Individual-v1"])
    batch, _ = seeded_batch(big, [0])
    z, theta = batch.z.reshape(1, -1), np.zeros((1, 100))
    with pytest.raises(ValueError, match=r"fold repair needs \(B, n\) positions and headings "
                       r"of the 25 robots of its sheet, got \(1, 100\)"):
        FoldRepair.for_config(CONFIG).robots(z, theta)
    assert not FoldRepair.for_config(big).robots(z, theta).any()
    # Actions of the collective mode: refused whether or not a cell is folded.
    small, _ = seeded_batch(CONFIG, [0])
    with pytest.raises(ValueError, match=r"fold repair needs \(B, 3n\) = \(1, 75\) actions of "
                       r"the individual mode, got \(1, 3\)"):
        FoldRepair.for_config(CONFIG).apply_batch(np.zeros((1, 3)), small)
