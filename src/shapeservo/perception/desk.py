"""Randomised RGB desk scenes of several cables, with the mask of all cables.

The scenes the learned segmenter (:mod:`shapeservo.perception.learned`) is trained and
validated on, and the hard scene kind ``"clutter"`` of :func:`~shapeservo.perception.synth.
make_scene`. Everything is drawn at random (domain randomisation), so that a network trained
on them has to tell a cable from its background by its shape and shading, not by one colour:

* **desk**: flat colour, wood grain, sheets of (ruled) paper, dark cloth, mottled noise,
  tiles, or pieces of several; a smooth illumination field, vignetting, cast shadows of
  large objects (soft-edged dark polygons);
* **cables**: 0 to 5 smooth curves of 3 to 20 px width (px at the frame's scale), any colour
  (saturated, black, white, grey, or the colour of the desk or of a distractor), shaded as a
  cylinder with a specular highlight on the lit side, sometimes a tracer stripe or printed
  dashes, a connector block at an end, a soft shadow beside the cable; cables cross, loop
  and run off the frame;
* **distractors** (background): blobs, rectangles, pens and rulers (straight bars with
  ends), short strokes, often of a cable's own colour; occluders (a hand, a gripper) over
  the cables;
* **camera**: white balance, gamma, Gaussian or motion blur, sensor noise, JPEG compression.

The mask is the visible cable (connectors, occluders and distractors excluded). Pixel
coordinates are ``(x, y) = (column, row)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError

_DS = 1.0  # px, spacing of the generated centrelines


@dataclass(frozen=True)
class DeskScene:
    """One generated desk scene.

    Attributes
    ----------
    rgb : (H, W, 3) uint8
        The image, R, G, B.
    mask : (H, W) bool
        Visible pixels of all cables.
    centrelines : tuple of (M_i, 2) float64
        Each cable's centreline, px ``(x, y)``, 1 px spacing (may leave the frame).
    widths : tuple of float
        Each cable's width, px.
    """

    rgb: NDArray[np.uint8]
    mask: NDArray[np.bool_]
    centrelines: tuple[NDArray[np.float64], ...]
    widths: tuple[float, ...]


# ----------------------------------------------------------------------------- helpers
def _field(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> NDArray[np.float32]:
    """Smooth random field in about -1..1, ``cells`` random values across the larger side."""
    h, w = shape
    n = max(2, int(cells))
    gh, gw = max(2, round(n * h / max(h, w))), max(2, round(n * w / max(h, w)))
    g = rng.normal(0, 1, (gh, gw)).astype(np.float32)
    return cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)


def _random_colour(rng: np.random.Generator) -> NDArray[np.float32]:
    """A cable-like colour: saturated hues most often, also black, white and greys."""
    u = rng.random()
    if u < 0.15:
        return np.full(3, rng.uniform(10, 50), np.float32) + rng.normal(0, 4, 3).astype(np.float32)
    if u < 0.27:
        return np.full(3, rng.uniform(190, 250), np.float32) + rng.normal(0, 5, 3).astype(
            np.float32
        )
    if u < 0.35:
        return np.full(3, rng.uniform(70, 170), np.float32) + rng.normal(0, 6, 3).astype(np.float32)
    hsv = np.array(
        [[[rng.uniform(0, 180), rng.uniform(80, 255), rng.uniform(90, 255)]]], np.float32
    )
    return cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32)


def _desk_colour(rng: np.random.Generator) -> NDArray[np.float32]:
    u = rng.random()
    if u < 0.3:  # wood, beige, brown
        hsv = [rng.uniform(8, 25), rng.uniform(60, 170), rng.uniform(90, 220)]
    elif u < 0.5:  # grey to white
        hsv = [rng.uniform(0, 180), rng.uniform(0, 30), rng.uniform(100, 245)]
    elif u < 0.7:  # dark cloth, black desk
        hsv = [rng.uniform(0, 180), rng.uniform(0, 80), rng.uniform(8, 60)]
    else:  # anything
        hsv = [rng.uniform(0, 180), rng.uniform(0, 200), rng.uniform(40, 240)]
    px = np.array([[hsv]], np.float32).astype(np.uint8)
    return cv2.cvtColor(px, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32)


def _texture(rng: np.random.Generator, shape: tuple[int, int]) -> NDArray[np.float32]:
    """A (H, W, 3) float desk texture."""
    h, w = shape
    base = _desk_colour(rng)
    img = np.empty((h, w, 3), np.float32)
    img[:] = base
    kind = rng.choice(["flat", "wood", "cloth", "noise", "tiles"], p=[0.2, 0.3, 0.2, 0.2, 0.1])
    if kind == "wood":
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        ang = rng.uniform(0, np.pi)
        u = xx * np.cos(ang) + yy * np.sin(ang)
        v = -xx * np.sin(ang) + yy * np.cos(ang)
        warp = _field(rng, shape, rng.uniform(2, 6)) * rng.uniform(5, 40)
        period = rng.uniform(3, 14)
        g = np.sin((u + warp + 0.02 * v * _field(rng, shape, 3)) / period * 2 * np.pi)
        g = np.sign(g) * np.abs(g) ** rng.uniform(0.3, 2.0)
        amp = rng.uniform(5, 40)
        img += (amp * g)[..., None] * np.array([1.0, 0.8, 0.6], np.float32)
        img += (_field(rng, shape, 8) * rng.uniform(3, 15))[..., None]
    elif kind == "cloth":
        n = rng.normal(0, 1, (h, w)).astype(np.float32)
        n = cv2.GaussianBlur(n, (0, 0), rng.uniform(0.5, 2.0))
        img += (n * rng.uniform(3, 15))[..., None]
        img += (_field(rng, shape, 5) * rng.uniform(2, 20))[..., None]
    elif kind == "noise":
        for cells in (rng.uniform(4, 12), rng.uniform(20, 80)):
            img += _field(rng, shape, cells)[..., None] * rng.uniform(3, 30, 3).astype(np.float32)
    elif kind == "tiles":
        step = int(rng.integers(25, 120))
        lw = int(rng.integers(1, 4))
        col = _desk_colour(rng)
        for x in range(int(rng.integers(0, step)), w, step):
            cv2.line(img, (x, 0), (x, h - 1), col.tolist(), lw)
        for y in range(int(rng.integers(0, step)), h, step):
            cv2.line(img, (0, y), (w - 1, y), col.tolist(), lw)
    img += rng.normal(0, rng.uniform(0.5, 4), (h, w, 1)).astype(np.float32)
    return img


def _paper(rng: np.random.Generator, img: NDArray[np.float32]) -> None:
    """Sheets of paper (white, coloured, ruled or printed) on the desk, in place."""
    h, w = img.shape[:2]
    for _ in range(int(rng.integers(1, 4))):
        c = rng.uniform([0, 0], [w, h])
        size = rng.uniform(0.2, 0.8) * max(h, w) * np.array([1.0, rng.uniform(0.6, 1.5)])
        box = cv2.boxPoints(((float(c[0]), float(c[1])), tuple(size), rng.uniform(0, 180)))
        m = np.zeros((h, w), np.uint8)
        cv2.fillPoly(m, [box.astype(np.int32)], 1)
        col = np.full(3, rng.uniform(200, 250), np.float32)
        if rng.random() < 0.3:
            col = _random_colour(rng) * 0.4 + 150
        sheet = np.empty((h, w, 3), np.float32)
        sheet[:] = col
        sheet += (_field(rng, (h, w), 4) * rng.uniform(2, 12))[..., None]
        if rng.random() < 0.5:  # ruled lines or printed text rows
            step = rng.uniform(8, 25)
            ang = np.radians(rng.uniform(0, 180))
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            t = (-xx * np.sin(ang) + yy * np.cos(ang)) % step
            ink = _random_colour(rng) if rng.random() < 0.5 else np.full(3, 40, np.float32)
            lines = t < rng.uniform(0.8, 2.5)
            if rng.random() < 0.5:  # text: dashed rows
                u = (xx * np.cos(ang) + yy * np.sin(ang)) % rng.uniform(4, 12)
                lines &= u < rng.uniform(2, 6)
            sheet[lines] = 0.5 * sheet[lines] + 0.5 * ink
        sel = m > 0
        img[sel] = sheet[sel]


def _shadow_polys(rng: np.random.Generator, img: NDArray[np.float32]) -> None:
    """Soft shadows of large objects (darker polygons with blurred edges), in place."""
    h, w = img.shape[:2]
    for _ in range(int(rng.integers(1, 3))):
        pts = rng.uniform([-0.3 * w, -0.3 * h], [1.3 * w, 1.3 * h], (int(rng.integers(3, 7)), 2))
        hull = cv2.convexHull(pts.astype(np.float32)).astype(np.int32)
        m = np.zeros((h, w), np.float32)
        cv2.fillPoly(m, [hull], 1.0)
        m = cv2.GaussianBlur(m, (0, 0), rng.uniform(2, 25))
        img *= (1.0 - rng.uniform(0.2, 0.6) * m)[..., None]


def _curve(rng: np.random.Generator, shape: tuple[int, int], width: float) -> NDArray:
    """A smooth random centreline, px, that enters the frame (it may leave it)."""
    h, w = shape
    diag = float(np.hypot(h, w))
    length = rng.uniform(0.3, 1.6) * diag
    n = max(8, int(length / _DS))
    s = np.linspace(0.0, 1.0, n)
    r_min = max(12.0, 1.5 * width) * rng.uniform(1.0, 4.0)
    kappa = np.zeros(n)
    for k in range(1, 7):
        kappa += rng.normal(0.0, rng.uniform(0.1, 0.7) / (r_min * k)) * np.sin(
            np.pi * k * s * rng.uniform(0.5, 3.0) + rng.uniform(0, 2 * np.pi)
        )
    if rng.random() < 0.25:  # a loop
        i = np.arange(n)
        c = rng.uniform(0.2, 0.8) * n
        sig = rng.uniform(1.0, 2.0) * max(25.0, 2.5 * width) / _DS
        g = np.exp(-0.5 * ((i - c) / sig) ** 2)
        kappa += g * rng.choice([-1, 1]) * 2 * np.pi / (g.sum() * _DS)
    kappa = np.clip(kappa, -1 / max(8.0, width), 1 / max(8.0, width))
    theta = rng.uniform(0, 2 * np.pi) + np.concatenate(([0.0], np.cumsum(kappa[:-1]) * _DS))
    xy = np.cumsum(np.stack([np.cos(theta), np.sin(theta)], axis=1) * _DS, axis=0)
    xy -= xy[int(rng.integers(0, n))]  # a random point of the cable ...
    return xy + rng.uniform([0, 0], [w, h])  # ... lies in the frame


def _normals(curve: NDArray) -> NDArray:
    t = np.gradient(curve, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    return np.stack([-t[:, 1], t[:, 0]], axis=1)


def _dist(curve: NDArray, shape: tuple[int, int]) -> NDArray[np.float32]:
    """Distance of every pixel to the polyline, px (cv2.distanceTransform, L2 5x5)."""
    line = np.full(shape, 255, np.uint8)
    pts = np.round(curve * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(line, [pts], False, 0, 1, cv2.LINE_8, shift=4)
    return cv2.distanceTransform(line, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def _blob(rng: np.random.Generator, shape: tuple[int, int], centre, size: float) -> NDArray:
    h, w = shape
    m = np.zeros((h, w), np.uint8)
    k = rng.random()
    c = (int(centre[0]), int(centre[1]))
    if k < 0.35:
        axes = (int(size), int(size * rng.uniform(0.2, 1.0)))
        cv2.ellipse(m, c, axes, rng.uniform(0, 180), 0, 360, 1, -1)
    elif k < 0.6:  # a pen, a ruler: a straight bar with ends
        bw = rng.uniform(3, 25)
        box = cv2.boxPoints((c, (size * rng.uniform(2, 6), bw), rng.uniform(0, 180)))
        cv2.fillPoly(m, [box.astype(np.int32)], 1)
    elif k < 0.8:  # a polygon
        pts = np.array(c) + rng.normal(0, size, (int(rng.integers(3, 8)), 2))
        cv2.fillPoly(m, [cv2.convexHull(pts.astype(np.int32))], 1)
    else:  # short scribbled strokes
        p = np.array(c, np.float64)
        for _ in range(int(rng.integers(2, 6))):
            q = p + rng.normal(0, size * 0.6, 2)
            a, b = tuple(int(v) for v in p), tuple(int(v) for v in q)
            cv2.line(m, a, b, 1, int(rng.integers(2, 7)))
            p = q
    return m > 0


# ----------------------------------------------------------------------------- the scene
def _draw_cable(
    rng: np.random.Generator,
    img: NDArray[np.float32],
    mask: NDArray[np.bool_],
    curve: NDArray,
    wd: float,
    col: NDArray,
    light: NDArray,
    connector: bool = True,
) -> bool:
    """Draw one cable (shadow, shading, dashes, stripe, highlight, connector) in place;
    False when it misses the frame."""
    h, w = mask.shape
    d = _dist(curve, (h, w))
    tube = d <= wd / 2
    if not tube.any():
        return False
    if rng.random() < 0.7:  # soft shadow beside the cable
        off = -light * rng.uniform(0.2, 1.0) * wd
        sh = cv2.warpAffine(
            tube.astype(np.float32), np.float32([[1, 0, off[0]], [0, 1, off[1]]]), (w, h)
        )
        sh = cv2.GaussianBlur(sh, (0, 0), rng.uniform(0.5, 0.6 * wd) + 0.3)
        img *= (1.0 - rng.uniform(0.2, 0.6) * sh)[..., None]
    r = np.clip(d / (wd / 2), 0, 1)
    amb = rng.uniform(0.3, 0.8)
    shade = amb + (1 - amb) * np.sqrt(1 - r * r) ** rng.uniform(0.3, 1.5)
    body = col[None, None, :] * shade[..., None]
    if rng.random() < 0.15:  # printed dashes along the cable
        dcol = _random_colour(rng)
        alt = np.zeros((h, w), np.uint8)
        step = int(rng.uniform(2, 8) * wd)
        for k in range(0, len(curve) - 1, 2 * step):
            seg = np.round(curve[k : k + step] * 16).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(alt, [seg], False, 1, int(np.ceil(wd)) + 2, shift=4)
        sel = alt > 0
        body[sel] = dcol * shade[sel][:, None]
    if rng.random() < 0.2 and wd >= 5:  # a tracer stripe
        ofs = curve + _normals(curve) * rng.uniform(-0.3, 0.3) * wd
        ds = _dist(ofs, (h, w))
        sel = ds <= rng.uniform(0.08, 0.2) * wd
        body[sel] = _random_colour(rng) * shade[sel][:, None]
    if rng.random() < 0.8:  # specular highlight on the lit side
        nrm = _normals(curve)
        side = np.sign(nrm @ light)[:, None]
        hl = curve + nrm * side * rng.uniform(0.1, 0.35) * wd
        dh = _dist(hl, (h, w))
        s = np.exp(-0.5 * (dh / max(0.6, rng.uniform(0.05, 0.15) * wd)) ** 2)
        s *= rng.uniform(0.2, 0.9)
        body += s[..., None] * (255.0 - body)
    img[tube] = body[tube]
    mask |= tube
    if connector and rng.random() < 0.3:  # a connector block at an end
        end = 0 if rng.random() < 0.5 else -1
        p = curve[end]
        t = curve[min(5, len(curve) - 1)] - curve[0] if end == 0 else curve[-1] - curve[-6]
        ang = np.degrees(np.arctan2(t[1], t[0]))
        size = (wd * rng.uniform(1.5, 4) + 4, wd * rng.uniform(1.3, 3) + 3)
        box = cv2.boxPoints(((float(p[0]), float(p[1])), size, float(ang)))
        m = np.zeros((h, w), np.uint8)
        cv2.fillPoly(m, [np.round(box).astype(np.int32)], 1)
        sel = m > 0
        ccol = _random_colour(rng) if rng.random() < 0.3 else np.full(3, rng.uniform(20, 230))
        img[sel] = ccol * (1.0 + 0.2 * _field(rng, (h, w), 4)[sel])[:, None]
        mask &= ~sel
    return True


def desk_scene(
    rng: np.random.Generator,
    shape: tuple[int, int] = (480, 640),
    n_cables: int | None = None,
    width_range: tuple[float, float] = (3.0, 20.0),
    *,
    target: tuple[NDArray, float, tuple[int, int, int]] | None = None,
    palette: tuple[int, int, int] | None = None,
) -> DeskScene:
    """Draw one randomised desk scene (see the module docstring).

    Parameters
    ----------
    rng : numpy.random.Generator
        Seeded generator; the scene is a function of its state.
    shape : (int, int)
        ``(H, W)`` of the image, px (at least 32 x 32).
    n_cables : int or None
        Number of cables; ``None`` draws 0..5 (0 with probability 0.05).
    width_range : (float, float)
        Cable widths are drawn log-uniformly in this range, px.
    target : (curve (M, 2) px, width px, RGB colour) or None
        A given cable drawn last, on top of the others, with no connector and no occluder
        in the scene (its centreline is then the last of :attr:`DeskScene.centrelines`).
    palette : RGB or None
        Most of the other cables and distractors take a colour near this one (clutter of
        the target's colour).

    Returns
    -------
    DeskScene
    """
    h, w = (int(v) for v in shape)
    if h < 32 or w < 32:
        raise ConfigError(f"shape must be at least (32, 32) px, got {shape!r}")
    lo_w, hi_w = (float(v) for v in width_range)
    if not 1.0 <= lo_w <= hi_w:
        raise ConfigError(f"width_range must be 1 <= low <= high px, got {width_range!r}")
    if n_cables is None:
        n_cables = 0 if rng.random() < 0.05 else int(rng.integers(1, 6))
    elif n_cables < 0:
        raise ConfigError(f"n_cables must be >= 0, got {n_cables!r}")
    img = _texture(rng, (h, w))
    if rng.random() < 0.35:
        _paper(rng, img)
    colours = [_random_colour(rng) for _ in range(n_cables)]
    dis_colours = colours
    if palette is not None:
        near = np.asarray(palette, np.float32)
        colours = [
            np.clip(near * rng.uniform(0.75, 1.15) + rng.normal(0, 12, 3), 0, 255).astype(
                np.float32
            )
            if rng.random() < 0.7
            else c
            for c in colours
        ]
        dis_colours = [*colours, near, near]  # distractors of the target's colour too
    # distractors, half of them in a cable's colour
    n_dis = int(rng.integers(0, 12))
    for _ in range(n_dis):
        m = _blob(rng, (h, w), rng.uniform([0, 0], [w, h]), rng.uniform(4, 0.15 * max(h, w)))
        if dis_colours and rng.random() < 0.5:
            col = dis_colours[int(rng.integers(len(dis_colours)))] * rng.uniform(0.8, 1.15)
        else:
            col = _random_colour(rng)
        shade = 1.0 + 0.25 * _field(rng, (h, w), 3)
        img[m] = col * shade[m][:, None]
    if rng.random() < 0.4:
        _shadow_polys(rng, img)
    light = rng.normal(0, 1, 2)
    light /= np.linalg.norm(light)
    mask = np.zeros((h, w), bool)
    curves, widths = [], []
    for col in colours:
        wd = float(np.exp(rng.uniform(np.log(lo_w), np.log(hi_w))))
        curve = _curve(rng, (h, w), wd)
        if _draw_cable(rng, img, mask, curve, wd, col, light):
            curves.append(curve)
            widths.append(wd)
    if target is not None:
        t_curve, t_width, t_colour = target
        t_curve = np.asarray(t_curve, np.float64)
        _draw_cable(
            rng,
            img,
            mask,
            t_curve,
            float(t_width),
            np.asarray(t_colour, np.float32),
            light,
            connector=False,
        )
        curves.append(t_curve)
        widths.append(float(t_width))
    n_occ = int(rng.integers(0, 2)) if target is None and rng.random() < 0.3 else 0
    for _ in range(n_occ):  # occluders
        m = _blob(rng, (h, w), rng.uniform([0, 0], [w, h]), rng.uniform(15, 0.2 * max(h, w)))
        col = np.array([rng.uniform(150, 230), rng.uniform(100, 170), rng.uniform(80, 140)])
        if rng.random() < 0.5:
            col = _random_colour(rng)
        img[m] = col * (1.0 + 0.2 * _field(rng, (h, w), 3)[m])[:, None]
        mask &= ~m
    img = _camera(rng, img)
    return DeskScene(img, mask, tuple(curves), tuple(widths))


def _camera(rng: np.random.Generator, img: NDArray[np.float32]) -> NDArray[np.uint8]:
    """Illumination, white balance, blur, noise and JPEG of a float image; uint8 out."""
    h, w = img.shape[:2]
    illum = 1.0 + rng.uniform(0.0, 0.5) * _field(rng, (h, w), rng.uniform(1.5, 4))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
    illum *= 1.0 - rng.uniform(0, 0.4) * r2 / 2
    img = img * np.clip(illum, 0.2, 2.0)[..., None] * rng.uniform(0.45, 1.3)
    img *= rng.uniform(0.8, 1.2, 3).astype(np.float32)
    img = 255.0 * (np.clip(img, 0, 255) / 255.0) ** rng.uniform(0.7, 1.4)
    u = rng.random()
    if u < 0.3:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.5, 1.8))
    elif u < 0.45:
        n = int(rng.integers(3, 12))
        k = np.zeros((n, n), np.float32)
        k[n // 2, :] = 1.0
        rot = cv2.getRotationMatrix2D(((n - 1) / 2, (n - 1) / 2), float(rng.uniform(0, 180)), 1)
        k = cv2.warpAffine(k, rot, (n, n))
        img = cv2.filter2D(img, -1, k / max(k.sum(), 1e-6))
    img = img + rng.normal(0, rng.uniform(0, 8), img.shape).astype(np.float32)
    out = np.clip(img, 0, 255).astype(np.uint8)
    if rng.random() < 0.7:
        q = int(rng.integers(25, 96))
        ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])
        if ok:
            out = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
    return out
