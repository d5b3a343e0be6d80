"""The compiled colour kernels (``perception._colour_core``) give, bit for bit, what the
plain numpy code they replaced gives, on random frames and paths (cables of two colours
painted on noise, paths cut, jittered, reversed and running off the frame)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shapeservo.perception import colour_path, synth
from shapeservo.perception.colour_path import DEFAULT_CHECK, ColourCheck

# ---- the plain references: colour_path's numpy code before the kernels ----


def _sample_ref(rgb, c, nrm, w):
    offs = np.array([-0.25 * w, 0.0, 0.25 * w])
    xy = c[:, None, :] + offs[None, :, None] * nrm[:, None, :]
    h, wd = rgb.shape[:2]
    x = np.clip(xy[..., 0], 0.0, wd - 1.0)
    y = np.clip(xy[..., 1], 0.0, h - 1.0)
    x0 = np.minimum(x.astype(np.intp), wd - 2 if wd > 1 else 0)
    y0 = np.minimum(y.astype(np.intp), h - 2 if h > 1 else 0)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    dx, dy = (1 if wd > 1 else 0), (wd if h > 1 else 0)
    flat = np.ascontiguousarray(rgb).reshape(-1, 3)
    i00 = y0 * wd + x0
    i10 = i00 + dy
    vals = (1 - fy) * ((1 - fx) * flat[i00] + fx * flat[i00 + dx]) + fy * (
        (1 - fx) * flat[i10] + fx * flat[i10 + dx]
    )
    a, b, c3 = vals[:, 0], vals[:, 1], vals[:, 2]
    out = np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c3)).astype(np.float32)
    inside = (xy[..., 0] >= 0) & (xy[..., 0] <= wd - 1) & (xy[..., 1] >= 0) & (xy[..., 1] <= h - 1)
    out[~inside.all(axis=1)] = np.nan
    return out


def _differs_ref(cols, ref, chk):
    ref = np.asarray(ref, np.float64)
    one = ref.ndim == 1
    ref = np.atleast_2d(ref)
    b = cols.mean(axis=1)[None, :]
    b_ref = np.maximum(ref.mean(axis=1), 1.0)[:, None]
    ratio = np.maximum(b, 1.0) / b_ref
    far = (ratio > chk.max_brightness_ratio) | (ratio < 1.0 / chk.max_brightness_ratio)
    lit = (b >= chk.min_brightness) & (b_ref >= chk.min_brightness)
    chroma = cols / np.maximum(cols.sum(axis=1, keepdims=True), 1e-6)
    c_ref = ref / (3.0 * b_ref)
    diff = chroma[None, :, :] - c_ref[:, None, :]
    dc2 = np.einsum("knc,knc->kn", diff, diff)
    out = far | (lit & (dc2 > chk.max_chroma**2))
    return out[0] if one else out


def _end_run_ref(c, tip, need, inner, chk):
    n = len(c)
    ks = np.arange(tip + need, n // 2 - inner + 1)
    ks = ks[:: max(1, len(ks) // 32)]
    if not len(ks):
        return None
    fin = np.all(np.isfinite(c), axis=1)
    cc = np.where(fin[:, None], c, np.median(c[fin], axis=0))
    m = int(ks[-1]) + inner
    cc, fin = cc[:m], fin[:m]
    win = np.lib.stride_tricks.sliding_window_view(cc, inner, axis=0)
    ref_b = np.median(win[ks], axis=2)
    csum = np.cumsum(cc, axis=0)
    ref_a = (csum[ks - 1] - csum[tip - 1]) / (ks - tip)[:, None]
    e = int(ks[-1])
    d_b = _differs_ref(cc[tip:e], ref_b, chk) & fin[None, tip:e]
    cs = np.cumsum(d_b, axis=1)
    frac_a = cs[np.arange(len(ks)), ks - 1 - tip] / (ks - tip)
    s0 = int(ks[0])
    d_a = _differs_ref(cc[s0:], ref_a, chk) & fin[None, s0:]
    idx = (ks - s0)[:, None] + np.arange(inner)[None, :]
    frac_b = d_a[np.arange(len(ks))[:, None], idx].mean(axis=1)
    hit = np.nonzero((frac_a >= 0.8) & (frac_b >= 0.8))[0]
    return int(ks[hit[0]]) if len(hit) else None


def _goes_on_ref(rgb, tip, d, cols, w, step, chk):
    if chk.beyond_widths <= 0:
        return None
    n = float(np.hypot(*d))
    if n < 1e-6:
        return None
    d = d / n
    i0 = math.ceil(w / step)
    near = cols[i0 : max(i0 + 1, int(4.0 * w / step))]
    near = near[np.all(np.isfinite(near), axis=1)]
    if not len(near):
        return None
    ref = np.median(near, axis=0)
    h, wd = rgb.shape[:2]
    length = chk.beyond_widths * max(w, 5.0)
    step = max(step, 2.0)
    pos = tip + (0.5 * w + 1.0 - step) * d
    lateral = np.array([-0.5, -0.25, 0.0, 0.25, 0.5]) * step
    c_ref = ref / max(float(ref.sum()), 1e-6)
    n_steps = math.ceil(length / step)
    hits = misses = 0
    k = len(lateral)
    for _ in range(n_steps):
        nrm = np.array([-d[1], d[0]])
        c = pos[None, :] + step * d[None, :] + lateral[:, None] * nrm[None, :]
        side = (w + 2.0) * nrm
        pts = np.vstack((c, c + side, c - side))
        if not (pts.min() >= 0 and pts[:, 0].max() <= wd - 1 and pts[:, 1].max() <= h - 1):
            break
        cols_all = _sample_ref(rgb, pts, np.tile(nrm, (len(pts), 1)), w)
        mid = cols_all[:k]
        dif = _differs_ref(cols_all, ref, chk)
        tube = ~dif[:k] & (dif[k : 2 * k] | dif[2 * k :])
        if not tube.any():
            misses += 1
            if misses > (1.0 - chk.beyond_fraction) * n_steps:
                break
            pos = c[len(c) // 2]
            continue
        hits += 1
        chroma = mid / np.maximum(mid.sum(axis=1, keepdims=True), 1e-6)
        dist = np.hypot(*(chroma[:, :2] - c_ref[:2]).T) + 1e-3 * np.abs(lateral)
        j = int(np.argmin(np.where(tube, dist, np.inf)))
        nd = c[j] - pos
        nd = d + nd / max(float(np.hypot(*nd)), 1e-9)
        d = nd / max(float(np.hypot(*nd)), 1e-9)
        pos = c[j]
    if hits >= chk.beyond_fraction * n_steps:
        return float((hits + misses) * step)
    return None


# ---- random frames and paths ----


def _case(rng: np.random.Generator):
    """A frame (noise, a cable of one colour with a stretch of another at an end, maybe
    running off the frame or dark) and a path along part of it, its width."""
    h, wd = 160, 200
    img = rng.uniform(60, 200) + rng.normal(0, rng.uniform(2, 30), (h, wd, 3))
    w = float(rng.uniform(3, 12))
    t = np.linspace(0, 1, 400)
    a, b = rng.uniform(-20, [wd + 20, h + 20], (2, 2))
    bend = rng.normal(0, 30, 2)
    curve = (1 - t)[:, None] * a + t[:, None] * b + np.sin(np.pi * t)[:, None] * bend
    cols = rng.uniform(0, 255, (2, 3)) * rng.choice([0.15, 1.0], (2, 1))
    split = int(rng.uniform(0.6, 1.0) * len(curve))
    for part, col in ((curve[:split], cols[0]), (curve[split:], cols[1])):
        if len(part) > 1:
            m = synth.render_tube(part, w, (h, wd))
            img[m] = col + rng.normal(0, 4, (int(m.sum()), 3))
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    i, j = sorted(rng.choice(len(curve), 2, replace=False))
    if rng.random() < 0.5:  # over the change of colour, a few widths past it
        i, j = int(rng.integers(0, split // 2)), min(len(curve) - 1, split + int(8 * w))
    path = curve[i : j + 1 : max(1, (j - i) // 31)]
    if rng.random() < 0.3:
        path = path[::-1]
    if rng.random() < 0.3:
        path = path + rng.normal(0, 0.3 * w, path.shape)
    return rgb, path, w


CHECKS = (DEFAULT_CHECK, ColourCheck(max_chroma=0.05, max_brightness_ratio=1.3, min_brightness=90))


@pytest.mark.parametrize("chk", CHECKS, ids=("default", "strict"))
def test_kernels_agree_with_the_plain_numpy_code_bit_for_bit(chk: ColourCheck) -> None:
    rng = np.random.default_rng(20)
    seen = {"end_run": 0, "goes_on": 0, "nan": 0}
    for _ in range(80):
        rgb, path, width = _case(rng)
        if len(path) < 2:
            continue
        w = colour_path._width(width)
        centres, tan, step = colour_path._centres(path, w)
        nrm = np.column_stack([-tan[:, 1], tan[:, 0]])
        cols = colour_path._sample(rgb, centres, nrm, w)
        np.testing.assert_array_equal(cols, _sample_ref(rgb, centres, nrm, w))
        seen["nan"] += bool(np.isnan(cols).any())
        if not np.isfinite(cols).all(axis=1).any():
            continue
        tip = math.ceil(w / step)
        need = math.ceil(chk.min_run_widths * w / step)
        inner = math.ceil(3.0 * w / step)
        for c, cs, ts in ((cols, centres, -tan), (cols[::-1], centres[::-1], tan[::-1])):
            k = colour_path._end_run(c, tip, need, inner, chk)
            assert k == _end_run_ref(c, tip, need, inner, chk)
            seen["end_run"] += k is not None
            d = ts[:tip].mean(axis=0)
            g = colour_path._goes_on(rgb, cs[0], d, c, w, step, chk)
            assert g == _goes_on_ref(rgb, cs[0], d, c, w, step, chk)
            seen["goes_on"] += g is not None
    # the cases exercise every branch: end stretches found, tubes followed, samples off-frame
    assert min(seen.values()) >= 5, seen


def test_the_natural_spline_is_scipys_bit_for_bit() -> None:
    from scipy.interpolate import CubicSpline

    from shapeservo.perception._colour_core import natural_spline

    rng = np.random.default_rng(4)
    for i in range(300):
        n = int(rng.integers(4, 50))
        # even knots as a path's resampled points give, and uneven ones (row interchanges)
        dx = rng.uniform(0.01, 10.0, n - 1) if i % 2 else rng.uniform(9, 11, n - 1)
        x = np.concatenate(([0.0], np.cumsum(dx)))
        y = rng.normal(300.0, 100.0, (n, 2))
        q = np.linspace(0.0, x[-1], int(rng.integers(2, 300)))
        np.testing.assert_array_equal(
            natural_spline(x, y, q), CubicSpline(x, y, bc_type="natural")(q)
        )
