"""Input validation helpers shared by every public entry point."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, LimitError, ShapeError


def as_vector(
    x: ArrayLike, name: str, size: int | None = None, finite: bool = True
) -> NDArray[np.float64]:
    """Return ``x`` as a 1-D float64 array, or raise :class:`ShapeError` naming ``name``."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be an array of numbers, got {x!r}") from exc
    if a.ndim != 1:
        raise ShapeError(f"{name} must be 1-D, got shape {a.shape}")
    if size is not None and a.shape[0] != size:
        raise ShapeError(f"{name} must have length {size}, got {a.shape[0]}")
    if finite and not np.all(np.isfinite(a)):
        raise ShapeError(f"{name} must be finite, got {a}")
    return a


def as_matrix(
    x: ArrayLike,
    name: str,
    shape: tuple[int | None, int | None] = (None, None),
    finite: bool = True,
) -> NDArray[np.float64]:
    """Return ``x`` as a 2-D float64 array of the given shape (``None`` = any)."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be an array of numbers, got {x!r}") from exc
    if a.ndim != 2:
        raise ShapeError(f"{name} must be 2-D, got shape {a.shape}")
    for axis, want in enumerate(shape):
        if want is not None and a.shape[axis] != want:
            raise ShapeError(f"{name} must have shape {shape}, got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ShapeError(f"{name} must be finite")
    return a


#: Largest joint speed a velocity limit may name, rad/s (a fast industrial arm: ~6 rad/s).
MAX_JOINT_SPEED = 10.0


def short(value: Any, width: int = 48) -> str:
    """``repr(value)`` cut to about ``width`` characters (messages stay one short line)."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 5] + " ...)"


