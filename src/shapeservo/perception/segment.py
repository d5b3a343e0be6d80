"""Colour image -> binary mask of the cable.

The default scene's cable is a saturated orange-red (rgba about (0.95, 0.35, 0.1)) on a grey
or blue background; :func:`segment_hsv` thresholds it in HSV (OpenCV convention: hue
0..179, saturation and value 0..255; a hue range with ``lower > upper`` wraps through red,
e.g. ``170..15``). Other segmenters: :class:`LabSegmenter` (a box in OpenCV's 8-bit CIE
Lab), :class:`BackgroundSegmenter` (difference to an image of the empty scene) and any
user function ``module:function`` (:func:`load_segmenter`). They all follow the
:class:`Segmenter` protocol: a callable ``rgb (H, W, 3) uint8 -> mask (H, W) bool``.

Segmenters with ``pixelwise = True`` decide each pixel from that pixel alone, so the
tracker may run them on a region of interest only; :meth:`BackgroundSegmenter.segment_roi`
does the same with the matching crop of its background.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError, ShapeError, ShapeServoError
from shapeservo.perception import _core

#: Default HSV range of the simulated orange-red cable (hue wraps through 0).
DEFAULT_LOWER: tuple[int, int, int] = (170, 110, 50)
DEFAULT_UPPER: tuple[int, int, int] = (22, 255, 255)


@runtime_checkable
class Segmenter(Protocol):
    """Anything that turns an RGB image into a cable mask."""

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """Return the (H, W) bool mask of the cable in an (H, W, 3) uint8 RGB image."""
        ...


def _check_rgb(rgb: object) -> NDArray[np.uint8]:
    if not isinstance(rgb, np.ndarray):
        raise ShapeError(f"rgb must be a numpy array (H, W, 3) uint8, got {type(rgb).__name__}")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
        raise ShapeError(f"rgb must have shape (H, W, 3), got {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ShapeError(f"rgb must have dtype uint8 (0..255), got {rgb.dtype}")
    return np.ascontiguousarray(rgb)


def _check_hsv(v: Sequence[int], name: str) -> tuple[int, int, int]:
    try:
        h, s, val = (int(x) for x in v)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be three integers (h, s, v), got {v!r}") from exc
    if not (0 <= h <= 179 and 0 <= s <= 255 and 0 <= val <= 255):
        raise ConfigError(f"{name} must be h in 0..179, s and v in 0..255 (OpenCV HSV), got {v!r}")
    return h, s, val


def _check_lab(v: Sequence[int], name: str) -> tuple[int, int, int]:
    try:
        a, b, c = (int(x) for x in v)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be three integers (L, a, b), got {v!r}") from exc
    if not all(0 <= x <= 255 for x in (a, b, c)):
        raise ConfigError(f"{name} must be L, a, b in 0..255 (OpenCV 8-bit Lab), got {v!r}")
    return a, b, c


def _hsv_range(hsv: NDArray[np.uint8], lo: Sequence[int], hi: Sequence[int]) -> NDArray:
    if lo[0] <= hi[0]:
        return cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
    m1 = cv2.inRange(hsv, np.array(lo, np.uint8), np.array((179, hi[1], hi[2]), np.uint8))
    m2 = cv2.inRange(hsv, np.array((0, lo[1], lo[2]), np.uint8), np.array(hi, np.uint8))
    return cv2.bitwise_or(m1, m2)


def clean_mask(
    mask: NDArray, min_blob_px: int = 30, max_hole_px: int = 64, open_px: int = 0
) -> NDArray[np.bool_]:
    """Remove small blobs and fill small holes of a binary mask.

    Parameters
    ----------
    mask : (H, W) bool or uint8
        Input mask (non-zero = foreground).
    min_blob_px : int
        8-connected foreground pieces smaller than this (px) are removed.
    max_hole_px : int
        4-connected background holes up to this area (px) are filled. Keep it below the area
        enclosed by a cable loop.
    open_px : int
        If > 0, a morphological opening with a square of this size first (removes hairs).

    Returns
    -------
    (H, W) bool ndarray
    """
    from shapeservo.perception.centreline import as_mask

    m = as_mask(mask).astype(bool).view(np.uint8)
    if open_px > 0:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((int(open_px), int(open_px)), np.uint8))
    if min_blob_px > 0:
        _, lab, st, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        small = st[:, cv2.CC_STAT_AREA] < min_blob_px
        small[0] = False
        if small.any():
            lut = (~small).astype(np.uint8)
            lut[0] = 0
            m = lut[lab]
    if max_hole_px > 0:
        pad = np.pad(m, 1)
        outside = pad.copy()
        cv2.floodFill(outside, None, (0, 0), 2)
        _core.fill_holes(pad, outside, int(max_hole_px))
        m = pad[1:-1, 1:-1]
    return m.astype(bool)


def segment_hsv(
    rgb: NDArray[np.uint8],
    lower: Sequence[int] = DEFAULT_LOWER,
    upper: Sequence[int] = DEFAULT_UPPER,
    min_blob_px: int = 30,
    max_hole_px: int = 64,
    open_px: int = 0,
) -> NDArray[np.bool_]:
    """Threshold an RGB image in HSV and clean the mask.

    Parameters
    ----------
    rgb : (H, W, 3) uint8
        Image, channels in R, G, B order (as MuJoCo and imageio give them; convert OpenCV's
        BGR images with ``img[..., ::-1]``).
    lower, upper : (h, s, v)
        Inclusive HSV bounds, OpenCV ranges (h 0..179, s and v 0..255). If
        ``lower[0] > upper[0]`` the hue range wraps around red: ``h >= lower[0] or
        h <= upper[0]``.
    min_blob_px, max_hole_px, open_px
        See :func:`clean_mask`.

    Returns
    -------
    (H, W) bool ndarray
    """
    img = _check_rgb(rgb)
    lo = _check_hsv(lower, "lower")
    hi = _check_hsv(upper, "upper")
    if lo[1] > hi[1] or lo[2] > hi[2]:
        raise ConfigError(f"lower s, v must be <= upper s, v, got lower={lo}, upper={hi}")
    m = _hsv_range(cv2.cvtColor(img, cv2.COLOR_RGB2HSV), lo, hi)
    if min_blob_px == 0 and max_hole_px == 0 and open_px == 0:
        return m > 0
    return clean_mask(m, min_blob_px, max_hole_px, open_px)


def _check_cleanup(obj: Any) -> None:
    for name in ("min_blob_px", "max_hole_px", "open_px"):
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"{name} must be an integer >= 0, got {v!r}")


@dataclass(frozen=True)
class HSVSegmenter:
    """:class:`Segmenter` thresholding in HSV (see :func:`segment_hsv`).

    ``min_blob_px = max_hole_px = open_px = 0`` returns the raw threshold (the centreline
    extractor removes specks and fills holes itself, so the tracker uses it that way).
    """

    pixelwise = True
    lower: tuple[int, int, int] = DEFAULT_LOWER
    upper: tuple[int, int, int] = DEFAULT_UPPER
    min_blob_px: int = 30
    max_hole_px: int = 64
    open_px: int = 0

    def __post_init__(self) -> None:
        lo = _check_hsv(self.lower, "lower")
        hi = _check_hsv(self.upper, "upper")
        if lo[1] > hi[1] or lo[2] > hi[2]:
            raise ConfigError(f"lower s, v must be <= upper s, v, got lower={lo}, upper={hi}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        _check_cleanup(self)

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        return segment_hsv(
            rgb, self.lower, self.upper, self.min_blob_px, self.max_hole_px, self.open_px
        )


@dataclass(frozen=True)
class LabSegmenter:
    """:class:`Segmenter` keeping the pixels inside a box of OpenCV's 8-bit CIE Lab.

    ``lower`` and ``upper`` are inclusive ``(L, a, b)`` bounds, each 0..255 (OpenCV's
    scaling: ``L * 255 / 100``, ``a + 128``, ``b + 128``). Lab separates lightness from
    colour better than HSV for dark or unsaturated cables (black, grey, white).
    """

    pixelwise = True
    lower: tuple[int, int, int] = (0, 0, 0)
    upper: tuple[int, int, int] = (255, 255, 255)
    min_blob_px: int = 0
    max_hole_px: int = 0
    open_px: int = 0

    def __post_init__(self) -> None:
        lo = _check_lab(self.lower, "lower")
        hi = _check_lab(self.upper, "upper")
        if any(a > b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(f"lower must be <= upper in L, a and b, got {lo} and {hi}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        _check_cleanup(self)

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        lab = cv2.cvtColor(_check_rgb(rgb), cv2.COLOR_RGB2Lab)
        m = cv2.inRange(lab, np.array(self.lower, np.uint8), np.array(self.upper, np.uint8))
        return _finish(m, self)


def _finish(m: NDArray[np.uint8] | NDArray[np.bool_], seg: Any) -> NDArray[np.bool_]:
    """The mask ``m`` (uint8, non-zero = cable, or bool) cleaned as ``seg`` says; a bool mask
    without a clean-up is returned as it is (no pass over the frame)."""
    if seg.min_blob_px == 0 and seg.max_hole_px == 0 and seg.open_px == 0:
        return m if m.dtype == np.bool_ else m > 0
    if m.dtype == np.bool_:
        m = m.view(np.uint8)
    return clean_mask(m, seg.min_blob_px, seg.max_hole_px, seg.open_px)


@dataclass(frozen=True)
class BackgroundSegmenter:
    """:class:`Segmenter` by background subtraction: the cable is what differs from an image
    of the empty scene (same camera, same pose, same lighting).

    A pixel is foreground when its largest per-channel difference to ``background`` exceeds
    ``threshold`` (0..255). With ``colour`` set to an :class:`HSVSegmenter` or
    :class:`LabSegmenter`, a pixel must also be of the cable's colour (other new objects,
    such as the gripper, drop out).
    """

    background: NDArray[np.uint8] = field(repr=False)
    threshold: int = 30
    colour: HSVSegmenter | LabSegmenter | None = None
    min_blob_px: int = 0
    max_hole_px: int = 0
    open_px: int = 0
    pixelwise = False

    def __post_init__(self) -> None:
        bg = _check_rgb(self.background).copy()
        bg.flags.writeable = False
        object.__setattr__(self, "background", bg)
        t = self.threshold
        if isinstance(t, bool) or not isinstance(t, int) or not 0 <= t <= 255:
            raise ConfigError(f"threshold must be an integer in 0..255, got {t!r}")
        _check_cleanup(self)

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        return self.segment_roi(rgb, (0, 0))

    def segment_roi(self, rgb: NDArray[np.uint8], origin: tuple[int, int]) -> NDArray[np.bool_]:
        """Segment ``rgb``, a crop of the frame whose top-left pixel is ``origin = (x, y)``."""
        img = _check_rgb(rgb)
        x0, y0 = origin
        bg = self.background[y0 : y0 + img.shape[0], x0 : x0 + img.shape[1]]
        if bg.shape != img.shape:
            raise ShapeError(
                f"frame crop {img.shape} at {origin} does not fit the background "
                f"{self.background.shape}"
            )
        diff = cv2.absdiff(img, bg).max(axis=2)
        m = (diff > self.threshold).view(np.uint8)
        if self.colour is not None:
            m = cv2.bitwise_and(m, self.colour(img).view(np.uint8))
        return _finish(m, self)


@dataclass(frozen=True)
class FunctionSegmenter:
    """A user function ``image -> mask`` as a :class:`Segmenter`; the result is checked."""

    function: Callable[[NDArray[np.uint8]], Any]
    name: str = ""
    pixelwise = False

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        try:
            m = np.asarray(self.function(rgb))
        except Exception as exc:  # the user's code: say whose it is
            raise ShapeServoError(
                f"segmenter {self.name or self.function!r} raised {type(exc).__name__}: {exc}"
            ) from exc
        if m.shape != rgb.shape[:2]:
            raise ShapeError(
                f"segmenter {self.name or self.function!r} returned shape {m.shape}, "
                f"expected the image's {rgb.shape[:2]}"
            )
        if m.dtype != np.bool_:
            if m.dtype.kind not in "uif":
                raise ShapeError(f"segmenter {self.name!r} returned dtype {m.dtype}")
            m = m > (0.5 if m.dtype.kind == "f" else 0)
        return m


def load_segmenter(spec: str) -> FunctionSegmenter:
    """Import a user segmenter named ``"package.module:function"`` (``function(image) -> mask``).

    Raises
    ------
    ConfigError
        The string is not ``module:function``, the module cannot be imported, or the
        attribute is missing or not callable.
    """
    if not isinstance(spec, str) or spec.count(":") != 1 or not all(spec.split(":")):
        raise ConfigError(f"a user segmenter must be 'module:function', got {spec!r}")
    mod_name, fn_name = spec.split(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(f"cannot import the segmenter module {mod_name!r}: {exc}") from None
    fn = getattr(mod, fn_name, None)
    if not callable(fn):
        raise ConfigError(f"{mod_name!r} has no callable {fn_name!r} (segmenter {spec!r})")
    return FunctionSegmenter(fn, spec)


def segment_region(
    segmenter: Segmenter, frame: NDArray[np.uint8], box: tuple[int, int, int, int]
) -> NDArray[np.bool_]:
    """The mask of the region ``box = (x0, y0, x1, y1)`` (exclusive ends) of ``frame``.

    Pixelwise segmenters and those with ``crops = True`` (convolutional, such as the
    learned one) see only the crop; :class:`BackgroundSegmenter` gets its origin; any other
    segmenter sees the whole frame and its mask is cropped.
    """
    x0, y0, x1, y1 = box
    if getattr(segmenter, "pixelwise", False) or getattr(segmenter, "crops", False):
        return segmenter(frame[y0:y1, x0:x1])
    if hasattr(segmenter, "segment_roi"):
        return segmenter.segment_roi(frame[y0:y1, x0:x1], (x0, y0))
    return np.asarray(segmenter(frame))[y0:y1, x0:x1]
