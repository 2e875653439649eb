"""Reward-weight sweeps on Optuna, one study shared by any number of workers and machines.

Each trial trains the paper's DDPG (:meth:`~sb3_flocking.training.TrainConfig.build_model`)
with eq. 6's weights ``w_F`` in [10, 20], ``w_psi`` and ``w_a`` in [1, 3] (and, optionally,
the noise sigma and the learning rate) drawn by Optuna, and scores the trained policy on
held-out seeds with :func:`flock_score`. Trials report intermediate scores for pruning.

Workers coordinate only through the Optuna storage (a relational database): a local SQLite
file by default, or any Optuna RDB URL (``postgresql://user:pass@host/db``) for workers on
several machines. Every worker of a study runs :func:`run_sweep` with the same settings; the
study's first worker stores them and a worker with different ones is refused. ``n_trials``
is the study's total. Heartbeats mark the trials of a worker that died as failed, and such a
trial is queued again with the same parameters (up to :data:`MAX_RETRIES` times).

The score (maximised)
---------------------
For ``E`` evaluation episodes of ``T`` steps, on seeds from :data:`SWEEP_SEED_BASE`:

* ``F``: the flocked fraction (episodes whose swarm flocked, docs/physics.md, "Metrics");
* ``S``: mean over the flocked episodes of ``1 - time_to_flock / T`` (0 if none flocked);
* ``q = 1/2 + atan(r) / pi`` with ``r`` the mean reward per step under the *reference*
  weights :data:`REFERENCE_REWARD_WEIGHTS` and no action term.

``score = F + S / (E + 1) + q / (E (E + 1) T)`` orders trials lexicographically: more flocked
episodes first, then faster flocking, then a higher reference return. The return is measured
with fixed weights because the trials' own weights differ: under its own weights, a trial
would score higher just by choosing a larger ``w_psi`` or ``w_a``.
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .evaluation import EVAL_SEED_BASE, EpisodeResult, evaluation_seeds, run_episodes
from .modelspec import FlockModelSpec
from .settings import SWEEP, TRAIN
from .training import (
    NOISE_TYPES,
    TrainConfig,
    atomic_save_model,
)

if TYPE_CHECKING:
    import optuna

#: First seed of the sweep's evaluation episodes: held out from training (which uses small
#: seeds) and apart from ``sb3-flocking evaluate``'s default range (from 1,000,000), so that
#: the chosen parameters can then be checked on seeds that the sweep never looked at.
SWEEP_SEED_BASE = EVAL_SEED_BASE + 100_000
#: (w_F, w_psi) of the reference return in the score: the env's defaults, the paper's w_F = 10
#: and w_psi = 1. The action term is left out (it rewards large gains, not a flock).
REFERENCE_REWARD_WEIGHTS = TRAIN.reward_weights
#: The search space (paper IV-D, section V: w_F in [10, 20], w_a in [1, 3]; w_psi as w_a).
W_FORCE_RANGE = (10.0, 20.0)
W_ALIGN_RANGE = (1.0, 3.0)
W_ACTION_RANGE = (1.0, 3.0)
#: w_a with ``reward="flocking"``, the only reward weight that acts there: from off (the
#: recipe's 0) to a term as large as the flocking score's lower half.
FLOCKING_W_ACTION_RANGE = (0.0, 1.0)
#: Log-uniform ranges of the optional parameters.
NOISE_SIGMA_RANGE = (0.05, 0.5)
LEARNING_RATE_RANGE = (1e-5, 1e-3)
#: Default storage: a SQLite file in the working directory (:data:`~sb3_flocking.settings.SWEEP`).
DEFAULT_STORAGE = SWEEP.storage
#: Environment variable that ``sb3-flocking sweep`` reads when ``--storage`` is not given
#: (so that a database password stays out of command lines and shell histories).
STORAGE_ENV = SWEEP.storage_env
DEFAULT_STUDY_NAME = SWEEP.study_name
#: Seconds between a running trial's heartbeats; a trial silent for twice that is failed.
DEFAULT_HEARTBEAT = SWEEP.heartbeat
#: How often a trial whose worker died is queued again.
MAX_RETRIES = 2
#: Study user attribute that holds the settings every worker must share.
SETTINGS_ATTR = "sb3_flocking.sweep.settings"


class SweepError(ValueError):
    """A sweep that cannot start (a one-line reason)."""


# ---------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class SweepSettings:
    """What every trial of a study shares (stored in the study; see the module docstring).

    :param robots: swarm size N (perfect square).
    :param mode: ``"collective"`` or ``"individual"``.
    :param steps: training env steps per trial.
    :param episode_steps: training episode length.
    :param learning_starts: random-action steps before learning.
    :param buffer_size: replay buffer size.
    :param noise: ``"ou"``, ``"normal"`` or ``"none"``.
    :param noise_sigma: noise scale when it is not tuned.
    :param learning_rate: learning rate when it is not tuned.
    :param tune_noise: also search the noise sigma in :data:`NOISE_SIGMA_RANGE`.
    :param tune_lr: also search the learning rate in :data:`LEARNING_RATE_RANGE`.
    :param reward: ``"paper"`` (search w_F, w_psi, w_a of eq. 6) or ``"flocking"`` (search
        only w_a in :data:`FLOCKING_W_ACTION_RANGE`; the rest of the run is the flocking
        recipe, :mod:`sb3_flocking.recipes`).
    :param seed: training seed of every trial (the same for all: trials differ by their
        parameters only).
    :param evals: evaluations per trial; all but the last are pruning checkpoints, evenly
        spaced in training.
    :param prune_episodes: episodes of each intermediate evaluation.
    :param eval_episodes: episodes of the final evaluation (E in the score).
    :param eval_episode_steps: length of evaluation episodes (T in the score).
    :param eval_seed: first evaluation seed.
    """

    robots: int = TRAIN.robots
    mode: str = TRAIN.mode
    steps: int = SWEEP.steps
    episode_steps: int = TRAIN.episode_steps
    learning_starts: int = TRAIN.learning_starts
    buffer_size: int = TRAIN.buffer_size
    noise: str = TRAIN.noise
    noise_sigma: float = TRAIN.noise_sigma
    learning_rate: float = TRAIN.learning_rate
    tune_noise: bool = False
    tune_lr: bool = False
    seed: int = TRAIN.seed
    reward: str = TRAIN.reward
    evals: int = SWEEP.evals
    prune_episodes: int = SWEEP.prune_episodes
    eval_episodes: int = SWEEP.eval_episodes
    eval_episode_steps: int = TRAIN.episode_steps
    eval_seed: int = SWEEP_SEED_BASE

    def __post_init__(self) -> None:
        for name in ("steps", "evals", "prune_episodes", "eval_episodes", "eval_episode_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SweepError(f"{name} must be an int >= 1, got {v!r}")
        if self.evals > self.steps:
            raise SweepError(f"evals={self.evals} cannot exceed steps={self.steps}")
        if self.noise not in NOISE_TYPES:
            raise SweepError(f"noise must be one of {', '.join(NOISE_TYPES)}, got {self.noise!r}")
        if self.tune_noise and self.noise == "none":
            raise SweepError("tune_noise needs noise 'ou' or 'normal', not 'none'")
        self.train_config({"w_action": 1.0})  # validates
        last = self.eval_seed + max(self.eval_episodes, self.prune_episodes) - 1
        if not isinstance(self.eval_seed, int) or self.eval_seed < 0:
            raise SweepError(f"eval_seed must be an int >= 0, got {self.eval_seed!r}")
        if self.eval_seed <= self.seed <= last:
            raise SweepError(f"evaluation seeds {self.eval_seed}..{last} include the training "
                             f"seed {self.seed}; choose another seed")

    def train_config(self, params: dict[str, float]) -> TrainConfig:
        """The :class:`TrainConfig` of one trial with ``params`` (Optuna's names)."""
        try:
            return TrainConfig(
                robots=self.robots, mode=self.mode, steps=self.steps, seed=self.seed,
                w_force=params.get("w_force", TRAIN.reward_weights[0]),
                w_align=params.get("w_align", TRAIN.reward_weights[1]),
                w_action=params["w_action"], noise=self.noise, reward=self.reward,
                noise_sigma=params.get("noise_sigma", self.noise_sigma),
                episode_steps=self.episode_steps, learning_starts=self.learning_starts,
                learning_rate=params.get("learning_rate", self.learning_rate),
                buffer_size=self.buffer_size, checkpoint_every=0, threads=1,
            )
        except ValueError as e:
            raise SweepError(str(e)) from None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SweepSettings:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})


