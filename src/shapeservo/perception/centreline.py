"""Binary mask of one cable -> ordered, subpixel centreline.

Pipeline (see ``docs/perception.md``):

1. connected components; drop specks; count pieces; crop to their bounding box;
2. fill small holes; thin the crop (Zhang-Suen plus staircase clean-up, compiled, visiting
   border pixels only);
3. split the skeleton into nodes (ends, junction clusters) and pixel chains (compiled);
4. prune spurs; merge each pair of odd junctions joined by a chain into one crossing region
   (this is how a shallow crossing, whose two strands share a stretch of skeleton, becomes
   one 4-way crossing); estimate every branch's position and direction 1-3 cable widths
   away from the region (quadratic fit), where the skeleton is undisturbed;
5. search the walk end to end that covers the skeleton with the least total bending through
   the crossings (branch-and-bound over the few crossings); with a previous frame, the
   near-ties are broken by closeness to it;
6. chain pieces across gaps; orient (previous frame, else the start hint, else topmost end);
7. subpixel: move each point to the mid-point of the mask's two edges along the normal,
   smooth (Savitzky-Golay), extend the ends to the tip of the mask minus half a width,
   resample to ``n_points`` equally spaced by arc length.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception import _core
from shapeservo.perception.types import CentrelineResult, Status, empty_result
from shapeservo.polyline import arc_length, resample_unchecked

_END, _JUNCTION, _CYCLE = 0, 1, 2
_PAD = 2
_DENOISE_MIN_WIDTH = 3.5  # px, rough width (2 area / boundary) from which to denoise


# ----------------------------------------------------------------------------- validation
def as_mask(mask: object, name: str = "mask") -> NDArray[np.uint8]:
    """Return a (H, W) uint8 view/copy of a bool or uint8 mask (non-zero = foreground).

    Raises
    ------
    ShapeError
        Not a numpy array, not 2-D, smaller than 3 x 3, or of another dtype than bool/uint8.
    """
    if not isinstance(mask, np.ndarray):
        raise ShapeError(
            f"{name} must be a numpy array (H, W) of bool or uint8, got {type(mask).__name__}"
        )
    if mask.ndim != 2:
        raise ShapeError(f"{name} must be 2-D (H, W), got shape {mask.shape}")
    if mask.shape[0] < 3 or mask.shape[1] < 3:
        raise ShapeError(f"{name} must be at least 3 x 3 px, got shape {mask.shape}")
    if mask.dtype == np.bool_:
        return np.ascontiguousarray(mask).view(np.uint8)
    if mask.dtype == np.uint8:
        return np.ascontiguousarray(mask)
    raise ShapeError(
        f"{name} must have dtype bool or uint8, got {mask.dtype} "
        "(threshold it first, e.g. mask > 0.5)"
    )


def _as_points(x: ArrayLike | None, name: str, shape1: int | None = None) -> NDArray | None:
    if x is None:
        return None
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be an array of numbers, got {x!r}") from exc
    if shape1 is None:
        if a.shape != (2,):
            raise ShapeError(f"{name} must have shape (2,) (x, y in px), got {a.shape}")
    elif a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 2:
        raise ShapeError(f"{name} must have shape (M, 2) with M >= 2 (x, y in px), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ShapeError(f"{name} must be finite, got non-finite values")
    return a


@dataclass(frozen=True)
class ExtractorConfig:
    """Tuning of :func:`extract_centreline` (all lengths in px unless said otherwise).

    Attributes
    ----------
    min_blob_px : int
        Connected pieces smaller than this many pixels are ignored as specks.
    max_hole_px : int
        Background holes up to this area inside the cable are filled.
    max_components : int
        More pieces than this -> ``SEVERAL_OBJECTS``.
    max_gap_px : float
        Pieces are chained across gaps up to this distance, else ``SEVERAL_OBJECTS``.
    max_gap_bend_rad : float
        Largest total bending (rad) accepted across a bridged gap.
    min_confidence : float
        Below this confidence the status is ``LOW_CONFIDENCE``.
    max_foreground_fraction : float
        More foreground than this fraction of the frame -> ``BAD_INPUT``.
    smooth_px : float
        Half-window of the Savitzky-Golay smoothing along the path.
    denoise : bool
        Thin a 3 x 3 majority-filtered copy of the mask unless the cable is very thin
        (ragged edges otherwise grow spurs); the subpixel step always uses the mask itself.
    min_length_px : float
        A path shorter than this (px) is ``LOW_CONFIDENCE`` (0: no minimum).
    min_length_widths : float
        A path shorter than this many cable widths (a width counted as at least 3 px) is
        ``LOW_CONFIDENCE`` (a fragment, a speck, noise);
        :func:`~shapeservo.perception.extract_centrelines` drops such paths and counts them
        in its message.
    min_width_px : float
        A path whose measured width (median cross-section) is under this (px) is
        ``LOW_CONFIDENCE``: a hairline of noise, not a cable that can be measured.
    max_turn_deg : float
        Largest turn of the path (deg) over one cable width of arc on either side of a
        point (chords of ``max(w, 5)`` px); a sharper bend (a kink, or two cables' ends
        meeting) is ``LOW_CONFIDENCE``. 70 deg admits bend radii down to ~0.9 cable widths.
    max_corner_deg : float
        Largest turn (deg) concentrated at one point between two straight stretches: the
        turn between chords of ``max(w, 5) + 3`` px before and after a point, less the larger
        turn of the chords next to them (an arc turns as much there, a corner does not). A
        sharper corner (two cables meeting end to end) is ``LOW_CONFIDENCE``.
    max_branch_widths : float
        A branch of the skeleton longer than this many widths left off the path (a T: one
        cable's end touching another's side) makes the path ``LOW_CONFIDENCE``.
    max_bridge_widths : float
        A gap bridged wider than this many cable widths (pieces of different objects?)
        makes the path ``LOW_CONFIDENCE``.
    max_hint_px : float
        Without a previous frame, a start hint farther than this (px) from both ends of the
        path makes it ``LOW_CONFIDENCE`` (the hint points at something else).
    max_hint_widths : float
        The same in cable widths (a width counted as at least 8 px, a click's precision; 0:
        off): a hint many widths beyond the path's end points at a stretch of the cable the
        mask lost (a thin cable in pieces) or at another object.
    max_crossing_turn_deg : float
        A path that turns by more than this (deg) through a crossing region while leaving
        two or more of its arms off the path (it turned onto another strand) is
        ``LOW_CONFIDENCE``.
    drop_far_blobs : bool
        Pieces much smaller than the largest one (< ``far_blob_fraction`` of its area) and
        farther than ``max_gap_px`` from every larger piece are dropped as clutter instead
        of making the frame ``SEVERAL_OBJECTS``; nearer ones are dropped too when the pieces
        do not line up as one cable with them (skeleton shorter than ``far_blob_fraction``
        of the longest piece's).
    far_blob_fraction : float
        See ``drop_far_blobs``.
    max_dropped_widths : float
        Without a previous frame, a piece left out as clutter with an end within this many
        widths (a width counted as at least 8 px) of a real end of the path makes the path
        ``LOW_CONFIDENCE``: it may be the cable's own far stretch beyond a gap of the mask
        (0: off).
    """

    min_blob_px: int = 30
    max_hole_px: int = 64
    max_components: int = 6
    max_gap_px: float = 120.0
    max_gap_bend_rad: float = 1.6
    min_confidence: float = 0.5
    max_foreground_fraction: float = 0.5
    smooth_px: float = 6.0
    denoise: bool = True
    min_length_px: float = 0.0
    min_length_widths: float = 5.0
    min_width_px: float = 2.0
    max_turn_deg: float = 70.0
    max_corner_deg: float = 30.0
    max_branch_widths: float = 4.0
    max_bridge_widths: float = 12.0
    max_hint_px: float = 80.0
    max_hint_widths: float = 3.0
    max_crossing_turn_deg: float = 45.0
    drop_far_blobs: bool = True
    far_blob_fraction: float = 0.25
    max_dropped_widths: float = 6.0

    def __post_init__(self) -> None:
        for name in ("min_blob_px", "max_hole_px", "max_components"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or v < 0:
                raise ConfigError(f"{name} must be an integer >= 0, got {v!r}")
        for name in (
            "max_gap_px",
            "max_gap_bend_rad",
            "smooth_px",
            "min_length_px",
            "min_length_widths",
            "min_width_px",
            "max_branch_widths",
            "max_bridge_widths",
            "max_hint_px",
            "max_hint_widths",
            "max_dropped_widths",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("min_confidence", "max_foreground_fraction", "far_blob_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
                raise ConfigError(f"{name} must be in [0, 1], got {v!r}")
        for name in ("max_turn_deg", "max_crossing_turn_deg", "max_corner_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 < v <= 180.0):
                raise ConfigError(f"{name} must be in (0, 180] degrees, got {v!r}")
        if not isinstance(self.denoise, bool) or not isinstance(self.drop_far_blobs, bool):
            raise ConfigError("denoise and drop_far_blobs must be true or false")


DEFAULT_CONFIG = ExtractorConfig()


# ----------------------------------------------------------------------------- geometry
_arclen = arc_length
resample = resample_unchecked


def _ang(u: NDArray, v: NDArray) -> float:
    c = float(u[0] * v[0] + u[1] * v[1])
    return math.acos(max(-1.0, min(1.0, c)))


def _unit(v: NDArray) -> NDArray:
    n = math.hypot(v[0], v[1])
    return v / n if n > 1e-12 else np.array([1.0, 0.0])


def _fit_end(chain: NDArray, s: NDArray, t0: float, t1: float) -> tuple[NDArray, NDArray]:
    """Position at arc ``t0`` and unit tangent (increasing arc) of a quadratic fit on [t0, t1]."""
    return _core.fit_end(np.ascontiguousarray(chain, dtype=np.float64), s, float(t0), float(t1))


def _hermite(p0: NDArray, t0: NDArray, p1: NDArray, t1: NDArray) -> NDArray:
    """Cubic Hermite from p0 (unit tangent t0) to p1 (unit tangent t1), ~1 px spacing, no ends."""
    return _core.hermite(
        np.asarray(p0, np.float64),
        np.asarray(t0, np.float64),
        np.asarray(p1, np.float64),
        np.asarray(t1, np.float64),
    )


# ----------------------------------------------------------------------------- graph
class _Graph:
    """Skeleton graph of the crop, in (x, y) px of the full image."""

    def __init__(self, sk: NDArray[np.uint8], origin: NDArray, width: float) -> None:
        kinds, pos, eu, ev, eoff, pix = _core.trace_graph(sk)
        self.w = width
        self.kind = kinds.astype(np.int64)
        self.pos = pos[:, ::-1] + origin
        self.eu = eu.astype(np.int64).tolist()
        self.ev = ev.astype(np.int64).tolist()
        xy = pix[:, ::-1] + origin
        s_all = _core.chain_arclen(pix, eoff)
        bounds = eoff.tolist()
        self.chain: list[NDArray] = [xy[a:b] for a, b in itertools.pairwise(bounds)]
        self.s: list[NDArray] = [s_all[a:b] for a, b in itertools.pairwise(bounds)]
        self.length = [float(s_all[b - 1]) if b > a else 0.0 for a, b in itertools.pairwise(bounds)]
        self.alive = [b - a >= 2 for a, b in itertools.pairwise(bounds)]

    def degree(self) -> NDArray:
        d = np.zeros(len(self.kind), np.int64)
        for e, ok in enumerate(self.alive):
            if ok:
                d[self.eu[e]] += 1
                d[self.ev[e]] += 1
        return d

    def _leave_dir(self, e: int, node: int, dist: float) -> NDArray:
        """Unit direction of chain ``e`` leaving ``node``, over ``dist`` px of arc."""
        c = self.chain[e] if self.eu[e] == node else self.chain[e][::-1]
        s = self.s[e] if self.eu[e] == node else self.s[e][-1] - self.s[e][::-1]
        k = int(np.searchsorted(s, min(dist, 0.5 * s[-1])))
        return _unit(c[min(k, len(c) - 1)] - c[0])

    def prune_spurs(self, short: float, long: float, straight_rad: float = 0.7) -> None:
        """Remove end chains shorter than ``short``, or shorter than ``long`` when the two other
        chains at their junction continue each other within ``straight_rad`` (a side spur)."""
        w = self.w
        for _ in range(4):
            deg = self.degree()
            changed = False
            order = sorted(range(len(self.alive)), key=lambda e: self.length[e])
            for e in order:
                if not self.alive[e] or self.length[e] >= long:
                    continue
                u, v = self.eu[e], self.ev[e]
                ku, kv = self.kind[u], self.kind[v]
                if ku == _END and kv == _JUNCTION:
                    j = v
                elif kv == _END and ku == _JUNCTION:
                    j = u
                else:
                    continue
                if deg[j] < 3:
                    continue
                if self.length[e] >= short:
                    if deg[j] != 3:
                        continue
                    others = [
                        f
                        for f, ok in enumerate(self.alive)
                        if ok and f != e and (self.eu[f] == j or self.ev[f] == j)
                    ]
                    if len(others) != 2 or self.eu[others[0]] == self.ev[others[0]]:
                        continue
                    d1 = self._leave_dir(others[0], j, 2.0 * w + 3.0)
                    d2 = self._leave_dir(others[1], j, 2.0 * w + 3.0)
                    if _ang(d1, -d2) > straight_rad:
                        continue
                self.alive[e] = False
                deg[j] -= 1
                deg[u if j == v else v] -= 1
                changed = True
            if not changed:
                break


class _UF:
    def __init__(self, n: int) -> None:
        self.p = list(range(n))

    def find(self, a: int) -> int:
        while self.p[a] != a:
            self.p[a] = self.p[self.p[a]]
            a = self.p[a]
        return a

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.p[max(ra, rb)] = min(ra, rb)


@dataclass
class _Branch:
    edge: int
    side: int  # 0: chain start at the region, 1: chain end at the region
    region: int
    anchor: NDArray  # position (x, y) where the branch leaves the region
    tangent: NDArray  # unit, pointing away from the region along the branch
    trim: float  # arc length cut off at this end


@dataclass
class _Walk:
    steps: list[tuple[int, int]]  # (edge, direction 0 = along chain, 1 = reversed)
    cost: float
    start_virtual: int  # branch id or -1
    end_virtual: int
    covered: float
    n_cross: int


class _Regions:
    """Crossing regions, branches and the walk search over one skeleton graph."""

    def __init__(self, g: _Graph) -> None:
        self.g = g
        self.uf = _UF(len(g.kind))
        self.internal = [False] * len(g.alive)
        self._join_tiny_chains()
        self._pair_odd_regions()
        self._absorb_short_self_loops()
        self.edges = [e for e, ok in enumerate(g.alive) if ok and not self.internal[e]]
        self._make_branches()
        self._pair_cost: dict[tuple[int, int], float] = {}

    def _join_tiny_chains(self) -> None:
        """Step 1: tiny chains between junctions are thinning artefacts: one region."""
        g, uf = self.g, self.uf
        for e, ok in enumerate(g.alive):
            if ok and g.eu[e] != g.ev[e]:
                if g.kind[g.eu[e]] == _JUNCTION and g.kind[g.ev[e]] == _JUNCTION:
                    if g.length[e] <= 0.5 * g.w + 2.0:
                        uf.union(g.eu[e], g.ev[e])
                        self.internal[e] = True

    def _region_degree(self) -> dict[int, int]:
        """Number of non-internal chain ends at each junction region."""
        g, uf = self.g, self.uf
        d: dict[int, int] = {}
        for e, ok in enumerate(g.alive):
            if ok and not self.internal[e]:
                for v in (g.eu[e], g.ev[e]):
                    if g.kind[v] == _JUNCTION:
                        r = uf.find(v)
                        d[r] = d.get(r, 0) + 1
        return d

    def _pair_odd_regions(self) -> None:
        """Step 2: pair odd regions through the chain joining them (a shared stretch)."""
        g, uf = self.g, self.uf
        odd = sorted(r for r, d in self._region_degree().items() if d % 2 == 1)
        if len(odd) < 2:
            return
        cand: dict[tuple[int, int], tuple[float, int]] = {}
        for e, ok in enumerate(g.alive):
            if not ok or self.internal[e]:
                continue
            u, v = g.eu[e], g.ev[e]
            if g.kind[u] != _JUNCTION or g.kind[v] != _JUNCTION:
                continue
            ru, rv = uf.find(u), uf.find(v)
            if ru == rv or ru not in odd or rv not in odd:
                continue
            if g.length[e] > 12.0 * g.w + 20.0:
                continue
            key = (min(ru, rv), max(ru, rv))
            if key not in cand or g.length[e] < cand[key][0]:
                cand[key] = (g.length[e], e)
        for a, b in _best_matching(odd, cand):
            _, e = cand[(a, b)]
            uf.union(a, b)
            self.internal[e] = True

    def _absorb_short_self_loops(self) -> None:
        """Step 3: short self-loops of a region (bubbles around holes) are internal."""
        g, uf = self.g, self.uf
        for e, ok in enumerate(g.alive):
            if ok and not self.internal[e]:
                u, v = g.eu[e], g.ev[e]
                if g.kind[u] == _JUNCTION and g.kind[v] == _JUNCTION and uf.find(u) == uf.find(v):
                    if g.length[e] <= 3.0 * g.w + 4.0:
                        self.internal[e] = True

    def _make_branches(self) -> None:
        """The branches leaving each region (an isolated cycle's pseudo-node is a region)."""
        g, uf = self.g, self.uf
        self.branches: list[_Branch] = []
        self.region_branches: dict[int, list[int]] = {}
        self.edge_branch: dict[tuple[int, int], int] = {}
        for e in self.edges:
            for side, v in ((0, g.eu[e]), (1, g.ev[e])):
                if g.kind[v] == _END:
                    continue
                r = uf.find(v) if g.kind[v] == _JUNCTION else -1 - v
                other = g.ev[e] if side == 0 else g.eu[e]
                to_region = g.kind[other] != _END
                b = self._make_branch(e, side, r, to_region)
                self.edge_branch[(e, side)] = len(self.branches)
                self.region_branches.setdefault(r, []).append(len(self.branches))
                self.branches.append(b)
        self.odd_regions = {r for r, bs in self.region_branches.items() if len(bs) % 2 == 1}

    def _make_branch(self, e: int, side: int, region: int, to_region: bool) -> _Branch:
        g = self.g
        w = g.w
        chain = g.chain[e] if side == 0 else g.chain[e][::-1]
        s = g.s[e] if side == 0 else g.s[e][-1] - g.s[e][::-1]
        length = g.length[e]
        trim = 0.8 * w + 1.0
        trim = min(trim, (0.45 if to_region else 0.7) * length)
        t1 = min(trim + max(2.5 * w + 4.0, 20.0), (0.5 if to_region else 1.0) * length)
        t1 = max(t1, trim + min(3.0, length - trim))
        anchor, tangent = _fit_end(chain, s, trim, t1)
        return _Branch(e, side, region, anchor, tangent, trim)

    def pair_cost(self, bi: int, bo: int) -> float:
        """Bending (rad) of entering a region through branch ``bi`` and leaving through ``bo``."""
        key = (bi, bo)
        c = self._pair_cost.get(key)
        if c is None:
            a, b = self.branches[bi], self.branches[bo]
            u = -a.tangent
            v = b.tangent
            ch = b.anchor - a.anchor
            d = math.hypot(ch[0], ch[1])
            if d < 0.5 * self.g.w:
                c = _ang(u, v)
            else:
                ch = ch / d
                c = _ang(u, ch) + _ang(ch, v)
            self._pair_cost[key] = c
        return c

    def pieces(self) -> list[list[int]]:
        """Edges grouped by connected piece of the graph."""
        g = self.g
        uf = _UF(len(g.kind))
        for e in self.edges:
            uf.union(self._node_key(g.eu[e]), self._node_key(g.ev[e]))
        groups: dict[int, list[int]] = {}
        for e in self.edges:
            groups.setdefault(uf.find(self._node_key(g.eu[e])), []).append(e)
        return list(groups.values())

    def _node_key(self, v: int) -> int:
        return self.uf.find(v) if self.g.kind[v] == _JUNCTION else v

    def search(self, edges: list[int], max_expand: int = 20000) -> list[_Walk]:
        """All end-to-end walks over the piece, best (least cost) first."""
        g = self.g
        w = g.w
        eset = set(edges)
        total = sum(g.length[e] for e in edges)
        walks: list[_Walk] = []
        seen: set[tuple] = set()
        budget = [max_expand]

        def other_end(e: int, d: int) -> tuple[int, int]:
            # returns (node, side at which we arrive)
            return (g.ev[e], 1) if d == 0 else (g.eu[e], 0)

        def finish(steps, cost, sv, ev_, used, n_cross):
            covered = sum(g.length[e] for e in used)
            c = cost + (total - covered) / w + 0.5 * ((sv >= 0) + (ev_ >= 0))
            key = tuple(steps)
            rkey = tuple((e, 1 - d) for e, d in reversed(steps))
            k = min(key, rkey)
            if k in seen:
                return
            seen.add(k)
            walks.append(_Walk(list(steps), c, sv, ev_, covered, n_cross))

        def walk_from(e: int, d: int, steps, cost, used, sv, n_cross):
            if budget[0] <= 0:
                return
            budget[0] -= 1
            steps.append((e, d))
            used.add(e)
            node, side = other_end(e, d)
            if g.kind[node] == _END:
                finish(steps, cost, sv, -1, used, n_cross)
            else:
                bi = self.edge_branch[(e, side)]
                r = self.branches[bi].region
                moved = False
                for bo in self.region_branches[r]:
                    b = self.branches[bo]
                    if bo == bi or b.edge in used or b.edge not in eset:
                        continue
                    if b.edge == e and len(self.region_branches[r]) > 1 and bo == bi:
                        continue
                    moved = True
                    walk_from(
                        b.edge,
                        b.side,
                        steps,
                        cost + self.pair_cost(bi, bo),
                        used,
                        sv,
                        n_cross + (len(self.region_branches[r]) >= 4),
                    )
                if r in self.odd_regions or not moved:
                    finish(steps, cost, sv, bi, used, n_cross)
            steps.pop()
            used.discard(e)

        starts = []
        for e in edges:
            for d, v in ((0, g.eu[e]), (1, g.ev[e])):
                if g.kind[v] == _END:
                    starts.append((e, d, -1))
        if not starts:  # no real end: start from odd regions (a cable end lies on a strand)
            for r in self.odd_regions:
                for bo in self.region_branches[r]:
                    b = self.branches[bo]
                    if b.edge in eset:
                        starts.append((b.edge, b.side, bo))
        if not starts:  # closed cycle: open it anywhere
            for bs in self.region_branches.values():
                for bo in bs:
                    b = self.branches[bo]
                    if b.edge in eset:
                        starts.append((b.edge, b.side, bo))
                        break
                if starts:
                    break
        for e, d, sv in starts:
            walk_from(e, d, [], 0.0, set(), sv, 0)
        walks.sort(key=lambda wk: wk.cost)
        return walks

    def transitions(self, walk: _Walk) -> list[tuple[int, int]]:
        """(entering branch, leaving branch) at each region the walk passes through."""
        out = []
        for (e, d), (e2, d2) in itertools.pairwise(walk.steps):
            bi = self.edge_branch.get((e, 1 if d == 0 else 0), -1)
            bo = self.edge_branch.get((e2, 0 if d2 == 0 else 1), -1)
            if bi >= 0 and bo >= 0:
                out.append((bi, bo))
        return out

    def sharp_crossings(self, walk: _Walk, max_rad: float) -> list[float]:
        """Turns (rad) above ``max_rad`` through a region where the walk leaves >= 2 arms unused.

        A straight pass through a crossing costs ~0; a walk that turns onto another strand
        at a crossing and leaves both remaining arms off the path is a wrong pairing (two
        cables crossing, or a cable end touching another cable).
        """
        used = {e for e, _ in walk.steps}
        out = []
        for bi, bo in self.transitions(walk):
            c = self.pair_cost(bi, bo)
            if c <= max_rad:
                continue
            r = self.branches[bi].region
            unused = sum(self.branches[b].edge not in used for b in self.region_branches[r])
            if unused >= 2:
                out.append(c)
        return out

    def crossings(self, walk: _Walk) -> int:
        """Crossings passed by a walk: a region with 2k branches holds k - 1 of them."""
        seen = set()
        for e, _ in walk.steps:
            for side in (0, 1):
                b = self.edge_branch.get((e, side))
                if b is not None:
                    seen.add(self.branches[b].region)
        return sum(max(0, len(self.region_branches[r]) // 2 - 1) for r in seen)

    def polyline(self, walk: _Walk) -> tuple[NDArray, NDArray, list[bool]]:
        """Points (x, y), per-point 'bridged' flags and [start is a real end, end is a real end]."""
        g = self.g
        parts: list[NDArray] = []
        flags: list[NDArray] = []
        prev_branch = -1
        for k, (e, d) in enumerate(walk.steps):
            chain = g.chain[e] if d == 0 else g.chain[e][::-1]
            s = g.s[e] if d == 0 else g.s[e][-1] - g.s[e][::-1]
            side_in = 0 if d == 0 else 1  # side of the chain we enter from
            side_out = 1 - side_in
            b_in = self.edge_branch.get((e, side_in), -1)
            b_out = self.edge_branch.get((e, side_out), -1)
            t0 = self.branches[b_in].trim if b_in >= 0 else 0.0
            t1 = s[-1] - (self.branches[b_out].trim if b_out >= 0 else 0.0)
            if k > 0 and prev_branch >= 0 and b_in >= 0:
                a, b = self.branches[prev_branch], self.branches[b_in]
                br = _hermite(a.anchor, -a.tangent, b.anchor, b.tangent)
                parts.append(np.vstack([a.anchor[None], br, b.anchor[None]]))
                flags.append(np.ones(len(br) + 2, bool))
            elif k == 0 and b_in >= 0:
                parts.append(self.branches[b_in].anchor[None])
                flags.append(np.zeros(1, bool))
            sel = (s > t0) & (s < t1)
            parts.append(chain[sel])
            flags.append(np.zeros(int(sel.sum()), bool))
            if b_out >= 0:
                parts.append(self.branches[b_out].anchor[None])
                flags.append(np.zeros(1, bool))
            prev_branch = b_out
        pts = np.vstack(parts)
        fl = np.concatenate(flags)
        # drop duplicates
        keep = np.ones(len(pts), bool)
        keep[1:] = np.hypot(*np.diff(pts, axis=0).T) > 1e-6
        e0, d0 = walk.steps[0]
        e1, d1 = walk.steps[-1]
        first = g.eu[e0] if d0 == 0 else g.ev[e0]
        last = g.ev[e1] if d1 == 0 else g.eu[e1]
        ends = [bool(g.kind[first] == _END), bool(g.kind[last] == _END)]
        return pts[keep], fl[keep], ends


def _best_matching(nodes: list[int], cand: dict[tuple[int, int], tuple[float, int]]):
    """Pairs of ``nodes`` joined by candidate chains: most pairs, then least total length."""
    if not cand:
        return []
    idx = {v: i for i, v in enumerate(nodes)}
    if len(nodes) > 16:
        used: set[int] = set()
        out = []
        for (a, b), _ in sorted(cand.items(), key=lambda kv: kv[1][0]):
            if a not in used and b not in used:
                used |= {a, b}
                out.append((a, b))
        return out
    adj: dict[int, list[tuple[int, float]]] = {}
    for (a, b), (length, _) in cand.items():
        adj.setdefault(idx[a], []).append((idx[b], length))
        adj.setdefault(idx[b], []).append((idx[a], length))
    memo: dict[int, tuple[int, float, tuple]] = {}

    def best(mask: int) -> tuple[int, float, tuple]:
        # first unmatched index i; either leave it single or match it
        if mask in memo:
            return memo[mask]
        i = 0
        while i < len(nodes) and mask >> i & 1:
            i += 1
        if i >= len(nodes):
            return (0, 0.0, ())
        r = best(mask | 1 << i)
        res = (r[0], r[1], r[2])
        for j, length in adj.get(i, []):
            if not mask >> j & 1:
                r2 = best(mask | 1 << i | 1 << j)
                c = (r2[0] + 1, r2[1] + length, ((nodes[i], nodes[j]), *r2[2]))
                if c[0] > res[0] or (c[0] == res[0] and c[1] < res[1]):
                    res = c
        memo[mask] = res
        return res

    return [tuple(sorted(p)) for p in best(0)[2]]


# ----------------------------------------------------------------------------- main entry
@dataclass
class _Piece:
    pts: NDArray
    fixed: NDArray
    ends: list[bool]
    walks: list[_Walk]
    covered: float
    total: float
    n_cross: int
    ambiguity: float  # cost gap to the best different walk (rad); inf if unique
    walk: _Walk | None = None
    edges: list[int] = field(default_factory=list)  # the piece's skeleton chains


def _piece_ends(p: NDArray, w: float) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    s = _arclen(p)
    span = min(max(2.5 * w + 4.0, 20.0), s[-1])
    a0, t0 = _fit_end(p, s, 0.0, span)
    rp = p[::-1]
    rs = s[-1] - s[::-1]
    a1, t1 = _fit_end(rp, rs, 0.0, span)
    return a0, -t0, a1, -t1  # positions and outward tangents at start and end


def _chain_pieces(pieces: list[_Piece], w: float, cfg: ExtractorConfig):
    """Order and orient pieces so that bridging the gaps costs least; None if implausible."""
    k = len(pieces)
    ends = [_piece_ends(p.pts, w) for p in pieces]
    best = None
    for perm in itertools.permutations(range(1, k)):
        order = (0, *perm)
        for flips in itertools.product((False, True), repeat=k):
            if flips[0]:
                continue  # the whole chain reversed is the same chain
            cost = 0.0
            gaps = []
            ok = True
            for a, b, fa, fb in zip(order[:-1], order[1:], flips[:-1], flips[1:], strict=True):
                ea, eb = ends[a], ends[b]
                pa, ta = (ea[0], ea[1]) if fa else (ea[2], ea[3])  # leaving end of a
                pb, tb = (eb[2], eb[3]) if fb else (eb[0], eb[1])  # entering end of b
                ch = pb - pa
                d = math.hypot(*ch)
                if d > cfg.max_gap_px:
                    ok = False
                    break
                if d < max(3.0, w):  # a tiny gap: its chord direction means nothing
                    bend = _ang(ta, -tb)
                else:
                    bend = _ang(ta, ch / d) + _ang(ch / d, -tb)
                if bend > cfg.max_gap_bend_rad:
                    ok = False
                    break
                cost += bend + d / (10.0 * w)
                gaps.append(d)
            if ok and (best is None or cost < best[0]):
                best = (cost, order, flips, gaps)
    return best


def extract_centreline(
    mask: NDArray,
    n_points: int = 32,
    start_hint: ArrayLike | None = None,
    previous: ArrayLike | None = None,
    config: ExtractorConfig = DEFAULT_CONFIG,
    *,
    offset: tuple[int, int] = (0, 0),
) -> CentrelineResult:
    """Ordered, subpixel centreline of the single cable in a binary mask.

    Parameters
    ----------
    mask : (H, W) bool or uint8 ndarray
        Foreground (non-zero) = cable.
    n_points : int
        Number of output points (>= 2), equally spaced along the arc length.
    start_hint : (2,) array_like or None
        Approximate pixel ``(x, y)`` of the gripper end; the path starts at the end nearer
        to it.
    previous : (M, 2) array_like or None
        Last frame's ordered points ``(x, y)`` px (any M >= 2). Used to keep the orientation
        (no index flip) and to break near-ties at crossings. When it is decisive it wins
        over ``start_hint``.
    config : ExtractorConfig
        Thresholds.
    offset : (int, int)
        Pixel ``(x, y)`` of the mask's top-left pixel in the frame when the mask is a window
        of a larger image: the hints and the result are in frame pixels, exactly as if the
        whole frame had been given.

    Returns
    -------
    CentrelineResult
        ``points`` is (n_points, 2) px ``(x, y)``, NaN unless :attr:`~CentrelineResult.has_points`.
        Without ``start_hint`` and ``previous`` the path starts at the topmost end.

    Raises
    ------
    ShapeError
        ``mask`` is not a 2-D bool/uint8 array of at least 3 x 3 px, or the hints are malformed.
    ConfigError
        ``n_points`` is not an integer >= 2.
    """
    t_start = time.perf_counter()
    m8 = as_mask(mask)
    if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 2:
        raise ConfigError(f"n_points must be an integer >= 2, got {n_points!r}")
    n_points = int(n_points)
    hint = _as_points(start_hint, "start_hint")
    prev = _as_points(previous, "previous", 2)
    if not isinstance(config, ExtractorConfig):
        raise ConfigError(f"config must be an ExtractorConfig, got {type(config).__name__}")
    try:
        ox, oy = (int(v) for v in offset)
    except (TypeError, ValueError):
        raise ShapeError(f"offset must be two integers (x, y) px, got {offset!r}") from None
    try:
        return _extract(m8, n_points, hint, prev, config, t_start, (ox, oy))
    except Exception as exc:  # a frame never ends the episode: it is bad input
        return empty_result(
            n_points,
            Status.BAD_INPUT,
            f"perception failed on this mask ({type(exc).__name__}: {exc})",
            (time.perf_counter() - t_start) * 1e3,
        )


def _corner_turn(pts: NDArray, k: int, skip_near: NDArray | None = None) -> float:
    """Largest turn (rad) concentrated at one point: the turn between the chords ``k`` before
    and after it less the larger turn of each chord with its outer neighbour chord (an arc
    turns as much there, a corner between straight stretches does not); 0 if too short.
    Points within ``k`` px of a point of ``skip_near`` are not looked at."""
    n = len(pts)
    if n < 4 * k + 1:
        return 0.0
    i = np.arange(2 * k, n - 2 * k)
    if skip_near is not None and len(skip_near):
        q = skip_near[:: max(1, len(skip_near) // 256)]
        near = np.zeros(len(i), bool)
        for j0 in range(0, len(i), 512):
            d = pts[i[j0 : j0 + 512], None, :] - q[None, :, :]
            near[j0 : j0 + 512] = np.min(np.hypot(d[..., 0], d[..., 1]), axis=1) < k
        i = i[~near]
        if not len(i):
            return 0.0
    c_in, c_out = pts[i] - pts[i - k], pts[i + k] - pts[i]
    c_before, c_after = pts[i - k] - pts[i - 2 * k], pts[i + 2 * k] - pts[i + k]
    t = _chord_angles(c_in, c_out)
    side = np.maximum(_chord_angles(c_before, c_in), _chord_angles(c_out, c_after))
    return float(np.max(t - side))


def _chord_angles(a: NDArray, b: NDArray) -> NDArray:
    """Unsigned angle (rad) between the rows of ``a`` and ``b``."""
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return np.abs(np.arctan2(cross, (a * b).sum(1)))


def _turns(pts: NDArray, k: int) -> NDArray:
    """Turn (rad) between the chords ``p[i-k] -> p[i]`` and ``p[i] -> p[i+k]`` at each i."""
    if len(pts) < 2 * k + 1:
        return np.zeros(0)
    a = pts[k:-k] - pts[: -2 * k]
    b = pts[2 * k :] - pts[k:-k]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = (a * b).sum(1)
    return np.abs(np.arctan2(cross, dot))


def _drop_far_blobs(keep: NDArray, areas: NDArray, labels: NDArray, boxes: NDArray, cfg):
    """Drop pieces much smaller than the largest and farther than ``max_gap_px`` from all
    larger pieces (clutter of the cable's colour elsewhere in the frame)."""
    a = areas[keep]
    big = a >= cfg.far_blob_fraction * a.max()
    if big.all():
        return keep
    bk = keep[big]
    x0, y0 = int(boxes[bk, 0].min()), int(boxes[bk, 1].min())
    x1, y1 = int(boxes[bk, 2].max()), int(boxes[bk, 3].max())
    lut = np.zeros(len(areas), bool)
    lut[bk] = True
    n_big = int(areas[bk].sum())  # every pixel of the larger pieces lies in their box
    step = max(1, n_big // 4000)
    bxy = np.empty((-(-n_big // step), 2))
    _core.label_points(labels, lut, y0, y1, x0, x1, step, bxy)
    out = list(keep[big])
    small = keep[~big]
    # each small piece's centroid, and whether it is surely near (or surely far from) the
    # larger pieces' pixels, by squared distances with half a pixel to spare; only a piece
    # in between (rare) is measured with numpy's hypot, so the test is exactly
    # min(hypot) <= max_gap_px
    g = float(cfg.max_gap_px)
    sure = math.isfinite(g) and g >= 1.0
    cx, cy = np.empty(len(small)), np.empty(len(small))
    state = np.empty(len(small), np.int8)
    lo2, hi2 = ((g - 0.5) ** 2, (g + 0.5) ** 2) if sure else (-1.0, math.inf)
    _core.blob_centroids_near(labels, small, boxes, bxy, lo2, hi2, cx, cy, state)
    for k, x, y, st in zip(small, cx, cy, state, strict=True):
        if st == 1 or (st == 2 and float(np.min(np.hypot(*(bxy - (x, y)).T))) <= g):
            out.append(k)
    return np.sort(np.array(out, dtype=keep.dtype))


_MAX_EDGES = 300  # more skeleton branches than this: noise, not a cable (and an unbounded walk)


def _fill_narrow_holes(crop: NDArray[np.uint8], outside: NDArray[np.uint8]) -> int:
    """Fill holes much narrower than the cable (a highlight along the cable segmented out);
    loop interiors are wider and stay. ``outside`` is the flood fill after ``fill_holes``
    (holes marked 3). Returns the number of pixels filled."""
    holes = np.empty_like(crop)
    if not _core.open_holes(crop, outside, holes):
        return 0
    w_full = _core.width_estimate(crop | holes)
    r = max(1, math.floor(0.2 * w_full))
    # a hole wider than 2 r + 1 keeps pixels under an erosion by a (2 r + 1) square
    eroded = cv2.erode(holes, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
    return _core.fill_narrow(crop, holes, eroded)


@dataclass
class _Prepared:
    """A mask turned into a pruned skeleton graph with its crossing regions."""

    crop: NDArray[np.uint8]  # the kept pieces, holes filled, with a _PAD border
    origin: NDArray  # frame pixel (x, y) of crop[0, 0]
    g: _Graph
    reg: _Regions
    width: float
    n_kept: int
    n_dropped: int


def _prepare(
    m8: NDArray[np.uint8],
    config: ExtractorConfig,
    offset: tuple[int, int],
    max_components: int,
    drop_far: bool,
) -> _Prepared | tuple[Status, str, int]:
    """Steps 1-4 of the pipeline, or ``(status, message, n_pieces)`` when the mask is unusable."""
    h, w_img = m8.shape
    n_fg = cv2.countNonZero(m8)
    if n_fg == 0:
        return Status.NO_OBJECT, "the mask is empty", 0
    if n_fg > config.max_foreground_fraction * h * w_img:
        return (
            Status.BAD_INPUT,
            f"{n_fg / (h * w_img):.0%} of the frame is foreground "
            f"(> {config.max_foreground_fraction:.0%}): not a cable",
            0,
        )
    bx, by, bw, bh = cv2.boundingRect(m8)
    ncc, labels = cv2.connectedComponents(m8, connectivity=8, ltype=cv2.CV_32S)
    areas_all, boxes = _core.component_stats(labels, ncc, by, by + bh, bx, bx + bw)
    keep = np.nonzero(areas_all >= max(1, config.min_blob_px))[0]
    keep = keep[keep > 0]
    if len(keep) == 0:
        return Status.NO_OBJECT, f"only specks (< {config.min_blob_px} px) in the mask", 0
    n_dropped = 0
    if drop_far and 1 < len(keep) <= 64:
        kept = _drop_far_blobs(keep, areas_all, labels, boxes, config)
        n_dropped = len(keep) - len(kept)
        keep = kept
    if len(keep) > max_components:
        return (
            Status.SEVERAL_OBJECTS,
            f"{len(keep)} pieces (> max_components={max_components})",
            len(keep),
        )
    x0, y0 = int(boxes[keep, 0].min()), int(boxes[keep, 1].min())
    x1, y1 = int(boxes[keep, 2].max()), int(boxes[keep, 3].max())
    crop = np.zeros((y1 - y0 + 2 * _PAD, x1 - x0 + 2 * _PAD), np.uint8)
    inner = crop[_PAD:-_PAD, _PAD:-_PAD]
    if len(keep) == ncc - 1:
        np.not_equal(m8[y0:y1, x0:x1], 0, out=inner.view(bool))
    else:
        lut = np.zeros(ncc, np.uint8)
        lut[keep] = 1
        _core.keep_labels(labels, lut, y0, x0, inner)
    area = int(areas_all[keep].sum())
    # fill small holes (background not reachable from the border, up to max_hole_px)
    if config.max_hole_px > 0:
        outside = crop.copy()
        cv2.floodFill(outside, None, (0, 0), 2)
        area += _core.fill_holes(crop, outside, int(config.max_hole_px))
        area += _fill_narrow_holes(crop, outside)
    # thin a denoised copy (3 x 3 majority vote) when the cable is wide enough to afford it;
    # the subpixel step uses the mask itself
    if config.denoise and _core.width_estimate(crop) >= _DENOISE_MIN_WIDTH:
        img = cv2.medianBlur(crop, 3)
    else:
        img = crop.copy()
    n_sk = _core.thin(img)
    origin = np.array([x0 - _PAD + offset[0], y0 - _PAD + offset[1]], np.float64)
    if n_sk < 2:
        return Status.BAD_INPUT, "the foreground thins to a point: not a cable", len(keep)
    g = _Graph(img, origin, 1.0)
    if len(g.eu) > _MAX_EDGES:
        return (
            Status.BAD_INPUT,
            f"the skeleton has {len(g.eu)} branches (> {_MAX_EDGES}): not a cable (noise?)",
            len(keep),
        )
    total_len = float(sum(g.length))
    width = max(1.0, area / max(total_len, 1.0))
    if total_len < 3.0 * width:
        return (
            Status.BAD_INPUT,
            f"blob of width ~{width:.0f} px and length ~{total_len:.0f} px: not a cable",
            len(keep),
        )
    g.w = width
    g.prune_spurs(1.0 * width + 3.0, 3.0 * width + 3.0)
    return _Prepared(crop, origin, g, _Regions(g), width, len(keep), n_dropped)


class _Refused(Exception):
    """A step found the mask unusable: ``status`` and ``message`` say why."""

    def __init__(self, status: Status, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _extract(m8, n_points, hint, prev, config, t_start, offset) -> CentrelineResult:
    def done(status: Status, msg: str, ncomp: int = 0) -> CentrelineResult:
        return empty_result(n_points, status, msg, (time.perf_counter() - t_start) * 1e3, ncomp)

    prep = _prepare(m8, config, offset, config.max_components, config.drop_far_blobs)
    if isinstance(prep, tuple):
        return done(*prep)
    try:
        pieces, n_tiny = _walk_pieces(prep, config)
        if prev is not None:
            _break_ties_with_previous(prep.reg, pieces, prev)
        pieces, ch, dropped = _chain_over_gaps(pieces, prep.width, config)
        pts, fixed, ends, gaps, bridged = _join_pieces(pieces, ch, prep.width, config)
        pts, fixed, ends = _orient(pts, fixed, ends, hint, prev)
        # subpixel
        pts, local_w, n_meas = _refine(prep.crop, pts, fixed, ends, prep.origin, prep.width, config)
        if len(pts) < 2:
            raise _Refused(Status.BAD_INPUT, "degenerate path")
        # without a previous frame the hint alone says which end is the gripper's
        hint_px = (
            min(math.hypot(*(p - hint)) for p in (pts[0], pts[-1]))
            if prev is None and hint is not None
            else 0.0
        )
        near = _near_dropped(pts, ends, dropped, prep.width, config) if prev is None else None
        return _judge(
            prep,
            pieces,
            pts,
            fixed,
            bridged,
            ends,
            gaps,
            local_w,
            n_meas,
            prep.n_dropped + len(dropped) + n_tiny,
            hint_px,
            n_points,
            config,
            t_start,
            (near,) if near else (),
        )
    except _Refused as r:
        return done(r.status, r.message, prep.n_kept)


def _walk_pieces(prep: _Prepared, config: ExtractorConfig) -> tuple[list[_Piece], int]:
    """The best walk over each piece of the skeleton, and how many tiny pieces were left out."""
    g, reg, width = prep.g, prep.reg, prep.width
    all_groups = reg.pieces()
    # drop tiny skeleton pieces (left-overs of specks kept by min_blob_px)
    groups = [es for es in all_groups if sum(g.length[e] for e in es) >= 2.0 * width]
    if not groups:
        raise _Refused(Status.BAD_INPUT, "no piece longer than two widths")
    if len(groups) > config.max_components:
        raise _Refused(Status.SEVERAL_OBJECTS, f"{len(groups)} skeleton pieces")
    pieces: list[_Piece] = []
    for es in groups:
        walks = reg.search(es)
        if not walks:
            raise _Refused(Status.LOW_CONFIDENCE, "no walk found through the skeleton")
        best = walks[0]
        total = sum(g.length[e] for e in es)
        amb = walks[1].cost - best.cost if len(walks) > 1 else math.inf
        pts, fixed, ends = reg.polyline(best)
        pieces.append(
            _Piece(pts, fixed, ends, walks, best.covered, total, reg.crossings(best), amb)
        )
        pieces[-1].walk = best
        pieces[-1].edges = es
    return pieces, len(all_groups) - len(groups)


def _break_ties_with_previous(reg: _Regions, pieces: list[_Piece], prev: NDArray) -> None:
    """Among near-tied walks of a single piece, take the one closest to the previous frame."""
    if len(pieces) != 1 or len(pieces[0].walks) <= 1:
        return
    p0 = pieces[0]
    cands = [wk for wk in p0.walks[:6] if wk.cost <= p0.walks[0].cost + 0.6]
    if len(cands) <= 1:
        return
    m = len(prev)
    scores = []
    for wk in cands:
        q = resample(reg.polyline(wk)[0], m)
        scores.append(min(np.mean(np.hypot(*(q - prev).T)), np.mean(np.hypot(*(q[::-1] - prev).T))))
    j = int(np.argmin(scores))
    if j != 0:
        pts, fixed, ends = reg.polyline(cands[j])
        p0.pts, p0.fixed, p0.ends, p0.walk = pts, fixed, ends, cands[j]
        p0.covered, p0.n_cross = cands[j].covered, reg.crossings(cands[j])
    srt = sorted(scores)
    # the previous frame disambiguates when the chosen walk is clearly closer
    if srt[1] > 1.5 * srt[0] + 1.0:
        p0.ambiguity = max(p0.ambiguity, 0.5)


def _chain_over_gaps(pieces: list[_Piece], width: float, config: ExtractorConfig):
    """Chain the pieces across gaps, dropping clutter; ``(pieces, chain or None, the pieces
    dropped)``."""
    dropped: list[_Piece] = []
    ch = _chain_pieces(pieces, width, config) if len(pieces) > 1 else None
    if ch is None and len(pieces) > 1 and config.drop_far_blobs:
        # clutter of the cable's colour near it: leave out the small pieces and try again
        longest = max(p.total for p in pieces)
        big = [p for p in pieces if p.total >= config.far_blob_fraction * longest]
        if len(big) < len(pieces):
            dropped += [p for p in pieces if p.total < config.far_blob_fraction * longest]
            pieces = big
            ch = _chain_pieces(pieces, width, config) if len(pieces) > 1 else None
    while ch is not None and config.drop_far_blobs:
        # a small piece chained at an end of the cable across a gap wider than two widths is
        # more likely clutter than the cable's tip (a visible stretch between two occluders
        # lies inside the chain; a crack from mask noise is narrow)
        longest = max(p.total for p in pieces)
        order, gaps = ch[1], ch[3]
        tips = {
            i
            for i, g in ((order[0], gaps[0]), (order[-1], gaps[-1]))
            if pieces[i].total < 0.25 * longest and g > 2.0 * width
        }
        if not tips:
            break
        dropped += [p for i, p in enumerate(pieces) if i in tips]
        pieces = [p for i, p in enumerate(pieces) if i not in tips]
        ch = _chain_pieces(pieces, width, config) if len(pieces) > 1 else None
    return pieces, ch, dropped


def _near_dropped(
    pts: NDArray, ends: list[bool], dropped: list[_Piece], width: float, cfg: ExtractorConfig
) -> str | None:
    """Why the path may be only part of the cable, or None: a piece left out as clutter has
    an end within ``max_dropped_widths`` widths (a width counted as at least 8 px) of one of
    the path's real ends. The piece was too small, too far or too bent to chain, but a
    cable's own far stretch, cut off by a gap of the mask (a thin cable, a shadow, blur),
    looks exactly like that; clutter of the cable's colour lies farther away."""
    if cfg.max_dropped_widths <= 0 or not dropped or len(pts) < 2:
        return None
    reach = cfg.max_dropped_widths * max(width, 8.0)
    best = None
    for name, i, real in (("gripper", 0, ends[0]), ("far", -1, ends[1])):
        if not real:
            continue
        for p in dropped:
            d = min(math.hypot(*(q - pts[i])) for q in (p.pts[0], p.pts[-1]))
            if d <= reach and (best is None or d < best[0]):
                best = (d, name, p.total)
    if best is None:
        return None
    d, name, length = best
    return (
        f"a piece of {length:.0f} px left out as clutter ends {d:.0f} px from its {name} end "
        f"(<= max_dropped_widths {cfg.max_dropped_widths:g}): the path may be only part of "
        "the cable"
    )


def _join_pieces(pieces: list[_Piece], ch, width: float, config: ExtractorConfig):
    """One path through the chained pieces, bridges flagged fixed.

    Returns ``(pts, fixed, ends, gaps px, the points bridging the gaps)``."""
    if len(pieces) == 1:
        return pieces[0].pts, pieces[0].fixed, pieces[0].ends, [], np.zeros((0, 2))
    if ch is None:
        raise _Refused(
            Status.SEVERAL_OBJECTS,
            f"{len(pieces)} pieces that do not line up as one cable "
            f"(gap > {config.max_gap_px:g} px or bend > {config.max_gap_bend_rad:g} rad)",
        )
    _, order, flips, gaps = ch
    parts, fl, bridges = [], [], []
    ends = [True, True]
    prev_end = None
    for i, (pi, f) in enumerate(zip(order, flips, strict=True)):
        pc = pieces[pi]
        p = pc.pts[::-1] if f else pc.pts
        fx = pc.fixed[::-1] if f else pc.fixed
        e2 = pc.ends[::-1] if f else pc.ends
        if i == 0:
            ends[0] = e2[0]
        if prev_end is not None:
            pa, ta = prev_end  # end point and direction of travel there
            _, t_out, _, _ = _piece_ends(p, width)  # outward tangent at this piece's start
            br = _hermite(pa, ta, p[0], -t_out)
            parts.append(br)
            bridges.append(br)
            fl.append(np.ones(len(br), bool))
        parts.append(p)
        fl.append(fx)
        _, _, _, t1 = _piece_ends(p, width)
        prev_end = (p[-1], t1)
        ends[1] = e2[1]
    gap_px = [float(d) for d in gaps]
    return np.vstack(parts), np.concatenate(fl), ends, gap_px, np.vstack(bridges)


def _orient(pts: NDArray, fixed: NDArray, ends: list[bool], hint, prev):
    """Gripper end first: as the previous frame when decisive, else nearest the hint, else
    the topmost end."""
    flip = False
    decided = False
    if prev is not None:
        q = resample(pts, len(prev))
        d_f = float(np.mean(np.hypot(*(q - prev).T)))
        d_r = float(np.mean(np.hypot(*(q[::-1] - prev).T)))
        if min(d_f, d_r) < 0.8 * max(d_f, d_r):
            flip = d_r < d_f
            decided = True
    if not decided and hint is not None:
        flip = math.hypot(*(pts[-1] - hint)) < math.hypot(*(pts[0] - hint))
        decided = True
    if not decided:
        a, b = pts[0], pts[-1]
        flip = (b[1], b[0]) < (a[1], a[0])
    if flip:
        return pts[::-1].copy(), fixed[::-1].copy(), ends[::-1]
    return pts, fixed, ends


def _judge(
    prep: _Prepared,
    pieces: list[_Piece],
    pts: NDArray,
    fixed: NDArray,
    bridged: NDArray,
    ends: list[bool],
    gaps: list[float],
    local_w: NDArray,
    n_meas: int,
    n_dropped: int,
    hint_px: float,
    n_points: int,
    config: ExtractorConfig,
    t_start: float,
    extra_doubts: tuple[str, ...] = (),
) -> CentrelineResult:
    """Confidence, status and message of the refined path; the result."""
    g, reg, width = prep.g, prep.reg, prep.width
    out = resample(pts, n_points)
    out.flags.writeable = False
    length = float(_arclen(pts)[-1])
    w_est = float(np.median(local_w)) if len(local_w) else width
    gap_px = float(sum(gaps))
    # several pieces with many real ends, that the best walk leaves largely unexplained
    n_real_ends = int(
        np.sum(g.kind[np.unique(np.array([[g.eu[e], g.ev[e]] for e in reg.edges]))] == _END)
    )
    covered = sum(p.covered for p in pieces)
    total = sum(p.total for p in pieces)
    n_cross = sum(p.n_cross for p in pieces)
    amb = min(p.ambiguity for p in pieces)
    c_amb = 1.0 if not math.isfinite(amb) else min(1.0, 0.35 + 0.65 * amb / 0.5)
    cov = covered / max(total, 1e-9)
    c_cov = min(1.0, max(0.0, (cov - 0.6) / 0.3))
    c_gap = max(0.0, 1.0 - 2.0 * gap_px / max(length, 1e-9))
    c_end = 0.6 ** (2 - sum(ends))
    free = max(1, int(np.sum(~fixed)))
    c_meas = min(1.0, max(0.0, (n_meas / free - 0.3) / 0.4))
    conf = float(np.clip(c_amb * c_cov * c_gap * c_end * c_meas, 0.0, 1.0))
    msgs = []
    if cov < 0.9:
        msgs.append(f"path explains {cov:.0%} of the skeleton")
    if c_amb < 1.0:
        msgs.append(f"crossing pairing margin {amb:.2f} rad")
    if sum(ends) < 2:
        msgs.append(f"{2 - sum(ends)} end(s) hidden in a crossing")
    if n_real_ends > 2 and cov < 0.85:
        raise _Refused(
            Status.SEVERAL_OBJECTS,
            f"skeleton has {n_real_ends} ends and one path explains {cov:.0%} of it",
        )
    doubts = _doubts(reg, pieces, pts, bridged, length, w_est, width, config)
    doubts += _piece_doubts(g, pieces, gaps, hint_px, width, config)
    doubts += list(extra_doubts)
    if n_dropped:
        msgs.append(f"{n_dropped} small piece(s) off the cable dropped (clutter)")
    if len(pieces) > 1:
        msgs.insert(0, f"{len(pieces)} pieces chained, {gap_px:.0f} px bridged")
    if doubts or conf < config.min_confidence:
        status = Status.LOW_CONFIDENCE
        if conf < config.min_confidence:
            doubts.append(f"confidence {conf:.2f} < {config.min_confidence:g}")
        msgs = doubts + msgs
        conf = min(conf, 0.99 * config.min_confidence) if doubts else conf
    elif len(pieces) > 1:
        status = Status.GAP
    else:
        status = Status.OK
    return CentrelineResult(
        points=out,
        status=status,
        confidence=conf,
        length_px=length,
        width_px=w_est,
        n_components=prep.n_kept,
        n_crossings=n_cross,
        gap_px=gap_px,
        time_ms=(time.perf_counter() - t_start) * 1e3,
        message="; ".join(msgs) if msgs else "ok",
    )


def _doubts(reg, pieces, pts, bridged, length, w_est, width, config) -> list[str]:
    """Reasons the path may be wrong whatever its confidence (each makes it LOW_CONFIDENCE)."""
    w = w_est if math.isfinite(w_est) else width
    doubts = _shape_doubts(pts, length, w, config, bridged)
    sharp = [
        a
        for p in pieces
        if p.walk is not None
        for a in reg.sharp_crossings(p.walk, math.radians(config.max_crossing_turn_deg))
    ]
    if sharp:
        doubts.append(
            f"turns {math.degrees(max(sharp)):.0f} deg through a crossing, leaving two arms "
            "off the path (onto another strand?)"
        )
    return doubts


def _shape_doubts(
    pts: NDArray, length: float, w: float, config: ExtractorConfig, bridged: NDArray | None = None
) -> list[str]:
    """A path that no single cable can have: a kink, a corner, too short.

    ``bridged`` are the points (x, y) bridging gaps between pieces: no corner is looked for
    near them (a bridge's bend has its own limit, ``max_gap_bend_rad``)."""
    doubts = []
    k = max(5, round(w))
    turn = _turns(pts, k)
    if len(turn) and float(turn.max()) > math.radians(config.max_turn_deg):
        doubts.append(
            f"bends {math.degrees(float(turn.max())):.0f} deg within one cable width "
            f"(> {config.max_turn_deg:g}): a kink, or two cables meeting"
        )
    else:
        corner = _corner_turn(pts, k + 3, bridged)
        if corner > math.radians(config.max_corner_deg):
            doubts.append(
                f"a corner of {math.degrees(corner):.0f} deg between two straight stretches "
                f"(> max_corner_deg {config.max_corner_deg:g}): two cables meeting end to end?"
            )
    if length < config.min_length_px:
        doubts.append(f"length {length:.0f} px < min_length_px {config.min_length_px:g}")
    elif length < config.min_length_widths * max(w, 3.0):
        doubts.append(
            f"length {length:.0f} px is {length / max(w, 3.0):.1f} widths "
            f"(< min_length_widths {config.min_length_widths:g}): a fragment, not a cable"
        )
    if w < config.min_width_px:
        doubts.append(
            f"width {w:.1f} px < min_width_px {config.min_width_px:g}: a hairline of noise?"
        )
    return doubts


def _piece_doubts(g, pieces, gaps, hint_px: float, width: float, cfg: ExtractorConfig) -> list[str]:
    """A path that may be of other objects: a long branch left off, a long bridge, a far hint."""
    doubts = []
    off = [
        g.length[e]
        for p in pieces
        if p.walk is not None
        for e in set(p.edges) - {e for e, _ in p.walk.steps}
    ]
    if off and max(off) > cfg.max_branch_widths * width:
        doubts.append(
            f"a branch of {max(off):.0f} px ({max(off) / width:.1f} widths) is off the path: "
            "another cable's end touching this one (a T)?"
        )
    if gaps and max(gaps) > cfg.max_bridge_widths * width:
        doubts.append(
            f"bridges a gap of {max(gaps):.0f} px ({max(gaps) / width:.1f} widths > "
            f"max_bridge_widths {cfg.max_bridge_widths:g}): pieces of different objects?"
        )
    if hint_px > cfg.max_hint_px:
        doubts.append(
            f"no end within max_hint_px {cfg.max_hint_px:g} of the start hint (nearest "
            f"{hint_px:.0f} px): the hint points at something else?"
        )
    elif cfg.max_hint_widths > 0 and hint_px > cfg.max_hint_widths * max(width, 8.0):
        doubts.append(
            f"the start hint is {hint_px:.0f} px ({hint_px / width:.1f} widths, > "
            f"max_hint_widths {cfg.max_hint_widths:g}) from the nearest end: the mask lost "
            "the cable there, or the hint points at something else?"
        )
    return doubts


def _refine(crop, pts, fixed, ends, origin, width, cfg: ExtractorConfig):
    """Subpixel refinement of a pixel path (x, y); returns (points, local widths, n measured)."""
    rc0 = np.ascontiguousarray((pts - origin)[:, ::-1])
    rc, fx, total = _core.resample_path(rc0, np.ascontiguousarray(fixed), 1.0)
    if total < 1.0:
        return pts, np.zeros(0), 0
    n = len(rc)
    out = np.empty_like(rc)
    lw = np.empty(n)
    half = max(2, round(0.5 * width))
    n_meas = _core.refine_normals(crop, rc, fx, half, float(width), out, lw)
    good = lw > 0
    if good.any():
        # a cross-section much narrower or wider than the cable's median hit a speck or a
        # hole of the mask: keep the skeleton position there
        med = float(np.median(lw[good]))
        odd = good & (np.abs(lw - med) > 0.3 * med + 1.0)
        if odd.any():
            out[odd] = rc[odd]
            n_meas -= int(odd.sum())
            good &= ~odd
    local_w = lw[good]
    hw = 0.5 * float(np.median(local_w)) if len(local_w) else 0.5 * width
    # smoothing along the path
    half_s = round(cfg.smooth_px)
    if half_s >= 2:
        out = _core.smooth_quadratic(out, half_s)
    # extend / trim the real ends to the mask's tip minus half a width
    res = out
    for end in (0, 1):
        if not ends[end]:
            continue
        q = res if end == 1 else res[::-1]
        k = min(len(q) - 1, max(2, round(width)))
        if k < 2:
            continue
        tan = q[-1] - q[-1 - k]
        nt = math.hypot(*tan)
        if nt < 1e-9:
            continue
        tan = tan / nt
        e = _core.march_to_edge(
            crop, float(q[-1, 0]), float(q[-1, 1]), float(tan[0]), float(tan[1]), 2.0 * width + 4.0
        )
        if e < 0:
            continue
        ext = e - hw
        if ext > 0.25:
            q = np.vstack([q, q[-1] + tan * ext])
        elif ext < -0.25:
            sq = _arclen(q)
            keep_to = sq[-1] + ext
            if keep_to > 1.0:
                j = int(np.searchsorted(sq, keep_to))
                f = (keep_to - sq[j - 1]) / max(sq[j] - sq[j - 1], 1e-9)
                q = np.vstack([q[:j], q[j - 1] + f * (q[j] - q[j - 1])])
        res = q if end == 1 else q[::-1]
    xy = res[:, ::-1] + origin
    return xy, local_w, n_meas
