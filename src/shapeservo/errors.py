"""Named exceptions of shapeservo.

Every error raised at the door of a public function is one of these, and its message names
the bad value and what was expected. A message reaches the user as one line
(:func:`one_line`), and so do shapeservo's warnings (:func:`show_own_warnings`).
"""

from __future__ import annotations

import re
import sys
import warnings
from pathlib import Path
from typing import Any

#: Longest message shown, characters (a huge value is cut, not echoed whole).
MAX_MESSAGE = 300


class ShapeServoError(Exception):
    """Base class of every error raised by shapeservo."""


class ConfigError(ShapeServoError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class ShapeError(ShapeServoError, ValueError):
    """An array has the wrong shape, dtype or contains non-finite values."""


class LimitError(ConfigError):
    """Joint velocity limits are malformed (must satisfy ``u_min < 0 < u_max``)."""


class SimulationError(ShapeServoError, RuntimeError):
    """The physics simulation became unstable (NaN or blow-up)."""


class EpisodeError(ShapeServoError, RuntimeError):
    """An episode could not finish: its world raised. The message names the world factory,
    the exception and how far the episode got; ``log`` holds the log rows of the steps that
    ran (a DataFrame, or ``None``). The command line's exit status for it is
    :attr:`exit_status` (1: the work started and failed, not bad input)."""

    exit_status = 1

    def __init__(self, message: str, log: Any = None) -> None:
        super().__init__(message)
        self.log = log


def one_line(text: str) -> str:
    """``text`` on one line, at most :data:`MAX_MESSAGE` characters."""
    line = " ".join(str(text).split())
    return line if len(line) <= MAX_MESSAGE else line[: MAX_MESSAGE - 4] + " ..."


#: Numpy's floating-point warnings ("invalid value encountered in divide", ...): the code
#: that meets them handles the NaN or inf; they say nothing a user can act on.
_FP_WARNING = re.compile(
    r"(invalid value|divide by zero|overflow|underflow) encountered|Mean of empty slice|"
    r"Degrees of freedom <= 0|All-NaN"
)
_PACKAGE = str(Path(__file__).resolve().parent)


def show_own_warnings() -> None:
    """From now on, shapeservo's warnings are one ``shapeservo: warning: ...`` line each (once
    per message) and every other warning (third-party libraries, numpy's floating-point
    ones) is not shown. The CLI does this for its command (:func:`main`); a benchmark's
    worker processes do it for themselves."""
    shown: set[str] = set()

    def show(message: Any, category: Any, filename: str, lineno: int, *rest: Any) -> None:
        text = str(message)
        try:
            ours = str(Path(filename).resolve()).startswith(_PACKAGE)
        except (OSError, ValueError):
            ours = False
        if not ours or _FP_WARNING.search(text) or text in shown:
            return
        shown.add(text)
        print(f"shapeservo: warning: {one_line(text)}", file=sys.stderr)

    warnings.simplefilter("always")
    warnings.showwarning = show
