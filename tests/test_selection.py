"""Model selection during training (sb3_flocking.selection): judged on fixed validation
swarms, the best policy kept, its score reproducible from the saved file."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest

from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.envs.episodes import selection_cost
from sb3_flocking.selection import SELECTION_FIELDS, read_best_cost
from sb3_flocking.settings import EVAL, TRAIN
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.training import run_training

TINY = dict(total_steps=240, learning_starts=40, buffer_size=500, batch_size=8, n_envs=2,
            episode_steps=6, checkpoint_every=0, select_every=80, select_episodes=3)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_the_cost_counts_a_swarm_that_never_flocks_as_the_whole_episode() -> None:
    assert selection_cost(np.array([100.0, -1.0]), never=1010.0) == pytest.approx(555.0)
    assert selection_cost(np.array([-1, -1]), never=60.0) == 60.0
    # along an axis: one cost per row, as the grid of constant gains is ranked
    assert selection_cost(np.array([[100, -1], [20, 40]]), 1010.0, axis=1).tolist() == [555.0, 30.0]


def test_the_validation_seeds_are_apart_from_training_evaluation_and_the_sweep() -> None:
    from sb3_flocking.settings import SWEEP

    ours = range(TRAIN.select_seed, TRAIN.select_seed + 10_000)
    for other in (EVAL.seed, SWEEP.eval_seed, 0):
        assert other + 10_000 <= ours.start or other >= ours.stop


def test_a_run_keeps_the_best_policy_and_its_score_reproduces(tmp_path: Path) -> None:
    config = TrainConfig.for_env("AESFlock-v1", imitation=False, **TINY)
    run_training(config, tmp_path / "run", progress_bar=False, log=lambda m: None)
    rows = _rows(tmp_path / "run" / "selection.csv")
    assert tuple(rows[0]) == SELECTION_FIELDS
    assert [int(r["timesteps"]) for r in rows] == [80, 160, 240]
    costs = [float(r["cost"]) for r in rows]
    assert [float(r["best_cost"]) for r in rows] == list(np.minimum.accumulate(costs))
    assert read_best_cost(tmp_path / "run" / "selection.csv") == min(costs)
    # The kept file is the policy of the lowest cost: judged again on the same swarms, it
    # scores that cost.
    best = load_flock_model(tmp_path / "run" / "best_model.zip")
    ev = evaluate_model(best, episodes=3, seed=TRAIN.select_seed, baseline=False)
    never = (config.episode_steps + 1) * config.env.time_per_step
    again = selection_cost(np.array([e.time_to_flock for e in ev.policy], float), never)
    assert again == min(costs)
    assert (tmp_path / "run" / "best_model.zip").stat().st_size < \
        (tmp_path / "run" / "model.zip").stat().st_size  # small: no optimiser state



def test_every_judgement_is_a_tensorboard_scalar_at_its_step(tmp_path: Path) -> None:
    """``select/`` scalars are written when the judgement is made: none is lost to the lack
    of an episode's end (SB3 dumps what a callback records only there), and the step-0
    judgement of a cloned actor is one of them. Here no training episode ends at all."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    config = TrainConfig.for_env("AESFlock-v1", imitation=False,
                                 **{**TINY, "episode_steps": 150})  # 2 x 120 steps: no end
    run_training(config, tmp_path / "run", progress_bar=False, log=lambda m: None)
    rows = _rows(tmp_path / "run" / "selection.csv")
    events = EventAccumulator(str(tmp_path / "run" / "tensorboard"))
    events.Reload()
    assert not events.Tags()["scalars"] or "episode/return" not in events.Tags()["scalars"]
    for key in ("flocked", "mean_time_to_flock", "cost"):
        scalars = events.Scalars(f"select/{key}")
        assert [s.step for s in scalars] == [int(r["timesteps"]) for r in rows] == [80, 160, 240]
        np.testing.assert_allclose([s.value for s in scalars],
                                   [float(r[key]) for r in rows], rtol=1e-6, equal_nan=True)

def test_a_resumed_run_drops_judgements_after_its_checkpoint(tmp_path: Path) -> None:
    config = TrainConfig.for_env("AESFlock-v1", imitation=False,
                                 **{**TINY, "checkpoint_every": 160, "total_steps": 160})
    run_dir = tmp_path / "run"
    run_training(config, run_dir, progress_bar=False, log=lambda m: None)
    # A judgement written after the checkpoint by a run that was then killed.
    with open(run_dir / "selection.csv", "a", newline="") as f:
        csv.DictWriter(f, fieldnames=list(SELECTION_FIELDS)).writerow(
            {"timesteps": 200, "flocked": 1.0, "mean_time_to_flock": 10.0, "cost": -5.0,
             "best_cost": -5.0})
    (run_dir / "best_model.zip").write_bytes(b"the policy judged at 200")  # its best_model
    said: list[str] = []
    run_training(config.replace(total_steps=240), run_dir, resume=True, progress_bar=False,
                 log=said.append)
    assert any(re.search(r"was judged after step \d+, where this run continues", m)
               for m in said)
    rows = _rows(run_dir / "selection.csv")
    assert [int(r["timesteps"]) for r in rows] == [80, 160, 240]
    assert all(float(r["cost"]) >= 0 for r in rows)
    # Kept aside, not lost; best_model.zip is, if any, the best of the rows kept.
    aside = run_dir / "best_model.before-resume.zip"
    assert aside.read_bytes() == b"the policy judged at 200"
    costs = [float(r["cost"]) for r in rows]
    assert float(rows[-1]["best_cost"]) == min(costs)
    if (run_dir / "best_model.zip").is_file():  # written by the judgement after the resume
        assert costs[-1] == min(costs) < min(costs[:-1])
    else:  # which was no better than the rows kept, whose best's file had been replaced
        assert costs[-1] >= min(costs[:-1])


def test_selection_is_off_for_the_paper_and_bad_values_are_refused() -> None:
    assert TrainConfig().select_every == 0
    assert TrainConfig.for_env("AESFlock-v1").select_every == 5000
    with pytest.raises(ValueError, match="select_every must be an int >= 0, got -1"):
        TrainConfig(select_every=-1)
    with pytest.raises(ValueError, match="select_episodes must be an int >= 1, got 0"):
        TrainConfig(select_episodes=0)
    assert math.isinf(read_best_cost(Path("/nonexistent/selection.csv")))
