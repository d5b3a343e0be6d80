"""Generated binary masks of a cable with a known, ordered centreline.

Every case is a smooth random curve (built from a random curvature profile, so it is smooth
to second order), drawn as a tube of a given width: pixel ``(x, y)`` is foreground iff the
distance from its centre to the curve is at most ``width / 2``. Pixel coordinates are
``(x, y) = (column, row)`` with the centre of the top-left pixel at ``(0, 0)``.

Kinds of curves:

``"smooth"``
    no self-contact at all;
``"loop"``
    one alpha loop: the cable crosses itself once at an angle of at least 30 degrees;
``"shallow"``
    a U-turn that comes back over the first strand at a shallow angle (8 to 30 degrees);
``"double"``
    two crossings.

Perturbations: boundary noise and specks (``noise``), small holes inside the cable
(``holes``), and a band of the cable hidden by an occluder (``occlusion``, which splits the
mask in two pieces and leaves a gap).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from shapeservo.errors import ConfigError
from shapeservo.polyline import arc_length

KINDS = ("smooth", "loop", "shallow", "double")

_DS = 0.25  # px, spacing of the dense true centreline


@dataclass(frozen=True)
class SynthCase:
    """One generated mask and its ground truth.

    Attributes
    ----------
    mask : (H, W) bool
        The cable's mask.
    centreline : (M, 2) float64
        The true centreline, px ``(x, y)``, densely sampled (0.25 px), ordered from the
        gripper end (``centreline[0]``) to the free end.
    width : float
        Tube width, px.
    kind : str
        One of :data:`KINDS`.
    crossing_angles_deg : tuple of float
        Angle of each self-crossing, degrees (empty for ``"smooth"``).
    occluded : bool
        Whether a band of the cable was hidden (the mask then has a gap).
    """

    mask: NDArray[np.bool_]
    centreline: NDArray[np.float64]
    width: float
    kind: str
    crossing_angles_deg: tuple[float, ...] = field(default=())
    occluded: bool = False

    @property
    def n_crossings(self) -> int:
        """Number of self-crossings of the true curve."""
        return len(self.crossing_angles_deg)


def _integrate(kappa: NDArray[np.float64], theta0: float) -> NDArray[np.float64]:
    theta = theta0 + np.concatenate(([0.0], np.cumsum(kappa[:-1]) * _DS))
    xy = np.stack([np.cos(theta), np.sin(theta)], axis=1) * _DS
    return np.concatenate([np.zeros((1, 2)), np.cumsum(xy[:-1], axis=0)], axis=0)


def _smooth_noise(rng: np.random.Generator, n: int, amp: float, n_modes: int = 4) -> NDArray:
    s = np.linspace(0.0, 1.0, n)
    out = np.zeros(n)
    for k in range(1, n_modes + 1):
        out += rng.normal(0.0, amp / k) * np.sin(np.pi * k * s + rng.uniform(0, 2 * np.pi))
    return out


def _bump(n: int, centre: int, sigma: float, total: float) -> NDArray[np.float64]:
    i = np.arange(n)
    g = np.exp(-0.5 * ((i - centre) / sigma) ** 2)
    return g * (total / (g.sum() * _DS))


def _crossings(curve: NDArray[np.float64]) -> list[tuple[float, float, NDArray]]:
    """Self-intersections of a polyline: (arc_i, arc_j, point) with the angle computed later."""
    c = curve[::8]  # 2 px segments
    a, b = c[:-1], c[1:]
    d = b - a
    n = len(a)
    if n < 3:
        return []
    # pairwise segment intersection
    ax, ay = a[:, 0][:, None], a[:, 1][:, None]
    dx, dy = d[:, 0][:, None], d[:, 1][:, None]
    ex, ey = d[:, 0][None, :], d[:, 1][None, :]
    fx, fy = a[:, 0][None, :] - ax, a[:, 1][None, :] - ay
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (fx * ey - fy * ex) / den
        u = (fx * dy - fy * dx) / den
    hit = (t >= 0) & (t < 1) & (u >= 0) & (u < 1) & (np.abs(den) > 1e-12)
    hit &= np.triu(np.ones((n, n), bool), k=2)
    out = []
    s = arc_length(c)
    for i, j in zip(*np.nonzero(hit), strict=True):
        p = a[i] + t[i, j] * d[i]
        out.append((s[i] + t[i, j] * np.hypot(*d[i]), s[j] + u[i, j] * np.hypot(*d[j]), p))
    return out


def _angle_between(u: NDArray, v: NDArray) -> float:
    c = abs(float(np.dot(u, v)) / (np.linalg.norm(u) * np.linalg.norm(v)))
    return float(np.degrees(np.arccos(min(1.0, c))))


def _valid(curve: NDArray, width: float, n_cross: int, min_angle: float, max_angle: float):
    """Check the designated crossing count and angles, and that nothing else touches."""
    cr = _crossings(curve)
    if len(cr) != n_cross:
        return None
    s_all = arc_length(curve)
    angles = []
    centres = []
    for si, sj, p in cr:
        i = int(np.searchsorted(s_all, si))
        j = int(np.searchsorted(s_all, sj))
        k = 8
        ti = curve[min(i + k, len(curve) - 1)] - curve[max(i - k, 0)]
        tj = curve[min(j + k, len(curve) - 1)] - curve[max(j - k, 0)]
        ang = _angle_between(ti, tj)
        if not (min_angle <= ang <= max_angle):
            return None
        angles.append(ang)
        centres.append((p, (width / 2 + 3) / np.sin(np.radians(ang) / 2) + width))
    # no other contact: coarse points farther apart than 3 widths along the curve stay apart
    c = curve[::8]
    s = s_all[::8]
    tree = cKDTree(c)
    pairs = tree.query_pairs(width + 3.0, output_type="ndarray")
    if len(pairs):
        far = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]]) > 3.0 * width + 6.0
        for i, j in pairs[far]:
            ok = any(np.hypot(*(c[i] - p)) < r and np.hypot(*(c[j] - p)) < r for p, r in centres)
            if not ok:
                return None
    # both ends must lie clear of every crossing region (where a shallow crossing's strands
    # merge into one blob), so that each end shows as a branch of its own
    for (si, sj, _), (_, r) in zip(cr, centres, strict=True):
        clear = r + 2 * width + 10
        for sv in (si, sj):
            if sv < clear or sv > s_all[-1] - clear:
                return None
    return tuple(angles)


def _place(rng, curve, shape, margin) -> NDArray | None:
    h, w = shape
    ang = rng.uniform(0, 2 * np.pi)
    r = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    c = curve @ r.T
    lo, hi = c.min(axis=0), c.max(axis=0)
    span = hi - lo
    room = np.array([w - 1 - 2 * margin, h - 1 - 2 * margin]) - span
    if np.any(room < 0):
        return None
    off = np.array([margin, margin]) - lo + rng.uniform(0, 1, 2) * room
    return c + off


def random_curve(
    rng: np.random.Generator,
    kind: str = "smooth",
    width: float = 8.0,
    shape: tuple[int, int] = (480, 640),
    max_tries: int = 400,
) -> tuple[NDArray[np.float64], tuple[float, ...]]:
    """Draw a random smooth curve of a given kind that fits in the frame.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (seed it for reproducible data).
    kind : str
        One of :data:`KINDS`.
    width : float
        Cable width, px (used to keep strands apart and the curve in the frame).
    shape : (int, int)
        Frame shape ``(H, W)``, px.
    max_tries : int
        Rejection-sampling budget.

    Returns
    -------
    curve : (M, 2) float64
        Dense ordered centreline, px ``(x, y)``, 0.25 px spacing.
    angles : tuple of float
        Crossing angles, degrees.
    """
    if kind not in KINDS:
        raise ConfigError(f"kind must be one of {KINDS}, got {kind!r}")
    w = float(width)
    margin = w + 4.0
    r_min = max(18.0, 1.8 * w)
    for _ in range(max_tries):
        if kind == "smooth":
            length = rng.uniform(250, 650)
            n = int(length / _DS)
            kappa = _smooth_noise(rng, n, 0.6 / r_min)
            kappa = np.clip(kappa, -1 / r_min, 1 / r_min)
            spec = (0, 0.0, 180.0)
        elif kind == "loop":
            length = rng.uniform(400, 750)
            n = int(length / _DS)
            kappa = _smooth_noise(rng, n, 0.15 / r_min, 3)
            radius = rng.uniform(max(2.2 * w, 22.0), 55.0)
            sigma = rng.uniform(0.7, 1.2) * np.pi * radius / _DS
            total = rng.choice([-1.0, 1.0]) * rng.uniform(2 * np.pi - 0.3, 2 * np.pi + 0.9)
            kappa = kappa + _bump(n, int(n * rng.uniform(0.4, 0.6)), sigma, total)
            spec = (1, 30.0, 150.0)
        elif kind == "shallow":
            alpha = np.radians(rng.uniform(10.0, 30.0))
            radius = rng.uniform(max(1.2 * w, 12.0), 30.0)
            gap = 2.0 * radius
            l1 = gap / np.tan(alpha) + rng.uniform(5 * w + 40, 5 * w + 140)
            l2 = gap / np.sin(alpha) + rng.uniform(5 * w + 40, 5 * w + 160)
            length = l1 + np.pi * radius + l2
            n = int(length / _DS)
            kappa = _smooth_noise(rng, n, 0.03 / r_min, 2)
            sigma = 0.4 * np.pi * radius / _DS
            sign = rng.choice([-1.0, 1.0])
            centre = int((l1 + 0.5 * np.pi * radius) / _DS)
            kappa = kappa + _bump(n, centre, sigma, sign * (np.pi + alpha))
            spec = (1, 8.0, 32.0)
        else:  # double
            length = rng.uniform(600, 950)
            n = int(length / _DS)
            kappa = _smooth_noise(rng, n, 0.1 / r_min, 3)
            for centre in (rng.uniform(0.25, 0.38), rng.uniform(0.62, 0.75)):
                radius = rng.uniform(max(2.2 * w, 22.0), 45.0)
                sigma = rng.uniform(0.7, 1.1) * np.pi * radius / _DS
                total = rng.choice([-1.0, 1.0]) * rng.uniform(2 * np.pi - 0.2, 2 * np.pi + 0.8)
                kappa = kappa + _bump(n, int(n * centre), sigma, total)
            spec = (2, 30.0, 150.0)
        curve = _integrate(kappa, 0.0)
        placed = _place(rng, curve, shape, margin)
        if placed is None:
            continue
        angles = _valid(placed, w, *spec)
        if angles is None:
            continue
        return placed, angles
    raise ConfigError(f"could not draw a {kind!r} curve of width {w} px in {max_tries} tries")


def render_tube(
    curve: NDArray[np.float64], width: float, shape: tuple[int, int] = (480, 640)
) -> NDArray[np.bool_]:
    """Rasterise the tube of ``width`` px around a dense polyline (exact pixel-centre test)."""
    h, w = shape
    band = np.zeros((h, w), np.uint8)
    pts = np.round(curve[::2] * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(band, [pts], False, 1, thickness=int(np.ceil(width)) + 4, shift=4)
    ys, xs = np.nonzero(band)
    seg_a, seg_b = curve[:-1], curve[1:]
    tree = cKDTree(curve)
    q = np.stack([xs, ys], axis=1).astype(np.float64)
    _, idx = tree.query(q)
    # exact point-to-segment distance on the two segments around the nearest vertex
    best = np.full(len(q), np.inf)
    for off in (-1, 0):
        k = np.clip(idx + off, 0, len(seg_a) - 1)
        a, b = seg_a[k], seg_b[k]
        d = b - a
        t = np.clip(
            np.einsum("ij,ij->i", q - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1
        )
        dist = np.hypot(*(q - (a + t[:, None] * d)).T)
        best = np.minimum(best, dist)
    mask = np.zeros((h, w), bool)
    mask[ys, xs] = best <= width / 2.0
    return mask


def perturb(
    rng: np.random.Generator,
    mask: NDArray[np.bool_],
    curve: NDArray[np.float64],
    width: float,
    noise: float = 0.0,
    holes: int = 0,
    occlusion: float = 0.0,
) -> NDArray[np.bool_]:
    """Return a perturbed copy of ``mask``.

    Parameters
    ----------
    noise : float
        Probability of flipping each pixel within 1 px of the tube boundary; also scatters
        ``int(200 * noise)`` specks of 1-4 px in the background.
    holes : int
        Number of small background discs (radius <= 0.3 width) punched inside the tube.
    occlusion : float
        Length of an occluded band, px, centred at a random point of the middle half.
    """
    out = mask.copy()
    h, w = mask.shape
    if noise > 0:
        er = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        di = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        band = di & ~er
        flip = band & (rng.random(mask.shape) < noise)
        out ^= flip
        for _ in range(int(200 * noise)):
            x, y = int(rng.integers(0, w - 2)), int(rng.integers(0, h - 2))
            out[y : y + int(rng.integers(1, 3)), x : x + int(rng.integers(1, 3))] = True
    if holes > 0 and width >= 6:
        s = arc_length(curve)
        for _ in range(holes):
            i = int(np.searchsorted(s, rng.uniform(0.1, 0.9) * s[-1]))
            p = curve[i] + rng.normal(0, 0.15 * width, 2)
            r = rng.uniform(0.8, 0.3 * width)
            cv2.circle(out.view(np.uint8), (round(p[0]), round(p[1])), round(r), 0, -1)
    if occlusion > 0:
        s = arc_length(curve)
        i = int(np.searchsorted(s, rng.uniform(0.3, 0.7) * s[-1]))
        j0 = int(np.searchsorted(s, s[i] - occlusion / 2))
        j1 = int(np.searchsorted(s, s[i] + occlusion / 2))
        sub = curve[j0:j1]
        pts = np.round(sub * 16).astype(np.int32).reshape(-1, 1, 2)
        occ = np.zeros((h, w), np.uint8)
        cv2.polylines(occ, [pts], False, 1, thickness=int(width * 2 + 6), shift=4)
        out &= ~occ.astype(bool)
    return out


def make_case(
    rng: np.random.Generator,
    kind: str = "smooth",
    width: float | None = None,
    shape: tuple[int, int] = (480, 640),
    noise: float = 0.0,
    holes: int = 0,
    occlusion: float = 0.0,
) -> SynthCase:
    """Generate one mask with its true centreline.

    Parameters
    ----------
    rng : numpy.random.Generator
        Seeded generator.
    kind : str
        One of :data:`KINDS`.
    width : float or None
        Cable width, px; ``None`` draws an integer in 3..15.
    shape : (int, int)
        ``(H, W)`` of the mask, px.
    noise, holes, occlusion
        See :func:`perturb`.
    """
    wd = float(rng.integers(3, 16)) if width is None else float(width)
    curve, angles = random_curve(rng, kind, wd, shape)
    if rng.random() < 0.5:
        curve = curve[::-1].copy()
    mask = render_tube(curve, wd, shape)
    if noise or holes or occlusion:
        mask = perturb(rng, mask, curve, wd, noise, holes, occlusion)
    return SynthCase(mask, curve, wd, kind, angles, occlusion > 0)


def random_mask(
    rng: np.random.Generator, kind: str = "smooth", width: float | None = None, **kw: float
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Shortcut for :func:`make_case` returning ``(mask, true_centreline)``."""
    case = make_case(rng, kind, width, **kw)  # type: ignore[arg-type]
    return case.mask, case.centreline


