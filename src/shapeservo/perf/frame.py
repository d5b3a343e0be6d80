"""``shapeservo perf perception --frame``: the whole frame, as the control loop perceives it.

A sequence of 640 x 480 RGB frames rendered from the default scene while the arm moves
(:class:`~shapeservo.sim.motion.RandomMotion`), then, in one process pinned to one core
with OpenCV and numba on one thread, per frame (median and p90 over the sequence and the
repeats, after a warm-up pass):

* ``mask only``: :func:`~shapeservo.perception.extract_centreline` on the frame's
  full-frame mask with the previous frame's points (the extractor alone);
* ``frame``: :meth:`CentrelineTracker.update` on the RGB frame as the loop calls it
  (segmentation of the region of interest around the last centreline, extraction,
  tracking checks), with the default :class:`~shapeservo.perception.config.PerceptionConfig`;
* ``frame, whole image``: the same with ``roi_margin_px = 0`` and the segmenter's own
  clean-up on (how frames were perceived before the region of interest: the reference).

The centrelines of ``frame`` are compared with those of ``frame, whole image`` (mean
point distance, px) and with the simulator's projected ground truth.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.perception.centreline import extract_centreline, resample
from shapeservo.perception.config import PerceptionConfig
from shapeservo.perception.segment import HSVSegmenter
from shapeservo.perf.output import publish
from shapeservo.perf.perception import _stats, one_core

GOAL_FRAME_MS = 3.0


def render_sequence(n_frames: int = 150, seed: int = 0) -> tuple[list[np.ndarray], list]:
    """RGB frames of the default scene with the arm moving, and the true centrelines (px)."""
    from shapeservo.experiments.config import DEFAULT_WORLD
    from shapeservo.sim.config import WorldConfig
    from shapeservo.sim.motion import RandomMotion
    from shapeservo.sim.world import CableWorld

    frames, truth = [], []
    with CableWorld(WorldConfig.from_dict(DEFAULT_WORLD)) as world:
        world.reset()
        lo, hi = world.velocity_limits()
        q_lo, q_hi = world.position_limits()
        motion = RandomMotion(lo, hi, q_lo, q_hi, seed=seed)
        for _ in range(n_frames):
            world.step(motion(world.time, world.q))
            frames.append(world.render(0))
            truth.append(world.centreline_px(0))
    return frames, truth


@dataclass
class _Passes:
    """Per pipeline: wall and thread-CPU ms per frame (all timed passes), and the centrelines
    and status counts of the first timed pass (the tracking pipelines only)."""

    times: dict[str, list[float]]
    cpu: dict[str, list[float]]
    pts: dict[str, list[np.ndarray]]
    statuses: dict[str, dict[str, int]]


def _time_pipelines(
    frames: list[np.ndarray],
    masks: list[np.ndarray],
    trackers: dict[str, Callable[[], Any]],
    hint: np.ndarray,
    n_points: int,
    repeats: int,
) -> _Passes:
    """A warm-up pass, then ``repeats`` timed passes of the mask-only extraction over
    ``masks`` and of each tracker (made fresh per pass by ``trackers``) over ``frames``."""
    times: dict[str, list[float]] = {"mask only": [], **{k: [] for k in trackers}}
    out = _Passes(
        times, {k: [] for k in times}, {k: [] for k in trackers}, {k: {} for k in trackers}
    )
    for rep in range(repeats + 1):  # the first pass warms up
        prev = None
        for m in masks:
            c0 = time.thread_time()
            t0 = time.perf_counter()
            r = extract_centreline(m, n_points, hint, prev)
            dt = (time.perf_counter() - t0) * 1e3
            dc = (time.thread_time() - c0) * 1e3
            prev = r.points if r.has_points else None
            if rep:
                out.times["mask only"].append(dt)
                out.cpu["mask only"].append(dc)
        for name, make in trackers.items():
            tr = make()
            for f in frames:
                c0 = time.thread_time()
                t0 = time.perf_counter()
                r = tr.update(f)
                dt = (time.perf_counter() - t0) * 1e3
                dc = (time.thread_time() - c0) * 1e3
                if rep:
                    out.times[name].append(dt)
                    out.cpu[name].append(dc)
                if rep == 1:
                    out.pts[name].append(np.asarray(r.points))
                    st = out.statuses[name]
                    st[r.status.value] = st.get(r.status.value, 0) + 1
    return out


def _error_vs_truth(pts: list[np.ndarray], truth: list, n_points: int) -> float:
    """Median over frames of the mean distance (px) of a pipeline's points to the truth."""
    e = [
        float(np.mean(np.hypot(*(p - resample(t, n_points)).T)))
        for p, t in zip(pts, truth, strict=True)
        if np.isfinite(p).all()
    ]
    return float(np.median(e)) if e else float("nan")


