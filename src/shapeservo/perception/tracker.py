"""Frame-to-frame centreline tracking: orientation kept, flips and jumps rejected."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception.centreline import (
    DEFAULT_CONFIG,
    ExtractorConfig,
    _as_points,
    extract_centreline,
)
from shapeservo.perception.segment import HSVSegmenter, Segmenter
from shapeservo.perception.types import CentrelineResult, Status


def _arclen(p: NDArray) -> NDArray:
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))))


def slide_along(points: NDArray, previous: NDArray) -> float:
    """Median shift (px) of ``points`` along ``previous`` (signed, + towards its far end).

    Each point is projected onto the previous polyline; the shift is the median of the
    projected arc position minus the previous point's own arc position. A value of several
    point spacings means the indices jumped along the cable.
    """
    s_prev = _arclen(previous)
    a, b = previous[:-1], previous[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    shifts = np.empty(len(points))
    for i, q in enumerate(points):
        t = np.clip(((q - a) * d).sum(1) / dd, 0.0, 1.0)
        foot = a + t[:, None] * d
        # nearest foot within a window around the expected index (crossings make it ambiguous)
        dist = np.hypot(*(q - foot).T)
        k = int(
            np.argmin(
                dist + 0.05 * np.abs(np.arange(len(a)) - i * (len(a) / max(len(points) - 1, 1)))
            )
        )
        shifts[i] = s_prev[k] + t[k] * math.sqrt(dd[k]) - s_prev[min(i, len(s_prev) - 1)]
    return float(np.median(shifts))


class CentrelineTracker:
    """Extract the centreline frame after frame, consistently.

    Each :meth:`update` passes the previous good result to :func:`extract_centreline` (which
    keeps the orientation and breaks near-ties at crossings), then checks the new result
    against it:

    * flip: the reversed order fits the previous points better than the given order;
    * jump: the points slid along the cable by more than ``max_slide_px``;
    * motion: the mean displacement exceeds ``max_motion_px``.

    Any of these turns an ``OK`` result into ``LOW_CONFIDENCE`` (the message says which);
    the last good result is kept as reference until ``max_misses`` bad frames in a row,
    after which the tracker re-acquires from scratch.

    Parameters
    ----------
    n_points : int
        Points per centreline.
    segmenter : Segmenter or None
        Turns RGB frames into masks (default: :class:`HSVSegmenter` for the orange cable).
        Frames that are already masks (2-D) skip it.
    start_hint : (2,) array_like or None
        Pixel of the gripper end; can be updated per frame in :meth:`update`.
    max_slide_px, max_motion_px : float
        Jump and motion thresholds, px.
    max_misses : int
        Bad frames in a row before the reference is dropped.
    config : ExtractorConfig
        Passed to :func:`extract_centreline`.
    """

    def __init__(
        self,
        n_points: int = 32,
        segmenter: Segmenter | None = None,
        start_hint: ArrayLike | None = None,
        max_slide_px: float = 25.0,
        max_motion_px: float = 60.0,
        max_misses: int = 5,
        config: ExtractorConfig = DEFAULT_CONFIG,
    ) -> None:
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 2:
            raise ConfigError(f"n_points must be an integer >= 2, got {n_points!r}")
        for name, v in (("max_slide_px", max_slide_px), ("max_motion_px", max_motion_px)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a finite number > 0, got {v!r}")
        if not isinstance(max_misses, int) or max_misses < 1:
            raise ConfigError(f"max_misses must be an integer >= 1, got {max_misses!r}")
        if segmenter is not None and not callable(segmenter):
            raise ConfigError(f"segmenter must be callable rgb -> mask, got {segmenter!r}")
        self.n_points = n_points
        self.segmenter: Segmenter = segmenter if segmenter is not None else HSVSegmenter()
        self.start_hint = _as_points(start_hint, "start_hint")
        self.max_slide_px = float(max_slide_px)
        self.max_motion_px = float(max_motion_px)
        self.max_misses = max_misses
        self.config = config
        self.last_good: CentrelineResult | None = None
        self.last: CentrelineResult | None = None
        self.misses = 0

    def reset(self) -> None:
        """Forget the reference (the next frame is acquired from scratch)."""
        self.last_good = None
        self.last = None
        self.misses = 0

    def update(self, frame: NDArray, start_hint: ArrayLike | None = None) -> CentrelineResult:
        """Process one frame: an (H, W, 3) uint8 RGB image or an (H, W) bool/uint8 mask.

        ``start_hint`` (px) overrides the tracker's hint for this frame and is kept.
        """
        if not isinstance(frame, np.ndarray):
            raise ShapeError(f"frame must be a numpy array, got {type(frame).__name__}")
        if start_hint is not None:
            self.start_hint = _as_points(start_hint, "start_hint")
        if frame.ndim == 3:
            mask = self.segmenter(frame)
        elif frame.ndim == 2:
            mask = frame
        else:
            raise ShapeError(f"frame must be (H, W, 3) RGB or (H, W) mask, got shape {frame.shape}")
        prev = self.last_good.points if self.last_good is not None else None
        res = extract_centreline(mask, self.n_points, self.start_hint, prev, self.config)
        if res.has_points and prev is not None:
            res = self._check(res, prev)
        self.last = res
        if res.status in (Status.OK, Status.GAP):
            self.last_good = res
            self.misses = 0
        else:
            self.misses += 1
            if self.misses >= self.max_misses:
                self.last_good = None
        return res

    def _check(self, res: CentrelineResult, prev: NDArray) -> CentrelineResult:
        pts = res.points
        d_f = float(np.mean(np.hypot(*(pts - prev).T)))
        d_r = float(np.mean(np.hypot(*(pts[::-1] - prev).T)))
        problems = []
        if d_r < 0.8 * d_f:
            problems.append(f"index flip (reversed fits {d_r:.1f} px vs {d_f:.1f} px)")
        if d_f > self.max_motion_px:
            problems.append(f"moved {d_f:.0f} px (> {self.max_motion_px:g})")
        slide = slide_along(pts, prev)
        if abs(slide) > self.max_slide_px:
            problems.append(f"slid {slide:+.0f} px along the cable (> {self.max_slide_px:g})")
        if not problems:
            return res
        msg = "; ".join(problems) + ("" if res.message == "ok" else "; " + res.message)
        return replace(
            res, status=Status.LOW_CONFIDENCE, confidence=min(res.confidence, 0.3), message=msg
        )
