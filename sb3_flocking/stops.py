"""How a command stops on a signal: SIGTERM raised where the process was, as Ctrl-C is, and
the exit status that says which signal it was (standard library only)."""

from __future__ import annotations

import signal
from types import FrameType


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process was, as Ctrl-C's KeyboardInterrupt is: a
    BaseException, so that no ``except Exception`` on the way swallows it, and the clean-up
    of Ctrl-C runs (a file being written is left as it was). ``signum`` says which signal."""

    signum = signal.SIGTERM


def raise_terminated(signum: int, frame: FrameType | None) -> None:
    """A SIGTERM handler: raise :class:`Terminated`."""
    raise Terminated


def exit_status(stop: KeyboardInterrupt) -> int:
    """As a shell says a stop by signal n: 128 + n (130 for Ctrl-C, 143 for SIGTERM); a stop
    that names no signal (a plain KeyboardInterrupt) is Ctrl-C's."""
    return 128 + int(getattr(stop, "signum", signal.SIGINT))
