"""The learned segmenter's scores: IoU of the all-cables mask, real vs synthetic; ms per frame.

* **synthetic**: ``--synthetic`` generated 640 x 480 desk scenes
  (:func:`shapeservo.perception.desk.desk_scene`, seed ``--seed``; the training data used
  seeds 1 and 2, so these scenes were never seen);
* **real**: the mBEST photographs in ``../shared/data/real-cables/mbest/`` (never trained
  on; GPL-3.0, read in place), all-cables mask ``labels > 0``, at their own 672 x 896 px and
  scaled to 480 x 640 (the size of the runtime frames), per set S1/S2/S3 (1, 2, 3 cables);
* **time**: median ms per 640 x 480 frame on one pinned core (``cv2.setNumThreads(1)``): the
  segmenter alone, and segmenter + :func:`~shapeservo.perception.extract_centrelines`; both
  the thread's CPU time (what one free core takes; the run is single-threaded) and the
  wall time (longer on a loaded machine; the load average is printed). With ``--against
  OTHER.onnx`` the other network is timed too, frame by frame in turn with this one (a
  shared machine's load then falls on both alike), and its IoU rows are printed beside.

IoU is pooled (all intersections over all unions of a set) and also given as the median of
the per-image IoU. Prints a table and writes it (text) and the numbers (JSON)::

    python benchmarks/learned_segmenter.py --synthetic 100 --out docs/measured/learned_segmenter
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np

from shapeservo.io import format_table, write_json
from shapeservo.perception import LearnedSegmenter, extract_centrelines
from shapeservo.perception.desk import desk_scene
from shapeservo.perf.perception import one_core

REPO = Path(__file__).resolve().parents[1]
MBEST = REPO / ".." / "shared" / "data" / "real-cables" / "mbest"


def mbest_samples(root: Path = MBEST):
    """Yield ``(set, k, rgb, all_cables_mask)`` of the mBEST photographs under ``root``."""
    for s, n in (("S1", 100), ("S2", 50), ("S3", 50)):
        for k in range(n):
            img = cv2.imread(str(root / s / "images" / f"img{k}.jpg"), cv2.IMREAD_COLOR)
            lab = cv2.imread(str(root / s / "labels" / f"img{k}.png"), cv2.IMREAD_UNCHANGED)
            if img is None or lab is None:
                continue
            yield s, k, np.ascontiguousarray(img[..., ::-1]), lab > 0


class _IoU:
    def __init__(self) -> None:
        self.inter = self.union = 0
        self.per: list[float] = []

    def add(self, pred: np.ndarray, gt: np.ndarray) -> None:
        i = int(np.logical_and(pred, gt).sum())
        u = int(np.logical_or(pred, gt).sum())
        self.inter += i
        self.union += u
        self.per.append(i / u if u else 1.0)

    def row(self, name: str) -> dict:
        return {
            "set": name,
            "images": len(self.per),
            "IoU pooled": self.inter / max(self.union, 1),
            "IoU median": float(np.median(self.per)) if self.per else float("nan"),
            "IoU p10": float(np.percentile(self.per, 10)) if self.per else float("nan"),
        }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synthetic", type=int, default=100, help="synthetic scenes (640 x 480)")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--real", type=Path, default=MBEST, help="mBEST folder")
    ap.add_argument("--max-real", type=int, default=None, help="at most this many photos")
    ap.add_argument("--model", default=None, help="ONNX file (default: the shipped one)")
    ap.add_argument("--against", default=None, help="another ONNX file, scored and timed too")
    ap.add_argument("--out", type=Path, default=None, help="write OUT.txt and OUT.json")
    args = ap.parse_args(argv)
    seg = LearnedSegmenter() if args.model is None else LearnedSegmenter(args.model)
    segs = (
        {"": seg}
        if args.against is None
        else {"": seg, " [against]": LearnedSegmenter(args.against)}
    )
    rng = np.random.default_rng(args.seed)
    scenes = [desk_scene(rng, (480, 640)) for _ in range(args.synthetic)]
    rows = []
    for tag, sg in segs.items():
        syn = _IoU()
        for sc in scenes:
            syn.add(sg(sc.rgb), sc.mask)
        rows.append(syn.row("synthetic desk 480x640" + tag))
    if args.real.is_dir():
        acc: dict = {}
        for n, (s, _, rgb, gt) in enumerate(mbest_samples(args.real)):
            if args.max_real is not None and n >= args.max_real:
                break
            small = cv2.resize(rgb, (480, 640), interpolation=cv2.INTER_AREA)
            gt_small = cv2.resize(gt.view(np.uint8), (480, 640), cv2.INTER_NEAREST) > 0
            for tag, sg in segs.items():
                for scale, img, want in (("native", rgb, gt), ("480x640", small, gt_small)):
                    pred = sg(img)
                    acc.setdefault((tag, scale, s), _IoU()).add(pred, want)
                    acc.setdefault((tag, scale, "all"), _IoU()).add(pred, want)
        for (tag, scale, s), a in sorted(
            acc.items(), key=lambda kv: (kv[0][1], kv[0][2], kv[0][0])
        ):
            rows.append(a.row(f"real mBEST {s} ({scale}){tag}"))
    else:
        print(f"no real photographs at {args.real}: real rows skipped")
    restore, note = one_core()
    try:
        frames = [sc.rgb for sc in scenes[: min(30, len(scenes))]]
        ms: dict[str, tuple[list[float], ...]] = {tag: ([], [], [], []) for tag in segs}
        for sg in segs.values():
            sg(frames[0])
        for _ in range(3):
            for f in frames:
                for tag, sg in segs.items():  # in turn, frame by frame
                    c0, t0 = time.thread_time(), time.perf_counter()
                    m = sg(f)
                    c1, t1 = time.thread_time(), time.perf_counter()
                    extract_centrelines(m)
                    c2, t2 = time.thread_time(), time.perf_counter()
                    for lst, v in zip(ms[tag], (t1 - t0, t2 - t0, c1 - c0, c2 - c0), strict=True):
                        lst.append(1e3 * v)
    finally:
        restore()
    timing: dict = {}
    for tag, (t_seg, t_all, c_seg, c_all) in ms.items():
        timing |= {
            f"segmenter median ms (CPU time of the thread){tag}": float(np.median(c_seg)),
            f"segmenter median ms (wall){tag}": float(np.median(t_seg)),
            f"segmenter + extract_centrelines median ms (CPU time){tag}": float(np.median(c_all)),
            f"segmenter + extract_centrelines median ms (wall){tag}": float(np.median(t_all)),
        }
    timing |= {
        "frames": len(frames) * 3,
        "cpu": note,
        "load average": [round(v, 2) for v in os.getloadavg()],
    }
    text = (
        "learned segmenter: IoU of the all-cables mask"
        + ("" if args.against is None else f" ([against]: {args.against})")
        + "\n"
        + format_table(rows, floatfmt=".3f")
        + "\n\ntime per 640 x 480 frame, one core\n"
        + "\n".join(
            f"{k}: {v if isinstance(v, str | list | int) else round(v, 2)}"
            for k, v in timing.items()
        )
    )
    print(text)
    out = {"rows": rows, "timing": timing, "settings": vars(args) | {"model": str(seg.model)}}
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".txt").write_text(text + "\n")
        write_json(args.out.with_suffix(".json"), {k: v for k, v in out.items()})
        print(f"wrote {args.out.with_suffix('.txt')} and .json")
    return out


if __name__ == "__main__":
    main()
