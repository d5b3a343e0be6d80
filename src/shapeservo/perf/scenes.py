"""``shapeservo perf perception --scenes``: RGB scenes closer to a real camera, per scene type.

Generated 640 x 480 RGB scenes of one cable (:func:`~shapeservo.perception.synth.make_scene`:
``plain``, ``textured`` table, orange-red ``distractors``, dim and uneven ``lighting``, other
cable ``colours``, very thin or thick cables (``thickness``), ``motion_blur``, and the hard
``clutter`` desk: wood, paper, shadows, other cables and distractors of the cable's colour,
highlights, connectors, cables off the frame, blur, JPEG), each perceived from the RGB image
to the centreline (segmentation, clean-up, extraction), with three segmenters:

* ``default``: the out-of-the-box HSV range of the simulated orange cable;
* ``calibrated``: the range learned from the scene itself and a 60 x 60 px region around
  the cable's middle (:func:`~shapeservo.perception.config.learn_colour_range`, space
  ``auto``), as ``shapeservo perception calibrate`` does;
* ``learned``: the mask of all cables by the learned segmenter
  (:class:`~shapeservo.perception.learned.LearnedSegmenter`), the cable picked from it by
  the start hint;
* ``learned+colour``: the same, picked also by the calibrated range of ``calibrated``
  (the tracker's ``pick_colour``; where the calibration refused, as ``learned``).

Each scene is perceived as the first frame of ``shapeservo track`` (a fresh
:class:`~shapeservo.perception.CentrelineTracker` with the start hint at the cable's
gripper end: the user's path, several-cables fallback and checks included).

Per scene type and segmenter: fraction usable (``ok``/``gap``), fraction ordered right,
**usable but wrong** (a silent wrong answer: usable status, not ordered), mean error of the
ordered results, and the median time per frame (segmentation + extraction, one core).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from shapeservo.errors import ConfigError
from shapeservo.perception import synth
from shapeservo.perception.config import learn_colour_range
from shapeservo.perception.learned import LearnedSegmenter
from shapeservo.perception.metrics import evaluate
from shapeservo.perception.segment import HSVSegmenter, LabSegmenter
from shapeservo.perception.tracker import CentrelineTracker
from shapeservo.perception.types import Status
from shapeservo.perf.output import publish
from shapeservo.perf.perception import _single_core, _stats


def _calibrated(sc: synth.Scene) -> Any:
    x, y = sc.centreline[len(sc.centreline) // 2]
    h, w = sc.rgb.shape[:2]
    x0, y0 = int(np.clip(x - 30, 0, w - 60)), int(np.clip(y - 30, 0, h - 60))
    try:
        lo, hi, rep = learn_colour_range(sc.rgb, (x0, y0, 60, 60), "auto")
    except ConfigError:
        return None
    return (HSVSegmenter if rep["space"] == "hsv" else LabSegmenter)(lo, hi)


def perf_scenes(
    json_path: Path | None = None,
    per_kind: int = 30,
    seed: int = 0,
    n_points: int = 32,
    verbose: bool = True,
) -> dict[str, Any]:
    """Run the scene benchmark; print a table, optionally write JSON; return it."""
    t_all = time.perf_counter()
    rng = np.random.default_rng(seed)
    kinds = synth.SCENES + synth.HARD_SCENES
    scenes = [synth.make_scene(rng, k) for k in kinds for _ in range(per_kind)]
    default = HSVSegmenter(min_blob_px=0, max_hole_px=0)
    learned = LearnedSegmenter()
    segs = [(sc, default, _calibrated(sc)) for sc in scenes]
    prev_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    prev_aff, pin_note = _single_core()
    rows: dict[tuple[str, str], dict[str, list]] = {}
    try:
        CentrelineTracker(n_points, default).update(scenes[0].rgb)  # warm-up
        for sc, d, c in segs:
            runs = (
                ("default", d, None),
                ("calibrated", c, None),
                ("learned", learned, None),
                ("learned+colour", learned, c),
            )
            for name, seg, colour in runs:
                keys = ("usable", "ordered", "wrong", "err", "ms", "cpu")
                acc = rows.setdefault((sc.kind, name), {k: [] for k in keys})
                if seg is None:  # calibration failed: nothing stands out
                    for k in ("usable", "ordered", "wrong"):
                        acc[k].append(False)
                    continue
                tr = CentrelineTracker(n_points, seg, sc.centreline[0], pick_colour=colour)
                c0 = time.thread_time()
                t0 = time.perf_counter()
                r = tr.update(sc.rgb)
                acc["ms"].append((time.perf_counter() - t0) * 1e3)
                acc["cpu"].append((time.thread_time() - c0) * 1e3)
                usable = r.status in (Status.OK, Status.GAP)
                a = evaluate(r.points, sc.centreline, sc.width)
                acc["usable"].append(usable)
                acc["ordered"].append(a.ordered)
                acc["wrong"].append(usable and not a.ordered)
                if a.ordered:
                    acc["err"].append(a.mean_error_px)
    finally:
        cv2.setNumThreads(prev_threads)
        if prev_aff is not None:
            os.sched_setaffinity(0, prev_aff)
    table = []
    per: dict[str, dict[str, Any]] = {}
    for (kind, name), acc in rows.items():
        med = _stats(acc["ms"])[0] if acc["ms"] else float("nan")
        cmed = _stats(acc["cpu"])[0] if acc["cpu"] else float("nan")
        row = {
            "usable_fraction": float(np.mean(acc["usable"])),
            "ordered_fraction": float(np.mean(acc["ordered"])),
            "usable_but_wrong_fraction": float(np.mean(acc["wrong"])),
            "mean_error_px": float(np.mean(acc["err"])) if acc["err"] else float("nan"),
            "median_ms": med,
            "cpu_median_ms": cmed,
            "n_scenes": len(acc["usable"]),
        }
        per.setdefault(kind, {})[name] = row
        table.append(
            {
                "scene": kind,
                "segmenter": name,
                "usable %": 100 * row["usable_fraction"],
                "ordered %": 100 * row["ordered_fraction"],
                "usable but wrong %": 100 * row["usable_but_wrong_fraction"],
                "error px": row["mean_error_px"],
                "median ms": med,
                "cpu median ms": cmed,
            }
        )
    wrong = [w for acc in rows.values() for w in acc["wrong"]]
    out: dict[str, Any] = {
        "per_scene": per,
        "usable_but_wrong_fraction": float(np.mean(wrong)),
        "settings": {
            "scenes": list(kinds),
            "per_kind": per_kind,
            "seed": seed,
            "n_points": n_points,
            "frame": [640, 480],
            "calibration": "box (space auto) learned from 60 x 60 px at the cable's middle",
            "cpu": pin_note,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "total_s": time.perf_counter() - t_all,
        },
    }
    publish(
        out,
        table,
        title="perception: RGB scenes of one cable (segmentation + extraction), per scene type",
        notes=[
            f"usable but wrong (silent wrong answers) overall: "
            f"{100 * out['usable_but_wrong_fraction']:.1f} %; "
            f"total {out['settings']['total_s']:.0f} s"
        ],
        json_path=json_path,
        say=print if verbose else None,
    )
    return out
