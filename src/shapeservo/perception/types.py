"""Result types of the perception module."""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray


class Status(enum.Enum):
    """What a centreline result is good for.

    ``OK``
        one cable, ordered end to end, confidence at or above the threshold.
    ``GAP``
        one cable seen in several pieces (occlusion); the pieces were chained and the gaps
        bridged by smooth interpolation. ``points`` is filled; ``gap_px`` says how much of
        the length was bridged.
    ``LOW_CONFIDENCE``
        a path was found (``points`` is filled) but it is doubtful: an ambiguous crossing,
        parts of the mask left unexplained, a jump or flip against the previous frame, ...
    ``NO_OBJECT``
        nothing (or only specks) in the mask. ``points`` is NaN.
    ``SEVERAL_OBJECTS``
        pieces that cannot be one cable (too many, too far apart, or the skeleton has more
        ends than one cable can have). ``points`` is NaN.
    ``BAD_INPUT``
        the foreground is not a thin curve (e.g. most of the frame is foreground, or a blob).
        ``points`` is NaN.
    """

    OK = "ok"
    GAP = "gap"
    LOW_CONFIDENCE = "low_confidence"
    NO_OBJECT = "no_object"
    SEVERAL_OBJECTS = "several_objects"
    BAD_INPUT = "bad_input"


#: Statuses that come with a filled ``points`` array.
WITH_POINTS = frozenset({Status.OK, Status.GAP, Status.LOW_CONFIDENCE})


@dataclass(frozen=True)
class CentrelineResult:
    """The ordered centreline of one cable in one image.

    Attributes
    ----------
    points : (N, 2) float64, read-only
        Pixel coordinates ``(x, y) = (column, row)`` (centre of the top-left pixel at
        ``(0, 0)``), equally spaced along the arc length, ordered gripper end first.
        Filled when ``status`` is ``OK``, ``GAP`` or ``LOW_CONFIDENCE``; all NaN otherwise.
    status : Status
        See :class:`Status`.
    confidence : float
        In ``[0, 1]``; 0 when there are no points.
    length_px : float
        Arc length of the polyline, px (NaN without points).
    width_px : float
        Estimated cable width, px (NaN when unknown).
    n_components : int
        Connected foreground pieces kept after removing specks.
    n_crossings : int
        Crossings resolved on the path.
    gap_px : float
        Length bridged over gaps between pieces, px.
    time_ms : float
        Wall time of the extraction, ms.
    message : str
        Human-readable reason for the status.
    """

    points: NDArray[np.float64]
    status: Status
    confidence: float
    length_px: float = float("nan")
    width_px: float = float("nan")
    n_components: int = 0
    n_crossings: int = 0
    gap_px: float = 0.0
    time_ms: float = 0.0
    message: str = ""

    @property
    def ok(self) -> bool:
        """``True`` iff ``status`` is :attr:`Status.OK`."""
        return self.status is Status.OK

    @property
    def has_points(self) -> bool:
        """``True`` iff ``points`` is filled (``OK``, ``GAP`` or ``LOW_CONFIDENCE``)."""
        return self.status in WITH_POINTS


def empty_result(
    n_points: int, status: Status, message: str, time_ms: float = 0.0, n_components: int = 0
) -> CentrelineResult:
    """A result without points (all NaN)."""
    pts = np.full((n_points, 2), np.nan)
    pts.flags.writeable = False
    return CentrelineResult(
        pts, status, 0.0, n_components=n_components, time_ms=time_ms, message=message
    )


def doubted(result: CentrelineResult, message: str, min_confidence: float) -> CentrelineResult:
    """``result`` made ``LOW_CONFIDENCE`` with ``message``: its confidence is lowered under
    ``min_confidence`` (to ``0.99 min_confidence`` at most), so status and confidence agree."""
    return replace(
        result,
        status=Status.LOW_CONFIDENCE,
        confidence=min(result.confidence, 0.99 * min_confidence),
        message=message,
    )
