"""Names a module hands out but does not own: lazy public exports and retired names.

Both are tables ``{name: "owner.module:name"}`` (or ``"owner.module:NAME.field"``, a field of
one of its objects), read on attribute access, so that one
mechanism serves the package's lazy exports (:func:`lazy_exports`, as PEP 562 intends) and the
names that moved to another module (:func:`retire`, warning as SB3 warns): a
``DeprecationWarning`` that names the new home and the release that removes the old one.

A keyword argument that was renamed is still taken by its former name, with the same
warning (:func:`renamed`). Standard library only, so that any layer may use it.
"""

from __future__ import annotations

import functools
import importlib
import sys
import types
import warnings
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

#: The release that removes the retired names.
REMOVAL = "0.5.0"
#: Every retired name, by the module that hands it out: ``{module: {name: "owner:name"}}``
#: (read by the tests and the changelog).
RETIRED: dict[str, dict[str, str]] = {}


def resolve(target: str) -> Any:
    """The object that ``"package.module:name"`` names (``"package.module"``: the module;
    ``"package.module:NAME.field"``: a field of one of its objects, a setting of
    :data:`~sb3_flocking.settings.TRAIN`, say)."""
    module, _, name = target.partition(":")
    value: Any = importlib.import_module(module)
    for part in name.split(".") if name else ():
        value = getattr(value, part)
    return value


def _check(table: Mapping[str, str]) -> dict[str, str]:
    for name, target in table.items():
        module, sep, attr = target.partition(":")
        if not module.startswith("sb3_flocking") or (sep and not attr):
            raise ValueError(f"{name}: target must be 'sb3_flocking.module:name', got {target!r}")
    return dict(table)


def lazy_exports(module: str, table: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` (PEP 562) that imports each name of ``table`` on first access
    and keeps it in the module's namespace.

    :param module: the module's ``__name__``.
    :param table: ``{name: "sb3_flocking.owner:name"}``.
    """
    table = _check(table)

    def __getattr__(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        value = resolve(table[name])
        setattr(sys.modules[module], name, value)
        return value

    return __getattr__


def lazy_dir(module: str, table: Mapping[str, str]) -> Callable[[], list[str]]:
    """A module ``__dir__`` (PEP 562) that lists the lazy names of ``table`` beside those
    already imported, so that ``dir()`` and completion show what ``__all__`` exports."""
    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[module])) | set(table))

    return __dir__


def _warning(module: str, name: str, target: str) -> str:
    owner, _, attr = target.partition(":")
    home = f"{owner}.{attr}" if attr else owner
    return f"{module}.{name} is deprecated and will be removed in {REMOVAL}: use {home} instead"


class _RetiringModule(types.ModuleType):
    """A module whose retired names warn when read from outside it.

    A PEP 562 ``__getattr__`` is asked only for names the module lacks; some modules still use
    a retired name themselves, so the hook sits on the module's class, the data model's way of
    customising a module's attributes. The module's own code reads its globals directly and
    is not warned.
    """

    def __getattribute__(self, name: str) -> Any:
        retired = types.ModuleType.__getattribute__(self, "__dict__").get("__retired__", {})
        if name in retired:
            module = types.ModuleType.__getattribute__(self, "__name__")
            warnings.warn(_warning(module, name, retired[name]), DeprecationWarning,
                          stacklevel=2)
            return resolve(retired[name])
        return types.ModuleType.__getattribute__(self, name)

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) - set(self.__dict__.get("__retired__", {})))


def retire(module: str, table: Mapping[str, str]) -> None:
    """Make the names of ``table`` warn when read from ``module``, and resolve them to their
    new home; the module keeps its own ``__getattr__``, if any, for the other names.

    :param module: the module's ``__name__`` (already in ``sys.modules``: call it at the
        module's end).
    :param table: ``{old name: "sb3_flocking.owner:name"}``.
    """
    table = _check(table)
    target = sys.modules[module]
    target.__dict__["__retired__"] = table
    RETIRED[module] = table
    if type(target) is types.ModuleType:
        target.__class__ = _RetiringModule


#: Every renamed keyword argument, by function: ``{"module.function": {old: new}}``.
RENAMED: dict[str, dict[str, str]] = {}

_F = TypeVar("_F", bound=Callable[..., Any])


def renamed(**old_to_new: str) -> Callable[[_F], _F]:
    """A decorator: the function still takes each keyword argument by its former name,
    with a ``DeprecationWarning`` that names the new one.

    :param old_to_new: ``old_name="new_name"`` for each renamed argument.
    """

    def decorate(func: _F) -> _F:
        where = f"{func.__module__}.{func.__qualname__}"
        RENAMED[where] = dict(old_to_new)

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            for old, new in old_to_new.items():
                if old not in kwargs:
                    continue
                if new in kwargs:
                    raise TypeError(f"{func.__qualname__}() got {new!r} and its former name "
                                    f"{old!r}; give {new!r} only")
                warnings.warn(f"{where}({old}=...) is deprecated and will be removed in "
                              f"{REMOVAL}: use {new}=...", DeprecationWarning, stacklevel=2)
                kwargs[new] = kwargs.pop(old)
            return func(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate
