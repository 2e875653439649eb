"""What a study's table shows for each kind of trial, and its best trial as a line."""

from __future__ import annotations

import pytest

optuna = pytest.importorskip("optuna", reason="optuna is not installed (pip install -e '.[sweep]')")
from optuna.distributions import FloatDistribution  # noqa: E402
from optuna.trial import TrialState, create_trial  # noqa: E402

from sb3_flocking.sweep.tables import best_summary, fmt_value, trials_table  # noqa: E402

DISTS = {"w_force": FloatDistribution(0.0, 20.0),
         "learning_rate": FloatDistribution(1e-5, 1e-2, log=True)}
DONE = {"flocked": 0.8, "time_to_flock": 123.4, "reference_return": 43.216, "steps": 1000,
        "seconds": 12.3, "worker": "h:1"}


def study_of(*trials: optuna.trial.FrozenTrial) -> optuna.Study:
    study = optuna.create_study(direction="maximize")
    for t in trials:
        study.add_trial(t)
    return study


def rows(study: optuna.Study) -> list[dict[str, str]]:
    """The table's rows as {column: cell}, its header and rule checked."""
    lines = trials_table(study).splitlines()
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    assert all(set(c) == {"-"} for c in cells[1])
    return [dict(zip(cells[0], r)) for r in cells[2:]]


def test_a_drawn_parameter_shows_three_figures_or_two_decimals() -> None:
    assert fmt_value("learning_rate", 0.000123456) == "0.000123"
    assert fmt_value("noise_sigma", 0.25) == "0.25"
    assert fmt_value("w_force", 12.3456) == "12.35"
    assert fmt_value("w_action", 0.5) == "0.50"


def test_each_kind_of_trial_in_the_table() -> None:
    params = {"w_force": 12.3456, "learning_rate": 0.000123456}
    study = study_of(
        create_trial(state=TrialState.COMPLETE, value=0.912345678, params=params,
                     distributions=DISTS, user_attrs=DONE),
        create_trial(state=TrialState.PRUNED, params=params, distributions=DISTS,
                     intermediate_values={250: 0.25, 500: 0.5, 100: 0.1},
                     user_attrs={"steps": 500, "seconds": 3.0, "worker": "h:2"}),
        create_trial(state=TrialState.COMPLETE, value=0.5, params=params, distributions=DISTS,
                     user_attrs={**DONE, "time_to_flock": None},
                     system_attrs={"failed_trial": 0}),
        create_trial(state=TrialState.FAIL, params=params, distributions=DISTS),
    )
    done, pruned, rerun, failed = rows(study)
    assert list(done) == ["trial", "state", "score", "w_F", "lr", "flocked", "time to flock",
                          "ref. return", "steps", "seconds", "worker"]
    assert done == {"trial": "0", "state": "COMPLETE", "score": "0.912346", "w_F": "12.35",
                    "lr": "0.000123", "flocked": "0.80", "time to flock": "123",
                    "ref. return": "43.22", "steps": "1000", "seconds": "12.3", "worker": "h:1"}
    # a pruned trial's last judgement, in parentheses: it was scored on fewer episodes
    assert (pruned["state"], pruned["score"], pruned["flocked"]) == ("PRUNED", "(0.5)", "")
    assert (rerun["state"], rerun["time to flock"]) == ("COMPLETE (re-run of 0)", "never")
    assert (failed["state"], failed["score"], failed["steps"]) == ("FAIL", "", "")


def test_a_pruned_trial_without_a_judgement_and_only_the_drawn_columns() -> None:
    study = study_of(create_trial(state=TrialState.PRUNED, params={"w_force": 1.0},
                                  distributions={"w_force": DISTS["w_force"]}))
    (row,) = rows(study)
    assert row["score"] == "" and "lr" not in row and row["w_F"] == "1.00"


def test_the_best_trial_in_one_line() -> None:
    assert best_summary(study_of()) == "best: no trial has completed yet"
    study = study_of(*(create_trial(state=TrialState.COMPLETE, value=v, params={"w_force": w},
                                    distributions={"w_force": DISTS["w_force"]})
                       for v, w in ((0.5, 1.0), (0.75, 2.5), (0.25, 3.0))))
    assert best_summary(study) == 'best: trial 1, score 0.75: {"w_force": 2.5}'
