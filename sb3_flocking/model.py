"""Deprecated: the Active Elastic Sheet physics is :mod:`sb3_flocking.physics`.

Importing this module warns and gives that module itself, so that every name (private ones
included) and every object is the same; it goes in release 0.5.0.
"""

from __future__ import annotations

import sys
import warnings

from . import physics
from ._deprecation import REMOVAL

warnings.warn(f"sb3_flocking.model is deprecated and will be removed in {REMOVAL}: use "
              "sb3_flocking.physics (the name 'model' is the SB3 agent everywhere else)",
              DeprecationWarning, stacklevel=2)
sys.modules[__name__] = physics
