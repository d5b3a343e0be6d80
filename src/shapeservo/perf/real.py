"""``shapeservo perf perception --real DIR``: the user's path on real labelled photographs.

For every labelled cable of every photograph in ``DIR`` (mBEST's layout, see
:mod:`shapeservo.perception.real_eval`): calibrate on a 60 px box on the cable (or on the
point at its centre, ``--point``), perceive the whole photograph as the first frame of
``shapeservo track`` does, with the gripper-end hint at one end of the cable and without
it, and score the result: **right / near miss / usable but wrong / refused**. The same with
other segmenters: ``oracle`` (the perfect mask of all the cables, no identities: what the
extractor and the hint reach when segmentation is perfect) or any segmenter name of the
``[perception]`` section (a learned one, or ``module:function``: rgb -> mask of all the
cables).

Then the time per frame with a colour range, one core, on each photograph resized to
640 x 480 pixels (480 x 640 for a portrait one): segmentation + extraction, the tracker's
first-frame path, median and p90.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import cv2

from shapeservo.errors import ConfigError
from shapeservo.perception import real_eval as rev
from shapeservo.perf.output import publish
from shapeservo.perf.perception import _stats, one_core

SEGMENTERS = ("colour", "oracle")


def _make(segmenter: str, point: bool) -> Any:
    if segmenter == "colour":
        return rev.colour_segmenter(point=point)
    if segmenter == "learned+colour":
        return rev.colour_segmenter(point=point, learned=True)
    if segmenter == "oracle":
        return rev.oracle_all_cables
    from shapeservo.perception.config import PerceptionConfig

    # any segmenter of the [perception] section ("learned", "module:function", ...): it
    # sees the photograph, the hint picks the cable among those it marks
    seg = PerceptionConfig(segmenter=segmenter).make_segmenter()
    return lambda photo, k, box: seg


def _timing(photos: list[rev.Photo], n_frames: int) -> dict[str, float]:
    """Median / p90 ms of one 640 x 480 frame with a colour range learned on its cable 1."""
    from shapeservo.perception.config import PerceptionConfig, learn_colour_range

    frames = []
    for p in photos[:n_frames]:
        box = p.box(1)
        if box is None:
            continue
        try:
            lo, hi, rep = learn_colour_range(p.rgb, box, "auto")
        except ConfigError:
            continue
        h, w = p.rgb.shape[:2]
        size = (640, 480) if w >= h else (480, 640)
        s = size[0] / w
        cfg = PerceptionConfig().with_colour(rep["space"], lo, hi)
        frames.append((cv2.resize(p.rgb, size, interpolation=cv2.INTER_AREA), cfg, p.hint(1) * s))
    if not frames:
        return {"median_ms": float("nan"), "p90_ms": float("nan"), "n": 0}
    restore, note = one_core()
    try:
        for rgb, cfg, hint in frames[:3]:  # warm-up
            cfg.make_tracker(32, hint).update(rgb)
        ts = []
        for _ in range(3):
            for rgb, cfg, hint in frames:
                tr = cfg.make_tracker(32, hint)
                t0 = time.perf_counter()
                tr.update(rgb)
                ts.append((time.perf_counter() - t0) * 1e3)
    finally:
        restore()
    med, p90 = _stats(ts)
    return {"median_ms": med, "p90_ms": p90, "n": len(ts), "cpu": note}


def perf_real(
    root: str | Path,
    json_path: Path | None = None,
    segmenters: tuple[str, ...] = SEGMENTERS,
    point: bool = False,
    limit: int | None = None,
    every: int = 1,
    timing_frames: int = 40,
    verbose: bool = True,
) -> dict[str, Any]:
    """Run the real-photograph benchmark; print a table, optionally write JSON; return it."""
    t_all = time.perf_counter()
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ConfigError(f"--every must be an integer >= 1, got {every!r}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ConfigError(f"--limit must be an integer >= 1, got {limit!r}")
    photos = list(rev.iter_photos(root, limit, every))
    table = []
    runs: dict[str, Any] = {}
    for seg in segmenters:
        make = _make(seg, point)
        for hint in (True, False):
            if seg == "oracle" and not hint:
                continue  # the all-cables mask needs the hint to pick one
            rows = [r for p in photos for r in rev.run_photo(p, make, hint=hint)]
            n = sum(r["outcome"] in rev.OUTCOMES for r in rows)
            tally = rev.tally(rows)
            name = f"{seg}{' (point)' if point and 'colour' in seg else ''}, " + (
                "with hint" if hint else "no hint"
            )
            runs[name] = {"counts": tally, "n_cables": n, "rows": rows}
            refused_cal = sum(r["status"] == "calibration" for r in rows)
            table.append(
                {"segmenter, hint": name, "cables": n}
                | {o: f"{tally[o]} ({100 * tally[o] / max(n, 1):.1f} %)" for o in rev.OUTCOMES}
                | {"calibration refused": refused_cal}
            )
    timing = _timing(photos, timing_frames) if "colour" in segmenters else {}
    out: dict[str, Any] = {
        "runs": {k: {kk: vv for kk, vv in v.items() if kk != "rows"} for k, v in runs.items()},
        "rows": {k: v["rows"] for k, v in runs.items()},
        "timing_colour_640x480": timing,
        "settings": {
            "root": str(root),
            "photos": len(photos),
            "every": every,
            "box_px": 60,
            "point": point,
            "right": "usable, RMS distance to the cable's mask <= max(3, w/4) px, covers >= 80 %",
            "near_miss": "usable, RMS <= w px, covers >= 50 %",
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "total_s": time.perf_counter() - t_all,
        },
    }
    notes = []
    if timing:
        notes.append(
            f"one 640 x 480 frame with a colour range, one core: median "
            f"{timing['median_ms']:.2f} ms, p90 {timing['p90_ms']:.2f} ms ({timing['n']} frames)"
        )
    notes.append(f"total {out['settings']['total_s']:.0f} s")
    publish(
        out,
        table,
        title=f"perception on {len(photos)} real photographs of {root}: the user's path per cable",
        notes=notes,
        json_path=json_path,
        say=print if verbose else None,
    )
    return out
