"""Several cables in one mask: each cable's ordered centreline, and picking the manipulated one.

The mask goes through the same steps as :func:`~shapeservo.perception.extract_centreline`
(pieces, skeleton, graph, spur pruning, crossing regions with their branches), then:

1. **Pairing.** At every crossing region the branches are paired so that the total turning
   (the pairing cost of the single-cable walk: incoming direction, chord, outgoing
   direction) plus the jump in curvature between the paired branches (over four widths;
   it tells a cable bending away from one it touches from a crossing) is least, over all
   pairings (exhaustive up to 8 branches, greedy above). A
   region with an odd number of branches leaves one unpaired: a cable end lying on another
   cable. The cost gap to the second-best pairing is the region's margin.
2. **Cables.** Starting at every real end (and every unpaired branch), the chains are
   followed through the pairings to the other end; each such path is one cable. Crossings
   between cables and a cable's own crossings are resolved the same way.
3. **Each cable** is refined to subpixel, smoothed and resampled exactly like a single
   cable, and gets its own confidence (pairing margins of the regions it passes, ends
   hidden in crossings, measurable cross-sections) and status (``OK`` or
   ``LOW_CONFIDENCE``; a kink or a length under ``min_length_px`` is ``LOW_CONFIDENCE``).

:func:`pick_cable` chooses the manipulated cable: the one nearest the previous frame's
centreline, else the one with an end nearest the gripper-end hint, and orients it.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception.centreline import (
    _END,
    DEFAULT_CONFIG,
    ExtractorConfig,
    _arclen,
    _as_points,
    _fit_end,
    _prepare,
    _refine,
    _shape_doubts,
    _Walk,
    as_mask,
    resample,
)
from shapeservo.perception.colour_path import colour_fraction
from shapeservo.perception.metrics import _point_to_segments
from shapeservo.perception.types import CentrelineResult, Status, doubted

__all__ = ["CablesResult", "extract_centrelines", "loose_beyond", "pick_cable"]

_MAX_EXACT = 8  # branches per region paired exhaustively


@dataclass(frozen=True)
class CablesResult:
    """All cables found in one mask.

    Attributes
    ----------
    cables : tuple of CentrelineResult
        One per cable (status ``OK`` or ``LOW_CONFIDENCE``, points filled), longest first;
        each oriented with its topmost end first.
    status : Status
        ``OK`` when at least one cable was found, else why not (``NO_OBJECT``,
        ``BAD_INPUT``...).
    message : str
        Human-readable summary.
    time_ms : float
        Wall time, ms.
    """

    cables: tuple[CentrelineResult, ...]
    status: Status
    message: str
    time_ms: float = 0.0


def _pairings(items: list[int]) -> list[list[tuple[int, int]]]:
    """All perfect matchings of an even list (or, odd, with one item left out)."""
    if len(items) % 2 == 1:
        out = []
        for i in range(len(items)):
            out += _pairings(items[:i] + items[i + 1 :])
        return out
    if not items:
        return [[]]
    a, rest = items[0], items[1:]
    out = []
    for i, b in enumerate(rest):
        for m in _pairings(rest[:i] + rest[i + 1 :]):
            out.append([(a, b), *m])
    return out


def _curvature(reg, bi: int) -> float:
    """Signed curvature (rad/px) of branch ``bi`` traversed away from its region."""
    b = reg.branches[bi]
    g = reg.g
    e = b.edge
    chain = g.chain[e] if b.side == 0 else g.chain[e][::-1]
    s = g.s[e] if b.side == 0 else g.s[e][-1] - g.s[e][::-1]
    other = g.ev[e] if b.side == 0 else g.eu[e]
    limit = g.length[e] * (1.0 if g.kind[other] == _END else 0.5)
    a0 = b.trim
    a1 = min(a0 + 2.0 * max(2.5 * g.w + 4.0, 20.0), limit)
    if a1 - a0 < 8.0:
        return 0.0
    am = 0.5 * (a0 + a1)
    _, t0 = _fit_end(chain, s, a0, am)
    _, t1 = _fit_end(chain, s, am, a1)
    turn = math.atan2(t0[0] * t1[1] - t0[1] * t1[0], t0[0] * t1[0] + t0[1] * t1[1])
    return turn / (am - a0)


def _pair_region(reg, bs: list[int]) -> tuple[dict[int, int], float]:
    """Least-turning pairing of a region's branches: partner map and margin (rad).

    The cost of a pair is the turning through the region plus the jump of curvature
    between the two branches over four cable widths: a cable bending away from another
    it touches (a kiss) keeps its own curvature, the wrong pairing would not.
    """
    if len(bs) < 2:
        return {}, math.inf
    kappa = {b: _curvature(reg, b) for b in bs}
    span = 4.0 * reg.g.w

    def cost(a: int, b: int) -> float:
        return reg.pair_cost(a, b) + span * abs(kappa[a] + kappa[b])

    if len(bs) <= _MAX_EXACT:
        ms = _pairings(bs)
        scored = sorted((sum(cost(a, b) for a, b in m), i) for i, m in enumerate(ms))
        best = ms[scored[0][1]]
        margin = scored[1][0] - scored[0][0] if len(scored) > 1 else math.inf
    else:  # greedy: cheapest pair first
        cand = sorted((cost(a, b), a, b) for a, b in itertools.combinations(bs, 2))
        used: set[int] = set()
        best = []
        for _, a, b in cand:
            if a not in used and b not in used:
                used |= {a, b}
                best.append((a, b))
        margin = 0.0
    partner: dict[int, int] = {}
    for a, b in best:
        partner[a], partner[b] = b, a
    return partner, margin


def extract_centrelines(
    mask: NDArray,
    n_points: int = 32,
    config: ExtractorConfig = DEFAULT_CONFIG,
    *,
    offset: tuple[int, int] = (0, 0),
    max_pieces: int = 64,
) -> CablesResult:
    """The ordered, subpixel centreline of every cable in a binary mask.

    Parameters
    ----------
    mask : (H, W) bool or uint8 ndarray
        Foreground (non-zero) = cables.
    n_points : int
        Points per centreline (>= 2).
    config : ExtractorConfig
        Thresholds (``max_components`` does not apply; ``max_pieces`` does).
    offset : (int, int)
        Frame pixel ``(x, y)`` of the mask's top-left pixel (see
        :func:`~shapeservo.perception.extract_centreline`).
    max_pieces : int
        More separate pieces than this -> ``SEVERAL_OBJECTS`` (clutter, not cables).

    Returns
    -------
    CablesResult

    Raises
    ------
    ShapeError, ConfigError
        Malformed arguments, as :func:`~shapeservo.perception.extract_centreline`.
    """
    t_start = time.perf_counter()
    m8 = as_mask(mask)
    if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 2:
        raise ConfigError(f"n_points must be an integer >= 2, got {n_points!r}")
    if not isinstance(config, ExtractorConfig):
        raise ConfigError(f"config must be an ExtractorConfig, got {type(config).__name__}")
    try:
        ox, oy = (int(v) for v in offset)
    except (TypeError, ValueError):
        raise ShapeError(f"offset must be two integers (x, y) px, got {offset!r}") from None
    try:
        cables, status, msg = _extract_all(m8, int(n_points), config, (ox, oy), max_pieces)
    except Exception as exc:  # a frame never ends an episode: it is bad input
        cables, status = (), Status.BAD_INPUT
        msg = f"perception failed on this mask ({type(exc).__name__}: {exc})"
    return CablesResult(cables, status, msg, (time.perf_counter() - t_start) * 1e3)


def _extract_all(m8, n_points, config, offset, max_pieces):
    prep = _prepare(m8, config, offset, max_pieces, drop_far=False)
    if isinstance(prep, tuple):
        return (), prep[0], prep[1]
    g, reg, width = prep.g, prep.reg, prep.width
    partner: dict[int, int] = {}
    margin: dict[int, float] = {}
    for r, bs in reg.region_branches.items():
        p, mg = _pair_region(reg, bs)
        partner.update(p)
        margin[r] = mg
    used: set[int] = set()
    n_edges = len(reg.edges)
    paths = []

    def follow(e: int, d: int) -> tuple[list[tuple[int, int]], list[int]]:
        steps, regions = [(e, d)], []
        used.add(e)
        while len(steps) <= n_edges:
            e, d = steps[-1]
            node = g.ev[e] if d == 0 else g.eu[e]
            if g.kind[node] == _END:
                break
            bi = reg.edge_branch[(e, 1 if d == 0 else 0)]
            bo = partner.get(bi)
            if bo is None:
                break
            b = reg.branches[bo]
            if b.edge in used and b.edge != e:
                break
            regions.append(b.region)
            steps.append((b.edge, 0 if b.side == 0 else 1))
            used.add(b.edge)
            if b.edge == e:  # a self-loop of a region: leave it at once
                break
        return steps, regions

    starts = [
        (e, d) for e in reg.edges for d, v in ((0, g.eu[e]), (1, g.ev[e])) if g.kind[v] == _END
    ]
    starts += [
        (b.edge, 0 if b.side == 0 else 1)
        for i, b in enumerate(reg.branches)
        if i not in partner and len(reg.region_branches[b.region]) > 1
    ]
    for e, d in starts:
        if e not in used:
            paths.append(follow(e, d))
    total = sum(g.length[e] for e in reg.edges)
    covered = sum(g.length[e] for e in used)
    cables = []
    n_short = 0
    for steps, regions in paths:
        walk = _Walk(steps, 0.0, -1, -1, 0.0, 0)
        pts, fixed, ends = reg.polyline(walk)
        if len(pts) < 2 or _arclen(pts)[-1] < max(config.min_length_widths, 1.0) * width:
            n_short += 1
            continue
        a, b = pts[0], pts[-1]
        if (b[1], b[0]) < (a[1], a[0]):  # topmost end first
            pts, fixed, ends = pts[::-1].copy(), fixed[::-1].copy(), ends[::-1]
        res = _cable(prep, pts, fixed, ends, regions, margin, width, n_points, config)
        if res is None or res.length_px < config.min_length_widths * max(res.width_px, 3.0):
            n_short += 1
        else:
            cables.append(res)
    cables.sort(key=lambda c: -c.length_px)
    short = f"{n_short} path(s) shorter than min_length_widths {config.min_length_widths:g} dropped"
    if not cables:
        return (
            (),
            Status.BAD_INPUT,
            "no cable-like path in the skeleton" + (f" ({short})" if n_short else ""),
        )
    explained = covered / max(total, 1e-9)
    msg = f"{len(cables)} cable(s); the paths explain {explained:.0%} of the skeleton"
    if n_short:
        msg += f"; {short}"
    return tuple(cables), Status.OK, msg


def _cable(prep, pts, fixed, ends, regions, margin, width, n_points, config):
    out_pts, local_w, n_meas = _refine(prep.crop, pts, fixed, ends, prep.origin, width, config)
    if len(out_pts) < 2:
        return None
    out = resample(out_pts, n_points)
    out.flags.writeable = False
    length = float(_arclen(out_pts)[-1])
    w_est = float(np.median(local_w)) if len(local_w) else width
    crossing = sorted({r for r in regions if len(prep.reg.region_branches[r]) >= 3})
    n_cross = sum(max(0, len(prep.reg.region_branches[r]) // 2 - 1) for r in crossing)
    amb = min((margin[r] for r in crossing), default=math.inf)
    c_amb = 1.0 if not math.isfinite(amb) else min(1.0, 0.35 + 0.65 * amb / 0.5)
    c_end = 0.6 ** (2 - sum(ends))
    free = max(1, int(np.sum(~fixed)))
    c_meas = min(1.0, max(0.0, (n_meas / free - 0.3) / 0.4))
    conf = float(np.clip(c_amb * c_end * c_meas, 0.0, 1.0))
    shape = _shape_doubts(out_pts, length, w_est, config)
    notes = []
    if c_amb < 1.0:
        notes.append(f"crossing pairing margin {amb:.2f} rad")
    if sum(ends) < 2:
        notes.append(
            f"{2 - sum(ends)} end(s) on another cable (a T) or hidden in a crossing: "
            "its end there is uncertain"
        )
    low = conf < config.min_confidence or bool(shape)
    if conf < config.min_confidence:
        shape.append(f"confidence {conf:.2f} < {config.min_confidence:g}")
    elif low:
        conf = 0.99 * config.min_confidence
    doubts = shape + notes
    return CentrelineResult(
        points=out,
        status=Status.LOW_CONFIDENCE if low else Status.OK,
        confidence=conf,
        length_px=length,
        width_px=w_est,
        n_components=prep.n_kept,
        n_crossings=n_cross,
        message="; ".join(doubts) if doubts else "ok",
    )


def pick_cable(
    cables: CablesResult,
    start_hint: ArrayLike | None = None,
    previous: ArrayLike | None = None,
    max_motion_px: float = 60.0,
    max_hint_px: float = 80.0,
    reach_widths: float = 6.0,
    min_confidence: float = 0.5,
    *,
    acquire_confidence: float = 0.7,
    hint_widths: float = 3.0,
    bridge: bool = False,
    image: NDArray | None = None,
    colour: Callable[[NDArray], NDArray] | None = None,
    min_colour_fraction: float = 0.6,
) -> CentrelineResult | None:
    """The manipulated cable among ``cables``, oriented gripper end first; None if unclear.

    With ``previous`` (last frame's points) the cable nearest to it (mean distance, either
    orientation, at most ``max_motion_px``) is picked and oriented like it; else the cable
    with an end nearest ``start_hint`` (at most ``max_hint_px`` away), that end first. With
    ``colour`` (a pixelwise segmenter of the calibrated cable's colour range) and ``image``
    (the RGB frame the mask is of), only cables of which at least ``min_colour_fraction``
    is of that colour (:func:`~shapeservo.perception.colour_path.colour_fraction`) are
    candidates; then, with neither a hint nor a previous frame, the one such cable is picked
    (none when several are), its topmost end first. The result's message says which cable
    of how many was picked and why.

    Acquiring (no previous frame), with ``bridge`` the picked cable is followed from its far
    end across gaps of the mask onto other cables that continue it (:func:`_bridge`: an end
    within ``reach_widths`` widths, >= 8 px each, on its line, the two directions and widths
    agreeing, no rival of about as near): the pieces of one cable the mask broke (a thin
    cable, a shadow across it). The result is then ``GAP`` (``gap_px`` bridged, its
    confidence lowered by the bridged fraction). The tracker bridges on masks of every
    cable only (the learned segmenter's): on a colour range's mask, where the pieces are
    one cable cut by others crossing on top, chaining some of them left paths of 8-50 % of
    the cable ``ok`` on mBEST's photographs (3 of 87 cables).

    Picked without a previous frame (acquiring the cable), a cable is ``LOW_CONFIDENCE``
    (confidence under ``min_confidence``, the message says why) when

    * its confidence is under ``acquire_confidence``: a crossing paired with a small margin
      or an end hidden in a crossing (a T), so the path may have turned onto another cable
      or stopped where the cable goes on;
    * picked by the hint, its end is farther from the hint than ``hint_widths`` widths (a
      width counted as at least 8 px, a click's precision; 0: no limit but
      ``max_hint_px``): the mask may have lost the cable between the hint and that end (the
      path is a piece), or the hint points at another cable;
    * its far end has another cable's end within ``reach_widths`` widths (a width counted as
      at least 8 px: a segmenter's holes in a thin cable are wider than the cable), or lies
      on another cable (within 1.5 widths of it): it may be only a piece of the cable (cut
      where another crosses on top of it, stopped at a crossing, or a thin cable the mask
      broke) or two cables meeting.
    """
    hint = _as_points(start_hint, "start_hint")
    prev = _as_points(previous, "previous", 2)
    for name, v, lo, hi in (
        ("acquire_confidence", acquire_confidence, 0.0, 1.0),
        ("hint_widths", hint_widths, 0.0, math.inf),
        ("min_colour_fraction", min_colour_fraction, 1e-9, 1.0),
    ):
        number = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        if not number or not lo <= v <= hi:
            raise ConfigError(f"{name} must be a number in [{lo:g}, {hi:g}], got {v!r}")
    if colour is not None and not callable(colour):
        raise ConfigError(f"colour must be a pixelwise segmenter (rgb -> mask), got {colour!r}")
    cs = cables.cables
    if not cs or (hint is None and prev is None and colour is None):
        return None
    cand = list(range(len(cs)))
    frac: list[float] | None = None
    if colour is not None:
        if image is None:
            raise ConfigError("pick_cable: colour needs the image the mask is of")
        frac = [colour_fraction(image, c.points, c.width_px, colour) for c in cs]
        cand = [i for i in cand if frac[i] >= min_colour_fraction]
        if not cand:
            return None
    if prev is not None:
        best = None
        for i in cand:
            q = resample(np.asarray(cs[i].points), len(prev))
            d_f = float(np.mean(np.hypot(*(q - prev).T)))
            d_r = float(np.mean(np.hypot(*(q[::-1] - prev).T)))
            d = min(d_f, d_r)
            if best is None or d < best[0]:
                best = (d, i, d_r < d_f)
        d, i, flip = best
        if d > max_motion_px:
            return None
        why = f"nearest the previous frame ({d:.1f} px)"
    elif hint is not None:
        dists = [
            (min(math.hypot(*(cs[i].points[0] - hint)), math.hypot(*(cs[i].points[-1] - hint))), i)
            for i in cand
        ]
        d, i = min(dists)
        if d > max_hint_px:
            return None
        c = cs[i]
        flip = math.hypot(*(c.points[-1] - hint)) < math.hypot(*(c.points[0] - hint))
        why = f"its end {d:.0f} px from the gripper-end hint"
    else:
        if len(cand) != 1:
            return None
        i, flip = cand[0], False
        why = "the only one of the calibrated colour"
    if frac is not None:
        why += f", {frac[i]:.0%} of it of the calibrated colour"
    c = cs[i]
    pts = np.asarray(c.points)[::-1].copy() if flip else np.asarray(c.points).copy()
    pts.flags.writeable = False
    msg = f"cable {i + 1} of {len(cs)}, {why}" + ("" if c.message == "ok" else "; " + c.message)
    out = replace(c, points=pts, message=msg, time_ms=cables.time_ms)
    if prev is None:
        others = [o for j, o in enumerate(cs) if j != i]
        w = max(c.width_px if math.isfinite(c.width_px) else 5.0, 3.0)
        if bridge:
            joined = _bridge(pts, others, w, reach_widths * max(w, 8.0))
            if joined is not None:
                pts, others, gap_px, n_joined = joined
                msg += (
                    f"; {n_joined + 1} pieces chained across {gap_px:.0f} px (gaps of the mask "
                    "on the cable's line)"
                )
                total = float(_arclen(pts)[-1])
                res_pts = resample(pts, len(c.points))
                res_pts.flags.writeable = False
                out = replace(
                    out,
                    points=res_pts,
                    status=Status.GAP if out.status is Status.OK else out.status,
                    confidence=out.confidence * max(0.0, 1.0 - gap_px / max(total, 1e-9)),
                    length_px=total,
                    gap_px=gap_px,
                    message=msg,
                )
                pts = res_pts
                if out.status is Status.GAP and out.confidence < min_confidence:
                    out = replace(out, status=Status.LOW_CONFIDENCE)
        gap = _next_end(pts[-1], others)
        why = None
        d_hint = math.hypot(*(pts[0] - hint)) if hint is not None else 0.0
        if hint_widths > 0 and d_hint > hint_widths * max(w, 8.0):
            why = (
                f"its end is {d_hint:.0f} px ({d_hint / w:.1f} widths) from the gripper-end "
                f"hint (> hint_widths {hint_widths:g}): the mask may have lost the cable "
                "there, or the hint points at another cable"
            )
        elif out.status in (Status.OK, Status.GAP) and out.confidence < acquire_confidence:
            why = (
                f"confidence {out.confidence:.2f} < acquire_confidence "
                f"{acquire_confidence:g} on a first frame: the path may turn onto another "
                "cable at a crossing or stop where the cable goes on"
            )
        elif gap < reach_widths * max(w, 8.0):
            why = (
                f"another cable's end {gap:.0f} px beyond its far end: only a piece of the "
                "cable (cut or stopped where another crosses it?), or two cables meeting"
            )
        elif _to_body(pts[-1], others) < 1.5 * w:
            why = (
                "its far end lies on another cable: only a piece of the cable (cut or "
                "stopped where another crosses it?), or two cables meeting"
            )
        if why is not None:
            out = doubted(out, f"{why}; {msg}", min_confidence)
    return out


def _direction(pts: NDArray, span: float) -> NDArray:
    """Unit direction (x, y) of ``pts`` at its last point, over ``span`` px of arc."""
    s = _arclen(pts)
    k = int(np.searchsorted(s, s[-1] - min(span, 0.5 * s[-1])))
    d = pts[-1] - pts[min(k, len(pts) - 2)]
    return d / max(float(np.hypot(*d)), 1e-9)


def _bridge(
    pts: NDArray, others: list[CentrelineResult], w: float, reach: float, max_bend: float = 0.8
) -> tuple[NDArray, list[CentrelineResult], float, int] | None:
    """Chain the cables of ``others`` that continue ``pts`` (N, 2) px past its far end.

    A continuation has an end within ``reach`` px of the far end, the gap's direction and
    its own direction there each within ``max_bend`` rad (together) of the path's, and a
    width within 1.6x; when a second candidate is within 1.5x the first one's distance the
    chain stops (ambiguous). Returns ``(points, the others left, px bridged, pieces
    joined)``, or None when nothing continues it.
    """
    span = max(2.0 * w, 10.0)
    left = list(others)
    bridged, joined = 0.0, 0
    for _ in range(16):
        end = pts[-1]
        t_end = _direction(pts, span)
        cands = []
        for j, o in enumerate(left):
            ow = o.width_px if math.isfinite(o.width_px) else w
            if not 1 / 1.6 <= max(ow, 3.0) / w <= 1.6:
                continue
            for q in (np.asarray(o.points), np.asarray(o.points)[::-1]):
                gvec = q[0] - end
                dist = float(np.hypot(*gvec))
                if dist > reach or len(q) < 2:
                    continue
                t_q = -_direction(q[::-1], span)  # the piece's direction leaving its end
                if dist > 1e-6:
                    g = gvec / dist
                    bend = math.acos(np.clip(t_end @ g, -1, 1)) + math.acos(np.clip(g @ t_q, -1, 1))
                else:
                    bend = math.acos(np.clip(t_end @ t_q, -1, 1))
                cands.append((dist, bend, j, q))
        ok = sorted(x for x in cands if x[1] <= max_bend)
        if not ok:
            break
        near = [x for x in cands if x[0] <= 1.5 * ok[0][0] + 2.0 and x[2] != ok[0][2]]
        if near:
            break  # another cable's end about as near: which one continues it is unclear
        dist, _, j, q = ok[0]
        pts = np.vstack([pts, q])
        bridged += dist
        joined += 1
        left.pop(j)
    if not joined:
        return None
    return pts, left, bridged, joined


def _next_end(p: NDArray, others: list[CentrelineResult]) -> float:
    """Distance (px) from ``p`` to the nearest end of the other cables (inf if none)."""
    d = [math.hypot(*(q - p)) for o in others for q in (o.points[0], o.points[-1])]
    return min(d, default=math.inf)


def _to_body(p: NDArray, others: list[CentrelineResult]) -> float:
    """Distance (px) from ``p`` to the nearest polyline of the other cables (inf if none)."""
    best = math.inf
    for o in others:
        pts = np.asarray(o.points)
        best = min(best, float(_point_to_segments(p, pts[:-1], pts[1:]).min()))
    return best


def loose_beyond(
    mask: NDArray,
    points: NDArray,
    width: float,
    paths: list[NDArray] = (),  # type: ignore[assignment]
    reach_widths: float = 6.0,
    cone_deg: float = 35.0,
) -> str | None:
    """Why the mask says a path stops short, or None: past an end of ``points`` (N, 2) px
    (a cable ``width`` px wide), within ``reach_widths`` widths (a width counted as at least
    8 px) and ``cone_deg`` of the end's direction, the mask holds at least two widths' worth
    of a cable's area that lies on none of ``paths`` nor on ``points`` (within 1.5 widths):
    pieces of the cable too short to be kept (a thin cable the segmenter broke up), so the
    path is only a piece of it."""
    p = np.asarray(points, np.float64)
    if len(p) < 3 or not np.all(np.isfinite(p)):
        return None
    m = np.asarray(mask)  # looked at in the ends' windows only
    h, wd = m.shape
    w = max(width if math.isfinite(width) else 5.0, 3.0)
    reach = reach_widths * max(w, 8.0)
    s = _arclen(p)
    for name, q in (("gripper", p), ("far", p[::-1])):
        e = q[0]
        k = min(int(np.searchsorted(_arclen(q), min(2.0 * w, 0.3 * s[-1]))), len(q) - 1)
        d = q[0] - q[k]
        if np.hypot(*d) < 1e-6:
            continue
        d /= np.hypot(*d)
        x0, x1 = max(0, int(e[0] - reach)), min(wd, int(e[0] + reach) + 1)
        y0, y1 = max(0, int(e[1] - reach)), min(h, int(e[1] + reach) + 1)
        if x1 <= x0 or y1 <= y0:
            continue
        win = m[y0:y1, x0:x1] > 0
        if not win.any():
            continue
        near = np.zeros(win.shape, np.uint8)
        for path in (p, *paths):
            pts = np.round((np.asarray(path) - [x0, y0]) * 16).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(near, [pts], False, 1, thickness=max(3, round(3.0 * w)), shift=4)
        ys, xs = np.nonzero(win & (near == 0))
        if not len(xs):
            continue
        v = np.column_stack([xs + x0 - e[0], ys + y0 - e[1]])
        r = np.hypot(*v.T)
        ahead = (r > w) & (r < reach) & (v @ d > np.cos(np.radians(cone_deg)) * r)
        area = int(ahead.sum())
        if area >= 2.0 * w * w:
            return (
                f"the mask goes on past its {name} end ({area} px of cable not on any path "
                f"within {reach:.0f} px): only a piece of a cable the mask broke up?"
            )
    return None
