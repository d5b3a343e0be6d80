"""Compiled kernels of the centreline extractor (numba, ``cache=True``).

Images are ``uint8`` 0/1 arrays with a one-pixel zero border, so that no kernel needs bounds
checks. Coordinates inside kernels are ``(row, col)``; the Python side converts to
``(x, y) = (col, row)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# 8-neighbourhood in ring order: N, NE, E, SE, S, SW, W, NW
_DY = np.array([-1, -1, 0, 1, 1, 1, 0, -1], dtype=np.int64)
_DX = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)


@njit(cache=True, nogil=True)
def _count_foreground(img: np.ndarray) -> int:
    """Number of non-zero pixels inside the one-pixel border."""
    h, w = img.shape
    n = 0
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if img[y, x]:
                n += 1
    return n


@njit(cache=True, nogil=True)
def _is_border_pixel(img: np.ndarray, y: int, x: int) -> bool:
    """Whether foreground pixel (y, x) has a background pixel among its 8 neighbours."""
    return (
        img[y - 1, x] == 0
        or img[y + 1, x] == 0
        or img[y, x - 1] == 0
        or img[y, x + 1] == 0
        or img[y - 1, x - 1] == 0
        or img[y - 1, x + 1] == 0
        or img[y + 1, x - 1] == 0
        or img[y + 1, x + 1] == 0
    )


@njit(cache=True, nogil=True)
def _border_pixels(img: np.ndarray, cy: np.ndarray, cx: np.ndarray) -> int:
    """Write the foreground pixels touching the background to ``cy, cx``; return how many."""
    h, w = img.shape
    n = 0
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if img[y, x] and _is_border_pixel(img, y, x):
                cy[n] = y
                cx[n] = x
                n += 1
    return n


@njit(cache=True, nogil=True)
def _guo_hall_deletable(img: np.ndarray, y: int, x: int, sub: int) -> bool:
    """Guo-Hall (1989) algorithm A1 deletion test of pixel (y, x) in sub-iteration ``sub``.

    C(p) = 1, 2 <= N(p) <= 3, and the sub-iteration's directional condition. Unlike
    Zhang-Suen it keeps 2-px diagonal strands.
    """
    p2 = img[y - 1, x]
    p3 = img[y - 1, x + 1]
    p4 = img[y, x + 1]
    p5 = img[y + 1, x + 1]
    p6 = img[y + 1, x]
    p7 = img[y + 1, x - 1]
    p8 = img[y, x - 1]
    p9 = img[y - 1, x - 1]
    c = (
        ((p2 == 0) and (p3 == 1 or p4 == 1))
        + ((p4 == 0) and (p5 == 1 or p6 == 1))
        + ((p6 == 0) and (p7 == 1 or p8 == 1))
        + ((p8 == 0) and (p9 == 1 or p2 == 1))
    )
    if c != 1:
        return False
    n1 = (p9 | p2) + (p3 | p4) + (p5 | p6) + (p7 | p8)
    n2 = (p2 | p3) + (p4 | p5) + (p6 | p7) + (p8 | p9)
    nn = min(n1, n2)
    if nn < 2 or nn > 3:
        return False
    if sub == 0:
        return not ((p6 | p7 | (1 - p9)) & p8)
    return not ((p2 | p3 | (1 - p5)) & p4)


@njit(cache=True, nogil=True)
def _code(img: np.ndarray, y: int, x: int) -> int:
    """The 8 neighbours of pixel (y, x) (0/1) as bits, ring order N, NE, E, ... NW."""
    c = 0
    for j in range(8):
        c |= np.int64(img[y + _DY[j], x + _DX[j]]) << j
    return c


@njit(cache=True, nogil=True)
def _deletable_table() -> np.ndarray:
    """:func:`_guo_hall_deletable` of every neighbourhood (:func:`_code`), per sub-iteration:
    (2, 256) bool."""
    img = np.zeros((3, 3), np.uint8)
    out = np.empty((2, 256), np.bool_)
    for c in range(256):
        for j in range(8):
            img[1 + _DY[j], 1 + _DX[j]] = (c >> j) & 1
        for sub in range(2):
            out[sub, c] = _guo_hall_deletable(img, 1, 1, sub)
    return out


@njit(cache=True, nogil=True)
def _guo_hall_pass(img, cy, cx, n: int, sub: int, dy, dx, table) -> int:
    """One sub-iteration over the candidates: delete the deletable ones (listed in ``dy, dx``;
    ``table`` is :func:`_deletable_table`)."""
    nd = 0
    for k in range(n):
        y = cy[k]
        x = cx[k]
        if img[y, x] == 0:
            continue
        if table[sub, _code(img, y, x)]:
            dy[nd] = y
            dx[nd] = x
            nd += 1
    for k in range(nd):
        img[dy[k], dx[k]] = 0
    return nd


@njit(cache=True, nogil=True)
def _next_candidates(img, cy, cx, n: int, dy, dx, nd: int, ny, nx) -> int:
    """The surviving candidates and the neighbours of deleted pixels, each once, to ``ny, nx``.

    Bit 2 of ``img`` marks "already listed" while the list is built, then is cleared.
    """
    m = 0
    for k in range(n):
        y = cy[k]
        x = cx[k]
        if img[y, x] == 1:
            img[y, x] = 3
            ny[m] = y
            nx[m] = x
            m += 1
    for k in range(nd):
        for j in range(8):
            yy = dy[k] + _DY[j]
            xx = dx[k] + _DX[j]
            if img[yy, xx] == 1:
                img[yy, xx] = 3
                ny[m] = yy
                nx[m] = xx
                m += 1
    for k in range(m):
        img[ny[k], nx[k]] = 1
    return m


@njit(cache=True, nogil=True)
def _is_simple_non_end(img: np.ndarray, y: int, x: int) -> bool:
    """Whether pixel (y, x) has >= 2 neighbours and 8-connectivity (Yokoi) number 1."""
    b = 0
    for j in range(8):
        b += img[y + _DY[j], x + _DX[j]]
    if b < 2:
        return False
    # ring E, NE, N, NW, W, SW, S, SE
    x1 = 1 - img[y, x + 1]
    x2 = 1 - img[y - 1, x + 1]
    x3 = 1 - img[y - 1, x]
    x4 = 1 - img[y - 1, x - 1]
    x5 = 1 - img[y, x - 1]
    x6 = 1 - img[y + 1, x - 1]
    x7 = 1 - img[y + 1, x]
    x8 = 1 - img[y + 1, x + 1]
    c = (x1 - x1 * x2 * x3) + (x3 - x3 * x4 * x5) + (x5 - x5 * x6 * x7) + (x7 - x7 * x8 * x1)
    return c == 1


@njit(cache=True, nogil=True)
def _remove_staircase(img: np.ndarray, cy: np.ndarray, cx: np.ndarray, n: int) -> None:
    """Delete simple, non-end pixels among the candidates until none is left."""
    changed = True
    while changed:
        changed = False
        for k in range(n):
            y = cy[k]
            x = cx[k]
            if img[y, x] != 0 and _is_simple_non_end(img, y, x):
                img[y, x] = 0
                changed = True


@njit(cache=True, nogil=True)
def thin(img: np.ndarray) -> int:
    """Guo-Hall thinning in place, then removal of redundant (staircase) pixels.

    Only border pixels are visited (a queue of candidates), so the cost grows with the
    cable's area, not the image's. Returns the number of skeleton pixels.
    """
    cap = _count_foreground(img)
    cy = np.empty(cap, np.int32)
    cx = np.empty(cap, np.int32)
    ny = np.empty(cap, np.int32)
    nx = np.empty(cap, np.int32)
    dy = np.empty(cap, np.int32)
    dx = np.empty(cap, np.int32)
    n = _border_pixels(img, cy, cx)
    table = _deletable_table()
    sub = 0
    idle = 0
    while True:
        nd = _guo_hall_pass(img, cy, cx, n, sub, dy, dx, table)
        sub ^= 1
        if nd == 0:
            idle += 1
            if idle >= 2:
                break
            continue
        idle = 0
        n = _next_candidates(img, cy, cx, n, dy, dx, nd, ny, nx)
        cy, ny = ny, cy
        cx, nx = nx, cx
    _remove_staircase(img, cy, cx, n)
    cnt = 0
    for k in range(n):
        if img[cy[k], cx[k]]:
            cnt += 1
    return cnt


@njit(cache=True, nogil=True)
def _skeleton_pixels(skel: np.ndarray, py, px, deg, node_id, visited) -> None:
    """List the skeleton pixels (row-major) and initialise their degree, node id and flag."""
    h, w = skel.shape
    k = 0
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if skel[y, x]:
                py[k] = y
                px[k] = x
                k += 1
                d = 0
                for j in range(8):
                    d += skel[y + _DY[j], x + _DX[j]]
                deg[y, x] = d
                node_id[y, x] = -1
                visited[y, x] = 0


@njit(cache=True, nogil=True)
def _flood_junction(skel, deg, node_id, y: int, x: int, label: int, stack):
    """Label the 8-connected cluster of degree >= 3 pixels around (y, x); its centroid."""
    w = skel.shape[1]
    node_id[y, x] = label
    stack[0] = y * w + x
    sp = 1
    sy = 0.0
    sx = 0.0
    cnt = 0
    while sp > 0:
        sp -= 1
        yy = stack[sp] // w
        xx = stack[sp] % w
        sy += yy
        sx += xx
        cnt += 1
        for j in range(8):
            y2 = yy + _DY[j]
            x2 = xx + _DX[j]
            if skel[y2, x2] and deg[y2, x2] >= 3 and node_id[y2, x2] < 0:
                node_id[y2, x2] = label
                stack[sp] = y2 * w + x2
                sp += 1
    return sy / cnt, sx / cnt


@njit(cache=True, nogil=True)
def _find_nodes(skel, py, px, deg, node_id, kinds, pos) -> int:
    """End points (degree <= 1) and junction clusters (degree >= 3) as nodes; return how many."""
    nn = 0
    stack = np.empty(py.shape[0], np.int64)
    for k in range(py.shape[0]):
        y = py[k]
        x = px[k]
        if node_id[y, x] >= 0:
            continue
        d = deg[y, x]
        if d == 1 or d == 0:
            node_id[y, x] = nn
            kinds[nn] = 0
            pos[nn, 0] = y
            pos[nn, 1] = x
            nn += 1
        elif d >= 3:
            cy, cx = _flood_junction(skel, deg, node_id, y, x, nn, stack)
            kinds[nn] = 1
            pos[nn, 0] = cy
            pos[nn, 1] = cx
            nn += 1
    return nn


@njit(cache=True, nogil=True)
def _walk_chain(skel, node_id, visited, y, x, y1, x1, a, pix, npix):
    """Follow the chain leaving node pixel (y, x) of node ``a`` through (y1, x1).

    Appends its pixels (from (y, x) to the node reached) to ``pix`` from ``npix``; returns
    the new ``npix`` and the node reached (``a`` at a dead end).
    """
    pix[npix, 0] = y
    pix[npix, 1] = x
    npix += 1
    prev_y = y
    prev_x = x
    cur_y = y1
    cur_x = x1
    end = -1
    while True:
        visited[cur_y, cur_x] = 1
        pix[npix, 0] = cur_y
        pix[npix, 1] = cur_x
        npix += 1
        nxt_y = -1
        nxt_x = -1
        for jj in range(8):
            y2 = cur_y + _DY[jj]
            x2 = cur_x + _DX[jj]
            if not skel[y2, x2] or (y2 == prev_y and x2 == prev_x):
                continue
            if node_id[y2, x2] >= 0:
                # prefer ending at a node (but not back at the start pixel at once)
                if not (npix == 2 and node_id[y2, x2] == a and y2 == y and x2 == x):
                    nxt_y = y2
                    nxt_x = x2
                    break
            elif not visited[y2, x2]:
                nxt_y = y2
                nxt_x = x2
        if nxt_y < 0:
            break
        if node_id[nxt_y, nxt_x] >= 0:
            pix[npix, 0] = nxt_y
            pix[npix, 1] = nxt_x
            npix += 1
            end = node_id[nxt_y, nxt_x]
            break
        prev_y = cur_y
        prev_x = cur_x
        cur_y = nxt_y
        cur_x = nxt_x
    if end < 0:
        end = a  # dead end (should not happen on a clean skeleton)
    return npix, end


@njit(cache=True, nogil=True)
def _trace_chains(skel, py, px, node_id, visited, eu, ev, eoff, pix):
    """Every chain leaving a node pixel, once; returns (number of chains, of chain pixels)."""
    w = skel.shape[1]
    npx = py.shape[0]
    cap = pix.shape[0]
    ne = 0
    npix = 0
    for k in range(npx):
        y = py[k]
        x = px[k]
        a = node_id[y, x]
        if a < 0:
            continue
        for j in range(8):
            y1 = y + _DY[j]
            x1 = x + _DX[j]
            if not skel[y1, x1]:
                continue
            b = node_id[y1, x1]
            if b >= 0:
                if b != a and y * w + x < y1 * w + x1:
                    # two node pixels touching: a chain of two pixels
                    if npix + 2 > cap or ne + 1 > npx:
                        continue
                    eu[ne] = a
                    ev[ne] = b
                    pix[npix, 0] = y
                    pix[npix, 1] = x
                    pix[npix + 1, 0] = y1
                    pix[npix + 1, 1] = x1
                    npix += 2
                    ne += 1
                    eoff[ne] = npix
                continue
            if visited[y1, x1]:
                continue
            if ne + 1 > npx:
                continue
            npix, end = _walk_chain(skel, node_id, visited, y, x, y1, x1, a, pix, npix)
            eu[ne] = a
            ev[ne] = end
            ne += 1
            eoff[ne] = npix
    return ne, npix


@njit(cache=True, nogil=True)
def _walk_cycle(skel, node_id, visited, y: int, x: int, pix, npix: int) -> int:
    """Follow an isolated cycle from its pseudo-node pixel (y, x) back to it; new ``npix``."""
    pix[npix, 0] = y
    pix[npix, 1] = x
    npix += 1
    prev_y = y
    prev_x = x
    cur_y = -1
    cur_x = -1
    for jj in range(8):
        y2 = y + _DY[jj]
        x2 = x + _DX[jj]
        if skel[y2, x2]:
            cur_y = y2
            cur_x = x2
            break
    while cur_y >= 0:
        visited[cur_y, cur_x] = 1
        pix[npix, 0] = cur_y
        pix[npix, 1] = cur_x
        npix += 1
        nxt_y = -1
        nxt_x = -1
        for jj in range(8):
            y2 = cur_y + _DY[jj]
            x2 = cur_x + _DX[jj]
            if not skel[y2, x2] or (y2 == prev_y and x2 == prev_x):
                continue
            if y2 == y and x2 == x and npix > 3:
                nxt_y = y2
                nxt_x = x2
                break
            if not visited[y2, x2] and node_id[y2, x2] < 0:
                nxt_y = y2
                nxt_x = x2
        if nxt_y < 0 or (nxt_y == y and nxt_x == x):
            pix[npix, 0] = y
            pix[npix, 1] = x
            npix += 1
            break
        prev_y = cur_y
        prev_x = cur_x
        cur_y = nxt_y
        cur_x = nxt_x
    return npix


@njit(cache=True, nogil=True)
def _trace_cycles(skel, py, px, deg, node_id, visited, kinds, pos, nn, eu, ev, eoff, pix, ne, npix):
    """Isolated cycles (no node at all), each given a pseudo-node; returns (nn, ne, npix)."""
    npx = py.shape[0]
    for k in range(npx):
        y = py[k]
        x = px[k]
        if node_id[y, x] >= 0 or visited[y, x] or deg[y, x] != 2:
            continue
        if ne + 1 > npx:
            break
        node_id[y, x] = nn
        kinds[nn] = 2
        pos[nn, 0] = y
        pos[nn, 1] = x
        a = nn
        nn += 1
        npix = _walk_cycle(skel, node_id, visited, y, x, pix, npix)
        eu[ne] = a
        ev[ne] = a
        ne += 1
        eoff[ne] = npix
    return nn, ne, npix


@njit(cache=True, nogil=True)
def trace_graph(skel: np.ndarray):
    """Split a thin skeleton into nodes and pixel chains.

    Returns
    -------
    node_kind : (K,) int8
        0 end point, 1 junction cluster, 2 pseudo-node of an isolated cycle.
    node_pos : (K, 2) float64
        Node position (row, col): the centroid of a junction cluster.
    edge_u, edge_v : (E,) int32
        Node at the start and end of each chain.
    edge_off : (E + 1,) int64
        Chain ``e`` is ``pix[edge_off[e]:edge_off[e + 1]]``.
    pix : (P, 2) int32
        Chain pixels (row, col), each chain including its two node pixels.
    """
    h, w = skel.shape
    npx = _count_foreground(skel)
    py = np.empty(npx, np.int32)
    px = np.empty(npx, np.int32)
    # per-pixel arrays are only ever read at skeleton pixels: initialise those only
    deg = np.empty((h, w), np.int8)
    node_id = np.empty((h, w), np.int32)
    visited = np.empty((h, w), np.uint8)
    _skeleton_pixels(skel, py, px, deg, node_id, visited)
    kinds = np.empty(npx + 1, np.int8)
    pos = np.zeros((npx + 1, 2), np.float64)
    nn = _find_nodes(skel, py, px, deg, node_id, kinds, pos)
    eu = np.empty(npx + 1, np.int32)
    ev = np.empty(npx + 1, np.int32)
    eoff = np.zeros(npx + 2, np.int64)
    pix = np.empty((2 * npx + 16, 2), np.int32)
    ne, npix = _trace_chains(skel, py, px, node_id, visited, eu, ev, eoff, pix)
    nn, ne, npix = _trace_cycles(
        skel, py, px, deg, node_id, visited, kinds, pos, nn, eu, ev, eoff, pix, ne, npix
    )
    return kinds[:nn], pos[:nn], eu[:ne], ev[:ne], eoff[: ne + 1], pix[:npix]


@njit(cache=True, nogil=True)
def _sample(img: np.ndarray, y: float, x: float) -> float:
    """Bilinear sample of a 0/1 uint8 image at (row, col); 0 outside."""
    h, w = img.shape
    if y < 0.0 or x < 0.0 or y > h - 1.001 or x > w - 1.001:
        return 0.0
    y0 = int(y)
    x0 = int(x)
    fy = y - y0
    fx = x - x0
    v00 = img[y0, x0]
    v01 = img[y0, x0 + 1]
    v10 = img[y0 + 1, x0]
    v11 = img[y0 + 1, x0 + 1]
    return (v00 * (1 - fx) + v01 * fx) * (1 - fy) + (v10 * (1 - fx) + v11 * fx) * fy


@njit(cache=True, nogil=True)
def _edge_along(img: np.ndarray, y: float, x: float, ny: float, nx: float, rmax: float) -> float:
    """Distance (px) along the unit direction (ny, nx) to the 0.5 level of the mask; -1 if none."""
    step = 0.25
    prev = _sample(img, y, x)
    if prev < 0.5:
        return -1.0
    r = step
    while r <= rmax:
        v = _sample(img, y + ny * r, x + nx * r)
        if v < 0.5:
            # linear interpolation of the 0.5 crossing between r - step and r
            return r - step + step * (prev - 0.5) / max(prev - v, 1e-9)
        prev = v
        r += step
    return -1.0


@njit(cache=True, nogil=True)
def refine_normals(
    img: np.ndarray,
    pts: np.ndarray,
    fixed: np.ndarray,
    half_win: int,
    width: float,
    out: np.ndarray,
    local_w: np.ndarray,
) -> int:
    """Move each point of a dense path (row, col) to the mid-point of the mask's two edges.

    The normal is taken from the path itself (``pts[i + half_win] - pts[i - half_win]``).
    Points flagged ``fixed`` (bridged through crossings or gaps) and points whose cross
    section is wider than 1.6 ``width`` (another strand nearby) keep their position.
    ``local_w[i]`` gets the measured cross-section (px), or -1. Returns how many moved.
    """
    n = pts.shape[0]
    rmax = 1.6 * width + 2.0
    moved = 0
    for i in range(n):
        out[i, 0] = pts[i, 0]
        out[i, 1] = pts[i, 1]
        local_w[i] = -1.0
        if fixed[i]:
            continue
        a = max(0, i - half_win)
        b = min(n - 1, i + half_win)
        ty = pts[b, 0] - pts[a, 0]
        tx = pts[b, 1] - pts[a, 1]
        nrm = np.sqrt(ty * ty + tx * tx)
        if nrm < 1e-9:
            continue
        ny = tx / nrm
        nx = -ty / nrm
        e1 = _edge_along(img, pts[i, 0], pts[i, 1], ny, nx, rmax)
        e2 = _edge_along(img, pts[i, 0], pts[i, 1], -ny, -nx, rmax)
        if e1 < 0.0 or e2 < 0.0:
            continue
        wd = e1 + e2
        if wd > 1.6 * width + 1.0:
            continue
        off = 0.5 * (e1 - e2)
        out[i, 0] = pts[i, 0] + ny * off
        out[i, 1] = pts[i, 1] + nx * off
        local_w[i] = wd
        moved += 1
    return moved


@njit(cache=True, nogil=True)
def march_to_edge(img: np.ndarray, y: float, x: float, dy: float, dx: float, rmax: float) -> float:
    """Distance (px) from (row, col) along unit (dy, dx) to the mask's 0.5 level; -1 if none."""
    return _edge_along(img, y, x, dy, dx, rmax)


