"""The worker: train and score trials of a study until it has its ``n_trials``.

Every worker of a study runs :func:`run_sweep` with the same settings (see
:mod:`sb3_flocking.sweep.storage`); ``n_trials`` is the study's total. Each trial trains the
paper's DDPG (:func:`~sb3_flocking.ddpg.build_model`) with the drawn parameters and is
scored on held-out seeds (:mod:`sb3_flocking.sweep.scoring`), reporting intermediate scores
for pruning.
"""

from __future__ import annotations

import logging
import numbers
import os
import signal
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from ..ddpg import build_model
from ..runfiles import atomic_save_model
from ..settings import SWEEP
from ..train_config import MAX_SEED
from ..training import prepare_run_dir
from .scoring import Score, score_model
from ..sweep_settings import SweepError, SweepSettings, suggest_params, sweep_integer
from .storage import (
    DEFAULT_HEARTBEAT,
    DEFAULT_STORAGE,
    DEFAULT_STUDY_NAME,
    INTERRUPT_HISTORY,
    MAX_RETRIES,
    open_study,
    queue_interrupted,
    redact,
    require_optuna,
    storage_identity,
    storage_url,
    study_exists,
)
from .tables import LABELS, fmt_value

if TYPE_CHECKING:
    import optuna



def train_and_score(
    settings: SweepSettings,
    params: dict[str, float],
    report: Callable[[float, int], None] | None = None,
    save_to: Path | None = None,
) -> Score:
    """Train one trial and score it: the objective without Optuna.

    Training is one ``learn`` call, as ``sb3-flocking train`` runs it (so the trial's noise
    runs on through the judgements: a ``learn`` call would reset it); at each of
    ``settings.evals - 1`` evenly spaced steps, the policy is scored on ``prune_episodes``
    episodes and ``report(score, num_timesteps)`` is called (which may raise to stop the
    trial). The last policy, not a selected one, is then scored on the full evaluation.
    """
    import torch as th

    th.set_num_threads(1)
    model = build_model(settings.train_config(params))
    callback = None
    if report is not None and settings.evals > 1:
        def judge() -> None:
            report(score_model(model, settings.prune_episodes, settings).value,
                   int(model.num_timesteps))

        n = settings.train.n_envs  # the swarms step together: a check at a multiple of n
        nominal = (settings.train.total_steps * k // settings.evals
                   for k in range(1, settings.evals))
        steps = sorted({-(-t // n) * n for t in nominal} - {0})
        callback = _JudgeAt([t for t in steps if t < settings.train.total_steps], judge)
    model.learn(total_timesteps=settings.train.total_steps, callback=callback,
                progress_bar=False)
    score = score_model(model, settings.eval_episodes, settings)
    if save_to is not None:
        save_to.mkdir(parents=True, exist_ok=True)
        atomic_save_model(model, save_to / "model.zip")
    return score

class _JudgeAt(BaseCallback):
    """Calls ``judge`` once the model has trained through each of ``steps`` (at the next
    rollout's start: SB3 trains on a step after its ``on_step``)."""

    def __init__(self, steps: list[int], judge: Callable[[], None]) -> None:
        super().__init__()
        self.steps, self.judge = sorted(steps), judge

    def _on_rollout_start(self) -> None:
        due = [t for t in self.steps if self.num_timesteps >= t]
        if due:  # once, however many checks one rollout passed
            self.steps = self.steps[len(due):]
            self.judge()

    def _on_step(self) -> bool:
        return True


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
        for key in ("retry_history", INTERRUPT_HISTORY):  # deaths, and stops
            b.superseded.update(int(n) for n in t.system_attrs.get(key, []))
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
    n_trials: int = SWEEP.n_trials,
    timeout: float | None = None,
    pruner: str | optuna.pruners.BasePruner = SWEEP.pruner,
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

    :param settings: what every trial of the study trains and how it is scored; a study
        stores them, and a worker with other settings is refused.
    :param storage: the study's Optuna storage (a path of an SQLite file, or a database URL;
        :func:`~sb3_flocking.sweep.storage.storage_url`).
    :param study_name: the study's name in the storage.
    :param n_trials: the study's total of finished trials; 0 runs none and only reads it
        (``settings``, ``pruner`` and the rest are then not compared with the study's).
    :param timeout: seconds after which this worker starts no trial; None: no limit.
    :param pruner: ``"median"``, ``"none"`` or an Optuna pruner; a study stores its pruner,
        and a worker with another is refused.
    :param sampler_seed: the TPE sampler's seed (one worker: a reproducible sweep); None:
        unseeded.
    :param heartbeat: seconds between a trial's heartbeats; a trial silent for twice that is
        failed and run again.
    :param out: if given, each completed trial's model (not a pruned one's) goes to
        ``out/trial-NNNN/model.zip``.
    :param log: where the worker's lines go (standard error by default).
    :raises RunSetupError: if ``out`` cannot be written.
    :raises SweepError: naming the argument, for a bad argument or settings that are not the
        study's.
    :return: the study.
    :raises ModuleNotFoundError: naming the ``sweep`` extra, if Optuna is not installed.
    """
    require_optuna()
    import optuna

    sweep_integer("n_trials", n_trials, 0)
    sweep_integer("heartbeat", heartbeat, 1)
    if sampler_seed is not None and sweep_integer("sampler_seed", sampler_seed, 0) > MAX_SEED:
        raise SweepError(f"sampler_seed must be an int from 0 to {MAX_SEED}, got {sampler_seed}")
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, numbers.Real)
                                or not timeout > 0):
        raise SweepError(f"timeout must be a number of seconds > 0 (or None), got {timeout!r}")
    if not isinstance(study_name, str) or not study_name.strip():
        raise SweepError(f"study_name must be a name, got {study_name!r}")
    if n_trials == 0 and not study_exists(storage, study_name):
        raise SweepError(
            f"n_trials=0 runs no trial and only reads a study, but study {study_name!r} is not "
            f"in {redact(storage_url(storage))}: n_trials must be >= 1 to start it"
        )
    from ..modelspec import check_device

    check_device(settings.train.device)  # refused now, not by every trial in turn
    # A folder that cannot be written is refused now, not after a trial's training.
    out_dir = prepare_run_dir(out) if out is not None else None
    claims = out_dir is not None and n_trials > 0  # a read of the study writes nothing
    # The study as it stands, read only where the folder's claim or the seed needs it.
    known = (open_study(storage, study_name) if (claims or sampler_seed is not None)
             and study_exists(storage, study_name) else None)
    if claims:  # another study's folder is refused before this one is made
        claim_out(out_dir, study_name, storage, known, mark=False)
    if sampler_seed is not None and known is not None:
        # A worker that starts again on a study must not draw its first trials again.
        sampler_seed = joining_seed(sampler_seed, len(known.trials))
    # A read (n_trials=0) is not a worker: the study's settings stand, whatever these are.
    study = (open_study(storage, study_name) if n_trials == 0 else
             open_study(storage, study_name, settings, pruner, sampler_seed, heartbeat))
    if claims:  # marked once the study has taken this worker (not for one it refused)
        claim_out(out_dir, study_name, storage, study)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    objective = _Objective(settings, worker, out_dir, log)
    done = budget(study).done
    if done < n_trials:  # what the worker is in for, before a trial's first line (minutes away)
        log(f"sweep: study {study_name!r} has {done} of n_trials={n_trials} "
            f"trials finished; each trial trains {settings.train.total_steps:,} env steps, "
            f"then is scored on {settings.eval_episodes} held-out swarms")
        t = settings.train
        if t.total_steps <= t.learning_starts:  # as train warns
            log(f"warning: total_steps={t.total_steps} is not more than learning_starts="
                f"{t.learning_starts}, so every trial takes only random actions and never "
                "trains the networks")
    start = time.monotonic()
    announced_wait = False
    unstarted: dict[int, float] = {}  # RUNNING trials not started by a worker, and since when
    while True:
        if timeout is not None and time.monotonic() - start >= timeout:
            log(f"sweep: timeout={timeout:g} s reached; this worker stops")
            break
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)
        fail_unstarted(study, unstarted, 2 * heartbeat, log)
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
            try:
                study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=True)
            except KeyboardInterrupt:  # its trial is FAIL: queued again, as a dead worker's
                try:
                    if objective.interrupted is not None:
                        _queue_again(study, objective.interrupted)
                finally:
                    if objective.sigint is not None:
                        signal.signal(signal.SIGINT, objective.sigint)
                        objective.sigint = None
                raise
            except ValueError as e:  # Optuna's tell of a trial that another worker finished
                if objective.current is None or _is_running(study, objective.current):
                    raise
                log(f"sweep: trial {objective.current} was failed as dead while this worker "
                    f"was silent for over twice the heartbeat ({heartbeat} s: paused, or "
                    f"asleep); it is queued again, up to {MAX_RETRIES} times, and this worker "
                    f"goes on ({e})")
    return study


#: A trial's user attribute: its own number, the first thing the worker that runs it
#: writes. A trial queued again inherits the attributes of the one it re-runs, whose number
#: differs, so only the value tells a started trial.
STARTED_ATTR = "started"


def is_started(trial: optuna.trial.FrozenTrial) -> bool:
    """Whether a worker's objective began ``trial`` (:data:`STARTED_ATTR`)."""
    return trial.user_attrs.get(STARTED_ATTR) == trial.number


def fail_unstarted(study: optuna.Study, unstarted: dict[int, float], grace: float,
                   log: Callable[[str], None]) -> list[int]:
    """Fail, and queue again, every trial RUNNING but never started that this worker has
    seen so for over ``grace`` seconds.

    Optuna makes a trial RUNNING in ``study.ask()`` and starts its heartbeat after (its
    sampler draws in between); a worker killed there leaves a trial with no heartbeat, which
    ``fail_stale_trials`` never fails, and a study whose budget it holds waits on it for
    ever. No clock of another machine is read: ``unstarted`` (trial number -> this worker's
    ``time.monotonic()`` when it first saw the trial unstarted) is kept from one call to the
    next. The trial is queued as a stopped one is (:func:`~.storage.queue_interrupted`): it
    never ran, so it uses up none of its ``MAX_RETRIES``.

    :return: the numbers of the trials failed.
    """
    import optuna
    from optuna.trial import TrialState

    now = time.monotonic()
    waiting = {t.number: t for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
               if not is_started(t)}
    for number in set(unstarted) - set(waiting):  # started, or finished, since
        del unstarted[number]
    failed = []
    for number, trial in sorted(waiting.items()):
        since = unstarted.setdefault(number, now)
        if now - since <= grace:
            continue
        try:
            study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        except optuna.exceptions.UpdateFinishedTrialError:  # another worker was first
            continue
        finally:
            del unstarted[number]
        queue_interrupted(study, trial)
        failed.append(number)
        log(f"sweep: trial {number} was RUNNING for over {grace:g} s and never started (its "
            "worker stopped between Optuna's ask and the trial's first heartbeat); it is "
            "failed and queued again")
    return failed


def _is_running(study: optuna.Study, number: int) -> bool:
    """Whether the study's trial ``number`` is still RUNNING."""
    from optuna.trial import TrialState

    return any(t.number == number and t.state == TrialState.RUNNING
               for t in study.get_trials(deepcopy=False))


def _queue_again(study: optuna.Study, number: int) -> None:
    """Queue again, with the same parameters, trial ``number``, which this worker was running
    when it was interrupted (Optuna has marked it FAIL), as the heartbeat queues a dead
    worker's. Only that trial: an earlier one that failed with an error stays failed."""
    from optuna.trial import TrialState

    stopped = [t for t in study.get_trials(deepcopy=False, states=(TrialState.FAIL,))
               if t.number == number]
    if stopped:
        queue_interrupted(study, stopped[0])


class _NoInterruptTraceback(logging.Filter):
    """Optuna logs a trial that Ctrl-C stopped with the whole traceback of the interrupt;
    its one line is enough (the worker says the rest)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and isinstance(record.exc_info[1], KeyboardInterrupt):
            record.exc_info, record.exc_text = None, None
        return True


logging.getLogger("optuna.study._optimize").addFilter(_NoInterruptTraceback())


#: The file in a sweep's ``out`` that names the study whose trial models it holds.
OUT_STUDY_FILE = "study.json"


def joining_seed(sampler_seed: int, n_trials: int) -> int:
    """The sampler seed of a worker given ``sampler_seed`` that joins a study of ``n_trials``
    trials: ``sampler_seed`` itself for a new study (a sweep run by one worker is the same
    every time), else one drawn from both, in 0 to MAX_SEED. Not ``sampler_seed + n_trials``:
    with that a worker seeded 0 that joins after one trial would draw what a fresh worker
    seeded 1 drew."""
    if n_trials == 0:
        return sampler_seed
    return int(np.random.SeedSequence([sampler_seed, n_trials]).generate_state(1)[0])


def claim_out(out: Path, study_name: str, storage: str, study: Any = None,
              mark: bool = True) -> None:
    """Mark ``out`` as the folder of this study's trial models, or refuse it if it holds
    another study's: trial numbers start at 0 in every study, so a second study would
    overwrite the first one's ``trial-NNNN/model.zip``. A folder of an earlier version (trial
    models, no ``study.json``) is this study's when ``study`` (the Optuna study) saved every
    one of them there. ``mark=False`` only checks.

    :raises SweepError: naming the folder and the study it holds.
    """
    import json

    from ..atomic import atomic_write_text

    mine = {"study": study_name, "storage": storage_identity(storage)}
    marker = out / OUT_STUDY_FILE
    if marker.is_file():
        try:
            theirs = json.loads(marker.read_text())
            theirs = {"study": theirs["study"], "storage": storage_identity(theirs["storage"])}
        except (ValueError, KeyError, TypeError):
            theirs = None
        if theirs != mine:
            raise SweepError(
                f"out {out} holds the trial models of another study ({marker}: {theirs}); "
                f"choose another out for study {study_name!r}")
        return
    trials = sorted(p.resolve() for p in out.glob("trial-*"))
    if trials and study is not None:  # an earlier version's folder: this study's own?
        own = {Path(t.user_attrs["model"]).resolve().parent for t in study.trials
               if "model" in t.user_attrs}
        foreign = [p.name for p in trials if p not in own]
        if foreign:
            raise SweepError(
                f"out {out} holds trial models ({', '.join(foreign[:3])}) that study "
                f"{study_name!r} did not save there; choose another out")
    elif trials:
        raise SweepError(f"out {out} holds trial models of a study that it does not name "
                         f"(no {OUT_STUDY_FILE}); choose another out for study {study_name!r}")
    if mark:
        atomic_write_text(marker, json.dumps(mine) + "\n")


class _Objective:
    def __init__(self, settings: SweepSettings, worker: str, out: Path | None,
                 log: Callable[[str], None]) -> None:
        self.settings, self.worker, self.out, self.log = settings, worker, out, log
        self.interrupted: int | None = None  # the trial that Ctrl-C stopped
        self.current: int | None = None  # the trial of the last call
        #: SIGINT's handler before the interrupt, while Ctrl-C is ignored (else None).
        self.sigint: Any = None

    def __call__(self, trial: optuna.Trial) -> float:
        self.interrupted, self.current = None, trial.number
        try:
            trial.set_user_attr(STARTED_ATTR, trial.number)  # first: see fail_unstarted
            return self._run(trial)
        except KeyboardInterrupt:
            self.interrupted = trial.number
            # A second Ctrl-C would cut short Optuna's record of the trial (left RUNNING,
            # the worker ending on an error of Optuna's) and its queueing again: ignored
            # until run_sweep has done both. (A repeated SIGTERM is ignored by the CLI.)
            if threading.current_thread() is threading.main_thread():
                self.sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
            raise

    def _run(self, trial: optuna.Trial) -> float:
        import optuna

        t0 = time.monotonic()
        params = suggest_params(trial, self.settings)
        trial.set_user_attr("worker", self.worker)
        retried = _retried_from(trial)
        note = f" (re-run of trial {retried})" if retried is not None else ""
        self.log(f"trial {trial.number}{note} on {self.worker}: {_fmt_params(params)}")

        def report(value: float, step: int) -> None:
            trial.report(value, step)
            # A trial trains for minutes to an hour: each evaluation says how it stands.
            self.log(f"trial {trial.number}: {step:,} steps, score {value:.6g}")
            if trial.should_prune():
                trial.set_user_attr("steps", step)
                trial.set_user_attr("seconds", round(time.monotonic() - t0, 1))
                self.log(f"trial {trial.number}: pruned at step {step} (score {value:.6g})")
                raise optuna.TrialPruned(f"score {value:.6g} at step {step}")

        save_to = self.out / f"trial-{trial.number:04d}" if self.out is not None else None
        score = train_and_score(self.settings, params, report, save_to)
        for k, v in score.attrs().items():
            trial.set_user_attr(k, v)
        trial.set_user_attr("steps", self.settings.train.total_steps)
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
    return ", ".join(f"{LABELS.get(k, k)}={fmt_value(k, v)}" for k, v in params.items())
