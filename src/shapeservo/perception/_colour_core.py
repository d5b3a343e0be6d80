"""Compiled kernels of :mod:`~shapeservo.perception.colour_path` (numba, ``cache=True``).

Each kernel does, sample by sample, the same floating-point operations in the same order
and types as the numpy expressions they replace (``float32`` colours, ``float64``
references and positions), so that their results are bit for bit those of the array code:
the sampler (:func:`sample_path`), the colour test (:func:`_differs`), the end-stretch
search (:func:`end_run`) and the tube walk past an end (:func:`walk_tube`). Pixel
coordinates are ``(x, y) = (column, row)``; images are ``(H, W, 3)`` uint8 RGB.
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
def _differs(
    col: np.ndarray,
    b_ref: float,
    r0: float,
    r1: float,
    r2: float,
    max_ratio: float,
    min_ratio: float,
    min_b: float,
    max_c2: float,
) -> bool:
    """Whether the float32 colour ``col`` (3,) is not the reference of brightness ``b_ref``
    and chromaticity ``r0, r1, r2`` (:func:`_ref_stats`); a NaN colour is not."""
    s = col[0] + col[1] + col[2]  # float32, as numpy sums float32 rows
    if s != s:
        return False  # NaN: neither far in brightness nor lit
    b = np.float32(s / 3)
    ratio = max(b, np.float32(1.0)) / b_ref
    if ratio > max_ratio or ratio < min_ratio:
        return True
    if not (b >= np.float32(min_b) and b_ref >= min_b):
        return False
    den = max(s, np.float32(1e-6))
    d0 = np.float64(col[0] / den) - r0
    d1 = np.float64(col[1] / den) - r1
    d2 = np.float64(col[2] / den) - r2
    return ((0.0 + d0 * d0) + d1 * d1) + d2 * d2 > max_c2


@njit(cache=True, nogil=True)
def _median32(v: np.ndarray) -> np.float32:
    """The median of float32 values as numpy's: the middle one, or the float32 mean of the
    two middle ones."""
    s = np.sort(v)
    m = len(s)
    if m % 2:
        return s[m // 2]
    return np.float32(s[m // 2 - 1] + s[m // 2]) / np.float32(2.0)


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
    """The first candidate ``k`` of ``ks`` (increasing, ``>= tip + 1``) such that the end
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
    for i in range(m):
        for ch in range(3):
            cc[i, ch] = c[i, ch] if fin[i] else fill[ch]
            csum[i, ch] = cc[i, ch] if i == 0 else csum[i - 1, ch] + cc[i, ch]
    ref = np.empty(3, np.float64)
    for k in ks:
        # the inner stretch's median against the end stretch c[tip:k]
        for ch in range(3):
            for i in range(inner):
                buf[i] = cc[k + i, ch]
            ref[ch] = _median32(buf[:inner])
        b_ref, r0, r1, r2 = _ref_stats(ref)
        cnt = 0
        for i in range(tip, k):
            if fin[i] and _differs(cc[i], b_ref, r0, r1, r2, max_ratio, min_ratio, min_b, max_c2):
                cnt += 1
        if not cnt / (k - tip) >= 0.8:
            continue
        # the end stretch's mean against the inner stretch c[k : k + inner]
        for ch in range(3):
            ref[ch] = np.float64(csum[k - 1, ch] - csum[tip - 1, ch]) / (k - tip)
        b_ref, r0, r1, r2 = _ref_stats(ref)
        cnt = 0
        for i in range(k, k + inner):
            if fin[i] and _differs(cc[i], b_ref, r0, r1, r2, max_ratio, min_ratio, min_b, max_c2):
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
    b_ref, r0, r1, r2 = _ref_stats(ref)
    px, py = pos[0], pos[1]
    dx, dy = d[0], d[1]
    cx = np.empty(k)
    cy = np.empty(k)
    col = np.empty(3, np.float32)
    mid = np.empty((k, 3), np.float32)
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
            _sample_one(rgb, cx[j], cy[j], nx, ny, w, mid[j])
            _sample_one(rgb, cx[j] + sx, cy[j] + sy, nx, ny, w, col)
            plus = _differs(col, b_ref, r0, r1, r2, max_ratio, min_ratio, min_b, max_c2)
            _sample_one(rgb, cx[j] - sx, cy[j] - sy, nx, ny, w, col)
            minus = _differs(col, b_ref, r0, r1, r2, max_ratio, min_ratio, min_b, max_c2)
            same = not _differs(mid[j], b_ref, r0, r1, r2, max_ratio, min_ratio, min_b, max_c2)
            tube[j] = same and (plus or minus)  # the cable's colour here, not beside it
            anyt = anyt or tube[j]
        if not anyt:  # no tube here (a highlight, something beside it): go on straight
            misses += 1
            if misses > max_misses:
                break
            px, py = cx[k // 2], cy[k // 2]
            continue
        hits += 1
        # the candidate nearest the cable's chromaticity (the tube's middle), then straightest
        for j in range(k):
            den = max(mid[j, 0] + mid[j, 1] + mid[j, 2], np.float32(1e-6))
            e0 = mid[j, 0] / den - c_ref[0]
            e1 = mid[j, 1] / den - c_ref[1]
            dist[j] = np.hypot(e0, e1) + 1e-3 * abs(lat[j]) if tube[j] else np.inf
        j = _argmin_nan(dist)
        mx, my = cx[j] - px, cy[j] - py
        nm = max(np.hypot(mx, my), 1e-9)
        ex, ey = dx + mx / nm, dy + my / nm  # the direction, smoothed over steps
        ne = max(np.hypot(ex, ey), 1e-9)
        dx, dy = ex / ne, ey / ne
        px, py = cx[j], cy[j]
    return hits, misses