@njit(cache=True, nogil=True)
def component_stats(labels: np.ndarray, n_labels: int, y0: int, y1: int, x0: int, x1: int):
    """Area and bounding box ``(x0, y0, x1, y1)`` (exclusive ends) of each label in a window."""
    area = np.zeros(n_labels, np.int64)
    box = np.empty((n_labels, 4), np.int64)
    box[:, 0] = 1 << 30
    box[:, 1] = 1 << 30
    box[:, 2] = -1
    box[:, 3] = -1
    for y in range(y0, y1):
        for x in range(x0, x1):
            lab = labels[y, x]
            if lab > 0:
                area[lab] += 1
                if x < box[lab, 0]:
                    box[lab, 0] = x
                if y < box[lab, 1]:
                    box[lab, 1] = y
                if x + 1 > box[lab, 2]:
                    box[lab, 2] = x + 1
                if y + 1 > box[lab, 3]:
                    box[lab, 3] = y + 1
    return area, box


@njit(cache=True, nogil=True)
def label_points(labels, lut, y0: int, y1: int, x0: int, x1: int, step: int, out) -> int:
    """Every ``step``-th pixel ``(x, y)`` (row-major) of the window ``[y0:y1, x0:x1]`` whose
    label is kept (``lut[label]`` true) into ``out`` (float64, as numpy's
    ``nonzero(lut[labels[window]])[::step]`` plus the window's corner); returns how many."""
    i = 0
    m = 0
    for y in range(y0, y1):
        for x in range(x0, x1):
            if lut[labels[y, x]]:
                if i % step == 0:
                    out[m, 0] = x
                    out[m, 1] = y
                    m += 1
                i += 1
    return m


