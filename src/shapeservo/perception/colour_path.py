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
from dataclasses import dataclass, is_dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError
from shapeservo.perception import _colour_core
from shapeservo.perception.types import CentrelineResult, Status, doubted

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
    beyond_widths : float
        How far past each end (from half a width past its tip) the image is looked at along
        the path's direction there (0: not at all).
    beyond_fraction : float
        The colour of the cable's last stretch over at least this fraction of the samples
        past an end is a doubt: the cable goes on where the path stops.
    """

    max_chroma: float = 0.14
    max_brightness_ratio: float = 2.5
    min_run_widths: float = 1.5
    min_brightness: float = 40.0
    beyond_widths: float = 3.0
    beyond_fraction: float = 0.8

    def __post_init__(self) -> None:
        for name in ("max_chroma", "min_run_widths", "min_brightness", "beyond_widths"):
            check_positive(getattr(self, name), name, allow_zero=name == "beyond_widths")
        r, f = self.max_brightness_ratio, self.beyond_fraction
        if check_positive(r, "max_brightness_ratio") <= 1:
            raise ConfigError(f"max_brightness_ratio must be > 1, got {r!r}")
        if not check_positive(f, "beyond_fraction") <= 1:
            raise ConfigError(f"beyond_fraction must be in (0, 1], got {f!r}")


DEFAULT_CHECK = ColourCheck()


def _width(width: float) -> float:
    return max(float(width) if math.isfinite(width) else 5.0, 3.0)


def path_colours(
    rgb: NDArray[np.uint8], points: NDArray, width: float
) -> tuple[NDArray[np.float32], float]:
    """The colours along ``points`` (K, 2) px of a cable ``width`` px wide: ``(colours (n, 3)
    float32 RGB, NaN where a sample leaves the image; the sample spacing, px)``."""
    w = _width(width)
    c, t, step = _centres(points, w)
    return _sample(rgb, c, np.column_stack([-t[:, 1], t[:, 0]]), w), step


def _centres(points: NDArray, w: float) -> tuple[NDArray, NDArray, float]:
    """Sample centres along ``points`` every third of the width ``w`` px: ``(centres (n, 2)
    px, unit tangents (n, 2), the spacing px)``."""
    step = max(1.0, w / 3.0)
    p = np.asarray(points, np.float64)
    seg = np.hypot(*np.diff(p, axis=0).T)
    keep = np.concatenate(([True], seg > 1e-9))
    p = p[keep]
    s = np.concatenate(([0.0], np.cumsum(seg[seg > 1e-9])))
    q = np.linspace(0.0, s[-1], max(2, int(s[-1] / step) + 1))
    if len(p) >= 4 and np.all(np.isfinite(p)) and np.all(np.diff(s) > 0):
        # a cubic through the points (their chords would cut across bends): scipy's natural
        # CubicSpline, computed as scipy does (bit for bit) without its set-up
        c = _colour_core.natural_spline(s, p, q)
    elif len(p) >= 4:
        c = CubicSpline(s, p, bc_type="natural")(q)  # which refuses such points
    else:
        c = np.column_stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])])
    t = np.gradient(c, axis=0)
    t /= np.maximum(np.hypot(*t.T), 1e-9)[:, None]
    return c, t, step


def _sample(rgb: NDArray, c: NDArray, nrm: NDArray, w: float) -> NDArray[np.float32]:
    """Median colour (float32 RGB) of three pixels across each centre ``c`` (n, 2) px, along
    its unit normal, within a quarter width, bilinear; NaN where a sample leaves the image."""
    # contiguous arrays: one compiled version of the kernel (no copy when they are already)
    c, nrm = (np.ascontiguousarray(v, np.float64) for v in (c, nrm))
    return _colour_core.sample_path(np.ascontiguousarray(rgb), c, nrm, float(w))


def _limits(chk: ColourCheck) -> tuple[float, float, float, float]:
    """The thresholds of ``chk`` as the kernels take them (``_colour_core._differs``)."""
    r = chk.max_brightness_ratio
    return r, 1.0 / r, chk.min_brightness, chk.max_chroma**2


def _end_run(c: NDArray, tip: int, need: int, inner: int, chk: ColourCheck) -> int | None:
    """The first ``k`` (samples) such that the end stretch ``c[tip:k]`` (at least ``need``
    long) and the next ``inner`` samples inward differ in colour, each from the other's
    median (the end stretch: its mean), in >= 80 % of their samples; None when there is
    none in the path's first half. Samples outside the image (NaN) count as agreeing."""
    ks = np.arange(tip + need, len(c) // 2 - inner + 1)
    ks = ks[:: max(1, len(ks) // 32)]  # at most ~32 candidate boundaries
    if not len(ks):
        return None
    k = _colour_core.end_run(np.ascontiguousarray(c), tip, ks, inner, *_limits(chk))
    return int(k) if k >= 0 else None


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
    centres, tan, step = _centres(p, w)
    cols = _sample(rgb, centres, np.column_stack([-tan[:, 1], tan[:, 0]]), w)
    tip = math.ceil(w / step)
    need = math.ceil(check.min_run_widths * w / step)
    inner = math.ceil(3.0 * w / step)
    doubts = []
    if not np.any(np.all(np.isfinite(cols), axis=1)):
        return []
    for name, c in (("gripper", cols), ("far", cols[::-1])):
        k = _end_run(c, tip, need, inner, check)
        if k is not None:
            doubts.append(
                f"the last {(k - tip) * step:.0f} px at its {name} end are of another "
                "colour than the cable before them (the path runs onto another object?)"
            )
        else:
            cs, ts = (centres, -tan) if name == "gripper" else (centres[::-1], tan[::-1])
            gone = _goes_on(rgb, cs[0], ts[:tip].mean(axis=0), c, w, step, check)
            if gone is not None:
                doubts.append(
                    f"the cable's colour goes on {gone:.0f} px past its {name} end (the "
                    "mask lost the rest of the cable?)"
                )
    return doubts


def _goes_on(
    rgb: NDArray,
    tip: NDArray,
    d: NDArray,
    cols: NDArray,
    w: float,
    step: float,
    chk: ColourCheck,
) -> float | None:
    """How far (px) the colour of the path's first stretch (``cols``, sampled from ``tip``)
    goes on past ``tip`` as a tube, followed step by step from the path's outward direction
    ``d`` there (a cable bends: a straight line would leave a thin one within a few widths);
    None when it does not, or when the frame ends first (a cable running off the frame).

    The tube is followed over ``beyond_widths`` widths (a width counted as at least 5 px, so
    that a thin cable is followed over more pixels than a mask's hole); at each step of a
    third of a width (>= 2 px) the centre may move sideways by up to half a step (bends down
    to a radius of about a width; the direction is the mean of the last move and the one
    before), to the candidate nearest the cable's chromaticity, keeping the cable's colour
    there while the image a width beside it on at least one side is not of that colour (a
    tube, not a blob or a desk of the cable's colour). A step without such a candidate goes
    on straight; the cable goes on when >= ``beyond_fraction`` of the steps found it."""
    if chk.beyond_widths <= 0:
        return None
    n = float(np.hypot(*d))
    if n < 1e-6:
        return None
    d = d / n
    i0 = math.ceil(w / step)
    near = cols[i0 : max(i0 + 1, int(4.0 * w / step))]
    near = near[np.all(np.isfinite(near), axis=1)]
    if not len(near):
        return None
    ref = np.median(near, axis=0)
    step = max(step, 2.0)  # steps of a pixel: the direction would follow pixel noise
    pos = tip + (0.5 * w + 1.0 - step) * d
    c_ref = ref / max(float(ref.sum()), 1e-6)
    n_steps = math.ceil(chk.beyond_widths * max(w, 5.0) / step)
    hits, misses = _colour_core.walk_tube(
        np.ascontiguousarray(rgb),
        pos,
        d,
        ref.astype(np.float64),
        c_ref,
        w,
        step,
        n_steps,
        (1.0 - chk.beyond_fraction) * n_steps,
        *_limits(chk),
    )
    if hits >= chk.beyond_fraction * n_steps:
        return float((hits + misses) * step)
    return None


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
    return doubted(result, msg, min_confidence)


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
    if is_dataclass(colour) and all(
        hasattr(colour, k) for k in ("min_blob_px", "max_hole_px", "open_px")
    ):  # the range alone: a clean-up of a 1-row image of samples would erase it
        colour = replace(colour, min_blob_px=0, max_hole_px=0, open_px=0)
    return float(np.mean(np.asarray(colour(img), bool)))
