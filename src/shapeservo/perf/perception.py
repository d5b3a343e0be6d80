"""``shapeservo perf perception``: speed and accuracy of the centreline extractor.

On generated 640 x 480 masks of one cable with a known centreline (widths 3-15 px; kinds
``smooth``, ``noisy`` (boundary noise, specks and holes), ``loop``, ``shallow`` and
``double`` crossings), in one process pinned to one core with OpenCV and numba on one
thread:

* time per frame of :func:`~shapeservo.perception.extract_centreline` (median and p90
  over all frames and repeats, after a warm-up pass; wall clock, and thread CPU time which
  is immune to other processes taking the core), side by side with a baseline:
  scikit-image ``skeletonize`` + ``skan.Skeleton`` + the geodesic path between the two
  farthest skeleton ends (the common "skeletonize and walk" approach);
* accuracy of both (see :mod:`shapeservo.perception.metrics`): fraction ordered correctly
  and mean point-to-curve error (px, over the ordered results), per kind.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from shapeservo.perception import synth
from shapeservo.perception.centreline import extract_centreline, resample
from shapeservo.perception.metrics import evaluate
from shapeservo.perf.output import publish

GOALS = {"median_ms": 2.0, "p90_ms": 4.0, "ordered_fraction": 0.995, "mean_error_px": 0.5}
MBEST = {"median_ms": 6.0, "p90_ms": 7.7, "ordered_fraction": 0.995, "mean_error_px": 1.05}

#: (kind, synth kind, count, perturbation) of the default run
CASES: tuple[tuple[str, str, int, dict[str, float]], ...] = (
    ("smooth", "smooth", 120, {}),
    ("noisy", "smooth", 40, {"noise": 0.15, "holes": 3}),
    ("loop", "loop", 60, {}),
    ("shallow", "shallow", 60, {}),
    ("double", "double", 40, {}),
)


def baseline_centreline(mask: np.ndarray, n_points: int = 32, start_hint=None) -> np.ndarray:
    """scikit-image skeletonize + skan graph + geodesic path between the farthest ends."""
    from scipy.sparse.csgraph import dijkstra
    from skan import Skeleton
    from skimage.morphology import skeletonize

    skel = skeletonize(mask)
    if skel.sum() < 2:
        return np.full((n_points, 2), np.nan)
    sk = Skeleton(skel)
    graph = sk.graph
    deg = np.asarray((graph > 0).sum(axis=1)).ravel()
    ends = np.nonzero(deg == 1)[0]
    if len(ends) < 2:
        ends = np.array([0])
    d0, _ = dijkstra(graph, indices=int(ends[0]), return_predecessors=True)
    a = int(ends[np.argmax(np.where(np.isfinite(d0[ends]), d0[ends], -1))])
    da, pred = dijkstra(graph, indices=a, return_predecessors=True)
    fin = np.where(np.isfinite(da[ends]), da[ends], -1)
    b = int(ends[np.argmax(fin)])
    path = [b]
    while path[-1] != a and pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    rc = sk.coordinates[np.array(path[::-1])]
    xy = rc[:, ::-1].astype(np.float64)
    if len(xy) < 2:
        return np.full((n_points, 2), np.nan)
    out = resample(xy, n_points)
    if start_hint is not None and np.hypot(*(out[-1] - start_hint)) < np.hypot(
        *(out[0] - start_hint)
    ):
        out = out[::-1]
    return out


def _single_core() -> tuple[Any, str]:
    prev = None
    note = "not pinned"
    if hasattr(os, "sched_getaffinity"):
        try:
            prev = os.sched_getaffinity(0)
            core = min(prev)
            os.sched_setaffinity(0, {core})
            note = f"pinned to core {core}"
        except OSError:
            prev = None
    return prev, note


def one_core() -> tuple[Callable[[], None], str]:
    """Run OpenCV and numba single-threaded on one pinned core (for timing).

    Returns a function that restores the previous settings, and a note on the pinning.
    """
    prev_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        import numba

        prev_numba = numba.get_num_threads()
        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover
        numba, prev_numba = None, None
    prev_aff, pin_note = _single_core()

    def restore() -> None:
        cv2.setNumThreads(prev_threads)
        if numba is not None and prev_numba is not None:
            numba.set_num_threads(prev_numba)
        if prev_aff is not None:
            os.sched_setaffinity(0, prev_aff)

    return restore, pin_note


def _stats(x: list[float]) -> tuple[float, float]:
    a = np.asarray(x)
    return float(np.median(a)), float(np.percentile(a, 90))


@dataclass
class _Timings:
    """Per case name: wall and thread-CPU milliseconds per mask, over all repeats."""

    wall: dict[str, list[float]] = field(default_factory=dict)
    cpu: dict[str, list[float]] = field(default_factory=dict)

    def add(self, name: str, wall_ms: float, cpu_ms: float | None = None) -> None:
        self.wall.setdefault(name, []).append(wall_ms)
        if cpu_ms is not None:
            self.cpu.setdefault(name, []).append(cpu_ms)


def make_cases(n_scale: float = 1.0, seed: int = 0) -> list[tuple[str, synth.SynthCase]]:
    """The generated masks of :data:`CASES` (``n_scale`` times each count), named by kind."""
    rng = np.random.default_rng(seed)
    cases: list[tuple[str, synth.SynthCase]] = []
    for name, kind, count, kw in CASES:
        for _ in range(max(1, round(count * n_scale))):
            cases.append((name, synth.make_case(rng, kind, **kw)))
    return cases


def _time_extractor(
    cases: list[tuple[str, synth.SynthCase]], n_points: int, repeats: int
) -> tuple[list[Any], _Timings]:
    """One warm-up pass (JIT, caches), then ``repeats`` timed passes of the extractor; the
    results of the first timed pass."""
    for _, c in cases:
        extract_centreline(c.mask, n_points, start_hint=c.centreline[0])
    results, t = [], _Timings()
    for rep in range(repeats):
        for name, c in cases:
            hint = c.centreline[0]
            c0 = time.thread_time()
            t0 = time.perf_counter()
            r = extract_centreline(c.mask, n_points, start_hint=hint)
            dt = (time.perf_counter() - t0) * 1e3
            t.add(name, dt, (time.thread_time() - c0) * 1e3)
            if rep == 0:
                results.append(r)
    return results, t


def _time_baseline(
    cases: list[tuple[str, synth.SynthCase]], n_points: int, repeats: int
) -> tuple[list[np.ndarray], _Timings]:
    """The same for :func:`baseline_centreline` (warmed up on three masks)."""
    for _, c in cases[:3]:
        baseline_centreline(c.mask, n_points, c.centreline[0])
    points, t = [], _Timings()
    for rep in range(repeats):
        for name, c in cases:
            t0 = time.perf_counter()
            p = baseline_centreline(c.mask, n_points, c.centreline[0])
            t.add(name, (time.perf_counter() - t0) * 1e3)
            if rep == 0:
                points.append(p)
    return points, t


def _summarise(
    sel: list[int],
    name: str,
    results: list[Any],
    acc: list[Any],
    t: _Timings,
    b_acc: list[Any] | None,
    bt: _Timings | None,
) -> dict[str, Any]:
    """The numbers of the masks ``sel`` (of case ``name``, or ``"all"``)."""
    keys = [name] if name != "all" else list(t.wall)
    med, p90 = _stats([x for k in keys for x in t.wall[k]])
    cmed, cp90 = _stats([x for k in keys for x in t.cpu[k]])
    ordered = [acc[i].ordered for i in sel]
    errs = [acc[i].mean_error_px for i in sel if acc[i].ordered]
    row: dict[str, Any] = {
        "n_masks": len(sel),
        "median_ms": med,
        "p90_ms": p90,
        "cpu_median_ms": cmed,
        "cpu_p90_ms": cp90,
        "ordered_fraction": float(np.mean(ordered)),
        "mean_error_px": float(np.mean(errs)) if errs else float("nan"),
        "statuses": {
            s: int(sum(results[i].status.value == s for i in sel))
            for s in sorted({results[i].status.value for i in sel})
        },
    }
    if b_acc is not None and bt is not None:
        bmed, bp90 = _stats(
            [x for k in ([name] if name != "all" else list(bt.wall)) for x in bt.wall[k]]
        )
        berr = [b_acc[i].mean_error_px for i in sel if b_acc[i].ordered]
        row.update(
            baseline_median_ms=bmed,
            baseline_p90_ms=bp90,
            baseline_ordered_fraction=float(np.mean([b_acc[i].ordered for i in sel])),
            baseline_mean_error_px=float(np.mean(berr)) if berr else float("nan"),
        )
    return row


def _table(per_case: dict[str, Any], overall: dict[str, Any], baseline: bool) -> list[dict]:
    """The printed table: one row per case and one for all masks."""
    rows = []
    for name, row in [*per_case.items(), ("all", overall)]:
        r = {
            "case": name,
            "masks": row["n_masks"],
            "median ms": row["median_ms"],
            "p90 ms": row["p90_ms"],
            "cpu p90 ms": row["cpu_p90_ms"],
            "ordered %": 100 * row["ordered_fraction"],
            "error px": row["mean_error_px"],
        }
        if baseline:
            r.update(
                {
                    "baseline median ms": row["baseline_median_ms"],
                    "baseline ordered %": 100 * row["baseline_ordered_fraction"],
                    "baseline error px": row["baseline_mean_error_px"],
                }
            )
        rows.append(r)
    return rows


def _result(
    per_case: dict[str, Any], overall: dict[str, Any], acc: list[Any], truth: list[Any]
) -> dict[str, Any]:
    """The numbers of the whole run: over all masks, crossing cases apart, the goals met."""
    crossing = [i for i, c in enumerate(truth) if c.n_crossings > 0]
    no_cross = [i for i, c in enumerate(truth) if c.n_crossings == 0]
    return {
        "median_ms": overall["median_ms"],
        "p90_ms": overall["p90_ms"],
        "cpu_median_ms": overall["cpu_median_ms"],
        "cpu_p90_ms": overall["cpu_p90_ms"],
        "baseline_median_ms": overall.get("baseline_median_ms", float("nan")),
        "baseline_p90_ms": overall.get("baseline_p90_ms", float("nan")),
        "ordered_fraction": overall["ordered_fraction"],
        "mean_error_px": overall["mean_error_px"],
        "baseline_ordered_fraction": overall.get("baseline_ordered_fraction", float("nan")),
        "baseline_mean_error_px": overall.get("baseline_mean_error_px", float("nan")),
        "ordered_fraction_crossing": float(np.mean([acc[i].ordered for i in crossing])),
        "ordered_fraction_no_crossing": float(np.mean([acc[i].ordered for i in no_cross])),
        "n_masks": len(truth),
        "per_case": per_case,
        "goals": GOALS,
        "mbest_reported": MBEST,
        "goals_met": {
            "median_ms": overall["median_ms"] <= GOALS["median_ms"],
            "p90_ms": overall["p90_ms"] <= GOALS["p90_ms"],
            "ordered_fraction": overall["ordered_fraction"] >= GOALS["ordered_fraction"],
            "mean_error_px": overall["mean_error_px"] <= GOALS["mean_error_px"],
        },
    }


def perf_perception(
    json_path: Path | None = None,
    n_scale: float = 1.0,
    repeats: int = 3,
    seed: int = 0,
    n_points: int = 32,
    baseline: bool = True,
    verbose: bool = True,
) -> dict[str, Any]:
    """Run the perception benchmark, print a table, optionally write JSON; return the numbers.

    Parameters
    ----------
    json_path : Path or None
        If given, the result dict is written there atomically.
    n_scale : float
        Multiplies the number of masks per kind (1.0: 320 masks, about 30 s in all).
    repeats : int
        Timed passes over all masks (after one warm-up pass).
    seed : int
        Seed of the generated masks.
    n_points : int
        Points per centreline.
    baseline : bool
        Also time and score the skeletonize + skan baseline.
    verbose : bool
        Print the table.

    Returns
    -------
    dict
        ``median_ms``, ``p90_ms``, ``baseline_median_ms``, ``ordered_fraction``,
        ``mean_error_px``, ``per_case`` (same numbers per kind), ``goals``, ``goals_met``...
    """
    t_all = time.perf_counter()
    if baseline:
        try:
            import skan  # noqa: F401  (the baseline needs it; it is a test extra)
        except ImportError:
            print("perception: skan is not installed; running without the baseline")
            baseline = False
    cases = make_cases(n_scale, seed)
    t_gen = time.perf_counter() - t_all

    restore, pin_note = one_core()
    try:
        results, t = _time_extractor(cases, n_points, repeats)
        b_points, bt = _time_baseline(cases, n_points, repeats) if baseline else ([], None)
    finally:
        restore()

    truth = [c for _, c in cases]
    acc = [evaluate(r.points, c.centreline, c.width) for r, c in zip(results, truth, strict=True)]
    b_acc = (
        [evaluate(p, c.centreline, c.width) for p, c in zip(b_points, truth, strict=True)]
        if baseline
        else None
    )
    per_case = {
        name: _summarise(
            [i for i, (n, _) in enumerate(cases) if n == name], name, results, acc, t, b_acc, bt
        )
        for name, *_ in CASES
    }
    overall = _summarise(list(range(len(cases))), "all", results, acc, t, b_acc, bt)
    out = _result(per_case, overall, acc, truth)
    out["settings"] = {
        "frame": [640, 480],
        "widths_px": [3, 15],
        "repeats": repeats,
        "seed": seed,
        "n_points": n_points,
        "threads": "cv2 1, numba 1",
        "timing": "wall clock (perf_counter) per frame; cpu_* = thread CPU time per frame, "
        "which excludes time the process waited for the core (machine load)",
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "cpu": pin_note,
        "machine": platform.processor() or platform.machine(),
        "error_metric": "mean point-to-curve distance of the output points (ordered results)",
        "ordered_metric": "each point within max(2, w/2) px of the true curve near its arc",
        "generation_s": t_gen,
        "total_s": time.perf_counter() - t_all,
    }
    met = ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in out["goals_met"].items())
    publish(
        out,
        _table(per_case, overall, baseline),
        title="perception: ordered centreline of one cable, 640x480 masks, one core",
        notes=[
            f"goals (<= {GOALS['median_ms']} ms median, <= {GOALS['p90_ms']} ms p90, "
            f">= {100 * GOALS['ordered_fraction']:.1f} % ordered, "
            f"<= {GOALS['mean_error_px']} px): {met}",
            f"crossing cases ordered {100 * out['ordered_fraction_crossing']:.1f} %, "
            f"others {100 * out['ordered_fraction_no_crossing']:.1f} %; "
            f"total {out['settings']['total_s']:.0f} s",
        ],
        json_path=json_path,
        say=print if verbose else None,
    )
    return out
