"""Argparse types of the command line: bounded integers and numbers.

A value out of its bounds is refused by the parser, so the CLI's one ``shapeservo: error:``
line names the option, the value and what it takes, before any work.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["int_in", "number_in"]


def _shown(text: str) -> str:
    return repr(text) if len(text) <= 40 else repr(text[:36]) + "..."


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: an integer in ``[lo, hi]``."""
    want = f"an integer in [{lo}, {hi}]"

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {want}, got {_shown(text)}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be {want}, got {_shown(text)}")
        return v

    return parse


def number_in(lo: float, hi: float, *, low_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``low_open``)."""
    want = f"a number in {'(' if low_open else '['}{lo:g}, {hi:g}]"
    if low_open and lo == 0:
        want = f"a positive number (at most {hi:g})"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {want}, got {_shown(text)}") from None
        ok = math.isfinite(v) and (lo < v if low_open else lo <= v) and v <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"must be {want}, got {_shown(text)}")
        return v

    return parse
