"""Errors a user can cause and fix: the CLI prints them as one paragraph and exits with 2."""

from __future__ import annotations

import difflib
import math
import numbers
import sys
from collections.abc import Iterable

import numpy as np

# The largest magnitude any number given to wbik may have (a position, a weight, a time ...):
# far beyond any robot, far below where squares and sums overflow.
LARGEST = 1e9
# numpy's float64 (an array of it is read as given)
FLOAT = np.dtype(np.float64)
# Numbers of smaller magnitude (but 0) are subnormal: not representable at full precision.
SMALLEST = sys.float_info.min
# How much of an offending value a message quotes.
QUOTE = 200


class WbikError(Exception):
    """Base class of every error that comes from the user's input, not from a bug."""


class UnknownNameError(WbikError, KeyError):
    """A robot, frame, joint, posture or option name that does not exist."""

    def __init__(self, kind: str, name: str, choices: Iterable[str], context: str = ""):
        self.kind, self.name = kind, name
        self.choices = sorted(set(choices))
        near = difflib.get_close_matches(str(name), self.choices, n=5, cutoff=0.5) \
            if len(str(name)) <= QUOTE else []
        if near:
            hint = "did you mean " + ", ".join(repr(n) for n in near) + "?"
        elif len(self.choices) <= 12:
            hint = "valid choices: " + ", ".join(self.choices)
        else:
            hint = f"{len(self.choices)} choices, e.g. " + ", ".join(self.choices[:8]) + ", ..."
        super().__init__(f"unknown {kind} {shorten(name)}{context}: {hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class ConfigError(WbikError):
    """A task-stack file that does not validate; the message names the file, line and key."""


def shorten(value, limit: int = QUOTE) -> str:
    """repr(value), cut to about ``limit`` characters (a message quotes, it does not copy)."""
    try:
        text = repr(value) if not isinstance(value, np.ndarray) else repr(value.tolist())
    except Exception:  # (a repr that fails: say what it is)
        text = f"<{type(value).__name__}>"
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


def clip(text: str, limit: int = QUOTE) -> str:
    """A text (a library's message, say) cut to about ``limit`` characters."""
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def number(value, what: str, *, low: float | None = None, high: float | None = None,
           low_open: bool = False, high_open: bool = False, integer: bool = False):
    """A user's number, checked: a real number (not a boolean, not a string), finite, not
    subnormal, of magnitude at most LARGEST, within [low, high] (open ends when asked);
    ``integer``: an int (numpy's too). Returns a float (an int with ``integer``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or (
            integer and not isinstance(value, numbers.Integral)):
        kind = "an integer" if integer else "a number"
        raise WbikError(f"{what} must be {kind}, got {shorten(value)}")
    if integer:
        x = int(value)
        bad = abs(x) > LARGEST
    else:
        try:
            x = float(value)
        except OverflowError:  # an int beyond float's range
            x = math.inf
        bad = not math.isfinite(x) or abs(x) > LARGEST or 0 < abs(x) < SMALLEST
    if bad:
        raise WbikError(f"{what} must be finite, of magnitude at most {LARGEST:g} and not "
                        f"subnormal, got {shorten(value)}")
    if low is not None and (x <= low if low_open else x < low) or \
            high is not None and (x >= high if high_open else x > high):
        lo = "" if low is None else f"{'(' if low_open else '['}{low:g}"
        hi = "" if high is None else f"{high:g}{')' if high_open else ']'}"
        where = f"in {lo}, {hi}" if lo and hi else (f"{'>' if low_open else '>='} {low:g}" if lo
                                                   else f"{'<' if high_open else '<='} {high:g}")
        raise WbikError(f"{what} must be {where}, got {shorten(value)}")
    return x


def bounded(a: np.ndarray) -> bool:
    """Whether every value of a float array is finite and of magnitude at most LARGEST."""
    if a.size <= 64:  # (plain floats: a fifth of numpy's two passes on a few numbers)
        return all(-LARGEST <= x <= LARGEST for x in a.ravel().tolist())  # (False for NaN)
    return bool(np.all(np.isfinite(a)) and np.max(np.abs(a)) <= LARGEST)


def array(value, what: str, shape: tuple | None = None, *, low: float | None = None) -> np.ndarray:
    """A user's array of numbers as floats, checked: numbers only (no booleans, no strings),
    of the given shape (a flat size when ``shape`` is one int in a tuple), finite, of
    magnitude at most LARGEST, each >= low when given."""
    if type(value) is np.ndarray and value.dtype is FLOAT:  # (a moving target's, per tick)
        a = value.copy()
    else:
        try:
            a = np.array(value, dtype=float)
            kinds = np.asarray(value).dtype.kind
        except (TypeError, ValueError, OverflowError):
            raise WbikError(f"{what} must be numbers, got {shorten(value)}") from None
        if kinds not in "iuf":  # booleans, strings, objects (None, ...)
            raise WbikError(f"{what} must be numbers, got {shorten(value)}")
    if shape is not None:
        if len(shape) == 1:
            a = a.reshape(-1)
        if a.shape != shape:
            want = f"{shape[0]} numbers" if len(shape) == 1 else "x".join(map(str, shape))
            got = f"{a.size}" if len(shape) == 1 else "x".join(map(str, a.shape)) or "a scalar"
            raise WbikError(f"{what} must be {want}, got {got}: {shorten(value)}")
    if a.size and not bounded(a):
        raise WbikError(f"{what} must be finite numbers of magnitude at most {LARGEST:g}, "
                        f"got {shorten(value)}")
    if low is not None and a.size and np.min(a) < low:
        raise WbikError(f"{what} must be >= {low:g}, got {shorten(value)}")
    return a
