"""Lifting a 2-D centreline to 3-D: depth back-projection and two-view triangulation.

Conventions: pixel ``(x, y) = (column, row)`` with the centre of the top-left pixel at
``(0, 0)``; pinhole ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``; camera frame x right,
y down, z forward (metres). A projection matrix is ``P = K [R | t]`` (3 x 4), mapping world
points to pixels.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix
from shapeservo.errors import ConfigError, ShapeError


def _check_k(k: ArrayLike) -> NDArray[np.float64]:
    km = as_matrix(k, "K", (3, 3))
    if km[2, 0] != 0 or km[2, 1] != 0 or km[2, 2] == 0 or km[0, 0] <= 0 or km[1, 1] <= 0:
        raise ShapeError(
            "K must be a pinhole matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0; "
            f"got {km.tolist()}"
        )
    return km / km[2, 2]


def _check_points(p: ArrayLike, name: str) -> NDArray[np.float64]:
    a = as_matrix(p, name, (None, 2), finite=False)
    return a


def lift_depth(
    points_px: ArrayLike,
    depth: NDArray,
    K: ArrayLike,
    radius_px: int = 2,
    depth_min: float = 1e-6,
    depth_max: float = np.inf,
) -> NDArray[np.float64]:
    """Back-project pixels to camera-frame 3-D points with a depth image.

    The depth of each point is the median of the valid depths (finite, in
    ``[depth_min, depth_max]``; zero means "no reading") in a ``(2 r + 1)^2`` window around
    its nearest pixel, which rides over holes and edge pixels of real depth sensors.

    Parameters
    ----------
    points_px : (N, 2) array_like
        Pixel positions ``(x, y)``; NaN rows give NaN.
    depth : (H, W) float ndarray
        Depth along the optical axis (z), metres.
    K : (3, 3) array_like
        Intrinsics.
    radius_px : int
        Half-size of the sampling window, px.
    depth_min, depth_max : float
        Valid depth range, metres.

    Returns
    -------
    (N, 3) float64
        Camera-frame points, metres; NaN where no valid depth was found.

    Notes
    -----
    A depth camera sees the cable's surface, so the points lie about one cable radius in
    front of the axis; add it along the ray if the axis is wanted.
    """
    pts = _check_points(points_px, "points_px")
    if not isinstance(depth, np.ndarray) or depth.ndim != 2:
        raise ShapeError(
            "depth must be a 2-D array (H, W) in metres, "
            f"got {getattr(depth, 'shape', type(depth))}"
        )
    if not np.issubdtype(depth.dtype, np.floating):
        raise ShapeError(f"depth must be float (metres), got dtype {depth.dtype}")
    if not isinstance(radius_px, int | np.integer) or radius_px < 0:
        raise ConfigError(f"radius_px must be an integer >= 0, got {radius_px!r}")
    km = _check_k(K)
    h, w = depth.shape
    n = len(pts)
    z = np.full(n, np.nan)
    r = int(radius_px)
    ok_rows = np.all(np.isfinite(pts), axis=1)
    for i in np.nonzero(ok_rows)[0]:
        cx, cy = int(np.rint(pts[i, 0])), int(np.rint(pts[i, 1]))
        y0, y1 = max(0, cy - r), min(h, cy + r + 1)
        x0, x1 = max(0, cx - r), min(w, cx + r + 1)
        if y0 >= y1 or x0 >= x1:
            continue
        win = depth[y0:y1, x0:x1]
        v = win[np.isfinite(win) & (win >= depth_min) & (win <= depth_max)]
        if v.size:
            z[i] = float(np.median(v))
    hom = np.concatenate([pts, np.ones((n, 1))], axis=1)
    rays = hom @ np.linalg.inv(km).T  # z-component is 1
    return rays * z[:, None]


def project(points_3d: ArrayLike, P: ArrayLike) -> NDArray[np.float64]:
    """Project (N, 3) world points with a 3 x 4 matrix to (N, 2) pixels ``(x, y)``."""
    x = as_matrix(points_3d, "points_3d", (None, 3), finite=False)
    pm = as_matrix(P, "P", (3, 4))
    h = np.concatenate([x, np.ones((len(x), 1))], axis=1) @ pm.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return h[:, :2] / h[:, 2:3]


def fundamental_from_projections(P_a: ArrayLike, P_b: ArrayLike) -> NDArray[np.float64]:
    """Fundamental matrix ``F`` with ``x_b^T F x_a = 0`` from two projection matrices."""
    pa = as_matrix(P_a, "P_a", (3, 4))
    pb = as_matrix(P_b, "P_b", (3, 4))
    _, _, vt = np.linalg.svd(pa)
    c = vt[-1]  # camera centre of a (homogeneous)
    e = pb @ c
    ex = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    f = ex @ pb @ np.linalg.pinv(pa)
    return f / np.linalg.norm(f)


def match_epipolar(
    points_a: ArrayLike,
    polyline_b: ArrayLike,
    F: ArrayLike,
    window: float = 0.25,
    min_angle_deg: float = 8.0,
) -> NDArray[np.float64]:
    """Match ordered points of view a to view b's ordered polyline along epipolar lines.

    Correspondence by index alone is wrong under perspective (arc length is not preserved);
    this intersects the epipolar line ``F x_a`` with the polyline of view b, keeping the
    intersection nearest to the same relative position along the cable (within ``window``
    of the length), which resolves the several intersections a curved cable has.

    Parameters
    ----------
    points_a : (N, 2) array_like
        Ordered points of view a, px.
    polyline_b : (M, 2) array_like
        Ordered polyline of the same cable in view b (same end first), px.
    F : (3, 3) array_like
        Fundamental matrix, ``x_b^T F x_a = 0``.
    window : float
        Fraction of the length around the expected position where intersections are kept.
    min_angle_deg : float
        Intersections where the epipolar line and the polyline meet at a smaller angle
        (degrees) are ill-conditioned and dropped.

    Returns
    -------
    (N, 2) float64
        Matching points in view b, NaN where the epipolar line misses the polyline.
    """
    pa = _check_points(points_a, "points_a")
    pb = as_matrix(polyline_b, "polyline_b", (None, 2))
    fm = as_matrix(F, "F", (3, 3))
    if len(pb) < 2:
        raise ShapeError(f"polyline_b needs at least 2 points, got {len(pb)}")
    seg_a, seg_b = pb[:-1], pb[1:]
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*(seg_b - seg_a).T))))
    length = s[-1]
    n = len(pa)
    out = np.full((n, 2), np.nan)
    for i in range(n):
        if not np.all(np.isfinite(pa[i])):
            continue
        line = fm @ np.array([pa[i, 0], pa[i, 1], 1.0])
        fa = seg_a @ line[:2] + line[2]
        fb = seg_b @ line[:2] + line[2]
        hit = np.nonzero((fa == 0) | (fa * fb < 0))[0]
        if hit.size == 0:
            continue
        seg = seg_b[hit] - seg_a[hit]
        sn = np.hypot(seg[:, 0], seg[:, 1])
        ln = math.hypot(line[0], line[1])
        sin_ang = np.abs(seg @ line[:2]) / np.maximum(sn * ln, 1e-12)
        keep = sin_ang >= math.sin(math.radians(min_angle_deg))
        hit = hit[keep]
        if hit.size == 0:
            continue
        t = fa[hit] / np.where(fa[hit] - fb[hit] == 0, 1.0, fa[hit] - fb[hit])
        sh = s[hit] + t * (s[hit + 1] - s[hit])
        expected = (i / max(n - 1, 1)) * length
        j = int(np.argmin(np.abs(sh - expected)))
        if abs(sh[j] - expected) > window * length:
            continue
        out[i] = seg_a[hit[j]] + t[j] * (seg_b[hit[j]] - seg_a[hit[j]])
    return out


def triangulate(
    points_a: ArrayLike, points_b: ArrayLike, P_a: ArrayLike, P_b: ArrayLike
) -> NDArray[np.float64]:
    """Linear (DLT) triangulation of corresponding pixels in two views.

    Parameters
    ----------
    points_a, points_b : (N, 2) array_like
        Corresponding pixels ``(x, y)`` in views a and b (see :func:`match_epipolar` for
        ordered centrelines); NaN rows give NaN.
    P_a, P_b : (3, 4) array_like
        Projection matrices. With calibrated cameras (``P = K [R | t]``) the result is
        metric, in the world frame; with projection matrices recovered from an uncalibrated
        pair (e.g. from a fundamental matrix) it is projective, defined up to a 4 x 4
        homography, as any uncalibrated two-view reconstruction.

    Returns
    -------
    (N, 3) float64
        World points.
    """
    a = _check_points(points_a, "points_a")
    b = _check_points(points_b, "points_b")
    if a.shape != b.shape:
        raise ShapeError(
            f"points_a and points_b must have the same shape, got {a.shape} and {b.shape}"
        )
    pa = as_matrix(P_a, "P_a", (3, 4))
    pb = as_matrix(P_b, "P_b", (3, 4))
    n = len(a)
    out = np.full((n, 3), np.nan)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    if not ok.any():
        return out
    aa, bb = a[ok], b[ok]
    # normalise rows for conditioning
    m = np.stack(
        [
            aa[:, 0:1] * pa[2] - pa[0],
            aa[:, 1:2] * pa[2] - pa[1],
            bb[:, 0:1] * pb[2] - pb[0],
            bb[:, 1:2] * pb[2] - pb[1],
        ],
        axis=1,
    )
    m = m / np.linalg.norm(m, axis=2, keepdims=True)
    _, _, vt = np.linalg.svd(m)
    x = vt[:, -1, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        out[ok] = x[:, :3] / x[:, 3:4]
    return out
