"""Deprecated: a sweep's settings and search space are :mod:`sb3_flocking.sweep_settings`.

Importing this module warns and gives that module itself, so that every name and every object
is the same; it goes in release 0.5.0.
"""

from __future__ import annotations

import sys
import warnings

from .. import sweep_settings
from .._deprecation import REMOVAL

warnings.warn(f"sb3_flocking.sweep.space is deprecated and will be removed in {REMOVAL}: use "
              "sb3_flocking.sweep_settings (a layer-3 module, torch- and Optuna-free)",
              DeprecationWarning, stacklevel=2)
sys.modules[__name__] = sweep_settings