def rgb_scene(
    curve: NDArray[np.float64],
    width: float,
    colour: tuple[int, int, int],
    seed: int = 0,
    background: tuple[int, int, int] = (150, 140, 125),
    shape: tuple[int, int] = (480, 640),
    texture: float = 12.0,
) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """RGB image of a tube of ``colour`` (shaded left to right) on a textured table; its mask.

    The table is ``background`` with a wood-like sinusoidal texture of amplitude ``texture``
    and pixel noise (sigma 3); the cable's brightness falls off to 75 % towards the left,
    and a lighter stripe along it imitates a specular highlight.
    """
    rng = np.random.default_rng(seed)
    mask = render_tube(curve, width, shape)
    img = np.empty((*shape, 3), np.float64)
    img[:] = background
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    grain = np.sin(xx / 9.0 + 2.0 * np.sin(yy / 37.0)) * np.cos(yy / 13.0)
    img += (texture * grain + 0.4 * texture * np.sin(xx / 3.1))[..., None]
    shade = 0.75 + 0.25 * np.linspace(0, 1, shape[1])[None, :, None]
    img[mask] = (np.asarray(colour, np.float64) * shade * np.ones((shape[0], 1, 1)))[mask]
    if width >= 5:
        hi = render_tube(curve + np.array([0.0, -0.2 * width]), 0.25 * width, shape) & mask
        img[hi] = 0.6 * img[hi] + 0.4 * 255.0
    img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), mask


