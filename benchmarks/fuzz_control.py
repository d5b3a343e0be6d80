"""Long fuzz run of the controllers and estimators (a benchmark, not a test).

Drives every named controller for N steps with random, often hostile inputs (random
magnitudes over 30 decades, NaN, inf, wrong shapes, non-numeric values, random Jacobians)
and counts: exceptions that escaped ``step`` (must be 0), commands outside the limits (must be
0), non-finite commands (must be 0), and faults reported. Prints a table and writes JSON.

    python benchmarks/fuzz_control.py --steps 100000 --json fuzz.json
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

from shapeservo.control import CONTROLLERS, make_controller
from shapeservo.io import format_table, write_json

U_MIN = np.array([-0.2, -0.3, -0.1, -0.5, -0.4, -0.25])
U_MAX = np.array([0.3, 0.2, 0.15, 0.4, 0.6, 0.35])


def hostile(rng: np.random.Generator, n: int) -> object:
    """A random input: mostly plausible vectors, sometimes garbage."""
    r = rng.random()
    if r < 0.6:
        return rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6)
    if r < 0.75:
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-300, 300)
        x[rng.integers(0, n)] = rng.choice([np.nan, np.inf, -np.inf])
        return x
    if r < 0.85:
        return rng.normal(size=int(rng.integers(0, 12)))
    if r < 0.9:
        return None
    if r < 0.95:
        return "garbage"
    return np.full(n, 10.0 ** rng.uniform(200, 308)) * rng.choice([-1, 1])


def fuzz(name: str, steps: int, seed: int) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctl = make_controller(
            name, n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(U_MIN), u_max=tuple(U_MAX)
        )
    counts = {"escaped": 0, "outside_limits": 0, "non_finite": 0, "faults": 0, "resets": 0}
    t0 = time.perf_counter()
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k in range(steps):
            if k % 500 == 0:
                J0 = rng.normal(size=(6, 6)) * 10.0 ** rng.uniform(-3, 3)
                ctl.reset(rng.normal(size=6), rng.normal(size=6), J0)
                counts["resets"] += 1
            try:
                out = ctl.step(hostile(rng, 6), u_applied=hostile(rng, 6))  # type: ignore[arg-type]
            except Exception:
                counts["escaped"] += 1
                continue
            if not np.all(np.isfinite(out.u)):
                counts["non_finite"] += 1
            elif np.any(out.u < U_MIN) or np.any(out.u > U_MAX):
                counts["outside_limits"] += 1
            counts["faults"] += int(out.fault)
    return {"controller": name, "steps": steps, **counts, "wall_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="steps per controller")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    rows = [fuzz(name, a.steps, a.seed) for name in sorted(CONTROLLERS)]
    print(format_table(rows, floatfmt=".1f"))
    bad = sum(int(r["escaped"]) + int(r["outside_limits"]) + int(r["non_finite"]) for r in rows)
    print(
        "PASS: no exception escaped, no command outside the limits, no NaN" if bad == 0 else "FAIL"
    )
    if a.json:
        write_json(a.json, {"rows": rows, "ok": bad == 0})


if __name__ == "__main__":
    main()