def suggest_params(trial: optuna.Trial, settings: SweepSettings) -> dict[str, float]:
    """Draw one trial's parameters from the search space."""
    if settings.reward == "flocking":  # w_F and w_psi do not enter the flocking reward
        params = {"w_action": trial.suggest_float("w_action", *FLOCKING_W_ACTION_RANGE)}
    else:
        params = {
            "w_force": trial.suggest_float("w_force", *W_FORCE_RANGE),
            "w_align": trial.suggest_float("w_align", *W_ALIGN_RANGE),
            "w_action": trial.suggest_float("w_action", *W_ACTION_RANGE),
        }
    if settings.tune_noise:
        params["noise_sigma"] = trial.suggest_float("noise_sigma", *NOISE_SIGMA_RANGE, log=True)
    if settings.tune_lr:
        params["learning_rate"] = trial.suggest_float(
            "learning_rate", *LEARNING_RATE_RANGE, log=True)
    return params


# ---------------------------------------------------------------------------- the score


@dataclass(frozen=True)
class Score:
    """:func:`flock_score` and its parts."""

    value: float
    flocked: float
    time_to_flock: float | None
    reference_return: float
    episodes: int

    def attrs(self) -> dict[str, Any]:
        return {"flocked": self.flocked, "time_to_flock": self.time_to_flock,
                "reference_return": self.reference_return, "eval_episodes": self.episodes}