def perf_frame(
    json_path: Path | None = None,
    n_frames: int = 150,
    repeats: int = 3,
    seed: int = 0,
    n_points: int = 32,
    verbose: bool = True,
) -> dict[str, Any]:
    """Time the whole-frame perception; print a table, optionally write JSON; return it."""
    t_all = time.perf_counter()
    frames, truth = render_sequence(n_frames, seed)
    hint = truth[0][0]
    seg_mask = HSVSegmenter()  # the mask-only reference: clean mask of the whole frame
    masks = [seg_mask(f) for f in frames]
    fast_cfg = PerceptionConfig()
    ref_cfg = PerceptionConfig(roi_margin_px=0.0)

    def ref_tracker() -> Any:
        tr = ref_cfg.make_tracker(n_points, hint)
        tr.segmenter = HSVSegmenter()  # with its own clean-up, as before
        return tr

    trackers = {
        "frame": lambda: fast_cfg.make_tracker(n_points, hint),
        "frame, whole image": ref_tracker,
    }
    restore, pin_note = one_core()
    try:
        passes = _time_pipelines(frames, masks, trackers, hint, n_points, repeats)
    finally:
        restore()
    times, cpu, pts, statuses = passes.times, passes.cpu, passes.pts, passes.statuses

    def err_truth(name: str) -> float:
        return _error_vs_truth(pts[name], truth, n_points)

    both = [
        float(np.mean(np.hypot(*(a - b).T)))
        for a, b in zip(pts["frame"], pts["frame, whole image"], strict=True)
        if np.isfinite(a).all() and np.isfinite(b).all()
    ]
    rows = []
    out: dict[str, Any] = {"per_pipeline": {}}
    for name, ts in times.items():
        med, p90 = _stats(ts)
        cmed = _stats(cpu[name])[0]
        row = {"pipeline": name, "median ms": med, "p90 ms": p90, "cpu median ms": cmed}
        row["error vs truth px"] = err_truth(name) if name in pts else float("nan")
        row["statuses"] = (
            ", ".join(f"{k} {v}" for k, v in sorted(statuses[name].items())) if name in pts else ""
        )
        rows.append(row)
        out["per_pipeline"][name] = {
            "median_ms": med,
            "p90_ms": p90,
            "cpu_median_ms": cmed,
            **(
                {"statuses": statuses[name], "error_vs_truth_px": err_truth(name)}
                if name in pts
                else {}
            ),
        }
    out.update(
        frame_median_ms=out["per_pipeline"]["frame"]["median_ms"],
        mask_only_median_ms=out["per_pipeline"]["mask only"]["median_ms"],
        whole_image_median_ms=out["per_pipeline"]["frame, whole image"]["median_ms"],
        frame_cpu_median_ms=out["per_pipeline"]["frame"]["cpu_median_ms"],
        roi_vs_whole_image_max_px=float(np.max(both)) if both else float("nan"),
        goal_frame_median_ms=GOAL_FRAME_MS,
        goal_met=out["per_pipeline"]["frame"]["median_ms"] <= GOAL_FRAME_MS,
        settings={
            "frames": n_frames,
            "repeats": repeats,
            "seed": seed,
            "n_points": n_points,
            "frame": list(frames[0].shape),
            "threads": "cv2 1, numba 1",
            "timing": "wall clock (perf_counter) per frame; cpu = thread CPU time, which "
            "excludes time the process waited for the core (machine load)",
            "cpu": pin_note,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "machine": platform.processor() or platform.machine(),
            "total_s": time.perf_counter() - t_all,
        },
    )
    publish(
        out,
        rows,
        title=f"perception of whole 640x480 RGB frames ({n_frames} rendered, arm moving), one core",
        notes=[
            f"goal <= {GOAL_FRAME_MS} ms median per frame: "
            f"{'met' if out['goal_met'] else 'NOT met'}; region-of-interest centrelines within "
            f"{out['roi_vs_whole_image_max_px']:.2f} px of the whole-image ones"
        ],
        json_path=json_path,
        say=print if verbose else None,
    )
    return out