#: Scene types of :func:`make_scene`.
SCENES = ("plain", "textured", "distractors", "lighting", "colours", "thickness", "motion_blur")
#: Harder scene types of :func:`make_scene`, closer to real desks (see ``"clutter"``).
HARD_SCENES = ("clutter",)
#: Cable colours of the ``"colours"`` scenes (RGB).
CABLE_COLOURS = {
    "green": (40, 150, 60),
    "blue": (30, 70, 190),
    "black": (25, 25, 28),
    "white": (235, 235, 230),
    "yellow": (225, 200, 30),
}
ORANGE = (242, 89, 25)


@dataclass(frozen=True)
class Scene:
    """A generated RGB scene with one cable and its ground truth.

    Attributes
    ----------
    rgb : (H, W, 3) uint8
    centreline : (M, 2) float64
        The true centreline (dense, px), gripper end first.
    width : float
        Cable width, px.
    kind : str
        One of :data:`SCENES`.
    colour : str
        ``"orange"`` (the simulated cable's colour) or a key of :data:`CABLE_COLOURS`.
    """

    rgb: NDArray[np.uint8]
    centreline: NDArray[np.float64]
    width: float
    kind: str
    colour: str = "orange"


def make_scene(rng: np.random.Generator, kind: str, shape: tuple[int, int] = (480, 640)) -> Scene:
    """A realistic-looking RGB scene of one cable (see :data:`SCENES`).

    ``plain``: orange cable on a lightly textured grey-beige table; ``textured``: strong
    wood-like texture; ``distractors``: 3-6 orange-red objects (blobs, a stripe) on the
    table, 40 px or more from the cable; ``lighting``: a dim scene (35-60 % brightness) with
    a strong left-right gradient; ``colours``: a green, blue, black, white or yellow cable;
    ``thickness``: a 3-4 px or 16-20 px cable; ``motion_blur``: linear blur of 5-15 px at a
    random angle.

    ``clutter`` (:data:`HARD_SCENES`): the orange cable (6-12 px, wholly in the frame) on a
    randomised desk of :func:`shapeservo.perception.desk.desk_scene`: wood grain, paper,
    cloth, cast shadows, 1-4 other cables and distractors mostly of a colour near the
    cable's own, highlights, stripes, connectors, cables running off the frame, blur, JPEG.
    """
    if kind not in SCENES + HARD_SCENES:
        raise ConfigError(f"kind must be one of {SCENES + HARD_SCENES}, got {kind!r}")
    if kind == "clutter":
        from shapeservo.perception.desk import desk_scene

        w = float(rng.uniform(6.0, 12.0))
        curve, _ = random_curve(rng, "smooth", w, shape)
        n_other = int(rng.integers(1, 5))
        sc = desk_scene(rng, shape, n_other, target=(curve, w, ORANGE), palette=ORANGE)
        return Scene(sc.rgb, curve, w, kind, "orange")
    seed = int(rng.integers(1 << 31))
    if kind == "thickness":
        w = float(rng.uniform(3.0, 4.0) if rng.random() < 0.5 else rng.uniform(16.0, 20.0))
    else:
        w = float(rng.uniform(6.0, 12.0))
    curve, _ = random_curve(rng, "smooth", w, shape)
    colour_name = "orange"
    colour = ORANGE
    if kind == "colours":
        colour_name = str(rng.choice(list(CABLE_COLOURS)))
        colour = CABLE_COLOURS[colour_name]
    texture = 30.0 if kind == "textured" else 8.0
    rgb, _ = rgb_scene(curve, w, colour, seed, shape=shape, texture=texture)
    img = rgb.astype(np.float64)
    if kind == "distractors":
        tree = cKDTree(curve[::4])
        placed = 0
        for _ in range(200):
            if placed >= rng.integers(3, 7):
                break
            c = rng.uniform([20, 20], [shape[1] - 20, shape[0] - 20])
            size = rng.uniform(4, 14, 2)
            if tree.query(c)[0] < 40 + size.max():
                continue
            col = np.array(ORANGE) * rng.uniform(0.8, 1.05) + rng.normal(0, 8, 3)
            m = np.zeros(shape, np.uint8)
            if rng.random() < 0.7:
                ang = float(rng.uniform(0, 180))
                centre = (int(c[0]), int(c[1]))
                axes = (int(size[0]), int(size[1]))
                cv2.ellipse(m, centre, axes, ang, 0, 360, 1, -1)
            else:  # a short thick stripe (tape, a label)
                d = rng.normal(size=2)
                d = 2.5 * size.max() * d / np.linalg.norm(d)
                p0, p1 = (c - d).astype(int), (c + d).astype(int)
                cv2.line(m, (int(p0[0]), int(p0[1])), (int(p1[0]), int(p1[1])), 1, 6)
            if tree.query(np.argwhere(m)[:, ::-1])[0].min() < 40:
                continue
            img[m > 0] = col
            placed += 1
    elif kind == "lighting":
        gain = rng.uniform(0.35, 0.6)
        ramp = np.linspace(rng.uniform(0.6, 1.0), rng.uniform(1.0, 1.5), shape[1])
        if rng.random() < 0.5:
            ramp = ramp[::-1]
        img *= gain * ramp[None, :, None]
    elif kind == "motion_blur":
        n = int(rng.integers(5, 16))
        k = np.zeros((n, n), np.float64)
        k[n // 2, :] = 1.0 / n
        rot = cv2.getRotationMatrix2D(((n - 1) / 2, (n - 1) / 2), float(rng.uniform(0, 180)), 1)
        k = cv2.warpAffine(k, rot, (n, n))
        img = cv2.filter2D(img, -1, k / k.sum())
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    return Scene(rgb, curve, w, kind, colour_name)


# ----------------------------------------------------------------------------- several cables
@dataclass(frozen=True)
class MultiCase:
    """A generated mask of several cables and their true centrelines.

    Attributes
    ----------
    mask : (H, W) bool
        Union of the cables' tubes.
    centrelines : tuple of (M_i, 2) float64
        Each cable's dense true centreline (0.25 px), px ``(x, y)``.
    width : float
        Tube width of every cable, px.
    crossing_angles_deg : tuple of float
        Angles of the crossings between cables, degrees.
    n_touching : int
        Pairs of cables touching side by side without crossing.
    """

    mask: NDArray[np.bool_]
    centrelines: tuple[NDArray[np.float64], ...]
    width: float
    crossing_angles_deg: tuple[float, ...] = field(default=())
    n_touching: int = 0


def _pair_crossings(ca: NDArray, cb: NDArray) -> list[tuple[float, float, NDArray, float]]:
    """Crossings of two polylines: (arc in a, arc in b, point, angle in degrees)."""
    a0, a1 = ca[::8][:-1], ca[::8][1:]
    b0, b1 = cb[::8][:-1], cb[::8][1:]
    da, db = a1 - a0, b1 - b0
    fx = b0[None, :, 0] - a0[:, None, 0]
    fy = b0[None, :, 1] - a0[:, None, 1]
    den = da[:, None, 0] * db[None, :, 1] - da[:, None, 1] * db[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (fx * db[None, :, 1] - fy * db[None, :, 0]) / den
        u = (fx * da[:, None, 1] - fy * da[:, None, 0]) / den
    hit = (t >= 0) & (t < 1) & (u >= 0) & (u < 1) & (np.abs(den) > 1e-12)
    sa, sb = arc_length(ca[::8]), arc_length(cb[::8])
    out = []
    for i, j in zip(*np.nonzero(hit), strict=True):
        p = a0[i] + t[i, j] * da[i]
        out.append(
            (
                sa[i] + t[i, j] * np.hypot(*da[i]),
                sb[j] + u[i, j] * np.hypot(*db[j]),
                p,
                _angle_between(da[i], db[j]),
            )
        )
    return out


def _fits(
    new: NDArray,
    others: list[NDArray],
    w: float,
    min_angle: float,
    touch: tuple[int, NDArray, float] | None = None,
) -> list | None:
    """Angles of the crossings of ``new`` with ``others`` if the set stays unambiguous.

    Every crossing at least ``min_angle``; crossing regions apart from each other and from
    every cable end; no contact elsewhere, except, with ``touch = (k, point, radius)``,
    where ``new`` touches cable ``k`` within ``radius`` of ``point``. ``None`` otherwise.
    """
    crossings = []
    for k, o in enumerate(others):
        for sa, sb, p, ang in _pair_crossings(new, o):
            if ang < min_angle:
                return None
            r = (w / 2 + 3) / np.sin(np.radians(ang) / 2) + w
            crossings.append((k, sa, sb, p, r))
    allc = [new, *others]
    ends = [c[[0, -1]] for c in allc]
    pts = np.vstack(ends)
    for _, _, _, p, r in crossings:
        if np.min(np.hypot(*(pts - p).T)) < r + 2 * w + 10:
            return None
    for i, (_, _, _, p, r) in enumerate(crossings):
        for _, _, _, q, r2 in crossings[i + 1 :]:
            if np.hypot(*(p - q)) < r + r2 + 2 * w:
                return None
    # existing crossings among the others must stay clear of the new cable's ends too
    new_ends = ends[0]
    for k, o in enumerate(others):
        for o2 in others[k + 1 :]:
            for _, _, p, ang in _pair_crossings(o, o2):
                r = (w / 2 + 3) / np.sin(np.radians(ang) / 2) + w
                if np.min(np.hypot(*(new_ends - p).T)) < r + 2 * w + 10:
                    return None
    # no other contact (ends of any cable included)
    tree = cKDTree(new[::4])
    for k, o in enumerate(others):
        for j, nb in enumerate(tree.query_ball_point(o[::4], w + 4.0)):
            q = o[::4][j]
            if nb and not any(ck == k and np.hypot(*(q - p)) < r for ck, _, _, p, r in crossings):
                if touch is not None and touch[0] == k and np.hypot(*(q - touch[1])) < touch[2]:
                    continue
                return None
    if touch is not None:  # the touch must stay clear of every end
        for e in np.vstack([c[[0, -1]] for c in allc]):
            if np.hypot(*(e - touch[1])) < touch[2] + 3 * w + 10:
                return None
    return [c[4] for c in crossings]


def _toucher(rng, curves, w, shape, min_angle):
    """A cable touching one of ``curves`` side by side (see :func:`make_multi`), or None."""
    h, wd = shape
    for _ in range(40):
        k = int(rng.integers(len(curves)))
        a = curves[k]
        sa = arc_length(a)
        i = int(np.searchsorted(sa, rng.uniform(0.3, 0.7) * sa[-1]))
        j0, j1 = max(i - 8, 0), min(i + 8, len(a) - 1)
        t = a[j1] - a[j0]
        t = t / np.linalg.norm(t)
        n = np.array([-t[1], t[0]]) * rng.choice([-1.0, 1.0])
        q = a[i] + n * (w - 0.5)  # the tubes overlap by half a pixel
        radius = rng.uniform(3.0, 6.0) * w
        l_arc, l0, l1 = radius * rng.uniform(0.6, 1.0), rng.uniform(60, 180), rng.uniform(60, 180)
        n_pts = int((l0 + 2 * l_arc + l1) / _DS)
        kappa = np.zeros(n_pts)
        i0, i1 = int(l0 / _DS), int((l0 + 2 * l_arc) / _DS)
        turn = float(n @ np.array([-t[1], t[0]]))  # +1: n is the left normal
        kappa[i0:i1] = turn / radius  # curving towards n: away from the other cable
        c = _integrate(kappa, 0.0)
        mid = (i0 + i1) // 2
        tc = c[mid + 1] - c[mid - 1]
        ang = np.arctan2(t[1], t[0]) - np.arctan2(tc[1], tc[0])
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        c = (c - c[mid]) @ rot.T + q
        if c.min() < w + 4 or c[:, 0].max() > wd - w - 5 or c[:, 1].max() > h - w - 5:
            continue
        res = _fits(c, curves, w, min_angle, touch=(k, q, 3.0 * w + 10.0))
        if res is not None:
            return c, res
    return None


def make_multi(
    rng: np.random.Generator,
    n_cables: int,
    width: float | None = None,
    shape: tuple[int, int] = (480, 640),
    min_angle_deg: float = 30.0,
    touching: bool = False,
    max_tries: int = 400,
) -> MultiCase:
    """A mask of ``n_cables`` smooth cables of one width that cross each other.

    Cables are added one at a time (rejection sampling, see :func:`_fits`): crossings of at
    least ``min_angle_deg``, each crossing region clear of the others and of every cable
    end, and no other contact between cables. With ``touching`` (``n_cables >= 2``) the last
    cable touches another one side by side without crossing it: it bends away (radius 3-6
    widths) from a point one width beside the other cable, the tubes merging over a short
    stretch.
    """
    if touching and n_cables < 2:
        raise ConfigError("touching needs n_cables >= 2")
    if not (isinstance(n_cables, int) and 1 <= n_cables <= 12):
        raise ConfigError(f"n_cables must be an integer in 1..12, got {n_cables!r}")
    for _ in range(max_tries):
        w = float(width) if width is not None else float(rng.uniform(4.0, 12.0))
        curves: list[NDArray] = []
        angles: list[float] = []
        for _ in range(n_cables - int(touching)):
            for _ in range(60):
                c, _ = random_curve(rng, "smooth", w, shape)
                s = arc_length(c)
                if s[-1] > 480:  # shorter cables leave room for several
                    c = c[s <= rng.uniform(220, 480)]
                res = _fits(c, curves, w, min_angle_deg)
                if res is not None:
                    curves.append(c)
                    angles += res
                    break
            else:
                break
        if touching and len(curves) == n_cables - 1:
            b = _toucher(rng, curves, w, shape, min_angle_deg)
            if b is None:
                continue
            curves.append(b[0])
            angles += b[1]
        if len(curves) == n_cables:
            mask = np.zeros(shape, bool)
            for c in curves:
                mask |= render_tube(c, w, shape)
            return MultiCase(mask, tuple(curves), w, tuple(angles), int(touching))
    raise ConfigError(f"could not place {n_cables} cables of width {width} px in {max_tries} tries")