@njit(cache=True, nogil=True)
def blob_centroids_near(labels, ks, boxes, pts, lo2: float, hi2: float, cx, cy, state) -> None:
    """For each label ``ks[i]``: its centroid ``(cx[i], cy[i])`` (px, as numpy's mean of its
    pixels' offsets in its box ``boxes[k] = (x0, y0, x1, y1)``, plus the box's corner) and
    ``state[i]``: 1 if a point of ``pts`` ((M, 2) float64 ``(x, y)`` px) lies within squared
    distance ``lo2`` (px^2) of it, else 2 if one lies within ``hi2``, else 0."""
    for i in range(len(ks)):
        k = ks[i]
        x0 = boxes[k, 0]
        y0 = boxes[k, 1]
        sx = 0
        sy = 0
        n = 0
        for y in range(y0, boxes[k, 3]):
            for x in range(x0, boxes[k, 2]):
                if labels[y, x] == k:
                    sx += x - x0
                    sy += y - y0
                    n += 1
        mx = sx / n + x0
        my = sy / n + y0
        cx[i] = mx
        cy[i] = my
        st = 0
        for j in range(pts.shape[0]):
            dx = pts[j, 0] - mx
            dy = pts[j, 1] - my
            d2 = dx * dx + dy * dy
            if d2 <= lo2:
                st = 1
                break
            if d2 <= hi2:
                st = 2
        state[i] = st


