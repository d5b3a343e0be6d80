"""Regions of interest of an image: the rectangle a frame needs (rendering and perception
look only there), clipped to the image, and an image blacked out around one."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["ROI", "black_outside", "clip_roi"]

#: A region of interest ``(x0, y0, x1, y1)`` of an image in pixels: columns ``x0 <= x < x1``,
#: rows ``y0 <= y < y1``.
ROI = tuple[int, int, int, int]


def clip_roi(roi: ROI | None, width: int, height: int) -> ROI | None:
    """``roi`` clipped to a ``width x height`` image; ``None`` (use the whole image) when it
    covers 90 % of the image or more, or nothing of it."""
    if roi is None:
        return None
    x0, y0, x1, y1 = (int(v) for v in roi)
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(int(width), x1), min(int(height), y1)
    if x1 <= x0 or y1 <= y0 or (x1 - x0) * (y1 - y0) >= 0.9 * width * height:
        return None
    return x0, y0, x1, y1


def black_outside(image: NDArray, roi: ROI | None) -> NDArray:
    """A copy of ``image`` (H, W[, C]) that is zero outside ``roi`` (see :func:`clip_roi`);
    ``image`` itself when ``roi`` is ``None`` or covers (nearly) everything."""
    r = clip_roi(roi, image.shape[1], image.shape[0])
    if r is None:
        return image
    x0, y0, x1, y1 = r
    out = np.zeros_like(image)
    out[y0:y1, x0:x1] = image[y0:y1, x0:x1]
    return out
