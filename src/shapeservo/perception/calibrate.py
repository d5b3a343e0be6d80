"""Learning the cable's colour range from a sample image: a box on the cable, or a point.

The cable is modelled against its surroundings:

1. **Cable pixels.** The region (a box drawn on one stretch of the cable, or a 61 px window
   around a point clicked on it) is clustered in Lab (k-means). The cable is the group at
   the clicked point, else the group at the box's centre when it is rare on the box's
   border, else the group rarest on the border; groups nearer the cable's colour than the
   background's (a shaded side, a highlight) may join it.
2. **Candidate ranges.** For each colour space (HSV, Lab; or the one asked for), for the
   cable's group alone and with the groups that joined it, and for two margins, the box
   spanning the 2nd..98th percentiles of the cable pixels, widened by the margin.
3. **Separation.** Each candidate is measured on the cable pixels (``recall``), on a ring
   of background 12 px wide around the region less the cable's own continuation
   (``border_leak``), and on the whole image (``image_fraction``). The candidate that
   separates best (recall minus leak minus twice the image fraction) among those that do
   not leak is returned (the narrower margin only where the normal one leaks).
4. **Refusal.** When every candidate keeps more than ``max_ring_leak`` of the ring or
   ``max_image_fraction`` of the image, or misses most of the cable, the calibration
   refuses (:class:`CalibrationRefused`, a :class:`~shapeservo.errors.ConfigError`) with
   the numbers and what to try; the refused best candidate rides along for a preview.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.perception.segment import HSVSegmenter, LabSegmenter, _check_rgb

__all__ = ["CalibrationRefused", "learn_colour_range"]

_RING_PX = 12
_POINT_WINDOW = 61


class CalibrationRefused(ConfigError):
    """The learned range would leak (or miss the cable). ``candidate`` is the best range
    tried, ``(space, lower, upper, report)``, for a preview of what it would keep."""

    def __init__(self, message: str, candidate: tuple[str, Any, Any, dict] | None) -> None:
        super().__init__(message)
        self.candidate = candidate


@dataclass(frozen=True)
class _Candidate:
    space: str
    lower: tuple[int, int, int]
    upper: tuple[int, int, int]
    recall: float
    leak: float
    image_fraction: float
    tight: bool  # the narrower margin, tried when the normal one leaks

    @property
    def score(self) -> float:
        return self.recall - self.leak - 2.0 * self.image_fraction


def _region(
    img: NDArray, roi: Sequence[int] | None, point: Sequence[int] | None
) -> tuple[int, int, int, int, tuple[int, int] | None]:
    """The region ``(x, y, w, h)`` and the clicked point inside it (crop coordinates)."""
    H, W = img.shape[:2]
    if (roi is None) == (point is None):
        raise ConfigError("give either roi=(x, y, w, h) or point=(x, y), not both or neither")
    if point is not None:
        try:
            px, py = (int(v) for v in point)
        except (TypeError, ValueError):
            raise ConfigError(f"point must be two integers X,Y, got {point!r}") from None
        if not (0 <= px < W and 0 <= py < H):
            raise ConfigError(f"point {px},{py} must lie inside the {W} x {H} image")
        half = _POINT_WINDOW // 2
        x, y = max(0, px - half), max(0, py - half)
        w, h = min(W, px + half + 1) - x, min(H, py + half + 1) - y
        if w < 8 or h < 8:
            raise ConfigError(f"the image ({W} x {H}) is too small for a window around a point")
        return x, y, w, h, (px - x, py - y)
    try:
        x, y, w, h = (int(v) for v in roi)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError(f"roi must be four integers X,Y,W,H, got {roi!r}") from None
    if w < 8 or h < 8 or x < 0 or y < 0 or x + w > W or y + h > H:
        raise ConfigError(
            f"roi {x},{y},{w},{h} must be at least 8 x 8 px and inside the {W} x {H} image"
        )
    return x, y, w, h, None


def _groups(crop: NDArray, clusters: int) -> tuple[NDArray, NDArray]:
    """K-means groups of the crop in Lab: (group index per pixel (h, w), Lab values (n, 3))."""
    h, w = crop.shape[:2]
    lab = cv2.cvtColor(crop, cv2.COLOR_RGB2Lab).reshape(-1, 3).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.5)
    cv2.setRNGSeed(0)
    _, idx, _ = cv2.kmeans(lab, int(clusters), None, crit, 3, cv2.KMEANS_PP_CENTERS)
    return idx.reshape(h, w), lab


def _cable_sets(
    idx: NDArray, lab: NDArray, clusters: int, point: tuple[int, int] | None
) -> tuple[list[NDArray], NDArray]:
    """Candidate cable pixel sets (the seed group, then with its kin) and the border mask."""
    h, w = idx.shape
    border = np.zeros((h, w), bool)
    border[:2, :] = border[-2:, :] = border[:, :2] = border[:, -2:] = True
    # the cable's groups are rare on the border (a cable crossing the region scores ~0.5,
    # the background ~1 or more)
    scores = []
    for k in range(clusters):
        sel = idx == k
        p_all = sel.mean()
        scores.append((sel & border).sum() / border.sum() / p_all if p_all >= 0.005 else math.inf)
    if point is not None:
        px, py = point
        win = idx[max(0, py - 1) : py + 2, max(0, px - 1) : px + 2].ravel()
        seed = int(np.bincount(win, minlength=clusters).argmax())
    else:
        c = idx[h // 2 - 2 : h // 2 + 3, w // 2 - 2 : w // 2 + 3].ravel()
        centre = int(np.bincount(c, minlength=clusters).argmax())
        seed = centre if scores[centre] < 0.8 else int(np.argmin(scores))
        if scores[seed] >= 0.8:
            raise ConfigError(
                "no colour in the region stands out from its border: draw the region around a "
                "stretch of the cable with background on every side, or click a point on it"
            )
    bg = (
        np.median(lab.reshape(h, w, 3)[border & (idx != seed)], axis=0)
        if (border & (idx != seed)).any()
        else lab.mean(axis=0)
    )
    cb = lab[idx.ravel() == seed].mean(axis=0)
    near = idx == seed  # with the groups nearer the cable's colour than the background's
    hue = idx == seed  # and with those of the cable's hue, more saturated than the background
    for k in range(clusters):
        if k != seed and scores[k] < 0.8:
            c = lab[idx.ravel() == k].mean(axis=0)
            ch, chb, chg = c[1:] - 128.0, cb[1:] - 128.0, bg[1:] - 128.0
            same_hue = (
                np.linalg.norm(chb) > 12.0
                and np.linalg.norm(ch) > np.linalg.norm(chg) + 6.0
                and float(ch @ chb)
                > math.cos(math.radians(25)) * np.linalg.norm(ch) * np.linalg.norm(chb)
            )
            if np.linalg.norm(c - cb) < np.linalg.norm(c - bg):  # shade or highlight
                near |= idx == k
                hue |= idx == k
            elif same_hue:
                hue |= idx == k
    seed_set = idx == seed
    if point is not None:  # keep what connects to the point
        _, lab_cc = cv2.connectedComponents(seed_set.view(np.uint8), connectivity=8)
        seed_set = lab_cc == lab_cc[point[1], point[0]]
        near = seed_set | (near & ~(idx == seed))
        hue = seed_set | (hue & ~(idx == seed))
    sets = [seed_set]
    for m in (near, hue):
        if m.sum() > sets[-1].sum():
            sets.append(m)
    if not seed_set.any() or seed_set.mean() > 0.6:
        raise ConfigError(
            "no colour in the region stands out from its border: draw the region around a "
            "stretch of the cable with background on every side, or click a point on it"
        )
    return sets, border


def _range(vals: NDArray, space: str, scale: float) -> tuple[tuple, tuple]:
    """The box of the cable pixels' values (OpenCV HSV or Lab) widened by a margin."""
    if space == "hsv":
        hue = vals[:, 0]
        ang = hue * (2 * math.pi / 180.0)
        mean = math.atan2(np.sin(ang).mean(), np.cos(ang).mean()) * 180.0 / (2 * math.pi)
        shift = round(90 - mean) % 180
        hs = (hue + shift) % 180
        h_lo, h_hi = np.percentile(hs, [2, 98])
        margin = 6 * scale
        if h_hi - h_lo + 2 * margin >= 179:
            hl, hh = 0, 179
        else:
            hl = math.floor(h_lo - margin - shift) % 180
            hh = math.ceil(h_hi + margin - shift) % 180
        s_lo, v_lo = np.percentile(vals[:, 1:], 2, axis=0)
        return (hl, max(0, int(s_lo - 40 * scale)), max(0, int(v_lo - 50 * scale))), (hh, 255, 255)
    m = np.array([40, 12, 12]) * scale
    lo = np.percentile(vals, 2, axis=0) - m
    hi = np.percentile(vals, 98, axis=0) + m
    return (
        tuple(int(v) for v in np.clip(np.floor(lo), 0, 255)),
        tuple(int(v) for v in np.clip(np.ceil(hi), 0, 255)),
    )