def flock_score(episodes: Sequence[EpisodeResult], episode_steps: int) -> Score:
    """The sweep's objective (see the module docstring): flocked fraction, then speed of
    flocking, then the reference return, folded into one float that orders them
    lexicographically. ``episodes`` must have been run under the reference weights."""
    e, t = len(episodes), int(episode_steps)
    if e < 1 or t < 1:
        raise ValueError("flock_score needs at least one episode of at least one step")
    flocked = [ep for ep in episodes if ep.flocked]
    f = len(flocked) / e
    ttf = sum(ep.time_to_flock for ep in flocked) / len(flocked) if flocked else None
    s = 1.0 - ttf / t if ttf is not None else 0.0
    ret = sum(ep.episode_return for ep in episodes) / e
    per_step = ret / t
    q = 0.5 + math.atan(per_step) / math.pi if math.isfinite(per_step) else 0.0
    value = f + s / (e + 1) + q / (e * (e + 1) * t)
    return Score(value=value, flocked=f, time_to_flock=ttf, reference_return=ret, episodes=e)


def score_model(model: Any, episodes: int, settings: SweepSettings) -> Score:
    """Score ``model`` on ``episodes`` held-out seeds under the reference weights."""
    spec = FlockModelSpec.from_model(model)
    seeds = evaluation_seeds(spec, episodes, settings.eval_seed)
    ref = replace(spec, config=replace(spec.config, reward_weights=REFERENCE_REWARD_WEIGHTS),
                  action_weight=0.0)

    def act(obs: Any) -> Any:
        return model.predict(obs, deterministic=True)[0]

    results = run_episodes(act, ref, seeds, settings.eval_episode_steps)
    return flock_score(results, settings.eval_episode_steps)


def baseline_score(settings: SweepSettings) -> Score:
    """The score of the constant mid-box gains (evaluate's baseline) on the sweep's seeds."""
    import numpy as np

    from .envs import FlockConfig
    from .evaluation import constant_gains

    config = FlockConfig(n_robots=settings.robots, action_mode=settings.mode,
                         reward_weights=REFERENCE_REWARD_WEIGHTS)
    spec = FlockModelSpec(config=config, action_weight=0.0)
    gains = constant_gains(spec)
    seeds = range(settings.eval_seed, settings.eval_seed + settings.eval_episodes)
    results = run_episodes(lambda obs: np.tile(gains, (len(obs), 1)), spec, list(seeds),
                           settings.eval_episode_steps)
    return flock_score(results, settings.eval_episode_steps)


