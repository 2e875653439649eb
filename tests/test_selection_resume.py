"""SelectBest's bookkeeping without training: what a start or a resume does with
``selection.csv`` and ``best_model.zip``, when the judgements fall, and what one writes.

tests/test_selection.py and tests/test_faults.py check the same through real runs (seconds to
minutes each); here the judgement is a stand-in, so that every branch runs in milliseconds."""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from stable_baselines3.common.logger import Logger

from sb3_flocking.selection import BEST_MODEL_ASIDE_FILE, SELECTION_FIELDS, SelectBest


def _write_rows(run: Path, rows: list[tuple[int, float]]) -> None:
    run.mkdir(parents=True, exist_ok=True)
    with open(run / "selection.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(SELECTION_FIELDS))
        w.writeheader()
        best = math.inf
        for t, cost in rows:
            best = min(best, cost)
            w.writerow({"timesteps": t, "flocked": 1.0, "mean_time_to_flock": cost,
                        "cost": cost, "best_cost": best})


def _rows(run: Path) -> list[tuple[int, float]]:
    path = run / "selection.csv"
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [(int(r["timesteps"]), float(r["cost"])) for r in csv.DictReader(f)]


class Counted(SelectBest):
    """SelectBest whose judgement only counts itself."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.judged_at: list[int] = []

    def judge(self) -> dict:
        self.judged_at.append(self.num_timesteps)
        return {}


def _start(run: Path, t: int, every: int = 80, judge_start: bool = False,
           log: list[str] | None = None) -> Counted:
    cb = Counted(every, 3, run, judge_start=judge_start,
                 log=None if log is None else log.append)
    cb.num_timesteps = t
    cb._on_training_start()
    return cb


def test_a_fresh_run_judges_first_at_every_steps_and_at_0_only_when_asked(tmp_path):
    cb = _start(tmp_path / "run", 0)
    assert (cb.judged_at, cb._next, cb.best_cost) == ([], 80, math.inf)
    cb = _start(tmp_path / "run", 0, judge_start=True)
    assert (cb.judged_at, cb._next) == ([0], 80)
    # A resumed run is not judged at its checkpoint's step, judge_start or not.
    cb = _start(tmp_path / "other", 160, judge_start=True)
    assert (cb.judged_at, cb._next) == ([], 240)


@pytest.mark.parametrize("t, every, first", [(0, 80, 80), (79, 80, 80), (80, 80, 160),
                                             (170, 80, 240), (5, 1, 6)])
def test_the_next_judgement_is_the_next_multiple_of_every(tmp_path, t, every, first):
    assert _start(tmp_path / "run", t, every=every)._next == first


def test_judgements_fall_on_the_multiples_of_every_that_a_step_reaches(tmp_path):
    cb = _start(tmp_path / "run", 0)
    for t in (1, 79, 80, 81, 159, 330, 331, 399, 400):
        cb.num_timesteps = t
        assert cb._on_step() is True
    # 330 passed 160, 240 and 320 at once (n_envs steps a call): one judgement, then 400.
    assert cb.judged_at == [80, 330, 400]
    assert cb._next == 480


def test_a_resume_drops_later_judgements_and_keeps_their_best_model_aside(tmp_path):
    run = tmp_path / "run"
    _write_rows(run, [(80, 50.0), (160, 40.0), (200, 10.0)])  # 200: after the checkpoint
    (run / "best_model.zip").write_bytes(b"judged at 200")
    said: list[str] = []
    cb = _start(run, 160, log=said)
    assert _rows(run) == [(80, 50.0), (160, 40.0)]
    assert cb.best_cost == 40.0 and cb.judged_at == []
    assert not (run / "best_model.zip").exists()
    assert (run / BEST_MODEL_ASIDE_FILE).read_bytes() == b"judged at 200"
    assert said == [f"note: {run / 'best_model.zip'} was judged after step 160, where this "
                    f"run continues; it is now {run / BEST_MODEL_ASIDE_FILE}"]
    # A second such resume keeps the first one's file too; without a log, a warning says it.
    _write_rows(run, [(80, 50.0), (160, 40.0), (240, 5.0)])
    (run / "best_model.zip").write_bytes(b"judged at 240")
    with pytest.warns(UserWarning, match="was judged after step 160, where this run continues"):
        _start(run, 160)
    assert (run / BEST_MODEL_ASIDE_FILE).read_bytes() == b"judged at 200"
    assert (run / "best_model.before-resume-2.zip").read_bytes() == b"judged at 240"
    _write_rows(run, [(80, 50.0), (160, 40.0), (240, 5.0)])
    (run / "best_model.zip").write_bytes(b"judged at 240 again")
    _start(run, 160, log=[])
    assert (run / "best_model.before-resume-3.zip").read_bytes() == b"judged at 240 again"


@pytest.mark.parametrize("later", [40.0, 45.0])  # no better than the kept best, or as good
def test_a_resume_keeps_best_model_when_no_dropped_judgement_beat_the_kept_rows(tmp_path, later):
    run = tmp_path / "run"
    _write_rows(run, [(80, 50.0), (160, 40.0), (200, later)])
    (run / "best_model.zip").write_bytes(b"judged at 160")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cb = _start(run, 160)
    assert _rows(run) == [(80, 50.0), (160, 40.0)] and cb.best_cost == 40.0
    assert (run / "best_model.zip").read_bytes() == b"judged at 160"
    assert not (run / BEST_MODEL_ASIDE_FILE).exists()


def test_a_resume_without_best_model_has_nothing_to_keep_aside(tmp_path):
    run = tmp_path / "run"
    _write_rows(run, [(80, 50.0), (200, 10.0)])
    said: list[str] = []
    cb = _start(run, 160, log=said)
    assert (_rows(run), cb.best_cost, said) == ([(80, 50.0)], 50.0, [])
    assert not any(run.glob("best_model*"))


def test_a_run_started_again_from_0_keeps_the_judgement_at_0_that_best_model_is(tmp_path):
    run = tmp_path / "run"
    _write_rows(run, [(0, 50.0)])
    (run / "best_model.zip").write_bytes(b"judged at 0")
    cb = _start(run, 0, judge_start=True)
    assert (cb.judged_at, cb.best_cost, _rows(run)) == ([], 50.0, [(0, 50.0)])
    assert (run / "best_model.zip").read_bytes() == b"judged at 0"


def test_a_run_started_again_from_0_after_a_better_judgement_judges_0_again(tmp_path):
    run = tmp_path / "run"
    _write_rows(run, [(0, 50.0), (80, 30.0)])
    (run / "best_model.zip").write_bytes(b"judged at 80")
    cb = _start(run, 0, judge_start=True, log=[])
    # Not written twice: the row at 0 goes too, and is made again by the judgement.
    assert (cb.judged_at, cb.best_cost, _rows(run)) == ([0], math.inf, [])
    assert (run / BEST_MODEL_ASIDE_FILE).read_bytes() == b"judged at 80"


def test_a_judgement_at_0_without_its_best_model_is_made_again(tmp_path):
    run = tmp_path / "run"
    _write_rows(run, [(0, 50.0)])
    cb = _start(run, 0, judge_start=True)
    assert (cb.judged_at, cb.best_cost, _rows(run)) == ([0], math.inf, [])


def test_without_judge_start_a_row_at_0_is_kept_as_any_other(tmp_path):
    run = tmp_path / "run"
    _write_rows(run, [(0, 50.0), (80, 30.0)])
    (run / "best_model.zip").write_bytes(b"judged at 80")
    cb = _start(run, 0, log=[])
    assert (cb.judged_at, cb.best_cost, _rows(run)) == ([], 50.0, [(0, 50.0)])
    assert (run / BEST_MODEL_ASIDE_FILE).read_bytes() == b"judged at 80"


def _judging(tmp_path: Path, monkeypatch, times_per_judgement: list[list[float]],
             best_cost: float = math.inf, run_dir: Path | None = None):
    """A SelectBest whose evaluation returns these times to flock, one list a judgement, on
    episodes of 100 steps of 10 time units; its saves are recorded."""
    import sb3_flocking.evaluation as evaluation
    import sb3_flocking.runfiles as runfiles

    queue = list(times_per_judgement)
    saved: list[int] = []

    def evaluate_model(model, episodes, seed, baseline):
        assert (episodes, seed, baseline) == (3, cb.seed, False)
        return SimpleNamespace(spec=SimpleNamespace(config=SimpleNamespace(time_per_step=10.0)),
                               episode_steps=100,
                               policy=[SimpleNamespace(time_to_flock=t) for t in queue.pop(0)])

    monkeypatch.setattr(evaluation, "evaluate_model", evaluate_model)
    monkeypatch.setattr(runfiles, "save_small_model", lambda model, path: saved.append(
        cb.num_timesteps))
    cb = SelectBest(80, 3, run_dir or tmp_path / "run")
    cb.model = SimpleNamespace(logger=Logger(folder=None, output_formats=[]))
    cb.best_cost = best_cost
    return cb, saved


def test_a_judgement_scores_by_the_cost_and_saves_only_a_strictly_better_policy(
        tmp_path, monkeypatch):
    never = 1010.0  # (100 steps + one decision) x 10 time units
    cb, saved = _judging(tmp_path, monkeypatch, [[100.0, -1.0, 50.0], [-1.0, -1.0, -1.0],
                                                 [-1.0, 50.0, 100.0], [30.0] * 3])
    rows = []
    for t in (80, 160, 240, 320):
        cb.num_timesteps = t
        rows.append(cb.judge())
    first = rows[0]
    assert first["flocked"] == pytest.approx(2 / 3)
    assert first["mean_time_to_flock"] == 75.0
    assert first["cost"] == pytest.approx((100 + never + 50) / 3)
    assert math.isnan(rows[1]["mean_time_to_flock"]) and rows[1]["flocked"] == 0.0
    assert rows[1]["cost"] == never
    assert rows[2]["cost"] == first["cost"]  # as good as the best: not saved again
    assert saved == [80, 320]
    assert [r["best_cost"] for r in rows] == [first["cost"]] * 3 + [30.0]
    with open(tmp_path / "run" / "selection.csv", newline="") as f:
        written = list(csv.DictReader(f))
    assert tuple(written[0]) == SELECTION_FIELDS
    assert [int(r["timesteps"]) for r in written] == [80, 160, 240, 320]
    np.testing.assert_allclose([float(r["best_cost"]) for r in written],
                               [r["best_cost"] for r in rows])
    # one header, at the top
    assert (tmp_path / "run" / "selection.csv").read_text().count("timesteps") == 1


def test_a_judgement_after_a_resume_is_measured_against_the_kept_best(tmp_path, monkeypatch):
    cb, saved = _judging(tmp_path, monkeypatch, [[60.0] * 3, [40.0] * 3], best_cost=50.0)
    cb.num_timesteps = 240
    assert cb.judge()["best_cost"] == 50.0 and saved == []
    cb.num_timesteps = 320
    assert cb.judge()["best_cost"] == 40.0 and saved == [320]


def test_an_empty_selection_file_gets_its_header(tmp_path, monkeypatch):
    cb, _ = _judging(tmp_path, monkeypatch, [[30.0] * 3])
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "selection.csv").write_text("")
    cb.num_timesteps = 80
    cb.judge()
    with open(tmp_path / "run" / "selection.csv", newline="") as f:
        assert [int(r["timesteps"]) for r in csv.DictReader(f)] == [80]


def test_a_best_model_without_a_judgement_on_record_does_not_stand_for_step_0(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "best_model.zip").write_bytes(b"no row names me")
    assert _start(run, 0, judge_start=True).judged_at == [0]


def test_defaults_and_the_bounds_of_the_arguments(tmp_path):
    cb = SelectBest(1, 1, tmp_path / "run", seed=0)  # the least of each is allowed
    assert (cb.every, cb.episodes, cb.seed, cb.judge_start, cb.verbose, cb.log) == (
        1, 1, 0, False, 0, None)
    from sb3_flocking.settings import TRAIN

    assert SelectBest(5, 2, tmp_path).seed == TRAIN.select_seed
    for kwargs, message in (({"every": 0}, "every must be an int >= 1, got 0"),
                            ({"episodes": 0}, "episodes must be an int >= 1, got 0"),
                            ({"seed": -1}, "seed must be an int >= 0, got -1"),
                            ({"judge_start": 1}, "judge_start must be")):
        args = {"every": 5, "episodes": 2, "run_dir": tmp_path, **kwargs}
        with pytest.raises((TypeError, ValueError), match=message):
            SelectBest(**args)


def test_a_judgement_makes_the_run_folder_and_its_parents(tmp_path, monkeypatch):
    cb, _ = _judging(tmp_path, monkeypatch, [[30.0] * 3],
                     run_dir=tmp_path / "runs" / "deep" / "run")
    cb.num_timesteps = 80
    cb.judge()
    assert _rows(cb.run_dir) == [(80, 30.0)]
