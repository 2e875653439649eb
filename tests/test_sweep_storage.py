"""The sweep storage's small parts: URLs, which Optuna callback re-runs a dead worker's trial,
and which errors in opening a storage are the race of two workers creating it."""

from __future__ import annotations

import importlib.util

import pytest

optuna = pytest.importorskip("optuna", reason="optuna is not installed (pip install -e '.[sweep]')")
from sqlalchemy import exc  # noqa: E402

from sb3_flocking.sweep import storage  # noqa: E402


def opening_fails(monkeypatch: pytest.MonkeyPatch, error: Exception,
                  times: int | None = None) -> list[str]:
    """Optuna's RDBStorage raising ``error`` at its first ``times`` tries (None: at every
    one), then opening as it does; returns the URL of each try."""
    tries: list[str] = []
    real = optuna.storages.RDBStorage

    def opening(url, **kwargs):
        tries.append(url)
        if times is None or len(tries) <= times:
            raise error
        return real(url, **kwargs)

    monkeypatch.setattr(optuna.storages, "RDBStorage", opening)
    return tries


def test_a_url_keeps_everything_after_its_scheme() -> None:
    """Only the first ``://`` splits a URL: a password may hold another."""
    driver = next(d for d in ("psycopg2", "psycopg") if importlib.util.find_spec(d) is not None)
    assert (storage.storage_url("postgresql://u:a://b@h:5432/db")
            == f"postgresql+{driver}://u:a://b@h:5432/db")
    assert storage.storage_url("sqlite:///a://b.db") == "sqlite:///a://b.db"


def test_the_retry_callback_is_optunas_newer_class_where_it_has_it(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Optuna 4.9 renamed the callback (the old name warns and will go); an older Optuna's is
    taken where the new one is not there."""
    newer = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
    if newer is not None:
        assert storage._retry_class() == (newer, "heartbeat_stale_trial_callback")
        assert isinstance(storage.retry_callback(), newer)
        monkeypatch.delattr(optuna.storages, "RetryHeartbeatStaleTrialCallback")
    assert storage._retry_class() == (optuna.storages.RetryFailedTrialCallback,
                                      "failed_trial_callback")


@pytest.mark.parametrize(("error", "race"), [
    (exc.IntegrityError("INSERT", {}, Exception("duplicate key: pg_type")), True),
    (exc.ProgrammingError("CREATE", {}, Exception("relation exists")), True),
    (exc.OperationalError("BEGIN", {}, Exception("database is locked")), True),
    (exc.OperationalError("CREATE", {}, Exception("table studies already exists")), True),
    (exc.OperationalError("connect", {}, Exception("connection refused")), False),
    (ValueError("database is locked"), False),  # not sqlalchemy's
    (RuntimeError("table already exists"), False),
])
def test_only_a_creation_race_is_opened_again(error: BaseException, race: bool) -> None:
    assert storage._is_creation_race(error) is race


def test_a_server_that_is_down_is_refused_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """Not a race: no second try, and the error names the URL without its password."""
    tries = opening_fails(monkeypatch, exc.OperationalError(
        "connect", {}, Exception("connection refused")))
    with pytest.raises(storage.SweepError, match=r"storage postgresql\+\w+://u:\*\*\*@h/db: "
                       r"cannot open it \(\(builtins.Exception\) connection refused"):
        storage.make_storage("postgresql://u:secret@h/db")
    assert len(tries) == 1


def test_a_race_is_opened_again_until_the_tables_are_there(
        monkeypatch: pytest.MonkeyPatch) -> None:
    real = optuna.storages.RDBStorage
    tries = opening_fails(monkeypatch, exc.IntegrityError(
        "INSERT", {}, Exception("duplicate key")), times=2)
    monkeypatch.setattr(storage.time, "sleep", lambda s: None)
    assert isinstance(storage.make_storage("sqlite:///:memory:"), real)
    assert len(tries) == 3


@pytest.mark.parametrize(("url", "engine"), [
    # a worker waits for another's write to SQLite instead of failing on "database is locked"
    ("sqlite:///x.db", {"connect_args": {"timeout": 120}}),
    # a connection that a restarted server dropped between trials is tested and made again
    ("postgresql://u:pw@h/db", {"pool_pre_ping": True}),
])
def test_the_engine_of_each_kind_of_database(monkeypatch: pytest.MonkeyPatch, tmp_path,
                                             url: str, engine: dict) -> None:
    given = {}
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(optuna.storages, "RDBStorage", lambda url, **kw: given.update(kw))
    storage.make_storage(url, heartbeat=7)
    assert given["engine_kwargs"] == engine and given["heartbeat_interval"] == 7
    retry, keyword = storage._retry_class()
    assert isinstance(given[keyword], retry)


def test_a_race_that_never_ends_is_tried_a_few_times_then_refused(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Each try waits longer than the one before (0.2 to 1 s, times the try's number), and
    the last one's error is said."""
    waits: list[float] = []
    tries = opening_fails(monkeypatch, exc.IntegrityError(
        "INSERT", {}, Exception("duplicate key value: pg_type")))
    monkeypatch.setattr(storage.time, "sleep", waits.append)
    with pytest.raises(storage.SweepError, match="cannot open it .*duplicate key value"):
        storage.make_storage("sqlite:///:memory:")
    assert len(tries) == storage._OPEN_ATTEMPTS == len(waits) + 1
    assert all(0.2 * k <= w <= 1.0 * k for k, w in enumerate(waits, start=1)), waits


def test_a_password_is_hidden_whatever_it_holds() -> None:
    assert storage.redact("postgresql://u:a://b@c@h:5432/db") == "postgresql://u:***@h:5432/db"
    assert storage.redact("postgresql://u@h/db") == "postgresql://u@h/db"  # none to hide
    assert storage.redact("runs/sweep.db") == "runs/sweep.db"


@pytest.mark.parametrize(("missing", "ours"), [
    ("optuna", True), ("optuna.samplers", True),  # Optuna not installed, or half of it
    ("sqlalchemy", False), ("optuna_extra", False),  # something Optuna needs: its own error
])
def test_a_missing_optuna_names_the_extra_and_a_missing_dependency_is_itself(
        monkeypatch: pytest.MonkeyPatch, missing: str, ours: bool) -> None:
    import builtins

    real = builtins.__import__

    def fails(name, *args, **kwargs):
        if name == "optuna":
            raise ModuleNotFoundError(f"No module named {missing!r}", name=missing)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fails)
    with pytest.raises(ModuleNotFoundError) as e:
        storage.require_optuna()
    assert ("sb3-flocking[sweep]" in str(e.value)) is ours
    assert e.value.name == ("optuna" if ours else missing)


def test_a_folder_that_cannot_be_made_is_said_in_words(tmp_path) -> None:
    (tmp_path / "f").write_text("a file where the folder would go")
    db = tmp_path / "f" / "sub" / "s.db"
    with pytest.raises(storage.SweepError) as e:
        storage.make_storage(str(db))
    assert str(e.value) == (f"storage sqlite:///{db}: cannot create its folder {db.parent} "
                            "(Not a directory)")
