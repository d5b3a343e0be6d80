"""Colour image -> binary mask of the cable.

The default scene's cable is a saturated orange-red (rgba about (0.95, 0.35, 0.1)) on a grey
or blue background; :func:`segment_hsv` thresholds it in HSV (OpenCV convention: hue
0..179, saturation and value 0..255; a hue range with ``lower > upper`` wraps through red,
e.g. ``170..15``). Any other segmentation plugs in through the :class:`Segmenter` protocol:
a callable ``rgb (H, W, 3) uint8 -> mask (H, W) bool``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError, ShapeError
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
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    if lo[0] <= hi[0]:
        m = cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
    else:
        m1 = cv2.inRange(hsv, np.array(lo, np.uint8), np.array((179, hi[1], hi[2]), np.uint8))
        m2 = cv2.inRange(hsv, np.array((0, lo[1], lo[2]), np.uint8), np.array(hi, np.uint8))
        m = cv2.bitwise_or(m1, m2)
    return clean_mask(m, min_blob_px, max_hole_px, open_px)


@dataclass(frozen=True)
class HSVSegmenter:
    """:class:`Segmenter` thresholding in HSV (see :func:`segment_hsv`)."""

    lower: tuple[int, int, int] = DEFAULT_LOWER
    upper: tuple[int, int, int] = DEFAULT_UPPER
    min_blob_px: int = 30
    max_hole_px: int = 64
    open_px: int = 0

    def __post_init__(self) -> None:
        _check_hsv(self.lower, "lower")
        _check_hsv(self.upper, "upper")
        for name in ("min_blob_px", "max_hole_px", "open_px"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f"{name} must be an integer >= 0, got {v!r}")

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        return segment_hsv(
            rgb, self.lower, self.upper, self.min_blob_px, self.max_hole_px, self.open_px
        )
