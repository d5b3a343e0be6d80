"""The image's colours along a path: doubts a mask of every cable cannot raise, and picking
the calibrated cable among several.

A mask of every cable (the learned segmenter's) says nothing about which object a pixel
belongs to: a path can run at its end onto a touching object (another cable, the cable's own
shadow) or turn at a crossing onto another cable and follow it to its end. The image still
shows it: a cable keeps its chromaticity along its length (shading, a shadow or a brighter
light change its brightness, not the ratios of its channels), so a path whose **end stretch**
(from a width inside the tip, at least ``min_run_widths`` widths long) is of another colour
than the stretch of the path just before it (over three widths) ran onto something else
there (:func:`colour_doubts`). Gradual changes of light along the cable pass: the stretch is
compared with its neighbour, not with the whole path.

With a calibrated colour range (``shapeservo perception calibrate``), :func:`colour_fraction`
says how much of a path is of the calibrated cable's colour, which
:func:`~shapeservo.perception.multi.pick_cable` uses to choose among the cables of the mask.

Colours are sampled every third of a width along a cubic spline through the path's points
(their chords would cut across bends), each the median of three pixels across it within a
quarter width of the centreline (a highlight stripe does not decide).
Pixel coordinates are ``(x, y) = (column, row)``; images are ``(H, W, 3)`` uint8 RGB.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from shapeservo.errors import ConfigError
from shapeservo.perception.types import CentrelineResult, Status

__all__ = ["ColourCheck", "check_colours", "colour_doubts", "colour_fraction", "path_colours"]


@dataclass(frozen=True)
class ColourCheck:
    """Thresholds of :func:`colour_doubts` (lengths in cable widths, a width >= 3 px).

    Attributes
    ----------
    max_chroma : float
        Largest chromaticity distance (Euclidean, of ``(r, g, b) / (r + g + b)``) between
        two stretches of one cable (orange against red: about 0.15; against grey: 0.4).
    max_brightness_ratio : float
        Largest brightness ratio (mean of the channels) between two stretches of one cable
        (a cast shadow darkens a cable to about 40 %).
    min_run_widths : float
        An end stretch of another colour at least this long is a doubt.
    min_brightness : float
        Samples darker than this (0..255) have no reliable chromaticity: they are compared
        by brightness only.
    """

    max_chroma: float = 0.14
    max_brightness_ratio: float = 2.5
    min_run_widths: float = 1.5
    min_brightness: float = 40.0

    def __post_init__(self) -> None:
        for name in ("max_chroma", "min_run_widths", "min_brightness"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < math.inf:
                raise ConfigError(f"{name} must be a finite number > 0, got {v!r}")
        r = self.max_brightness_ratio
        if isinstance(r, bool) or not isinstance(r, int | float) or not 1 < r < math.inf:
            raise ConfigError(f"max_brightness_ratio must be a finite number > 1, got {r!r}")


DEFAULT_CHECK = ColourCheck()


def _width(width: float) -> float:
    return max(float(width) if math.isfinite(width) else 5.0, 3.0)


def path_colours(
    rgb: NDArray[np.uint8], points: NDArray, width: float
) -> tuple[NDArray[np.float32], float]:
    """The colours along ``points`` (K, 2) px of a cable ``width`` px wide: ``(colours (n, 3)
    float32 RGB, NaN where a sample leaves the image; the sample spacing, px)``."""
    w = _width(width)
    step = max(1.0, w / 3.0)
    p = np.asarray(points, np.float64)
    seg = np.hypot(*np.diff(p, axis=0).T)
    keep = np.concatenate(([True], seg > 1e-9))
    p = p[keep]
    s = np.concatenate(([0.0], np.cumsum(seg[seg > 1e-9])))
    q = np.linspace(0.0, s[-1], max(2, int(s[-1] / step) + 1))
    if len(p) >= 4:  # a cubic through the points: their chords would cut across bends
        c = CubicSpline(s, p, bc_type="natural")(q)
    else:
        c = np.column_stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])])
    t = np.gradient(c, axis=0)
    t /= np.maximum(np.hypot(*t.T), 1e-9)[:, None]
    nrm = np.column_stack([-t[:, 1], t[:, 0]])
    offs = np.array([-0.25 * w, 0.0, 0.25 * w])
    xy = (c[:, None, :] + offs[None, :, None] * nrm[:, None, :]).astype(np.float32)
    vals = cv2.remap(
        np.ascontiguousarray(rgb, np.uint8).astype(np.float32),
        xy[..., 0],
        xy[..., 1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0),
    )
    out = np.median(vals, axis=1).astype(np.float32)
    h, wd = rgb.shape[:2]
    inside = (xy[..., 0] >= 0) & (xy[..., 0] <= wd - 1) & (xy[..., 1] >= 0) & (xy[..., 1] <= h - 1)
    out[~inside.all(axis=1)] = np.nan
    return out, step


def _differs(cols: NDArray, ref: NDArray, chk: ColourCheck) -> NDArray[np.bool_]:
    """Whether each colour of ``cols`` (n, 3) is not the colour ``ref`` (3,)."""
    b = cols.mean(axis=1)
    b_ref = max(float(ref.mean()), 1.0)
    ratio = np.maximum(b, 1.0) / b_ref
    far = (ratio > chk.max_brightness_ratio) | (ratio < 1.0 / chk.max_brightness_ratio)
    lit = (b >= chk.min_brightness) & (b_ref >= chk.min_brightness)
    chroma = cols / np.maximum(cols.sum(axis=1, keepdims=True), 1e-6)
    dc = np.linalg.norm(chroma - ref / (3.0 * b_ref), axis=1)
    return far | (lit & (dc > chk.max_chroma))


def colour_doubts(
    rgb: NDArray[np.uint8], points: NDArray, width: float, check: ColourCheck = DEFAULT_CHECK
) -> list[str]:
    """Reasons the image gives against the path ``points`` (gripper end first) of a cable of
    ``width`` px: an end stretch of another colour than the path before it (see the
    module); empty when the colours agree or the path is too short to tell."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
        return []
    w = _width(width)
    cols, step = path_colours(rgb, p, w)
    tip = math.ceil(w / step)
    need = math.ceil(check.min_run_widths * w / step)
    inner = math.ceil(3.0 * w / step)
    doubts = []
    for name, c in (("gripper", cols), ("far", cols[::-1])):
        for k in range(tip + need, len(c) // 2 - inner + 1):
            a, b = c[tip:k], c[k : k + inner]
            a = a[np.all(np.isfinite(a), axis=1)]
            b = b[np.all(np.isfinite(b), axis=1)]
            if len(a) <= need // 2 or len(b) <= inner // 2:
                continue
            if (
                np.mean(_differs(a, np.median(b, axis=0), check)) >= 0.8
                and np.mean(_differs(b, np.median(a, axis=0), check)) >= 0.8
            ):
                doubts.append(
                    f"the last {(k - tip) * step:.0f} px at its {name} end are of another "
                    "colour than the cable before them (the path runs onto another object?)"
                )
                break
    return doubts


def check_colours(
    rgb: NDArray[np.uint8],
    result: CentrelineResult,
    check: ColourCheck = DEFAULT_CHECK,
    min_confidence: float = 0.5,
) -> CentrelineResult:
    """``result`` made ``LOW_CONFIDENCE`` (confidence under ``min_confidence``, the reasons
    first in its message) when :func:`colour_doubts` finds any; unchanged otherwise and when
    it is not usable (``OK``/``GAP``)."""
    if result.status not in (Status.OK, Status.GAP):
        return result
    doubts = colour_doubts(rgb, result.points, result.width_px, check)
    if not doubts:
        return result
    msg = "; ".join(doubts) + ("" if result.message == "ok" else "; " + result.message)
    return replace(
        result,
        status=Status.LOW_CONFIDENCE,
        confidence=min(result.confidence, 0.99 * min_confidence),
        message=msg,
    )


def colour_fraction(
    rgb: NDArray[np.uint8],
    points: NDArray,
    width: float,
    colour: Callable[[NDArray[np.uint8]], NDArray],
) -> float:
    """The fraction of the path ``points`` whose colour ``colour`` keeps: a pixelwise
    segmenter (a calibrated :class:`~shapeservo.perception.HSVSegmenter` or
    :class:`~shapeservo.perception.LabSegmenter`), run on the path's sampled colours."""
    cols, _ = path_colours(rgb, points, width)
    cols = cols[np.all(np.isfinite(cols), axis=1)]
    if not len(cols):
        return 0.0
    img = np.clip(np.round(cols), 0, 255).astype(np.uint8)[None]
    return float(np.mean(np.asarray(colour(img), bool)))
