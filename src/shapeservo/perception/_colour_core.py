"""Compiled kernels of :mod:`~shapeservo.perception.colour_path` (numba, ``cache=True``).

Each kernel does, sample by sample, the same floating-point operations in the same order
and types as the code it replaces (``float32`` colours, ``float64`` references and
positions), so that its results are bit for bit that code's: the spline through a path's
points (:func:`natural_spline`, scipy's natural ``CubicSpline``), the sampler
(:func:`sample_path`), the colour test (:func:`_differs`), the end-stretch search
(:func:`end_run`) and the tube walk past an end (:func:`walk_tube`). Pixel coordinates are
``(x, y) = (column, row)``; images are ``(H, W, 3)`` uint8 RGB.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _bilinear(rgb: np.ndarray, x: float, y: float, ch: int) -> float:
    """Channel ``ch`` of ``rgb`` at ``(x, y)`` px, bilinear, the point clipped to the image."""
    h, wd = rgb.shape[0], rgb.shape[1]
    x = min(max(x, 0.0), wd - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    x0 = min(int(x), wd - 2 if wd > 1 else 0)
    y0 = min(int(y), h - 2 if h > 1 else 0)
    fx = x - x0
    fy = y - y0
    x1 = x0 + (1 if wd > 1 else 0)
    y1 = y0 + (1 if h > 1 else 0)
    top = (1 - fx) * rgb[y0, x0, ch] + fx * rgb[y0, x1, ch]
    bot = (1 - fx) * rgb[y1, x0, ch] + fx * rgb[y1, x1, ch]
    return (1 - fy) * top + fy * bot


@njit(cache=True, nogil=True)
def _sample_one(
    rgb: np.ndarray, cx: float, cy: float, nx: float, ny: float, w: float, out: np.ndarray
) -> None:
    """``out`` (3,) float32: the median colour of three pixels across ``(cx, cy)`` px along
    the unit normal ``(nx, ny)``, at ``-w/4, 0, w/4``; NaN when one leaves the image."""
    h, wd = rgb.shape[0], rgb.shape[1]
    o = 0.25 * w
    xa, ya = cx + -o * nx, cy + -o * ny
    xb, yb = cx + 0.0 * nx, cy + 0.0 * ny
    xc, yc = cx + o * nx, cy + o * ny
    inside = True
    for x, y in ((xa, ya), (xb, yb), (xc, yc)):
        if not (x >= 0 and x <= wd - 1 and y >= 0 and y <= h - 1):
            inside = False
    for ch in range(3):
        if not inside:
            out[ch] = np.nan
            continue
        a = _bilinear(rgb, xa, ya, ch)
        b = _bilinear(rgb, xb, yb, ch)
        c = _bilinear(rgb, xc, yc, ch)
        out[ch] = np.float32(max(min(a, b), min(max(a, b), c)))  # the median of three


@njit(cache=True, nogil=True)
def sample_path(rgb: np.ndarray, c: np.ndarray, nrm: np.ndarray, w: float) -> np.ndarray:
    """The median colours (n, 3) float32 of three pixels across each centre ``c`` (n, 2) px
    along its unit normal ``nrm`` (n, 2), within a quarter width ``w`` px; NaN where a
    sample leaves the image."""
    n = c.shape[0]
    out = np.empty((n, 3), np.float32)
    for i in range(n):
        _sample_one(rgb, c[i, 0], c[i, 1], nrm[i, 0], nrm[i, 1], w, out[i])
    return out


@njit(cache=True, nogil=True)
def _ref_stats(ref: np.ndarray) -> tuple[float, float, float, float]:
    """``(b_ref, chromaticity r, g, b)`` of a float64 reference colour (3,)."""
    b_ref = max((ref[0] + ref[1] + ref[2]) / 3, 1.0)
    k = 3.0 * b_ref
    return b_ref, ref[0] / k, ref[1] / k, ref[2] / k


@njit(cache=True, nogil=True)
def _stats(col: np.ndarray) -> tuple[np.float32, np.float32, np.float32, np.float32]:
    """``(brightness, chromaticity r, g, b)`` of a float32 colour (3,), in float32 as numpy
    computes them for float32 rows; a NaN brightness for a NaN colour."""
    s = col[0] + col[1] + col[2]
    den = max(s, np.float32(1e-6))
    return np.float32(s / 3), col[0] / den, col[1] / den, col[2] / den


@njit(cache=True, nogil=True)
def _differs(
    b: np.float32,
    c0: np.float32,
    c1: np.float32,
    c2: np.float32,
    b_ref: float,
    r0: float,
    r1: float,
    r2: float,
    max_ratio: float,
    min_ratio: float,
    min_b: float,
    max_c2: float,
) -> bool:
    """Whether a colour of brightness ``b`` and chromaticity ``c0, c1, c2`` (:func:`_stats`)
    is not the reference of brightness ``b_ref`` and chromaticity ``r0, r1, r2``
    (:func:`_ref_stats`); a NaN colour is not."""
    if b != b:
        return False  # NaN: neither far in brightness nor lit
    ratio = max(b, np.float32(1.0)) / b_ref
    if ratio > max_ratio or ratio < min_ratio:
        return True
    if not (b >= np.float32(min_b) and b_ref >= min_b):
        return False
    d0 = np.float64(c0) - r0
    d1 = np.float64(c1) - r1
    d2 = np.float64(c2) - r2
    return ((0.0 + d0 * d0) + d1 * d1) + d2 * d2 > max_c2


@njit(cache=True, nogil=True)
def _median32(v: np.ndarray) -> np.float32:
    """The median of float32 values (no NaN) as numpy's: the middle one, or the float32 mean
    of the two middle ones. ``v`` is sorted in place."""
    m = len(v)
    for i in range(1, m):  # insertion sort: a few values
        x = v[i]
        j = i - 1
        while j >= 0 and v[j] > x:
            v[j + 1] = v[j]
            j -= 1
        v[j + 1] = x
    if m % 2:
        return v[m // 2]
    return np.float32(v[m // 2 - 1] + v[m // 2]) / np.float32(2.0)


@njit(cache=True, nogil=True)
def end_run(
    c: np.ndarray,
    tip: int,
    ks: np.ndarray,
    inner: int,
    max_ratio: float,
    min_ratio: float,
    min_b: float,
    max_c2: float,
) -> int:
    """The first candidate ``k`` of ``ks`` (increasing, ``>= tip + 1``; ``tip >= 1``, as
    ``colour_path`` gives it: ``csum[tip - 1]`` is read) such that the end
    stretch ``c[tip:k]`` (float32 colours (n, 3), NaN rows count as agreeing) and the next
    ``inner`` samples differ in colour, each from the other's median (end stretch: its
    mean), in >= 80 % of their samples; -1 when none does."""
    n = c.shape[0]
    fin = np.empty(n, np.bool_)
    nf = 0
    for i in range(n):
        fin[i] = np.isfinite(c[i, 0]) and np.isfinite(c[i, 1]) and np.isfinite(c[i, 2])
        nf += fin[i]
    fill = np.empty(3, np.float32)
    buf = np.empty(max(nf, inner), np.float32)
    for ch in range(3):
        j = 0
        for i in range(n):
            if fin[i]:
                buf[j] = c[i, ch]
                j += 1
        fill[ch] = _median32(buf[:nf]) if nf else np.nan
    m = ks[-1] + inner
    cc = np.empty((m, 3), np.float32)
    csum = np.empty((m, 3), np.float32)
    st = np.empty((m, 4), np.float32)  # brightness, chromaticity of each sample
    for i in range(m):
        for ch in range(3):
            cc[i, ch] = c[i, ch] if fin[i] else fill[ch]
            csum[i, ch] = cc[i, ch] if i == 0 else csum[i - 1, ch] + cc[i, ch]
        st[i, 0], st[i, 1], st[i, 2], st[i, 3] = _stats(cc[i])
    ref = np.empty(3, np.float64)
    lim = (max_ratio, min_ratio, min_b, max_c2)
    for k in ks:
        # the inner stretch's median against the end stretch c[tip:k]
        for ch in range(3):
            for i in range(inner):
                buf[i] = cc[k + i, ch]
            ref[ch] = _median32(buf[:inner])
        rs = _ref_stats(ref)
        cnt = 0
        for i in range(tip, k):
            if fin[i] and _differs(st[i, 0], st[i, 1], st[i, 2], st[i, 3], *rs, *lim):
                cnt += 1
        if not cnt / (k - tip) >= 0.8:
            continue
        # the end stretch's mean against the inner stretch c[k : k + inner]
        for ch in range(3):
            ref[ch] = np.float64(csum[k - 1, ch] - csum[tip - 1, ch]) / (k - tip)
        rs = _ref_stats(ref)
        cnt = 0
        for i in range(k, k + inner):
            if fin[i] and _differs(st[i, 0], st[i, 1], st[i, 2], st[i, 3], *rs, *lim):
                cnt += 1
        if cnt / inner >= 0.8:
            return k
    return -1


@njit(cache=True, nogil=True)
def _argmin_nan(v: np.ndarray) -> int:
    """``np.argmin``: the first NaN if there is one, else the first smallest."""
    j = 0
    for i in range(len(v)):
        if v[i] != v[i]:
            return i
        if v[i] < v[j]:
            j = i
    return j


@njit(cache=True, nogil=True)
def walk_tube(
    rgb: np.ndarray,
    pos: np.ndarray,
    d: np.ndarray,
    ref: np.ndarray,
    c_ref: np.ndarray,
    w: float,
    step: float,
    n_steps: int,
    max_misses: float,
    max_ratio: float,
    min_ratio: float,
    min_b: float,
    max_c2: float,
) -> tuple[int, int]:
    """``(hits, misses)`` of the walk of ``colour_path._goes_on`` from ``pos`` (2,) px in
    the unit direction ``d`` (2,): ``n_steps`` steps of ``step`` px, stopping where the
    frame ends or after more than ``max_misses`` misses. ``ref`` (3,) float64 is the
    cable's colour, ``c_ref`` (3,) float32 its chromaticity, ``w`` its width (px)."""
    h, wd = rgb.shape[0], rgb.shape[1]
    lat = np.array([-0.5, -0.25, 0.0, 0.25, 0.5]) * step
    k = len(lat)
    rs = _ref_stats(ref)
    lim = (max_ratio, min_ratio, min_b, max_c2)
    px, py = pos[0], pos[1]
    dx, dy = d[0], d[1]
    cx = np.empty(k)
    cy = np.empty(k)
    col = np.empty(3, np.float32)
    tube = np.empty(k, np.bool_)
    dist = np.empty(k)
    hits = misses = 0
    for _ in range(n_steps):
        nx, ny = -dy, dx
        sx, sy = (w + 2.0) * nx, (w + 2.0) * ny
        ok = True
        for j in range(k):
            cx[j] = px + step * dx + lat[j] * nx
            cy[j] = py + step * dy + lat[j] * ny
            for s in (-1.0, 0.0, 1.0):  # the candidate and a width beside it
                x = cx[j] + sx if s > 0 else (cx[j] - sx if s < 0 else cx[j])
                y = cy[j] + sy if s > 0 else (cy[j] - sy if s < 0 else cy[j])
                if not (x >= 0 and y >= 0 and x <= wd - 1 and y <= h - 1):
                    ok = False
        if not ok:
            break  # the frame ends: as far as it is seen
        anyt = False
        for j in range(k):
            _sample_one(rgb, cx[j] + sx, cy[j] + sy, nx, ny, w, col)
            plus = _differs(*_stats(col), *rs, *lim)
            _sample_one(rgb, cx[j] - sx, cy[j] - sy, nx, ny, w, col)
            minus = _differs(*_stats(col), *rs, *lim)
            _sample_one(rgb, cx[j], cy[j], nx, ny, w, col)
            b, c0, c1, c2 = _stats(col)
            same = not _differs(b, c0, c1, c2, *rs, *lim)
            tube[j] = same and (plus or minus)  # the cable's colour here, not beside it
            anyt = anyt or tube[j]
            # its distance from the cable's chromaticity (the tube's middle), then straightest
            dist[j] = np.hypot(c0 - c_ref[0], c1 - c_ref[1]) + 1e-3 * abs(lat[j])
            if not tube[j]:
                dist[j] = np.inf
        if not anyt:  # no tube here (a highlight, something beside it): go on straight
            misses += 1
            if misses > max_misses:
                break
            px, py = cx[k // 2], cy[k // 2]
            continue
        hits += 1
        # the candidate nearest the cable's chromaticity, then straightest
        j = _argmin_nan(dist)
        mx, my = cx[j] - px, cy[j] - py
        nm = max(np.hypot(mx, my), 1e-9)
        ex, ey = dx + mx / nm, dy + my / nm  # the direction, smoothed over steps
        ne = max(np.hypot(ex, ey), 1e-9)
        dx, dy = ex / ne, ey / ne
        px, py = cx[j], cy[j]
    return hits, misses


@njit(cache=True, nogil=True)
def natural_spline(x: np.ndarray, y: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``scipy.interpolate.CubicSpline(x, y, bc_type="natural")(q)``, step for step: the
    slopes at the knots by LAPACK's ``gtsv`` elimination (partial pivoting) of the same
    tridiagonal system, the same piecewise-cubic coefficients and their evaluation in powers
    of the offset into the interval (``x`` (n,) strictly increasing, n >= 3; ``y`` (n, m);
    ``q`` (k,) within ``[x[0], x[-1]]``): (k, m)."""
    n, m = y.shape
    dx = np.empty(n - 1)
    slope = np.empty((n - 1, m))
    for i in range(n - 1):
        dx[i] = x[i + 1] - x[i]
        for j in range(m):
            slope[i, j] = (y[i + 1, j] - y[i, j]) / dx[i]
    # the system of the slopes s: dl (sub-diagonal), d, du (super-diagonal), b (n, m)
    d = np.empty(n)
    du = np.empty(n - 1)
    dl = np.empty(n - 1)
    b = np.empty((n, m))
    d[0], du[0] = 2 * dx[0], dx[0]
    for i in range(1, n - 1):
        d[i] = 2 * (dx[i - 1] + dx[i])
        du[i] = dx[i - 1]
        dl[i - 1] = dx[i]
    d[n - 1], dl[n - 2] = 2 * dx[n - 2], dx[n - 2]
    for j in range(m):
        b[0, j] = -0.5 * 0.0 * dx[0] ** 2 + 3 * (y[1, j] - y[0, j])
        b[n - 1, j] = 0.5 * 0.0 * dx[n - 2] ** 2 + 3 * (y[n - 1, j] - y[n - 2, j])
        for i in range(1, n - 1):
            b[i, j] = 3 * (dx[i] * slope[i - 1, j] + dx[i - 1] * slope[i, j])
    # gtsv: forward elimination with row interchanges where |d| < |dl|
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):
            fact = dl[i] / d[i]
            d[i + 1] = d[i + 1] - fact * du[i]
            for j in range(m):
                b[i + 1, j] = b[i + 1, j] - fact * b[i, j]
            if i < n - 2:
                dl[i] = 0.0
        else:
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            if i < n - 2:
                dl[i] = du[i + 1]
                du[i + 1] = -fact * dl[i]
            du[i] = temp
            for j in range(m):
                temp = b[i, j]
                b[i, j] = b[i + 1, j]
                b[i + 1, j] = temp - fact * b[i + 1, j]
    # ... and back substitution, column by column
    for j in range(m):
        b[n - 1, j] = b[n - 1, j] / d[n - 1]
        b[n - 2, j] = (b[n - 2, j] - du[n - 2] * b[n - 1, j]) / d[n - 2]
        for i in range(n - 3, -1, -1):
            b[i, j] = (b[i, j] - du[i] * b[i + 1, j] - dl[i] * b[i + 2, j]) / d[i]
    # CubicHermiteSpline's coefficients, PPoly's evaluation
    out = np.empty((len(q), m))
    iv = 0
    for k in range(len(q)):
        xq = q[k]
        if xq == x[n - 1]:
            iv = n - 2
        else:
            while iv > 0 and xq < x[iv]:
                iv -= 1
            while iv < n - 2 and xq >= x[iv + 1]:
                iv += 1
        s = xq - x[iv]
        h = dx[iv]
        for j in range(m):
            t = (b[iv, j] + b[iv + 1, j] - 2 * slope[iv, j]) / h
            c0 = t / h
            c1 = (slope[iv, j] - b[iv, j]) / h - t
            z = 1.0
            res = 0.0 + y[iv, j] * z * 1.0
            z *= s
            res = res + b[iv, j] * z * 1.0
            z *= s
            res = res + c1 * z * 1.0
            z *= s
            out[k, j] = res + c0 * z * 1.0
    return out
