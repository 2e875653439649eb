"""Where a study lives: Optuna's RDB storage (SQLite or PostgreSQL), opening and joining it.

Workers coordinate only through the storage: a local SQLite file by default, or any Optuna
RDB URL (``postgresql://user:pass@host/db``) for workers on several machines. The study's
first worker stores its settings and a worker with different ones is refused. Heartbeats
mark the trials of a worker that died as failed, and such a trial is queued again with the
same parameters (up to :data:`MAX_RETRIES` times).
"""

from __future__ import annotations

import random
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..settings import SWEEP
from ..sweep_settings import PRUNERS, SweepError, SweepSettings

if TYPE_CHECKING:
    import optuna

#: Default storage: a SQLite file under ``runs/`` (:data:`~sb3_flocking.settings.SWEEP`).
DEFAULT_STORAGE = SWEEP.storage
#: Environment variable that ``sb3-flocking sweep`` reads when no storage is given (so that
#: a database password stays out of command lines and shell histories).
STORAGE_ENV = SWEEP.storage_env
DEFAULT_STUDY_NAME = SWEEP.study_name
#: Seconds between a running trial's heartbeats; a trial silent for twice that is failed.
DEFAULT_HEARTBEAT = SWEEP.heartbeat
#: How often a trial whose worker died is queued again.
MAX_RETRIES = 2
#: Study user attribute that holds the settings every worker must share.
SETTINGS_ATTR = "sb3_flocking.sweep.settings"


#: What installs Optuna and the PostgreSQL driver: the package's ``sweep`` extra.
INSTALL_SWEEP = "pip install 'sb3-flocking[sweep]'"


def require_optuna() -> None:
    """Check that Optuna can be imported (it is the ``sweep`` extra's, not a dependency).

    :raises ModuleNotFoundError: naming the extra to install, if it cannot.
    """
    try:
        import optuna  # noqa: F401
    except ModuleNotFoundError as e:
        if e.name != "optuna" and not (e.name or "").startswith("optuna."):
            raise
        raise ModuleNotFoundError(
            f"sweeps need Optuna, which this Python environment lacks: {INSTALL_SWEEP}",
            name="optuna") from None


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


def sqlite_file(storage: str) -> Path | None:
    """The file of a SQLite storage (a URL or a plain path), None for another database or an
    in-memory one."""
    url = storage_url(storage)
    if not url.startswith("sqlite:///"):
        return None
    path = url[len("sqlite:///"):].split("?", 1)[0]
    return None if path in ("", ":memory:") else Path(path)


def storage_identity(storage: str) -> str:
    """A storage as one name however it is spelled: a SQLite file by its absolute path, a
    database URL without its driver, its password hidden (``postgresql+psycopg2://u:pw@h/db``
    and ``postgresql://u:pw@h/db``, on machines with other drivers, are one storage)."""
    file = sqlite_file(storage)
    if file is not None:
        return f"sqlite:///{file.resolve()}"
    scheme, sep, rest = redact(storage_url(storage)).partition("://")
    return scheme.split("+", 1)[0] + sep + rest


def study_exists(storage: str, study_name: str) -> bool:
    """Whether ``storage`` holds ``study_name``; a SQLite file that is not there is not
    created."""
    import optuna

    file = sqlite_file(storage)
    if file is not None and not file.is_file():
        return False
    return study_name in optuna.study.get_all_study_names(storage=make_storage(storage))


def _retry_class() -> tuple[type, str]:
    """Optuna's callback class that queues a failed trial again, and the ``RDBStorage``
    argument that takes it: ``RetryHeartbeatStaleTrialCallback`` since Optuna 4.9, before it
    ``RetryFailedTrialCallback``."""
    import optuna

    newer = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
    if newer is not None:
        return newer, "heartbeat_stale_trial_callback"
    return optuna.storages.RetryFailedTrialCallback, "failed_trial_callback"


def retry_callback() -> Any:
    """Optuna's callback that queues a failed trial again with the same parameters (at most
    :data:`MAX_RETRIES` times), for a trial whose worker died or was interrupted."""
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        warnings.simplefilter("ignore", FutureWarning)
        return _retry_class()[0](max_retry=MAX_RETRIES)


