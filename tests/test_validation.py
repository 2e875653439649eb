"""The argument checks every part shares (sb3_flocking.validation), each at its edges: the
least and most allowed pass, one past is refused with a message naming the argument."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest

from sb3_flocking.validation import (
    SQUARE_SWARM_RULE,
    WrongTypeError,
    boolean,
    choice,
    finite,
    finite_text,
    integer,
    integer_text,
    is_square_swarm,
    named_text,
    only_fields,
    only_names,
    seed_list,
    square_swarm,
    square_swarm_text,
)


def test_finite_takes_numbers_of_any_kind_and_refuses_the_rest():
    for value in (0, 2, -3.5, np.float32(0.25), np.int64(7), True + 0):
        got = finite("x", value)
        assert type(got) is float and got == float(value)
    for value in ("1.0", b"1", True, None, [1.0], 1j):
        with pytest.raises(WrongTypeError, match=r"^x must be a real number, got "):
            finite("x", value)
    for value in (math.inf, -math.inf, math.nan, np.float64("nan")):
        with pytest.raises(ValueError, match=r"^x must be a finite number, got "):
            finite("x", value)
    # a WrongTypeError is a TypeError and a ValueError both
    assert issubclass(WrongTypeError, TypeError) and issubclass(WrongTypeError, ValueError)


@pytest.mark.parametrize("kwargs, allowed, refused, message", [
    (dict(positive=True), [1e-300, 1.0], [0.0, -1e-300], "x must be > 0, got "),
    (dict(non_negative=True), [0.0, 1.0], [-1e-300, -1.0], "x must be >= 0, got "),
    (dict(at_most=2.5), [2.5, -10.0], [2.5000000000000004, 3.0], "x must be <= 2.5, got "),
    (dict(at_least=-1.0), [-1.0, 5.0], [-1.0000000000000002, -2.0], "x must be >= -1, got "),
])
def test_finite_bounds_are_inclusive_where_they_say_so(kwargs, allowed, refused, message):
    for value in allowed:
        assert finite("x", value, **kwargs) == value
    for value in refused:
        with pytest.raises(ValueError, match="^" + message + repr(value)):
            finite("x", value, **kwargs)


def test_finite_with_both_bounds_checks_both():
    assert finite("x", 0.5, at_least=0.0, at_most=1.0) == 0.5
    with pytest.raises(ValueError, match="x must be >= 0, got -0.5"):
        finite("x", -0.5, at_least=0.0, at_most=1.0)
    with pytest.raises(ValueError, match="x must be <= 1, got 1.5"):
        finite("x", 1.5, at_least=0.0, at_most=1.0)


def test_integer_takes_ints_and_numpy_ints_at_or_above_low():
    for value, low in ((0, 0), (5, 5), (np.int32(3), 1), (-7, None)):
        got = integer("n", value, low)
        assert type(got) is int and got == value
    with pytest.raises(ValueError, match=r"^n must be an int >= 5, got 4$"):
        integer("n", 4, 5)
    for value in (True, False, 2.0, "3", None, np.float64(1.0)):
        with pytest.raises(WrongTypeError, match=r"^n must be an int, got "):
            integer("n", value)


def test_seed_list_takes_any_iterable_of_seeds():
    assert seed_list(range(3)) == [0, 1, 2]
    assert seed_list(np.array([4, 0])) == [4, 0]
    assert seed_list((0,)) == [0]
    with pytest.raises(ValueError, match=r"seeds\[1\] must be an int >= 0, got -1"):
        seed_list([0, -1])
    with pytest.raises(ValueError, match="seeds must hold at least one seed"):
        seed_list([])
    for value in ("123", b"1", 5, np.array(3)):
        with pytest.raises(WrongTypeError, match="seeds must be an iterable of ints >= 0"):
            seed_list(value)


def test_boolean_takes_only_bools_and_none_where_allowed():
    assert boolean("f", True) is True and boolean("f", False) is False
    assert boolean("f", None, none=True) is None
    assert boolean("f", False, none=True) is False
    with pytest.raises(WrongTypeError, match=r"^f must be true or false, got None$"):
        boolean("f", None)
    for value in (1, 0, "no", np.bool_(True)):
        with pytest.raises(WrongTypeError, match=r"^f must be True, False or None, got "):
            boolean("f", value, none=True)


def test_square_swarms_are_perfect_squares_from_4():
    assert [n for n in range(0, 50) if is_square_swarm(n)] == [4, 9, 16, 25, 36, 49]
    assert not any(is_square_swarm(v) for v in (True, 25.0, "25", None, 1, 0, -4))
    assert square_swarm("n_robots", 100) == 100
    with pytest.raises(ValueError, match=re.escape(f"n_robots must be {SQUARE_SWARM_RULE}, got 1")):
        square_swarm("n_robots", 1)
    assert square_swarm_text("--robots", "16") == 16
    for text in ("15", "x", "4.0"):
        said = re.escape(f"--robots must be {SQUARE_SWARM_RULE}, got")
        with pytest.raises(ValueError, match=said):
            square_swarm_text("--robots", text)


def test_text_readers_name_the_option_and_the_rule():
    assert integer_text("--steps", "0", 0) == 0
    assert integer_text("--seed", "-3") == -3
    with pytest.raises(ValueError, match=r"^--steps must be an int >= 1, got 'ten'$"):
        integer_text("--steps", "ten", 1)
    with pytest.raises(ValueError, match=r"^--seed must be an int, got '1.5'$"):
        integer_text("--seed", "1.5")
    with pytest.raises(ValueError, match=r"^--steps must be an int >= 1, got 0$"):
        integer_text("--steps", "0", 1)
    assert finite_text("--lr", "1e-3") == 1e-3
    with pytest.raises(ValueError, match=r"^--lr must be a number, got 'fast'$"):
        finite_text("--lr", "fast")
    with pytest.raises(ValueError, match=r"^--lr must be a finite number, got inf$"):
        finite_text("--lr", "inf")
    assert named_text("--out", "runs/a") == "runs/a"
    for text in ("", "   ", "\t"):
        with pytest.raises(ValueError, match="^--out must name a path, got "):
            named_text("--out", text)
    with pytest.raises(ValueError, match="^--storage must name a URL, got ''$"):
        named_text("--storage", "", "a URL")


def test_choice_and_names_list_what_is_allowed():
    assert choice("noise", "ou", ("ou", "normal")) == "ou"
    with pytest.raises(ValueError, match=r"^noise must be one of 'ou', 'normal', got 'OU'$"):
        choice("noise", "OU", ("ou", "normal"))

    @dataclass
    class Point:
        x: float
        y: float

    only_fields(Point, {"x": 1, "y": 2}, "Point fields")
    only_fields(Point, {}, "Point fields")
    with pytest.raises(ValueError, match=r"^unknown Point fields \['w', 'z'\]; "
                                         r"allowed: \['x', 'y'\]$"):
        only_fields(Point, {"z": 1, "x": 0, "w": 2}, "Point fields")
    only_names("options", ["a"], ("a", "b"))
    with pytest.raises(ValueError, match=r"^unknown options \['c'\]; allowed: \['a', 'b'\]$"):
        only_names("options", {"c": 1}, ["b", "a", "a"])