def check_limits(
    u_min: ArrayLike, u_max: ArrayLike, max_speed: float | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Validate per-joint asymmetric limits ``u_min < 0 < u_max`` and return float64 copies.

    With ``max_speed`` (rad/s, e.g. :data:`MAX_JOINT_SPEED` for a user's configuration) the
    limits must also lie within ``+-max_speed``.
    """
    lo = as_vector(u_min, "u_min")
    hi = as_vector(u_max, "u_max")
    if lo.shape != hi.shape:
        raise LimitError(f"u_min and u_max must have the same length, got {lo.size} and {hi.size}")
    if lo.size == 0:
        raise LimitError("limits must name at least one joint")
    if np.any(lo >= 0):
        raise LimitError(f"every u_min must be < 0 (rad/s), got u_min = {lo}")
    if np.any(hi <= 0):
        raise LimitError(f"every u_max must be > 0 (rad/s), got u_max = {hi}")
    for name, v in (("u_min", -lo), ("u_max", hi)):
        if max_speed is not None and np.any(v > max_speed):
            j = int(np.argmax(v > max_speed))
            raise LimitError(
                f"velocity limits must lie within +-{max_speed:g} rad/s, got "
                f"{name}[{j}] = {(lo if name == 'u_min' else hi)[j]:.3g}"
            )
    return lo.copy(), hi.copy()


def check_positive(value: float, name: str, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (or >= 0), else raise ConfigError."""
    try:
        v = float(value)
    except OverflowError:  # an integer too large for a float (a JSON or YAML 10**400)
        v = math.inf
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a number, got {short(value)}") from exc
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        want = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be finite and {want}, got {short(value)}")
    return v


def check_at_most(value: float, limit: float, name: str, unit: str = "") -> float:
    """Return ``value`` if it is at most ``limit``, else raise ConfigError naming both."""
    if float(value) > limit:
        raise ConfigError(f"{name} must be at most {limit:g}{unit}, got {short(value)}")
    return float(value)


#: Largest magnitude of a finite number in a configuration file (a Young's modulus of steel
#: is 2e11 Pa); larger ones are typos or attacks, refused before any work.
MAX_CONFIG_NUMBER = 1e12
#: Largest magnitude of an integer in a configuration file (a 64-bit seed).
MAX_CONFIG_INT = 2**63 - 1


def _expected(value: Any, hint: Any, name: str) -> str | None:
    """What ``hint`` expects when ``value`` does not match it, else ``None``.

    A nested dataclass given as a table is checked with :func:`check_table` (which raises).
    """
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any or hint is object:
        return None
    if hint is bool:
        return None if isinstance(value, bool | np.bool_) else "true or false"
    if hint is int:
        ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
        if ok and abs(int(value)) > MAX_CONFIG_INT:
            return f"an integer of at most {MAX_CONFIG_INT} in size"
        return None if ok else "an integer"
    if hint is float:
        ok = isinstance(value, int | float | np.integer | np.floating)
        if not ok or isinstance(value, bool):
            return "a number"
        if isinstance(value, int | np.integer):  # exact: float() of a huge int overflows
            big = abs(int(value)) > MAX_CONFIG_NUMBER
        else:  # nan and inf are left to the class, which asks for a finite number
            big = math.isfinite(value) and abs(float(value)) > MAX_CONFIG_NUMBER
        return f"a number of at most {MAX_CONFIG_NUMBER:g} in size" if big else None
    if hint is str:
        if isinstance(value, str) and not value.strip():
            return "a non-empty string"
        return None if isinstance(value, str) else "a string"
    if hint is type(None):
        return None if value is None else "none"
    if origin is typing.Literal:
        ok = any(type(value) is type(a) and value == a for a in args)
        return None if ok else f"one of {list(args)}"
    if origin is typing.Union or origin is types.UnionType:
        wants = [_expected(value, a, name) for a in args]
        return None if None in wants else " or ".join(w for w in wants if w)
    if origin in (tuple, list) or origin is Sequence:
        if isinstance(value, str) or not isinstance(value, list | tuple):
            return "a list"
        if origin is tuple and args and args[-1] is not Ellipsis and len(args) != len(value):
            return f"a list of {len(args)}"
        for i, v in enumerate(value):
            a = args[0] if origin is not tuple or args[-1] is Ellipsis else args[i]
            want = _expected(v, a, f"{name}[{i}]") if args else None
            if want is not None:
                return f"a list ({name}[{i}] must be {want})"
        return None
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return None
        if isinstance(value, Mapping):
            check_table(hint, value, name)
            return None
        return "a table"
    if origin in (dict, Mapping) or hint in (dict, Mapping):
        return None if isinstance(value, Mapping) else "a table"
    return None  # a type this check does not know: the class checks it


def check_table(cls: type, table: Mapping[str, Any], where: str = "") -> None:
    """Check the types of the keys of ``table`` against the fields of dataclass ``cls``.

    Booleans are only ``true``/``false`` (no strings, no numbers), integers are whole
    numbers (not booleans), numbers are not strings, lists are lists; nested dataclasses
    are checked table by table. Keys that are not fields are left to the class (which
    refuses them). Raises :class:`ConfigError` naming the key (``where.key``), what it
    expects and the value.
    """
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # an annotation that cannot be resolved: the class checks itself
        return
    if not isinstance(table, Mapping):
        return
    for key, value in table.items():
        if key not in hints:
            continue
        name = f"{where}.{key}" if where else str(key)
        want = _expected(value, hints[key], name)
        if want is not None:
            raise ConfigError(f"{name} must be {want}, got {short(value)}")


def check_call_args(func: Any, params: Mapping[str, Any], where: str) -> None:
    """Check the types of the keyword arguments ``params`` against ``func``'s annotations
    (as :func:`check_table` does for a dataclass); unannotated or unknown names pass."""
    try:
        hints = typing.get_type_hints(func)
    except Exception:  # an annotation that cannot be resolved: the callee checks itself
        return
    for key, value in params.items():
        if key not in hints or key == "return":
            continue
        name = f"{where}.{key}"
        want = _expected(value, hints[key], name)
        if want is not None:
            raise ConfigError(f"{name} must be {want}, got {short(value)}")