# ---------------------------------------------------------------------------- one trial


def train_and_score(
    settings: SweepSettings,
    params: dict[str, float],
    report: Callable[[float, int], None] | None = None,
    save_to: Path | None = None,
) -> Score:
    """Train one trial and score it: the objective without Optuna.

    Training runs in ``settings.evals`` chunks; after each chunk but the last, the policy is
    scored on ``prune_episodes`` episodes and ``report(score, num_timesteps)`` is called
    (which may raise to stop the trial). The last chunk ends with the full evaluation.
    """
    import torch as th

    th.set_num_threads(1)
    model = settings.train_config(params).build_model()
    done = 0
    for k in range(1, settings.evals + 1):
        target = settings.steps * k // settings.evals
        model.learn(total_timesteps=target - done, reset_num_timesteps=(k == 1),
                    progress_bar=False)
        done = target
        if k < settings.evals and report is not None:
            report(score_model(model, settings.prune_episodes, settings).value,
                   int(model.num_timesteps))
    score = score_model(model, settings.eval_episodes, settings)
    if save_to is not None:
        save_to.mkdir(parents=True, exist_ok=True)
        atomic_save_model(model, save_to / "model.zip")
    return score


# ---------------------------------------------------------------------------- storage, study


def storage_url(storage: str) -> str:
    """An Optuna RDB URL; a plain path is taken as a SQLite file.

    A ``postgresql://`` (or ``postgres://``) URL without a driver gets the installed one,
    psycopg2 (the ``sweep`` extra's) first: SQLAlchemy 2.1 would otherwise pick psycopg 3.
    """
    import importlib.util

    if "://" not in storage:
        return f"sqlite:///{storage}"
    scheme, rest = storage.split("://", 1)
    if scheme in ("postgresql", "postgres"):
        for driver in ("psycopg2", "psycopg"):
            if importlib.util.find_spec(driver) is not None:
                return f"postgresql+{driver}://{rest}"
        return f"postgresql://{rest}"
    return storage


def make_storage(storage: str, heartbeat: int = DEFAULT_HEARTBEAT) -> optuna.storages.RDBStorage:
    """Optuna's RDB storage with heartbeats and re-queueing of trials whose worker died."""
    import optuna

    url = storage_url(storage)
    if url.startswith("sqlite"):
        # Workers wait for each other's writes instead of failing on "database is locked".
        engine_kwargs: dict[str, Any] = {"connect_args": {"timeout": 120}}
    else:
        engine_kwargs = {"pool_pre_ping": True}
    retry_cls = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        warnings.simplefilter("ignore", FutureWarning)
        if retry_cls is not None:  # Optuna >= 4.9
            callbacks = {"heartbeat_stale_trial_callback": retry_cls(max_retry=MAX_RETRIES)}
        else:
            callbacks = {"failed_trial_callback":
                         optuna.storages.RetryFailedTrialCallback(max_retry=MAX_RETRIES)}
        for attempt in range(1, _OPEN_ATTEMPTS + 1):
            try:
                return optuna.storages.RDBStorage(
                    url, engine_kwargs=engine_kwargs, heartbeat_interval=int(heartbeat),
                    **callbacks,
                )
            except ImportError as e:
                raise SweepError(f"--storage {_redact(url)}: {e} (for PostgreSQL: pip install "
                                 "psycopg2-binary)") from None
            except Exception as e:  # sqlalchemy's errors: a bad URL, a server that is down
                if attempt < _OPEN_ATTEMPTS and _is_creation_race(e):
                    time.sleep(random.uniform(0.2, 1.0) * attempt)
                    continue
                msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise SweepError(f"--storage {_redact(url)}: cannot open it ({msg})") from None
    raise AssertionError("unreachable")  # pragma: no cover


#: Tries at opening a storage that other workers are creating at the same moment.
_OPEN_ATTEMPTS = 6


