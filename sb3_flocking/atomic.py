"""Files written whole or not at all: a crash or an interrupt while one is written leaves the
file that was there before (or none), never a torn one.

Standard library only, so that every layer writes its files (a law, a table, a GIF, a run's
``config.json``) this way.
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


#: Flags of a file made new (never one there before), binary where the system has text files.
_NEW_FILE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)


def _remove_ours(path: str, opened: bool, e: BaseException) -> None:
    """After ``e``, remove the file at ``path`` if it is ours: not where O_EXCL refused the
    name before the open returned (a FileExistsError), for then another writer holds it."""
    if (opened or not isinstance(e, FileExistsError)) and os.path.exists(path):
        os.unlink(path)


@contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[IO[bytes]]:
    """A binary file to write ``path`` through: written beside it under a temporary name,
    synced to disk, and renamed onto ``path`` only when the block ends without an error
    (the rename is atomic on POSIX and Windows within one file system)."""
    path = Path(os.path.realpath(path))  # through a link: the file it names is replaced
    kept = stat.S_IMODE(path.stat().st_mode) if path.is_file() else None
    # A new file's mode is the usual one: 0666 less the process's umask, which the system
    # applies (tempfile.mkstemp would make it 0600).
    tmp = str(path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp")
    fd: int | None = None
    try:
        # Opened inside the try: Ctrl-C can land between the open's return and the next
        # line, and the file it made must go too (CI once found one left).
        fd = os.open(tmp, _NEW_FILE, 0o666)
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        if kept is not None:  # the mode of the file it replaces
            os.chmod(tmp, kept)
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException as e:
        _remove_ours(tmp, fd is not None, e)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_file`."""
    with atomic_file(path) as f:
        f.write(text.encode())


def probe_writable(folder: str | os.PathLike[str], size: int = 65536) -> None:
    """Write ``size`` bytes to a file in ``folder``, synced, and remove it: ``OSError`` if a
    file cannot be made there (real bytes: an empty file can be made on a full disk)."""
    probe = os.path.join(folder, f".write-test-{secrets.token_hex(6)}")
    fd: int | None = None
    try:  # opened inside the try, as in atomic_file, so that Ctrl-C leaves no probe behind
        fd = os.open(probe, _NEW_FILE, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(b"\0" * size)
            f.flush()
            os.fsync(f.fileno())
        os.unlink(probe)
    except BaseException as e:
        _remove_ours(probe, fd is not None, e)
        raise


def fsync_dir(folder: str | os.PathLike[str]) -> None:
    """Sync a folder's entries to disk, so that a rename into it survives a power cut (POSIX;
    elsewhere a folder cannot be opened, and this does nothing)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
