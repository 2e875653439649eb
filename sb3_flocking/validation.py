"""Argument checks shared by the env config and the training config: each names the argument,
the value and what is allowed."""

from __future__ import annotations

import math
import numbers
from dataclasses import fields
from typing import Any, Literal, overload


class WrongTypeError(TypeError, ValueError):
    """A value of the wrong type (text for a number, 2.5 for a count, ``"no"`` for a flag): a
    ``TypeError``, and a ``ValueError`` too, as the checks raised for some of these before
    (so that ``except ValueError`` still catches every bad argument)."""


def finite(
    name: str, value: Any, *, positive: bool = False, non_negative: bool = False,
    at_most: float | None = None, at_least: float | None = None,
) -> float:
    """``value`` as a finite float; :class:`WrongTypeError` if it is no number (text is
    none, though ``float`` reads it, and a bool is a flag), ``ValueError`` otherwise.

    :param name: the parameter's name, for the message.
    :param value: the value given.
    :param positive: refuse 0 and below.
    :param non_negative: refuse below 0.
    :param at_most: refuse above this.
    :param at_least: refuse below this.
    """
    try:
        if isinstance(value, (str, bytes, bytearray, bool)):
            raise TypeError
        x = float(value)
    except (TypeError, ValueError):
        raise WrongTypeError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if positive and x <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if non_negative and x < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    if at_most is not None and x > at_most:
        raise ValueError(f"{name} must be <= {at_most:g}, got {value!r}")
    if at_least is not None and x < at_least:
        raise ValueError(f"{name} must be >= {at_least:g}, got {value!r}")
    return x


def integer(name: str, value: Any, low: int | None = None) -> int:
    """``value`` as an int (numpy ints too, not bools), at least ``low`` if given; naming
    ``name`` otherwise: :class:`WrongTypeError` for no int, ``ValueError`` for too small."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise WrongTypeError(f"{name} must be an int, got {value!r}")
    if low is not None and value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    return int(value)


def seed_list(seeds: Any) -> list[int]:
    """``seeds`` (any iterable of them: a list, a range, a 1-D array; one seed per episode)
    as a list of ints >= 0: ``ValueError`` naming the first bad one, or saying that there is
    none."""
    try:
        if isinstance(seeds, (str, bytes)):
            raise TypeError
        seeds = list(seeds)  # a 0-d array or a number raises here
    except TypeError:
        raise WrongTypeError(f"seeds must be an iterable of ints >= 0, got {seeds!r}") from None
    if len(seeds) == 0:
        raise ValueError("seeds must hold at least one seed (one per episode), got none")
    return [integer(f"seeds[{i}]", s, 0) for i, s in enumerate(seeds)]


@overload
def boolean(name: str, value: Any, *, none: Literal[False] = False) -> bool: ...


@overload
def boolean(name: str, value: Any, *, none: bool) -> bool | None: ...


def boolean(name: str, value: Any, *, none: bool = False) -> bool | None:
    """``value`` if it is a bool (or None, where ``none`` allows it), else
    :class:`WrongTypeError` naming ``name``: ``"no"`` would otherwise be read as true."""
    if none and value is None:
        return None
    if not isinstance(value, bool):
        allowed = "True, False or None" if none else "true or false"
        raise WrongTypeError(f"{name} must be {allowed}, got {value!r}")
    return value


#: Swarm sizes of a square lattice (``FlockConfig`` without ``grid_shape``): what the
#: training config and every ``--robots`` of the command line accept.
SQUARE_SWARM_RULE = "a perfect square >= 4 (e.g. 25, 100)"


def is_square_swarm(n: Any) -> bool:
    """Whether ``n`` is an int of :data:`SQUARE_SWARM_RULE`."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 4:
        return False
    return math.isqrt(n) ** 2 == n


def square_swarm(name: str, value: Any) -> int:
    """``value`` if it is a swarm size of :data:`SQUARE_SWARM_RULE`, else ``ValueError``."""
    if not is_square_swarm(value):
        raise ValueError(f"{name} must be {SQUARE_SWARM_RULE}, got {value!r}")
    return int(value)


def _read(name: str, text: str, parse: Any, rule: str) -> Any:
    """``parse(text)``, or ``ValueError`` naming ``name``, ``rule`` and the text."""
    try:
        return parse(text)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {rule}, got {text!r}") from None


def integer_text(name: str, text: str, low: int | None = None) -> int:
    """An int read from text (the command line) by :func:`integer`'s rule."""
    rule = "an int" if low is None else f"an int >= {low}"
    return integer(name, _read(name, text, int, rule), low)


def finite_text(name: str, text: str) -> float:
    """A finite float read from text (the command line) by :func:`finite`'s rule."""
    return finite(name, _read(name, text, float, "a number"))


def square_swarm_text(name: str, text: str) -> int:
    """A swarm size read from text (the command line) by :func:`square_swarm`'s rule."""
    return square_swarm(name, _read(name, text, int, SQUARE_SWARM_RULE))


def named_text(name: str, text: str, what: str = "a path") -> str:
    """``text`` if it names something (a path, a URL): not empty or blank, which a path
    would read as the current folder; else ``ValueError`` naming ``name`` and ``what``."""
    if not text.strip():
        raise ValueError(f"{name} must name {what}, got {text!r}")
    return text


def choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``, else ``ValueError`` listing them."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def only_fields(cls: type, d: dict[str, Any], what: str) -> None:
    """``ValueError`` if ``d`` has keys that are not fields of the dataclass ``cls``."""
    only_names(what, d, [f.name for f in fields(cls)])


def only_names(what: str, d: Any, known: Any) -> None:
    """``ValueError`` if ``d`` has keys that are not among ``known``, naming both."""
    unknown = set(d) - set(known)
    if unknown:
        raise ValueError(f"unknown {what} {sorted(unknown)}; allowed: {sorted(set(known))}")
