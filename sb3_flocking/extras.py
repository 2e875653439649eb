"""Optional dependencies, each named by the extra of ``setup.cfg`` that installs it."""

from __future__ import annotations

import importlib
from types import ModuleType


def import_extra(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module``, which the ``extra`` installs (it is no dependency of the package).

    :param what: what needs it, the message's subject (``"CMA-ES searches"``).
    :raises ModuleNotFoundError: saying what needs ``module`` and the extra that installs it,
        where it is missing (an import that ``module`` itself makes fails as it does).
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name != module and not (e.name or "").startswith(module + "."):
            raise
        raise ModuleNotFoundError(
            f"{what} need {module}, which this Python environment lacks: pip install "
            f"'sb3-flocking[{extra}]' (in a checkout: pip install -e '.[{extra}]')",
            name=module) from None
