"""Rasterise a rod as a shaded tube over a plain background (OpenCV, no OpenGL).

The renderer of a world without a scene graph (:class:`~shapeservo.sim.elastica_world.
ElasticaWorld`): the rod's centreline polyline is projected with the pinhole camera of
:mod:`shapeservo.sim.camera` and drawn as a chain of round-capped segments whose width is the
rod's true projected diameter ``2 r f / depth`` at each segment. The tube is shaded like a
diffuse cylinder lit from the camera (bright along its axis, darker at its silhouette) in a
few concentric bands. Everything is drawn at ``supersample`` times the resolution inside the
rod's bounding box and averaged down (``INTER_AREA``), which antialiases the silhouette and
places it to ``1 / supersample`` px.

Pixel convention: that of :mod:`shapeservo.sim.camera`, ``(x, y) = (column, row)`` with
``(0, 0)`` the centre of the top-left pixel.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix
from shapeservo.errors import ConfigError, ShapeError

__all__ = ["BACKGROUND_RGB", "floor_depth", "render_tube", "render_tube_depth"]

#: Background colour (RGB): the default MuJoCo scene's floor as its camera shows it (the floor
#: ``FLOOR_RGBA`` under the headlight; measured from a rendered frame), so segmenters tuned on
#: that scene see the same contrast.
BACKGROUND_RGB: tuple[int, int, int] = (162, 171, 187)
#: Fixed-point fraction bits of the coordinates given to OpenCV (1/16 px).
_SHIFT = 4
#: Concentric shading bands (outer to inner); band ``k`` covers the fraction ``_BANDS[k]`` of
#: the radius and takes the brightness of a diffuse cylinder at the middle of its ring.
_BANDS = (1.0, 0.8, 0.6, 0.4, 0.2)
#: Brightness ``ambient + diffuse cos(angle)`` of the cylinder (scales the rod's colour).
_AMBIENT, _DIFFUSE = 0.6, 0.6


@lru_cache(maxsize=4)
def _plain(height: int, width: int, bg: tuple[int, int, int]) -> NDArray[np.uint8]:
    """A read-only (height, width, 3) image of colour ``bg`` (copying it beats filling)."""
    out = np.empty((height, width, 3), dtype=np.uint8)
    out[:] = bg
    out.flags.writeable = False
    return out


def _filled(height: int, width: int, bg: tuple[int, int, int]) -> NDArray[np.uint8]:
    """A new (height, width, 3) image of colour ``bg``."""
    big = _plain(max(height, 2048), max(width, 2048), bg)
    return big[:height, :width].copy()


def _shade(rgb: NDArray[np.float64], k: int) -> tuple[float, float, float]:
    outer = _BANDS[k]
    inner = _BANDS[k + 1] if k + 1 < len(_BANDS) else 0.0
    a = 0.5 * (outer + inner)  # radial position of the ring's middle, 0 axis .. 1 edge
    b = _AMBIENT + _DIFFUSE * math.sqrt(max(0.0, 1.0 - a * a))
    c = np.clip(rgb * b * 255.0, 0.0, 255.0)
    return float(c[0]), float(c[1]), float(c[2])


def render_tube(
    size: tuple[int, int],
    px: ArrayLike,
    radius_px: ArrayLike,
    rgb: ArrayLike,
    background: ArrayLike = BACKGROUND_RGB,
    supersample: int = 4,
) -> NDArray[np.uint8]:
    """Image of a tube along the polyline ``px`` (M x 2, px) of radii ``radius_px`` (M,, px).

    Parameters
    ----------
    size : (int, int)
        ``(width, height)`` of the image (px).
    px : array_like, shape (M, 2)
        Projected centreline, ``(column, row)`` px; non-finite points (behind the camera)
        break the tube there.
    radius_px : array_like, shape (M,)
        Projected radius at each point (px).
    rgb : array_like, shape (3,) or (4,)
        Colour of the rod in [0, 1] (alpha ignored).
    background : array_like, shape (3,)
        Background colour, RGB uint8 values.
    supersample : int
        Sub-pixel resolution of the drawing (1..8).

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        RGB image.
    """
    w, h = (int(v) for v in size)
    if w < 1 or h < 1:
        raise ConfigError(f"size must be positive (width, height) px, got {size}")
    if isinstance(supersample, bool) or not 1 <= int(supersample) <= 8:
        raise ConfigError(f"supersample must be an integer in [1, 8], got {supersample!r}")
    s = int(supersample)
    P = as_matrix(px, "px", shape=(None, 2), finite=False)
    r = np.asarray(radius_px, dtype=float).reshape(-1)
    if r.shape[0] != P.shape[0]:
        raise ShapeError(f"radius_px must have {P.shape[0]} entries, got {r.shape[0]}")
    colour = np.asarray(rgb, dtype=float).reshape(-1)[:3]
    bg_arr = np.asarray(background).reshape(-1)
    if bg_arr.size != 3 or np.any(bg_arr < 0) or np.any(bg_arr > 255):
        raise ConfigError(f"background must be 3 values in 0..255, got {background!r}")
    bg = (int(bg_arr[0]), int(bg_arr[1]), int(bg_arr[2]))
    image = _filled(h, w, bg)
    ok = np.isfinite(P).all(axis=1) & np.isfinite(r) & (r > 0)
    seg = np.flatnonzero(ok[:-1] & ok[1:])
    if seg.size == 0:
        return image
    pts = P[ok]
    reach = float(r[ok].max()) + 2.0
    x0 = max(0, math.floor(float(pts[:, 0].min()) - reach))
    y0 = max(0, math.floor(float(pts[:, 1].min()) - reach))
    x1 = min(w, math.ceil(float(pts[:, 0].max()) + reach) + 1)
    y1 = min(h, math.ceil(float(pts[:, 1].max()) + reach) + 1)
    if x1 <= x0 or y1 <= y0:
        return image
    canvas = _filled((y1 - y0) * s, (x1 - x0) * s, bg)
    # pixel centre u of the image is at (u - x0 + 0.5) s - 0.5 on the canvas; 1/16 px fixed point
    scale = float(1 << _SHIFT)
    Q = np.rint(((P - [x0, y0]) + 0.5) * s * scale - 0.5 * scale)
    # finite, but far outside the canvas: clip so the int32 coordinates OpenCV takes hold
    Q = np.clip(np.nan_to_num(Q), -(2**28), 2**28).astype(np.int64)
    r_seg = 0.5 * (r[seg] + r[seg + 1])
    for k, frac in enumerate(_BANDS):
        col = _shade(colour, k)
        for i, rad in zip(seg.tolist(), r_seg.tolist(), strict=True):
            thick = max(1, round(2.0 * rad * frac * s))
            a = (int(Q[i, 0]), int(Q[i, 1]))
            b = (int(Q[i + 1, 0]), int(Q[i + 1, 1]))
            cv2.line(canvas, a, b, col, thick, cv2.LINE_8, _SHIFT)
    image[y0:y1, x0:x1] = cv2.resize(canvas, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    return image


def floor_depth(
    size: tuple[int, int], K: ArrayLike, T_world_cam: ArrayLike, height: float = 0.0
) -> NDArray[np.float32]:
    """Depth (H, W) along the optical axis (m) of the plane ``z = height`` (world frame)
    seen by a camera; 0 where a pixel's ray does not meet it in front of the camera."""
    w, h = (int(v) for v in size)
    Km = np.asarray(K, dtype=float)
    T = np.asarray(T_world_cam, dtype=float)
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    # a pixel's ray at unit depth (camera frame), in world axes: only its z matters here
    r = T[2, :3]
    dz = r[0] * (u - Km[0, 2]) / Km[0, 0] + r[1] * (v - Km[1, 2]) / Km[1, 1] + r[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (height - T[2, 3]) / dz
    return np.where(np.isfinite(z) & (z > 0), z, 0.0).astype(np.float32)


def render_tube_depth(
    background: NDArray[np.float32],
    px: ArrayLike,
    depth: ArrayLike,
    distance: ArrayLike,
    radius_px: ArrayLike,
    radius: float,
) -> NDArray[np.float32]:
    """Depth image (H, W), m along the optical axis, of the tube of :func:`render_tube` over
    ``background`` (a copy is drawn on): its near surface, ``depth (1 - radius c / distance)``
    with ``c = sqrt(1 - a^2)`` at the relative offset ``a`` from the axis, in the same bands
    as the shading (no antialiasing: a depth pixel is one surface's).

    Parameters
    ----------
    background : ndarray (H, W) float32
        Depth of everything else (e.g. :func:`floor_depth`).
    px : array_like (M, 2)
        Projected centreline, px; non-finite points break the tube.
    depth, distance : array_like (M,)
        Each point's depth along the optical axis and distance from the camera centre (m).
    radius_px : array_like (M,)
        Projected radius (px).
    radius : float
        The rod's radius (m).
    """
    image = np.array(background, dtype=np.float32)
    if image.ndim != 2:
        raise ShapeError(f"background must be a (H, W) depth image, got shape {image.shape}")
    P = as_matrix(px, "px", shape=(None, 2), finite=False)
    z = np.asarray(depth, dtype=float).reshape(-1)
    dist = np.asarray(distance, dtype=float).reshape(-1)
    r = np.asarray(radius_px, dtype=float).reshape(-1)
    ok = np.isfinite(P).all(axis=1) & np.isfinite(r) & (r > 0) & (z > 0)
    seg = np.flatnonzero(ok[:-1] & ok[1:])
    if seg.size == 0:
        return image
    scale = float(1 << _SHIFT)
    Q = np.clip(np.nan_to_num(np.rint(P * scale)), -(2**28), 2**28).astype(np.int64)
    zs = 0.5 * (z[seg] + z[seg + 1])
    ds = 0.5 * (dist[seg] + dist[seg + 1])
    rs = 0.5 * (r[seg] + r[seg + 1])
    for k, frac in enumerate(_BANDS):
        inner = _BANDS[k + 1] if k + 1 < len(_BANDS) else 0.0
        a = 0.5 * (frac + inner)
        c = math.sqrt(max(0.0, 1.0 - a * a))
        for i, zi, di, rad in zip(seg.tolist(), zs.tolist(), ds.tolist(), rs.tolist(), strict=True):
            thick = max(1, round(2.0 * rad * frac))
            val = float(zi * (1.0 - radius * c / di))
            p0 = (int(Q[i, 0]), int(Q[i, 1]))
            p1 = (int(Q[i + 1, 0]), int(Q[i + 1, 1]))
            cv2.line(image, p0, p1, val, thick, cv2.LINE_8, _SHIFT)
    return image
