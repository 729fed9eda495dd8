"""argparse value types shared by every ``omnikick`` command (one place for their messages)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def finite_float(text: str) -> float:
    """``float(text)`` for argparse, rejecting NaN and infinities (``float`` alone accepts ``'nan'``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0 (durations, perturbation levels)."""
    value = finite_float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = finite_float(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def int_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type for integers >= ``minimum`` (counts: 1, seeds: 0)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be >= {minimum}")
        return value

    return parse


positive_int = int_at_least(1)


def float_within(low: float, high: float, unit: str = "", low_open: bool = False) -> Callable[[str], float]:
    """An argparse type for finite numbers in [low, high] (or (low, high] with ``low_open``); ``unit`` for the message."""
    def parse(text: str) -> float:
        value = finite_float(text)
        if value > high or value < low or (low_open and value == low):
            left = "(" if low_open else "["
            raise argparse.ArgumentTypeError(f"{text!r} is outside {left}{low:g}, {high:g}]{' ' + unit if unit else ''}")
        return value

    return parse


#: A kick direction [deg] within ±360 (0 ahead, +90 left).
direction = float_within(-360.0, 360.0, "deg")


def int_within(low: int, high: int) -> Callable[[str], int]:
    """An argparse type for integers in [low, high]."""
    at_least = int_at_least(low)

    def parse(text: str) -> int:
        value = at_least(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"{text!r} must be <= {high}")
        return value

    return parse


#: The largest parameter file read [bytes]: a kick parameter file is a few kB.
MAX_PARAMS_BYTES = 1 << 20


def params_file(text: str) -> str:
    """A readable regular file of at most :data:`MAX_PARAMS_BYTES` (a device or a huge file is refused unread)."""
    import os
    import stat

    try:
        info = os.stat(text)
    except FileNotFoundError:
        raise argparse.ArgumentTypeError(f"parameter file {text} not found") from None
    except OSError as error:
        raise argparse.ArgumentTypeError(f"cannot read parameter file {text}: {error.strerror or error}") from None
    if not stat.S_ISREG(info.st_mode):
        raise argparse.ArgumentTypeError(f"parameter file {text} is not a regular file")
    if info.st_size > MAX_PARAMS_BYTES:
        raise argparse.ArgumentTypeError(f"parameter file {text} is {info.st_size} bytes, more than "
                                         f"{MAX_PARAMS_BYTES} (a parameter file is a few kB)")
    return text
