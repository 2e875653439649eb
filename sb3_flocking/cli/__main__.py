"""``python -m sb3_flocking.cli``: the ``sb3-flocking`` command."""

import sys

from sb3_flocking.cli import main

status = main()
# CPython 3.11 to 3.13 end a ``python -m`` program by SIGINT itself (-2 to its parent), whatever
# status it exits with, once a Ctrl-C has passed out of an exec() or eval() of a string, even
# one caught later: imports make many (namedtuples, dataclasses), so a Ctrl-C during one turned
# the command's 130 into -2. An exec() of a string of its own clears that record.
exec("")
sys.exit(status)