def _is_creation_race(e: BaseException) -> bool:
    """Two workers that open a new database at once both create Optuna's tables; the loser
    gets a duplicate key (PostgreSQL: pg_type; SQLite: alembic_version), a "table already
    exists", or SQLite's "database is locked". Opening again then finds the tables."""
    try:
        from sqlalchemy import exc
    except ImportError:  # pragma: no cover - optuna depends on sqlalchemy
        return False
    if isinstance(e, (exc.IntegrityError, exc.ProgrammingError)):
        return True
    return isinstance(e, exc.OperationalError) and (
        "locked" in str(e) or "already exists" in str(e))


def _redact(url: str) -> str:
    """The URL without its password."""
    if "://" in url and "@" in url:
        scheme, rest = url.split("://", 1)
        cred, host = rest.rsplit("@", 1)
        if ":" in cred:
            return f"{scheme}://{cred.split(':', 1)[0]}:***@{host}"
    return url


def open_study(
    storage: str,
    study_name: str = DEFAULT_STUDY_NAME,
    settings: SweepSettings | None = None,
    pruner: str | optuna.pruners.BasePruner = "median",
    sampler_seed: int | None = None,
    heartbeat: int = DEFAULT_HEARTBEAT,
) -> optuna.Study:
    """Create the study or join it. With ``settings``, a study started with other settings is
    refused; the first worker stores its own."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    st = make_storage(storage, heartbeat)
    if not isinstance(pruner, str):
        p: optuna.pruners.BasePruner = pruner
    elif pruner == "median":
        # Prune below the median of earlier trials at the same step, once 3 trials have
        # finished, and never before learning has started.
        warmup = settings.learning_starts if settings is not None else 0
        p = optuna.pruners.MedianPruner(
            n_startup_trials=3, n_warmup_steps=warmup)
    elif pruner == "none":
        p = optuna.pruners.NopPruner()
    else:
        raise SweepError(f"pruner must be 'median' or 'none', got {pruner!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=sampler_seed, constant_liar=True)
    study = optuna.create_study(storage=st, study_name=study_name, direction="maximize",
                                sampler=sampler, pruner=p, load_if_exists=True)
    if settings is not None:
        _check_settings(study, settings, heartbeat)
    return study


def _check_settings(study: optuna.Study, settings: SweepSettings, heartbeat: int) -> None:
    # The heartbeat too: a worker with a shorter one would fail the healthy trials of others.
    mine = {**settings.to_dict(), "heartbeat": int(heartbeat)}
    theirs = study.user_attrs.get(SETTINGS_ATTR)
    if theirs is None:
        study.set_user_attr(SETTINGS_ATTR, mine)
        return
    diff = [f"{k}={theirs.get(k)!r} there, {v!r} here" for k, v in mine.items()
            if theirs.get(k) != v]
    if diff:
        raise SweepError(
            f"study {study.study_name!r} was started with other settings ({'; '.join(diff)}); "
            "give this worker the same options or choose another --study-name"
        )


# ---------------------------------------------------------------------------- the worker


@dataclass
class Budget:
    """Trials of a study by what they mean for its ``n_trials``."""

    done: int = 0      # COMPLETE, PRUNED, or FAIL and not queued again
    running: int = 0
    waiting: int = 0   # queued (a retry of a trial whose worker died)
    superseded: set[int] = field(default_factory=set)


def budget(study: optuna.Study) -> Budget:
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    b = Budget()
    for t in trials:
        b.superseded.update(int(n) for n in t.system_attrs.get("retry_history", []))
    for t in trials:
        if t.state in (TrialState.COMPLETE, TrialState.PRUNED):
            b.done += 1
        elif t.state == TrialState.FAIL and t.number not in b.superseded:
            b.done += 1
        elif t.state == TrialState.RUNNING:
            b.running += 1
        elif t.state == TrialState.WAITING:
            b.waiting += 1
    return b


def run_sweep(
    settings: SweepSettings,
    storage: str = DEFAULT_STORAGE,
    study_name: str = DEFAULT_STUDY_NAME,
    n_trials: int = 20,
    timeout: float | None = None,
    pruner: str | optuna.pruners.BasePruner = "median",
    sampler_seed: int | None = None,
    heartbeat: int = DEFAULT_HEARTBEAT,
    out: str | os.PathLike[str] | None = None,
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr, flush=True),
) -> optuna.Study:
    """Work on a study until it has ``n_trials`` finished trials, or ``timeout`` seconds.

    A worker starts a trial while the study has fewer than ``n_trials`` trials finished,
    running or queued. When the rest of the budget is held by trials running on other
    workers, it waits (polling every ``heartbeat`` seconds) until they finish, or until their
    worker is found dead and a trial is queued again, which it then runs. No trial starts
    after ``timeout`` seconds; one that is running finishes. Two workers that ask for the
    study's last trial at the same moment may both start one: a study can end with up to
    (workers - 1) trials more than ``n_trials``.

    :param out: if given, each finished trial's model goes to ``out/trial-NNNN/model.zip``.
    :return: the study.
    """
    import optuna

    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 0:
        raise SweepError(f"n_trials must be an int >= 0, got {n_trials!r}")
    if timeout is not None and not timeout > 0:
        raise SweepError(f"timeout must be > 0 seconds, got {timeout!r}")
    study = open_study(storage, study_name, settings, pruner, sampler_seed, heartbeat)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    out_dir = Path(out) if out is not None else None
    objective = _Objective(settings, worker, out_dir, log)
    start = time.monotonic()
    announced_wait = False
    while True:
        if timeout is not None and time.monotonic() - start >= timeout:
            log(f"sweep: --timeout {timeout:g} s reached; this worker stops")
            break
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)
        b = budget(study)
        if b.done >= n_trials:
            break
        if b.waiting == 0 and b.done + b.running >= n_trials:
            if not announced_wait:
                log(f"sweep: waiting for {b.running} trial(s) running on other workers")
                announced_wait = True
            pause = float(heartbeat)
            if timeout is not None:
                pause = min(pause, max(0.0, timeout - (time.monotonic() - start)))
            time.sleep(max(pause, 0.1))
            continue
        announced_wait = False
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=True)
    return study


class _Objective:
    def __init__(self, settings: SweepSettings, worker: str, out: Path | None,
                 log: Callable[[str], None]) -> None:
        self.settings, self.worker, self.out, self.log = settings, worker, out, log

    def __call__(self, trial: optuna.Trial) -> float:
        import optuna

        t0 = time.monotonic()
        params = suggest_params(trial, self.settings)
        trial.set_user_attr("worker", self.worker)
        retried = _retried_from(trial)
        note = f" (re-run of trial {retried})" if retried is not None else ""
        self.log(f"trial {trial.number}{note} on {self.worker}: {_fmt_params(params)}")

        def report(value: float, step: int) -> None:
            trial.report(value, step)
            if trial.should_prune():
                trial.set_user_attr("steps", step)
                trial.set_user_attr("seconds", round(time.monotonic() - t0, 1))
                self.log(f"trial {trial.number}: pruned at step {step} (score {value:.6g})")
                raise optuna.TrialPruned(f"score {value:.6g} at step {step}")

        save_to = self.out / f"trial-{trial.number:04d}" if self.out is not None else None
        score = train_and_score(self.settings, params, report, save_to)
        for k, v in score.attrs().items():
            trial.set_user_attr(k, v)
        trial.set_user_attr("steps", self.settings.steps)
        trial.set_user_attr("seconds", round(time.monotonic() - t0, 1))
        if save_to is not None:
            trial.set_user_attr("model", str(save_to / "model.zip"))
        ttf = "never" if score.time_to_flock is None else f"{score.time_to_flock:.0f}"
        self.log(f"trial {trial.number}: score {score.value:.6g} (flocked {score.flocked:.2f}, "
                 f"time to flock {ttf}, reference return {score.reference_return:.4g}) in "
                 f"{time.monotonic() - t0:.0f} s")
        return score.value


def _retried_from(trial: optuna.Trial) -> int | None:
    """The number of the trial that ``trial`` re-runs (its worker died), if any."""
    for t in trial.study.get_trials(deepcopy=False):
        if t.number == trial.number:
            n = t.system_attrs.get("failed_trial")
            return None if n is None else int(n)
    return None


def _fmt_params(params: dict[str, float]) -> str:
    return ", ".join(f"{_LABELS.get(k, k)}={_fmt_value(k, v)}" for k, v in params.items())


_LABELS = {"w_force": "w_F", "w_align": "w_psi", "w_action": "w_a", "noise_sigma": "sigma",
           "learning_rate": "lr"}


def _fmt_value(name: str, v: float) -> str:
    return f"{v:.3g}" if name in ("noise_sigma", "learning_rate") else f"{v:.2f}"


# ---------------------------------------------------------------------------- output


def trials_table(study: optuna.Study) -> str:
    """A markdown table of every trial of the study, by number (see :func:`_fmt_score`)."""
    trials = sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
    names = [n for n in ("w_force", "w_align", "w_action", "noise_sigma", "learning_rate")
             if any(n in t.params for t in trials)]
    cols = ["trial", "state", "score", *(_LABELS[n] for n in names), "flocked",
            "time to flock", "ref. return", "steps", "seconds", "worker"]
    rows = [cols]
    for t in trials:
        a = t.user_attrs
        ttf = a.get("time_to_flock")
        state = t.state.name
        retry = t.system_attrs.get("failed_trial")
        if retry is not None:
            state += f" (re-run of {retry})"
        rows.append([
            str(t.number), state, _fmt_score(t),
            *(_fmt_value(n, t.params[n]) if n in t.params else "" for n in names),
            "" if "flocked" not in a else f"{a['flocked']:.2f}",
            "" if "flocked" not in a else ("never" if ttf is None else f"{ttf:.0f}"),
            "" if "reference_return" not in a else f"{a['reference_return']:.4g}",
            str(a.get("steps", "")), str(a.get("seconds", "")), str(a.get("worker", "")),
        ])
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    fmt = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    lines = [fmt(rows[0]), "| " + " | ".join("-" * w for w in widths) + " |"]
    lines += [fmt(r) for r in rows[1:]]
    return "\n".join(lines)


def _fmt_score(t: optuna.trial.FrozenTrial) -> str:
    """The score; for a pruned trial its last intermediate score, in parentheses (it was
    measured on fewer episodes, so it does not compare with the others)."""
    from optuna.trial import TrialState

    if t.state == TrialState.PRUNED:
        last = t.intermediate_values
        return f"({last[max(last)]:.6g})" if last else ""
    return "" if t.value is None else f"{t.value:.6g}"


def best_summary(study: optuna.Study, program: str = "sb3-flocking") -> str:
    """The best trial's parameters and the ``train`` command that repeats its settings.

    The command gives every option that a trial sets (:meth:`SweepSettings.train_config`),
    the drawn parameters to full precision, so that ``config.json`` of the run it starts
    holds the trial's settings exactly.

    :param program: how to call ``sb3-flocking`` in the printed command.
    """
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
    if not done:
        return "best: no trial has completed yet"
    best = study.best_trial
    settings = SweepSettings.from_dict(study.user_attrs.get(SETTINGS_ATTR, {}))
    c = settings.train_config(best.params)
    opts = [f"--robots {c.robots}", f"--mode {c.mode}", f"--steps {c.steps}", f"--seed {c.seed}",
            f"--reward {c.reward}",
            f"--w-force {c.w_force!r}", f"--w-align {c.w_align!r}", f"--w-action {c.w_action!r}",
            f"--noise {c.noise}", f"--noise-sigma {c.noise_sigma!r}", f"--lr {c.learning_rate!r}",
            f"--episode-steps {c.episode_steps}", f"--learning-starts {c.learning_starts}",
            f"--buffer-size {c.buffer_size}"]
    return (
        f"best: trial {best.number}, score {best.value:.6g}: {json.dumps(best.params)}\n"
        f"its settings: {program} train {' '.join(opts)} --out runs/best-trial-{best.number}\n"
        f"(the same with --steps {TRAIN.total_steps} trains it with the paper's budget)"
    )