@njit(cache=True, nogil=True)
def keep_labels(labels: np.ndarray, lut: np.ndarray, y0: int, x0: int, out: np.ndarray) -> None:
    """``out[i, j] = lut[labels[y0 + i, x0 + j]]`` over ``out``'s shape (a window of kept
    labels, as numpy's ``lut[labels[window]]`` without its index array)."""
    h, w = out.shape
    for i in range(h):
        for j in range(w):
            out[i, j] = lut[labels[y0 + i, x0 + j]]


@njit(cache=True, nogil=True)
def open_holes(img: np.ndarray, outside: np.ndarray, holes: np.ndarray) -> int:
    """``holes`` (0/1) = the holes :func:`fill_holes` left open (``outside == 3`` where ``img``
    is 0); returns how many pixels they hold."""
    h, w = img.shape
    n = 0
    for y in range(h):
        for x in range(w):
            v = 1 if outside[y, x] == 3 and img[y, x] == 0 else 0
            holes[y, x] = v
            n += v
    return n


@njit(cache=True, nogil=True)
def _flood4(a: np.ndarray, y: int, x: int, old: int, new: int, stack, comp) -> int:
    """Set the 4-connected region of pixels ``== old`` holding (y, x) (one of them) to
    ``new``; its pixels (flat indices) go to ``comp``. Returns how many."""
    h, w = a.shape
    a[y, x] = new
    stack[0] = y * w + x
    sp = 1
    nc = 0
    while sp > 0:
        sp -= 1
        c = stack[sp]
        comp[nc] = c
        nc += 1
        cy = c // w
        cx = c % w
        for j in range(4):
            yy = cy + (-1 if j == 0 else (1 if j == 1 else 0))
            xx = cx + (-1 if j == 2 else (1 if j == 3 else 0))
            if 0 <= yy < h and 0 <= xx < w and a[yy, xx] == old:
                a[yy, xx] = new
                stack[sp] = yy * w + xx
                sp += 1
    return nc


