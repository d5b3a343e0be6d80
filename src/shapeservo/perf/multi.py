"""``shapeservo perf perception --multi``: several cables per mask.

Generated 640 x 480 masks of 2 to 6 smooth cables of one width (4-12 px) crossing each
other at 30 degrees or more (:func:`~shapeservo.perception.synth.make_multi`), in one
process pinned to one core with OpenCV and numba on one thread:

* time per mask of :func:`~shapeservo.perception.extract_centrelines` (median and p90 over
  all masks and repeats, after a warm-up pass);
* per true cable: ordered right (:func:`~shapeservo.perception.metrics.evaluate`, with the
  output cable and orientation that fit it best) and the mean error over the ordered ones;
* picking: for each mask, a hint at one true cable's first point; whether
  :func:`~shapeservo.perception.pick_cable` returns that cable ordered from that end;
* apart, masks where one cable touches another side by side (``touching=True``).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.io import format_table, write_json
from shapeservo.perception import synth
from shapeservo.perception.metrics import evaluate
from shapeservo.perception.multi import extract_centrelines, pick_cable
from shapeservo.perf.perception import _stats, one_core

GOALS = {"median_ms": 6.0, "ordered_fraction": 0.98, "mean_error_px": 1.0}
MBEST = {"ordered_fraction": 0.977, "ms_4_10_cables": 12.0}


def _best(cables, truth: np.ndarray, width: float):
    best = None
    for c in cables:
        for p in (c.points, c.points[::-1]):
            a = evaluate(p, truth, width)
            if best is None or (a.ordered, -a.mean_error_px) > (best.ordered, -best.mean_error_px):
                best = a
    return best


def perf_multi(
    json_path: Path | None = None,
    per_count: int = 30,
    counts: tuple[int, ...] = (2, 3, 4, 5, 6),
    repeats: int = 3,
    seed: int = 0,
    n_points: int = 32,
    verbose: bool = True,
) -> dict[str, Any]:
    """Run the multi-cable benchmark; print a table, optionally write JSON; return it."""
    t_all = time.perf_counter()
    rng = np.random.default_rng(seed)
    cases = [(n, synth.make_multi(rng, n)) for n in counts for _ in range(per_count)]
    # touching pairs: the last cable touches another side by side (reported apart)
    n_touch = max(1, per_count // 5)
    cases += [(-n, synth.make_multi(rng, n, touching=True)) for n in counts for _ in range(n_touch)]
    t_gen = time.perf_counter() - t_all
    restore, pin_note = one_core()
    keys = [*counts, *(-n for n in counts)]
    times: dict[int, list[float]] = {n: [] for n in keys}
    cpu: dict[int, list[float]] = {n: [] for n in keys}
    results = []
    try:
        for _, c in cases:  # warm-up
            extract_centrelines(c.mask, n_points)
        for rep in range(repeats):
            for n, c in cases:
                c0 = time.thread_time()
                t0 = time.perf_counter()
                r = extract_centrelines(c.mask, n_points)
                times[n].append((time.perf_counter() - t0) * 1e3)
                cpu[n].append((time.thread_time() - c0) * 1e3)
                if rep == 0:
                    results.append(r)
    finally:
        restore()
    per: dict[int, dict[str, Any]] = {}
    all_ordered, all_err, all_pick = [], [], []
    touch_ordered: list[bool] = []
    for n in keys:
        ordered, errs, picks, found = [], [], [], []
        for (m, c), r in zip(cases, results, strict=True):
            if m != n:
                continue
            found.append(len(r.cables))
            for truth in c.centrelines:
                a = _best(r.cables, truth, c.width)
                ok = a is not None and a.ordered
                ordered.append(ok)
                if ok:
                    errs.append(a.mean_error_px)
            k = int(rng.integers(len(c.centrelines)))
            truth = c.centrelines[k]
            p = pick_cable(r, start_hint=truth[0])
            picks.append(p is not None and evaluate(p.points, truth, c.width).ordered)
        med, p90 = _stats(times[n])
        per[n] = {
            "n_masks": per_count if n > 0 else n_touch,
            "median_ms": med,
            "p90_ms": p90,
            "cpu_median_ms": _stats(cpu[n])[0],
            "ordered_fraction": float(np.mean(ordered)),
            "mean_error_px": float(np.mean(errs)) if errs else float("nan"),
            "picked_right_fraction": float(np.mean(picks)),
            "cables_found_mean": float(np.mean(found)),
        }
        if n < 0:
            touch_ordered += ordered
            continue
        all_ordered += ordered
        all_err += errs
        all_pick += picks
    med, p90 = _stats([t for n in counts for t in times[n]])
    cmed, cp90 = _stats([t for n in counts for t in cpu[n]])
    out: dict[str, Any] = {
        "median_ms": med,
        "p90_ms": p90,
        "cpu_median_ms": cmed,
        "cpu_p90_ms": cp90,
        "ordered_fraction": float(np.mean(all_ordered)),
        "mean_error_px": float(np.mean(all_err)) if all_err else float("nan"),
        "picked_right_fraction": float(np.mean(all_pick)),
        "touching_ordered_fraction": float(np.mean(touch_ordered)),
        "n_masks": len(cases),
        "n_cables": len(all_ordered),
        "per_count": {(str(n) if n > 0 else f"{-n} touching"): v for n, v in per.items()},
        "goals": GOALS,
        "mbest_reported": MBEST,
        "settings": {
            "frame": [640, 480],
            "widths_px": [4, 12],
            "min_crossing_deg": 30,
            "repeats": repeats,
            "seed": seed,
            "n_points": n_points,
            "threads": "cv2 1, numba 1",
            "timing": "wall clock (perf_counter) per mask; cpu_* = thread CPU time, which "
            "excludes time the process waited for the core (machine load)",
            "cpu": pin_note,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "machine": platform.processor() or platform.machine(),
            "generation_s": t_gen,
            "total_s": time.perf_counter() - t_all,
        },
    }
    out["goals_met"] = {
        "median_ms": med <= GOALS["median_ms"],
        "ordered_fraction": out["ordered_fraction"] >= GOALS["ordered_fraction"],
        "mean_error_px": out["mean_error_px"] <= GOALS["mean_error_px"],
    }
    if verbose:
        rows = [
            {
                "cables": n if n > 0 else f"{-n}, touching",
                "masks": v["n_masks"],
                "median ms": v["median_ms"],
                "p90 ms": v["p90_ms"],
                "cpu median ms": v["cpu_median_ms"],
                "ordered %": 100 * v["ordered_fraction"],
                "error px": v["mean_error_px"],
                "picked right %": 100 * v["picked_right_fraction"],
            }
            for n, v in per.items()
        ]
        rows.append(
            {
                "cables": "all (no touching)",
                "masks": len(cases) - n_touch * len(counts),
                "median ms": med,
                "p90 ms": p90,
                "cpu median ms": cmed,
                "ordered %": 100 * out["ordered_fraction"],
                "error px": out["mean_error_px"],
                "picked right %": 100 * out["picked_right_fraction"],
            }
        )
        print("perception: several cables per 640x480 mask, one core")
        print(format_table(rows, floatfmt=".3g"))
        met = ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in out["goals_met"].items())
        print(
            f"goals (<= {GOALS['median_ms']} ms median, >= {100 * GOALS['ordered_fraction']:.0f} "
            f"% ordered, <= {GOALS['mean_error_px']} px): {met}; "
            f"total {out['settings']['total_s']:.0f} s"
        )
    if json_path is not None:
        write_json(json_path, out)
        if verbose:
            print(f"wrote {json_path}")
    return out
