"""The ``--quick`` smoke runs of the scripts whose default folder holds committed results.

A smoke run works in a temporary folder, removed at the end, unless it is given a folder; a
folder inside the repository's ``results/`` or ``docs/`` is refused, as the smoke run's tiny
budgets would overwrite the committed files there (and caches that the next full run reads).
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

ROOT = Path(__file__).resolve().parents[1]
#: The folders of committed results and the docs' tables and figures.
COMMITTED = (ROOT / "results", ROOT / "docs")
T = TypeVar("T")


def holds_committed_results(folder: Path) -> bool:
    """Whether ``folder`` is, or lies inside, one of :data:`COMMITTED`."""
    where = folder.resolve()
    return any(where == c or c in where.parents for c in COMMITTED)


def run_quick(ap: argparse.ArgumentParser, folder: Path | None, option: str, prefix: str,
              run: Callable[[Path], T]) -> T:
    """``run(folder)`` for a ``--quick`` smoke run: in a temporary folder (``prefix``),
    removed afterwards, where ``folder`` is None; a ``folder`` of committed results is
    refused through ``ap.error`` (exit 2), before anything runs.

    :param option: the option that gave ``folder``, for the message.
    """
    if folder is None:
        with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
            result = run(Path(tmp))
        print(f"--quick: {tmp} was a temporary folder, now removed")
        return result
    if holds_committed_results(folder):
        ap.error(f"--quick with {option} {folder}: that folder holds committed results, which "
                 f"a smoke run would overwrite; leave {option} out (a temporary folder) or "
                 "give one outside results/ and docs/")
    return run(folder)