def _ring(shape: tuple[int, int], x: int, y: int, w: int, h: int) -> NDArray[np.bool_]:
    """Pixels within ``_RING_PX`` outside the region (clipped to the image)."""
    H, W = shape
    ring = np.zeros((H, W), bool)
    ring[max(0, y - _RING_PX) : y + h + _RING_PX, max(0, x - _RING_PX) : x + w + _RING_PX] = True
    ring[y : y + h, x : x + w] = False
    return ring


def learn_colour_range(
    rgb: NDArray[np.uint8],
    roi: Sequence[int] | None = None,
    space: str = "hsv",
    clusters: int = 4,
    *,
    point: Sequence[int] | None = None,
    max_ring_leak: float = 0.25,
    max_image_fraction: float = 0.2,
) -> tuple[tuple[int, int, int], tuple[int, int, int], dict[str, Any]]:
    """Learn the colour box of the cable from a region of a sample image, or a point on it.

    Parameters
    ----------
    rgb : (H, W, 3) uint8
        Sample image, RGB.
    roi : (x, y, w, h) px, optional
        A region holding a stretch of the cable with background on every side.
    space : {"hsv", "lab", "auto"}
        Colour space of the box (``"auto"``: the one that separates the cable from its
        surroundings best).
    clusters : int
        K-means groups of the region's colours.
    point : (x, y) px, optional
        A pixel on the cable (instead of ``roi``): the cable is the colour group there,
        connected to it, in a 61 px window.
    max_ring_leak, max_image_fraction : float
        Refuse a range keeping more than this fraction of the background ring around the
        region (the cable's own continuation discounted) or of the whole image.

    Returns
    -------
    lower, upper : (3,) int
        The box (OpenCV HSV or 8-bit Lab).
    report : dict
        ``cable_fraction`` (of the region), ``recall`` (cable pixels inside the box),
        ``border_leak`` (ring pixels inside the box beyond the cable's continuation),
        ``image_fraction`` (of the whole image inside the box), ``space`` (the one used),
        ``region`` (x, y, w, h).

    Raises
    ------
    CalibrationRefused
        Every candidate range leaks into the background or misses the cable (the message
        says by how much and what to try).
    ConfigError
        Bad ``roi``, ``point`` or ``space``, or no colour that stands out.
    """
    img = _check_rgb(rgb)
    if space not in ("hsv", "lab", "auto"):
        raise ConfigError(f"space must be 'hsv', 'lab' or 'auto', got {space!r}")
    x, y, w, h, pt = _region(img, roi, point)
    crop = img[y : y + h, x : x + w]
    idx, lab = _groups(crop, clusters)
    sets, border = _cable_sets(idx, lab, int(clusters), pt)
    ring = _ring(img.shape[:2], x, y, w, h)
    n_ring = max(int(ring.sum()), 1)
    # the cable continues through the ring where it crosses the region's border
    cable_border = int((sets[-1] & border).sum()) / 2.0  # border is 2 px deep
    expected = min(1.0, cable_border * _RING_PX / n_ring)
    small = cv2.resize(img, (max(1, img.shape[1] // 2), max(1, img.shape[0] // 2)))
    spaces = ("hsv", "lab") if space == "auto" else (space,)
    cands: list[_Candidate] = []
    for sp in spaces:
        conv = cv2.COLOR_RGB2HSV if sp == "hsv" else cv2.COLOR_RGB2Lab
        vals_all = cv2.cvtColor(crop, conv)
        seg_cls = HSVSegmenter if sp == "hsv" else LabSegmenter
        for cable in sets:
            core = cv2.erode(cable.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            if core.sum() < 20:
                core = cable
            vals = vals_all[core].astype(np.int64)
            for scale in (1.0, 0.5):
                lo, hi = _range(vals, sp, scale)
                seg = seg_cls(lo, hi, 0, 0, 0)
                recall = float(seg(crop)[sets[-1]].mean())
                ring_in = float(seg(img)[ring].mean())
                cands.append(
                    _Candidate(
                        sp,
                        lo,
                        hi,
                        recall,
                        max(0.0, ring_in - expected),
                        float(seg(small).mean()),
                        scale < 1.0,
                    )
                )
    ok = [
        c
        for c in cands
        if c.recall >= 0.6 and c.leak <= max_ring_leak and c.image_fraction <= max_image_fraction
    ]
    # the normal margin keeps the cable's blended edges; the narrow one only when it leaks
    ok = [c for c in ok if not c.tight] or ok
    best = max(ok or cands, key=lambda c: c.score)
    report: dict[str, Any] = {
        "cable_fraction": float(sets[-1].mean()),
        "recall": best.recall,
        "border_leak": best.leak,
        "image_fraction": best.image_fraction,
        "space": best.space,
        "region": (x, y, w, h),
    }
    if not ok:
        why = []
        if best.image_fraction > max_image_fraction:
            why.append(f"{best.image_fraction:.0%} of the image (> {max_image_fraction:.0%})")
        if best.leak > max_ring_leak:
            why.append(f"{best.leak:.0%} of the background around the region")
        if best.recall < 0.6:
            why.append(f"only {best.recall:.0%} of the cable")
        tried = " and ".join(spaces)
        raise CalibrationRefused(
            f"the learned colour range ({tried} tried) would keep {', '.join(why)}: not "
            "written. Try a tighter box around one plain stretch of the cable, a point on "
            "it (--point X,Y), "
            + ("another space (--space hsv or lab), " if space != "auto" else "")
            + "or a segmenter that does not depend on colour",
            (best.space, best.lower, best.upper, report),
        )
    return best.lower, best.upper, report
