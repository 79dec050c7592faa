"""The command line's option types (argparse ``type=``): each refuses a bad value in one line. Shared by
``particledyn run``'s parser and the sweep's."""

from __future__ import annotations

import argparse
import math
import re

__all__ = ["number", "integer", "positive_float", "nonnegative_float", "positive_int", "seed", "port"]


def _parsed(text: str, kind: type, noun: str):
    """``kind(text)`` (float or int), or the argument error saying that ``text`` is not ``noun``."""
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from None


def number(text: str) -> float:
    return _parsed(text, float, "a number")


def positive_float(text: str) -> float:
    value = number(text)
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def nonnegative_float(text: str) -> float:
    value = number(text)
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be finite and >= 0, got {text}")
    return value


#: An integer as the command line takes it: ASCII digits, a sign (Python's int() also takes "5_0" as 50 and
#: other scripts' digits, "５", in silence)
_INTEGER = re.compile(r"\s*[+-]?[0-9]+\s*")


def integer(text: str) -> int:
    if not _INTEGER.fullmatch(str(text)):
        hint = " (digits only: no '_' between them)" if "_" in str(text) else ""
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer{hint}")
    return int(text)


def positive_int(text: str) -> int:
    value = integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def seed(text: str) -> int:
    value = integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def port(text: str) -> int:
    value = integer(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535, got {text}")
    return value
