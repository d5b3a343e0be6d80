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

from shapeservo.perception import synth
from shapeservo.perception.metrics import evaluate
from shapeservo.perception.multi import extract_centrelines, pick_cable
from shapeservo.perf.output import publish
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


def make_cases(
    rng: np.random.Generator, counts: tuple[int, ...], per_count: int, n_touch: int
) -> list[tuple[int, synth.MultiCase]]:
    """``per_count`` masks of each number of cables in ``counts``, then ``n_touch`` of each
    where the last cable touches another side by side (keyed ``-n``, reported apart)."""
    cases = [(n, synth.make_multi(rng, n)) for n in counts for _ in range(per_count)]
    cases += [(-n, synth.make_multi(rng, n, touching=True)) for n in counts for _ in range(n_touch)]
    return cases


def _time(
    cases: list[tuple[int, synth.MultiCase]], keys: list[int], n_points: int, repeats: int
) -> tuple[list[Any], dict[int, list[float]], dict[int, list[float]]]:
    """One warm-up pass, then ``repeats`` timed passes of :func:`extract_centrelines`: the
    results of the first timed pass, wall and thread-CPU ms per mask by case key."""
    times: dict[int, list[float]] = {n: [] for n in keys}
    cpu: dict[int, list[float]] = {n: [] for n in keys}
    results = []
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
    return results, times, cpu


def _score(
    cases: list[tuple[int, synth.MultiCase]], results: list[Any], n: int, rng: np.random.Generator
) -> tuple[list[bool], list[float], list[bool], list[int]]:
    """For the masks keyed ``n``: per true cable whether it came out ordered (and its error
    when it did), per mask whether picking at a random true cable's first point (drawn from
    ``rng``) returned that cable ordered, and the number of cables found."""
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
    return ordered, errs, picks, found


def _table(per: dict[int, dict[str, Any]], out: dict[str, Any], n_masks: int) -> list[dict]:
    """The printed table: one row per number of cables (touching apart) and one for all."""
    rows: list[dict[str, Any]] = [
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
            "masks": n_masks,
            "median ms": out["median_ms"],
            "p90 ms": out["p90_ms"],
            "cpu median ms": out["cpu_median_ms"],
            "ordered %": 100 * out["ordered_fraction"],
            "error px": out["mean_error_px"],
            "picked right %": 100 * out["picked_right_fraction"],
        }
    )
    return rows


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
    n_touch = max(1, per_count // 5)
    cases = make_cases(rng, counts, per_count, n_touch)
    t_gen = time.perf_counter() - t_all
    keys = [*counts, *(-n for n in counts)]
    restore, pin_note = one_core()
    try:
        results, times, cpu = _time(cases, keys, n_points, repeats)
    finally:
        restore()
    per: dict[int, dict[str, Any]] = {}
    all_ordered, all_err, all_pick = [], [], []
    touch_ordered: list[bool] = []
    for n in keys:
        ordered, errs, picks, found = _score(cases, results, n, rng)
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
    met = ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in out["goals_met"].items())
    publish(
        out,
        _table(per, out, len(cases) - n_touch * len(counts)),
        title="perception: several cables per 640x480 mask, one core",
        notes=[
            f"goals (<= {GOALS['median_ms']} ms median, >= {100 * GOALS['ordered_fraction']:.0f} "
            f"% ordered, <= {GOALS['mean_error_px']} px): {met}; "
            f"total {out['settings']['total_s']:.0f} s"
        ],
        json_path=json_path,
        say=print if verbose else None,
    )
    return out
