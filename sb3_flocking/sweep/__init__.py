"""Reward-weight sweeps on Optuna, one study shared by any number of workers and machines.

Each trial trains the paper's DDPG with eq. 6's weights ``w_F`` in [10, 20], ``w_psi`` and
``w_a`` in [1, 3] (with ``reward="flocking"``: w_a in [0, 1]; optionally also the noise sigma
and the learning rate) drawn by Optuna, and scores the trained policy on held-out seeds with
:func:`flock_score`. Trials report intermediate scores for pruning. The parts:

- :mod:`~sb3_flocking.sweep_settings`: :class:`SweepSettings` (a trial's
  :class:`~sb3_flocking.train_config.TrainConfig` and the search fields) and the search
  space; torch- and Optuna-free.
- :mod:`~sb3_flocking.sweep.scoring`: the score of a trained policy.
- :mod:`~sb3_flocking.sweep.storage`: the Optuna storage, opening and joining a study.
- :mod:`~sb3_flocking.sweep.worker`: :func:`run_sweep`, the loop of one worker.
- :mod:`~sb3_flocking.sweep.tables`: the trials' table and the best trial.

The names of the parts are importable from here; they load on first use, so that reading
the settings (as ``sb3-flocking sweep --help`` does) loads neither torch nor Optuna.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._deprecation import lazy_dir, lazy_exports

# Keyed by owner module; the settings live in the layer-3 sweep_settings (no torch, no Optuna).
_PARTS: dict[str, tuple[str, ...]] = {
    "sb3_flocking.sweep_settings": (
        "SWEEP_SEED_BASE", "W_FORCE_RANGE", "W_ALIGN_RANGE", "W_ACTION_RANGE",
        "FLOCKING_W_ACTION_RANGE", "NOISE_SIGMA_RANGE", "LEARNING_RATE_RANGE", "PARAM_FIELDS",
        "SEARCHED_FIELDS", "SweepError", "SweepSettings", "default_trial", "suggest_params"),
    f"{__name__}.scoring": (
        "REFERENCE_REWARD_WEIGHTS", "Score", "flock_score", "score_model", "baseline_score"),
    f"{__name__}.storage": (
        "DEFAULT_STORAGE", "STORAGE_ENV", "DEFAULT_STUDY_NAME", "DEFAULT_HEARTBEAT", "MAX_RETRIES",
        "SETTINGS_ATTR", "storage_url", "make_storage", "open_study", "sqlite_file",
        "study_exists", "INSTALL_SWEEP", "require_optuna"),
    f"{__name__}.worker": ("train_and_score", "Budget", "budget", "run_sweep"),
    f"{__name__}.tables": ("trials_table", "best_trial", "best_summary"),
}
_WHERE = {name: f"{owner}:{name}" for owner, names in _PARTS.items() for name in names}
__getattr__ = lazy_exports(__name__, _WHERE)
__dir__ = lazy_dir(__name__, _WHERE)

if TYPE_CHECKING:
    from ..sweep_settings import (
        FLOCKING_W_ACTION_RANGE,
        LEARNING_RATE_RANGE,
        NOISE_SIGMA_RANGE,
        PARAM_FIELDS,
        SEARCHED_FIELDS,
        SWEEP_SEED_BASE,
        W_ACTION_RANGE,
        W_ALIGN_RANGE,
        W_FORCE_RANGE,
        SweepError,
        SweepSettings,
        default_trial,
        suggest_params,
    )
    from .scoring import REFERENCE_REWARD_WEIGHTS, Score, baseline_score, flock_score, score_model
    from .storage import (
        DEFAULT_HEARTBEAT,
        DEFAULT_STORAGE,
        INSTALL_SWEEP,
        DEFAULT_STUDY_NAME,
        MAX_RETRIES,
        SETTINGS_ATTR,
        STORAGE_ENV,
        make_storage,
        open_study,
        require_optuna,
        sqlite_file,
        storage_url,
        study_exists,
    )
    from .tables import best_summary, best_trial, trials_table
    from .worker import Budget, budget, run_sweep, train_and_score


__all__ = sorted(_WHERE)