#: A queued trial's system attribute: the trials before it that Ctrl-C (or SIGTERM) stopped.
#: Optuna's ``retry_history`` counts deaths alone, against :data:`MAX_RETRIES`.
INTERRUPT_HISTORY = "interrupt_history"


def queue_interrupted(study: Any, trial: Any) -> None:
    """Queue again with the same parameters a trial that Ctrl-C (or SIGTERM) stopped, however
    often it was stopped before: it did not fail. Its stops are kept apart from its deaths
    (:data:`INTERRUPT_HISTORY`), so they use up none of the :data:`MAX_RETRIES` that a trial
    whose worker died gets (a third stop dropped the trial, and the study counted it done)."""
    import optuna

    attrs = {"failed_trial": trial.number, **trial.system_attrs}  # the first one's number
    attrs[INTERRUPT_HISTORY] = [*attrs.get(INTERRUPT_HISTORY, []), trial.number]
    study.add_trial(optuna.create_trial(
        state=optuna.trial.TrialState.WAITING, params=trial.params,
        distributions=trial.distributions, user_attrs=trial.user_attrs, system_attrs=attrs))


def make_storage(storage: str, heartbeat: int = DEFAULT_HEARTBEAT) -> optuna.storages.RDBStorage:
    """Optuna's RDB storage with heartbeats and re-queueing of trials whose worker died (the
    folder of a SQLite file is created)."""
    import optuna

    url = storage_url(storage)
    file = sqlite_file(storage)
    if file is not None:
        try:
            file.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SweepError(f"storage {url}: cannot create its folder {file.parent} "
                             f"({e.strerror or e})") from None
    if url.startswith("sqlite"):
        # Workers wait for each other's writes instead of failing on "database is locked".
        engine_kwargs: dict[str, Any] = {"connect_args": {"timeout": 120}}
    else:
        engine_kwargs = {"pool_pre_ping": True}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        warnings.simplefilter("ignore", FutureWarning)
        callbacks = {_retry_class()[1]: retry_callback()}
        for attempt in range(1, _OPEN_ATTEMPTS + 1):
            try:
                return optuna.storages.RDBStorage(
                    url, engine_kwargs=engine_kwargs, heartbeat_interval=int(heartbeat),
                    **callbacks,
                )
            except ImportError as e:
                raise SweepError(f"storage {redact(url)}: {e} (for PostgreSQL: pip install "
                                 "psycopg2-binary)") from None
            except Exception as e:  # sqlalchemy's errors: a bad URL, a server that is down
                if attempt < _OPEN_ATTEMPTS and _is_creation_race(e):
                    time.sleep(random.uniform(0.2, 1.0) * attempt)
                    continue
                msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise SweepError(f"storage {redact(url)}: cannot open it ({msg})") from None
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


