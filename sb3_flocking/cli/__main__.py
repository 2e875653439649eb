"""``python -m sb3_flocking.cli``: the ``sb3-flocking`` command."""

import sys

from sb3_flocking.cli import main

sys.exit(main())
