"""What ``sb3-flocking evaluate`` prints (evaluation.format_table) and which held-out seeds it
refuses (evaluation.check_held_out), on episodes made by hand."""

from __future__ import annotations

import re

import numpy as np
import pytest
from PIL import Image

from sb3_flocking import FlockConfig
from sb3_flocking.envs.episodes import EpisodeResult
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.evaluation import (CLONING_SWARMS, SELECTION_SWARMS, Evaluation,
                                     check_held_out, format_table)
from sb3_flocking.modelspec import FlockModelSpec


def ep(seed: int, ttf: float, ret: float, length: int = 100, shape: float | None = None):
    return EpisodeResult(seed=seed, episode_return=ret, length=length, final_global_force=0.5,
                         final_alignment=0.25, final_polarisation=0.75, time_to_flock=ttf,
                         time_to_flock_shape=shape)


def rows(table: str) -> dict[str, list[str]]:
    """The table's rows by their first cell, each cell stripped."""
    out = {}
    for line in table.splitlines():
        if line.startswith("| ") and not re.match(r"\| -+ \|", line):
            cells = [c.strip() for c in line.strip("|").split("|")]
            out[cells[0]] = cells[1:]
    return out


def test_a_v1_table_gives_each_metric_its_mean_and_spread_beside_the_baseline():
    spec = FlockModelSpec(FlockConfig(**ENV_KWARGS["AESFlock-v1"]))
    ev = Evaluation(seeds=(5, 6), episode_steps=100, spec=spec,
                    policy=(ep(5, 200, 10.0, shape=200), ep(6, -1, 20.0, 40, shape=-1)),
                    baseline=(ep(5, 300, 1.0, shape=300), ep(6, 400, 3.0, shape=400)))
    text = format_table(ev)
    assert text.startswith("N=25, collective, 2 episodes of 100 decisions of 10 time units "
                           "(1000 time units), seeds 5..6\n\n")
    r = rows(text)
    assert r["metric"] == ["policy", "baseline (mid gains)"]
    assert r["return"] == ["15 ± 5", "2 ± 1"]
    assert r["final polarisation"] == ["0.75 ± 0", "0.75 ± 0"]
    assert r["time to flock, time units (flocked episodes)"] == ["200 ± 0", "350 ± 50"]
    assert r["flocked fraction (shape criterion; 95% interval)"] == ["0.50 [0.09, 0.91]",
                                                                     "1.00 [0.34, 1.00]"]
    assert r["diverged (ended early; their final metrics are the env's stand-ins)"] == [
        "1 of 2", "0 of 2"]
    assert not any("shape" in k and "flocked fraction (" not in k for k in r)  # not twice


def test_a_v0_table_of_one_episode_without_a_baseline():
    spec = FlockModelSpec(FlockConfig())
    ev = Evaluation(seeds=(7,), episode_steps=1000, spec=spec, policy=(ep(7, -1, -3.0, 1000),))
    text = format_table(ev)
    assert text.startswith("N=25, collective, 1 episode of 1000 steps, seed 7\n\n")
    r = rows(text)
    assert r["metric"] == ["policy"] and r["return"] == ["-3 ± 0"]
    assert r["time to flock, time units (flocked episodes)"] == ["n/a"]  # none flocked
    assert r["flocked fraction (95% interval)"] == ["0.00 [0.00, 0.79]"]
    assert not any(k.startswith("diverged") for k in r)  # every episode ran its length


def test_held_out_seeds_are_refused_only_for_a_model_of_this_package():
    ours = FlockModelSpec(FlockConfig(**ENV_KWARGS["AESFlock-v1"]))
    guessed = FlockModelSpec(FlockConfig(), inferred=True)
    for swarms in (SELECTION_SWARMS, CLONING_SWARMS):
        seeds = list(range(swarms.stop - 2, swarms.stop + 2))  # overlaps the end
        with pytest.raises(ValueError, match=str(swarms.start)):
            check_held_out(ours, seeds)
        check_held_out(guessed, seeds)  # a plain SB3 model was never selected on them
    check_held_out(ours, [])
    check_held_out(ours, [SELECTION_SWARMS.start - 2, SELECTION_SWARMS.start - 1])  # next to
    check_held_out(ours, [SELECTION_SWARMS.stop, SELECTION_SWARMS.stop + 1])  # it, not in it


def test_beating_the_baseline_is_more_flocks_or_as_many_sooner_on_average():
    from sb3_flocking.evaluation import beats_baseline

    spec = FlockModelSpec(FlockConfig())

    def versus(policy, baseline):
        return beats_baseline(Evaluation(
            seeds=tuple(range(len(policy))), episode_steps=100, spec=spec,
            policy=tuple(ep(i, t, 0.0) for i, t in enumerate(policy)),
            baseline=tuple(ep(i, t, 0.0) for i, t in enumerate(baseline))))

    assert versus([10, 10, -1], [11, 11, -1])  # as many, sooner: the means 10 and 11
    assert not versus([11, 11, -1], [10, 10, -1])
    assert versus([90, 90, 90], [10, 10, -1])  # more flocks win, however slow
    assert not versus([-1, -1], [-1, -1])  # no flock is no win


def test_evaluation_seeds_may_start_at_zero():
    from sb3_flocking.evaluation import evaluation_seeds

    assert evaluation_seeds(FlockModelSpec(FlockConfig()), 3, seed=0) == (0, 1, 2)
    with pytest.raises(ValueError, match="include training seed"):
        evaluation_seeds(FlockModelSpec(FlockConfig(), train_seeds=(1,)), 3, seed=0)


def test_a_strip_of_one_column_stacks_its_frames(tmp_path):
    from sb3_flocking.evaluation import save_strip

    frames = [np.full((4, 5, 3), v, np.uint8) for v in (10, 20, 30)]
    path = save_strip(frames, tmp_path / "strip.png", columns=1, gap=2)
    image = np.asarray(Image.open(path))
    assert image.shape == (3 * 4 + 2 * 2, 5, 3)
    assert image[0, 0, 0] == 10 and image[6, 0, 0] == 20 and image[4, 0, 0] == 255
