"""What went wrong in a configured episode, said once.

- :func:`world_errors`: a world (a user's
  ``package.module:callable``, or a simulator) raised while the episode was set up or
  ran. The loop stopped the arm on its way out (``world.stop()``,
  :mod:`shapeservo.loop.stopping`); here the world that raised is stopped (again), or,
  without ``stop``, sent zero velocity for one period. The
  :class:`~shapeservo.errors.EpisodeError` names the world factory, the exception and how
  far the episode got, and holds the log rows of the steps that ran (:class:`KeptRows`),
  which ``shapeservo run`` writes as an incomplete results folder.
- :class:`SegmenterWatch`: a user's segmenter (``module:function``) that raises makes its
  frame bad input (the arm is held), frame after frame until the watchdog; the watch keeps
  the first exception and counts them, so the summary can say why, once, and so can an
  error on a perception that kept failing (:func:`perception_said`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from shapeservo.errors import ConfigError, EpisodeError, ShapeServoError
from shapeservo.loop.observer import StepObserver, StepView

__all__ = ["KeptRows", "SegmenterWatch", "perception_said", "world_errors"]


class KeptRows:
    """A :class:`~shapeservo.loop.observer.StepObserver` that keeps every step's log row
    and passes everything on to ``inner`` (the caller's observer, if any)."""

    def __init__(self, inner: StepObserver | None = None) -> None:
        self.inner = inner
        self.wants_frames = bool(inner is not None and inner.wants_frames)
        self.rows: list[Mapping[str, Any]] = []

    def started(self, info: Mapping[str, Any]) -> None:
        if self.inner is not None:
            self.inner.started(info)

    def step(self, view: StepView) -> None:
        self.rows.append(view.row)
        if self.inner is not None:
            self.inner.step(view)


def _raiser(exc: BaseException, world: Any, truth: Any) -> Any:
    """The world (``world``, its ground truth ``truth``, or a twin of ``world``'s class)
    through whose method ``exc``, or an exception it was raised from, went last; ``None``
    when it came from elsewhere."""
    found = None
    seen: BaseException | None = exc
    while seen is not None and found is None:
        tb = seen.__traceback__
        while tb is not None:
            owner = tb.tb_frame.f_locals.get("self")
            if owner is not None and (
                owner is world or owner is truth or isinstance(owner, type(world))
            ):
                found = owner
            tb = tb.tb_next
        seen = seen.__cause__
    return found


def _said(exc: BaseException) -> str:
    """``Type: message`` of ``exc`` on one line, the message cut to 120 characters."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text if len(text) <= 120 else text[:116] + ' ...'}"


def _hold(arm: Any, dt: float | None, failure: str) -> str:
    """Hold ``arm`` after a world failed with ``failure`` (:func:`_said`); say how: its
    ``stop()`` (again, after the loop's), else zero velocity for one period ``dt`` (s)."""
    stop = getattr(arm, "stop", None)
    try:
        if stop is not None:
            stop()
            return "the arm was stopped (world.stop())"
        arm.step(np.zeros(np.size(arm.q)), dt)
    except Exception as exc:
        again = _said(exc)
        how = "stopped" if stop is not None else "sent zero velocity"
        return f"the arm could not be {how}: " + (
            "the world raised again" if again == failure else again
        )
    return "zero velocity was commanded"


def _failure(
    exc: BaseException,
    spec: str,
    world: Any,
    truth: Any = None,
    rows: Sequence[Mapping[str, Any]] | None = None,
    dt: float | None = None,
) -> EpisodeError | None:
    """The :class:`~shapeservo.errors.EpisodeError` of ``exc`` when a world raised it (the
    episode's ``world``, its ground truth ``truth`` or a twin of it), after holding that
    world's arm; ``None`` when ``exc`` came from elsewhere. ``spec`` names the world
    factory; ``rows`` are the log rows of the steps that ran (``None``: the episode was
    being set up); ``dt`` is the control period, s. A ConfigError (bad input, already one
    line naming the value) stays itself."""
    owner = None if isinstance(exc, ConfigError) else _raiser(exc, world, truth)
    if owner is None:
        return None
    failure = _said(exc)
    held = _hold(owner if isinstance(owner, type(world)) else world, dt, failure)
    k = len(rows or ())
    if rows is None:
        when = "while the episode was set up"
    else:
        when = f"after {k} steps (t = {k * (dt or 0.0):.2f} s)" if k else "before the first step"
    log = None if rows is None else pd.DataFrame(list(rows))
    return EpisodeError(f"world {spec!r} raised {failure} {when}; {held}", log=log)


@contextmanager
def world_errors(
    spec: str, world: Any, truth: Any = None, kept: KeptRows | None = None, dt: float | None = None
) -> Iterator[None]:
    """Inside the block, an exception a world raises becomes an
    :class:`~shapeservo.errors.EpisodeError`, after the world's arm is held (see
    :func:`_failure`; ``kept``: the steps that ran, ``None`` while the episode is set up)."""
    try:
        yield
    except Exception as exc:
        rows = None if kept is None else kept.rows
        failed = _failure(exc, spec, world, truth, rows, dt)
        if failed is None:
            raise
        raise failed from exc


class SegmenterWatch:
    """A user's segmenter that remembers why it failed: the first exception's message
    (``first``) and the number of frames that raised (``failures``). The exception still
    goes on to the tracker, which makes the frame bad input, as without the watch.

    ``__slots__``: the exploration cache takes it from the episode's fresh perceiver, as it
    is (:mod:`.explore_cache`), so the episode's watch is the one that counts.
    """

    __slots__ = ("failures", "first", "inner")
    pixelwise = False  # as a user's FunctionSegmenter: it sees the whole frame

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.failures = 0
        self.first: str | None = None

    @classmethod
    def of(cls, perception: Any) -> SegmenterWatch | None:
        """A watch on the user segmenter of ``perception`` (a PerceptionConfig); ``None``
        when its segmenter is a built-in one."""
        if ":" not in str(perception.segmenter):
            return None
        return cls(perception.make_segmenter())

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        try:
            return self.inner(rgb)
        except Exception as exc:
            self.failures += 1
            if self.first is None:
                own = isinstance(exc, ShapeServoError)  # FunctionSegmenter names itself
                self.first = str(exc) if own else f"{type(exc).__name__}: {exc}"
            raise


@contextmanager
def perception_said(watch: Callable[[], SegmenterWatch | None]) -> Iterator[None]:
    """Inside the block, shapeservo's own error on a perception that kept failing
    (``perception failed 10 frames in a row: bad_input``) also says what the user's
    segmenter raised (``watch()``: the episode's watch, ``None`` without one)."""
    try:
        yield
    except ShapeServoError as exc:
        w = watch()
        why = None if w is None else w.first
        if why is None or type(exc) is not ShapeServoError or why in str(exc):
            raise
        raise ShapeServoError(f"{exc}; {why}") from exc