@njit(cache=True, nogil=True)
def fill_narrow(img: np.ndarray, holes: np.ndarray, eroded: np.ndarray) -> int:
    """Fill in ``img`` each 4-connected hole of ``holes`` (0/1; overwritten) with no pixel
    left in ``eroded`` (``holes`` eroded): the narrow ones. Returns the number of pixels
    filled."""
    h, w = holes.shape
    stack = np.empty(h * w, np.int64)
    comp = np.empty(h * w, np.int64)
    n = 0
    for y in range(h):
        for x in range(w):
            if holes[y, x] != 1:
                continue
            nc = _flood4(holes, y, x, 1, 2, stack, comp)
            wide = False
            for k in range(nc):
                if eroded[comp[k] // w, comp[k] % w] > 0:
                    wide = True
                    break
            if not wide:
                for k in range(nc):
                    img[comp[k] // w, comp[k] % w] = 1
                n += nc
    return n


@njit(cache=True, nogil=True)
def fill_holes(img: np.ndarray, outside: np.ndarray, max_area: int) -> int:
    """Fill the 4-connected background holes of ``img`` up to ``max_area`` px, in place.

    ``outside`` is ``img`` flood-filled with 2 from the border (so holes are its zeros); it
    is overwritten. Returns the number of pixels filled.
    """
    h, w = img.shape
    stack = np.empty(h * w, np.int64)
    comp = np.empty(h * w, np.int64)
    filled = 0
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if outside[y, x] != 0:
                continue
            nc = _flood4(outside, y, x, 0, 3, stack, comp)
            if nc <= max_area:
                for k in range(nc):
                    img[comp[k] // w, comp[k] % w] = 1
                filled += nc
    return filled


@njit(cache=True, nogil=True)
def fit_end(chain: np.ndarray, s: np.ndarray, t0: float, t1: float):
    """Least-squares quadratic (or line) ``p(s)`` on ``t0 <= s <= t1``.

    Returns the position at ``t0`` and the unit tangent there (direction of increasing s).
    """
    n = 0
    for i in range(s.shape[0]):
        if s[i] >= t0 - 1e-9 and s[i] <= t1 + 1e-9:
            n += 1
    pos = np.empty(2)
    tan = np.empty(2)
    if n < 4:
        i0 = 0
        while i0 < s.shape[0] - 1 and s[i0] < t0:
            i0 += 1
        i1 = min(i0 + 1, s.shape[0] - 1)
        j0 = i0 if i1 > i0 else max(0, i0 - 1)
        pos[0] = chain[i0, 0]
        pos[1] = chain[i0, 1]
        tan[0] = chain[i1, 0] - chain[j0, 0]
        tan[1] = chain[i1, 1] - chain[j0, 1]
    else:
        span = 0.0
        for i in range(s.shape[0]):
            if s[i] >= t0 - 1e-9 and s[i] <= t1 + 1e-9:
                span = max(span, s[i] - t0)
        quad = span > 6.0 and n >= 6
        # normal equations in u = (s - t0) / span for conditioning
        sc = max(span, 1e-9)
        m00 = 0.0
        m01 = 0.0
        m02 = 0.0
        m12 = 0.0
        m22 = 0.0
        bx0 = 0.0
        bx1 = 0.0
        bx2 = 0.0
        by0 = 0.0
        by1 = 0.0
        by2 = 0.0
        for i in range(s.shape[0]):
            if s[i] >= t0 - 1e-9 and s[i] <= t1 + 1e-9:
                u = (s[i] - t0) / sc
                m00 += 1.0
                m01 += u
                m02 += u * u
                m12 += u * u * u
                m22 += u * u * u * u
                bx0 += chain[i, 0]
                bx1 += chain[i, 0] * u
                bx2 += chain[i, 0] * u * u
                by0 += chain[i, 1]
                by1 += chain[i, 1] * u
                by2 += chain[i, 1] * u * u
        if quad:
            a = np.array([[m00, m01, m02], [m01, m02, m12], [m02, m12, m22]])
            cx = np.linalg.solve(a, np.array([bx0, bx1, bx2]))
            cy = np.linalg.solve(a, np.array([by0, by1, by2]))
        else:
            a = np.array([[m00, m01], [m01, m02]])
            cx = np.linalg.solve(a, np.array([bx0, bx1]))
            cy = np.linalg.solve(a, np.array([by0, by1]))
        pos[0] = cx[0]
        pos[1] = cy[0]
        tan[0] = cx[1]
        tan[1] = cy[1]
    nt = np.sqrt(tan[0] * tan[0] + tan[1] * tan[1])
    if nt < 1e-12:
        tan[0] = 1.0
        tan[1] = 0.0
    else:
        tan[0] /= nt
        tan[1] /= nt
    return pos, tan


@njit(cache=True, nogil=True)
def smooth_quadratic(p: np.ndarray, half: int) -> np.ndarray:
    """Savitzky-Golay smoothing (order 2) of a polyline with a window shrinking at the ends.

    The window of point ``i`` is ``2 k + 1`` samples with ``k = min(half, i, n - 1 - i)``, so
    the end points stay put and a quadratic arc is reproduced exactly.
    """
    n = p.shape[0]
    out = np.empty_like(p)
    for i in range(n):
        k = min(half, i, n - 1 - i)
        if k < 1:
            out[i, 0] = p[i, 0]
            out[i, 1] = p[i, 1]
            continue
        # SG order-2 centre weights: (3 (3k^2 + 3k - 1) - 15 j^2) / ((2k - 1)(2k + 1)(2k + 3))
        den = (2 * k - 1) * (2 * k + 1) * (2 * k + 3)
        c0 = 3.0 * (3 * k * k + 3 * k - 1)
        sx = 0.0
        sy = 0.0
        for j in range(-k, k + 1):
            wgt = (c0 - 15.0 * j * j) / den
            sx += wgt * p[i + j, 0]
            sy += wgt * p[i + j, 1]
        out[i, 0] = sx
        out[i, 1] = sy
    return out


@njit(cache=True, nogil=True)
def width_estimate(img: np.ndarray) -> float:
    """Rough cable width (px): 2 x area / number of boundary pixels (4-neighbour background)."""
    h, w = img.shape
    area = 0
    nb = 0
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if img[y, x]:
                area += 1
                if (
                    img[y - 1, x] == 0
                    or img[y + 1, x] == 0
                    or img[y, x - 1] == 0
                    or img[y, x + 1] == 0
                ):
                    nb += 1
    return 2.0 * area / max(nb, 1)


@njit(cache=True, nogil=True)
def hermite(p0: np.ndarray, t0: np.ndarray, p1: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """Cubic Hermite from p0 (unit tangent t0) to p1 (unit tangent t1), ~1 px steps, no ends."""
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    d = np.sqrt(dx * dx + dy * dy)
    n = max(2, int(np.ceil(d)))
    out = np.empty((n - 1, 2))
    for k in range(1, n):
        u = k / n
        h00 = 2 * u**3 - 3 * u**2 + 1
        h10 = u**3 - 2 * u**2 + u
        h01 = -2 * u**3 + 3 * u**2
        h11 = u**3 - u**2
        out[k - 1, 0] = h00 * p0[0] + h10 * d * t0[0] + h01 * p1[0] + h11 * d * t1[0]
        out[k - 1, 1] = h00 * p0[1] + h10 * d * t0[1] + h01 * p1[1] + h11 * d * t1[1]
    return out


@njit(cache=True, nogil=True)
def chain_arclen(pix: np.ndarray, eoff: np.ndarray) -> np.ndarray:
    """Cumulative arc length (px) inside each chain ``pix[eoff[e]:eoff[e + 1]]``."""
    s = np.empty(pix.shape[0])
    for e in range(eoff.shape[0] - 1):
        a = eoff[e]
        b = eoff[e + 1]
        if b <= a:
            continue
        s[a] = 0.0
        for i in range(a + 1, b):
            dy = pix[i, 0] - pix[i - 1, 0]
            dx = pix[i, 1] - pix[i - 1, 1]
            s[i] = s[i - 1] + np.sqrt(dx * dx + dy * dy)
    return s


@njit(cache=True, nogil=True)
def resample_path(pts: np.ndarray, fixed: np.ndarray, step: float):
    """Resample a polyline at ``step`` px of arc length; a sample is fixed if a neighbour is."""
    n = pts.shape[0]
    s = np.empty(n)
    s[0] = 0.0
    for i in range(1, n):
        dx = pts[i, 0] - pts[i - 1, 0]
        dy = pts[i, 1] - pts[i - 1, 1]
        s[i] = s[i - 1] + np.sqrt(dx * dx + dy * dy)
    total = s[n - 1]
    m = int(np.ceil(total / step)) + 1
    out = np.empty((m, 2))
    fx = np.zeros(m, np.bool_)
    j = 0
    for k in range(m):
        t = min(total, k * total / max(m - 1, 1))
        while j < n - 2 and s[j + 1] < t:
            j += 1
        seg = s[j + 1] - s[j]
        f = (t - s[j]) / seg if seg > 1e-12 else 0.0
        out[k, 0] = pts[j, 0] + f * (pts[j + 1, 0] - pts[j, 0])
        out[k, 1] = pts[j, 1] + f * (pts[j + 1, 1] - pts[j, 1])
        fx[k] = fixed[j] or fixed[j + 1]
    return out, fx, total
