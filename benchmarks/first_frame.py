"""Time of a first frame with the learned segmenter, part by part, for several networks.

The first frame of ``shapeservo track`` (a fresh :class:`CentrelineTracker` with the cable's
start as the hint: segmentation, the single-cable extraction, the several-cables fallback
and every check) on 20 generated scenes per kind (``synth.make_scene(default_rng(7), kind)``),
and its parts: the segmenter call, the colour checks (``colour_doubts``) and
``extract_centreline`` of the mask. One pinned core (``cv2.setNumThreads(1)``, numba on one
thread), thread CPU time, medians over ``--passes`` passes; the networks are called **in
turn**, scene by scene, so a shared machine's load falls on all alike::

    python benchmarks/first_frame.py \\
        --model shipped=src/shapeservo/perception/models/cable_seg.onnx \\
        --model lite=training/models/cable_seg_lite.onnx
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from shapeservo.perception import synth
from shapeservo.perception.centreline import extract_centreline
from shapeservo.perception.colour_path import colour_doubts
from shapeservo.perception.learned import DEFAULT_MODEL, LearnedSegmenter
from shapeservo.perception.tracker import CentrelineTracker
from shapeservo.perf.perception import one_core

PARTS = ("first frame", "segmenter", "colour_doubts", "extract_centreline")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append", help="NAME=FILE.onnx (repeat; default shipped)")
    ap.add_argument("--kinds", default="plain,clutter", help="scene kinds, comma-separated")
    ap.add_argument("--scenes", type=int, default=20, help="scenes per kind")
    ap.add_argument("--passes", type=int, default=5)
    args = ap.parse_args(argv)
    models = dict(m.split("=", 1) for m in (args.model or [f"shipped={DEFAULT_MODEL}"]))
    segs = {k: LearnedSegmenter(v) for k, v in models.items()}
    restore, note = one_core()
    out: dict = {}
    try:
        for kind in args.kinds.split(","):
            rng = np.random.default_rng(7)
            scenes = [synth.make_scene(rng, kind) for _ in range(args.scenes)]

            def first(seg, sc):
                return CentrelineTracker(32, seg, sc.centreline[0]).update(sc.rgb)

            res = {k: [first(s, sc) for sc in scenes] for k, s in segs.items()}
            masks = {k: [s(sc.rgb) for sc in scenes] for k, s in segs.items()}
            ms = {k: {p: [] for p in PARTS} for k in segs}
            for _ in range(args.passes):
                for i, sc in enumerate(scenes):
                    for k, seg in segs.items():
                        t = ms[k]
                        c = time.thread_time()
                        first(seg, sc)
                        t["first frame"].append(time.thread_time() - c)
                        c = time.thread_time()
                        seg(sc.rgb)
                        t["segmenter"].append(time.thread_time() - c)
                        r = res[k][i]
                        if r.has_points:
                            c = time.thread_time()
                            colour_doubts(sc.rgb, r.points, r.width_px)
                            t["colour_doubts"].append(time.thread_time() - c)
                        c = time.thread_time()
                        extract_centreline(masks[k][i], 32, start_hint=sc.centreline[0])
                        t["extract_centreline"].append(time.thread_time() - c)
            for k in segs:
                med = {
                    p: 1e3 * float(np.median(v)) if v else float("nan") for p, v in ms[k].items()
                }
                out[f"{k} {kind}"] = med
                print(
                    f"{k:10s} {kind:8s} "
                    + "  ".join(f"{p} {v:.2f}" for p, v in med.items())
                    + f"  (ms; load {os.getloadavg()[0]:.1f})",
                    flush=True,
                )
    finally:
        restore()
    print(note)
    return out


if __name__ == "__main__":
    main()