def redact(url: str) -> str:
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
    pruner: str | optuna.pruners.BasePruner = SWEEP.pruner,
    sampler_seed: int | None = None,
    heartbeat: int = DEFAULT_HEARTBEAT,
) -> optuna.Study:
    """Create the study or join it. With ``settings``, a study started with other settings is
    refused; the first worker stores its own.

    :param storage: an Optuna RDB URL, or a SQLite file's path.
    :param study_name: the study to create or join.
    :param settings: this worker's settings, compared with the study's (None: not checked).
    :param pruner: a name of :data:`~sb3_flocking.sweep_settings.PRUNERS`, or an Optuna pruner.
    :param sampler_seed: the TPE sampler's seed (None: unseeded).
    :param heartbeat: seconds between a trial's heartbeats; a trial silent for twice that is
        failed and run again.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    st = make_storage(storage, heartbeat)
    if not isinstance(pruner, str):
        p: optuna.pruners.BasePruner = pruner
    elif pruner == "median":
        # Prune below the median of earlier trials at the same step, once 3 trials have
        # finished, and never before learning has started.
        warmup = settings.train.learning_starts if settings is not None else 0
        p = optuna.pruners.MedianPruner(
            n_startup_trials=3, n_warmup_steps=warmup)
    elif pruner == "none":
        p = optuna.pruners.NopPruner()
    else:
        raise SweepError(f"pruner must be one of {PRUNERS} or an optuna pruner, got {pruner!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=sampler_seed, constant_liar=True)
    study = optuna.create_study(storage=st, study_name=study_name, direction="maximize",
                                sampler=sampler, pruner=p, load_if_exists=True)
    if settings is not None:
        _check_settings(study, settings, heartbeat, pruner_name(pruner))
    return study


def pruner_name(pruner: str | optuna.pruners.BasePruner) -> str:
    """The pruner as a study stores it: ``"median"`` or ``"none"``, or an Optuna pruner's
    class (``"optuna.pruners.ThresholdPruner"``)."""
    if isinstance(pruner, str):
        return pruner
    return f"{type(pruner).__module__.split('._')[0]}.{type(pruner).__qualname__}"


#: The version of the score a study's trials are ranked by (stored with its settings): 2
#: since the speed term reads a time to flock against the episode's time, not its steps.
SCORE_VERSION = 2


def stored_settings(stored: dict[str, Any]) -> SweepSettings:
    """The :class:`SweepSettings` of a study's stored settings (:data:`SETTINGS_ATTR`),
    without what is stored beside them: the worker's heartbeat and pruner, and the score's
    version."""
    return SweepSettings.from_dict({k: v for k, v in stored.items() if k not in _BESIDE})


#: What a study stores beside its :class:`SweepSettings`, as workers must share it: the
#: heartbeat (a shorter one would fail the healthy trials of others), the pruner (trials
#: pruned by one rule and not by another do not rank together), the score's version.
_BESIDE = ("heartbeat", "pruner", "score")


def _check_settings(study: optuna.Study, settings: SweepSettings, heartbeat: int,
                    pruner: str) -> None:
    mine = {**settings.to_dict(), "heartbeat": int(heartbeat), "pruner": pruner,
            "score": SCORE_VERSION}
    theirs = study.user_attrs.get(SETTINGS_ATTR)
    if theirs is None:
        study.set_user_attr(SETTINGS_ATTR, mine)
        return
    # Read the stored settings as this version reads them: a field added since (imitation,
    # say) is what that study ran, not a difference that no worker could match.
    try:
        read = stored_settings(theirs)
    except (ValueError, TypeError) as e:  # a newer version's fields, say
        raise SweepError(f"study {study.study_name!r} holds settings that this version cannot "
                         f"read ({e}); join it with the version that started it or choose "
                         "another study_name") from None
    version = theirs.get("score", 1)
    if version > SCORE_VERSION or (version < SCORE_VERSION and read.train.env.time_per_step != 1):
        # Version 1 read a v1 trial's time to flock (time units) against its length in
        # decisions: its scores and this version's are on other scales (on v0 the same).
        raise SweepError(
            f"study {study.study_name!r} ranks its trials by score version {version} there, "
            f"{SCORE_VERSION} here (since 2 the speed term reads time units, not decisions); "
            "on its env the two do not compare: choose another study_name")
    # A study stored before its pruner was (0.3.0's development): any pruner joins it.
    theirs = {**read.to_dict(), "heartbeat": theirs.get("heartbeat"),
              "pruner": theirs.get("pruner", pruner), "score": SCORE_VERSION}
    ours, other = _flat(mine), _flat(theirs)
    diff = [f"{k}={other.get(k)!r} there, {v!r} here" for k, v in ours.items()
            if other.get(k) != v]
    if diff:
        raise SweepError(
            f"study {study.study_name!r} was started with other settings ({'; '.join(diff)}); "
            "give this worker the same settings or choose another study_name"
        )



def _flat(d: dict[str, Any]) -> dict[str, Any]:
    """Nested settings as ``{"train.env.n_robots": 25, ...}``, so that a difference names the
    field (settings stored by earlier versions are flat already); lists compare as lists."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in _flat(v).items()})
        else:
            out[k] = list(v) if isinstance(v, tuple) else v
    return out
