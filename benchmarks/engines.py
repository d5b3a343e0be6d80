"""The same controllers on two physics engines: the MuJoCo cable and the PyElastica rod.

Runs ``shapeservo bench`` (:func:`shapeservo.experiments.bench.run_bench`) once per engine
(``--world mujoco`` and ``--world elastica``) with the same controllers, their default
estimators, features, perception and time budget on ``--targets`` seeded reachable targets
drawn in each world, then times each engine alone (seeded random joint motion at the
velocity limits, no rendering). Prints a table and writes it to ``OUT/engines.md``
(atomically); the benchmarks themselves are in ``OUT/<engine>/`` (resumable).

    python benchmarks/engines.py --targets 10 --out results/engines
    python benchmarks/engines.py --targets 3 --controllers smc --duration 10   # a quick look

Needs the extra: ``pip install "shapeservo[elastica]"``.

Columns: ``success`` (within ``converge_px`` held ``hold_s``, ground truth), ``t_conv_s``
(median time to converge of the successful episodes), ``final_px`` (median final RMS image
error, ground truth), ``wall_s`` (median wall time of an episode: world, target
measurement, exploration when not cached, servoing), ``physics_rtf`` (median over episodes
of ``dt`` / the median physics time of a step: simulated seconds per wall second of the
engine inside the loop) and, per engine, ``engine_rtf`` (the engine alone, random motion).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.experiments.bench import BenchConfig, run_bench
from shapeservo.experiments.config import RunConfig
from shapeservo.io import atomic_write_text, format_table
from shapeservo.sim.motion import RandomMotion
from shapeservo.worlds import load_factory

ENGINES = ("mujoco", "elastica")


def engine_rtf(engine: str, seconds: float, seed: int = 0) -> float:
    """Simulated seconds per wall second of ``engine``'s default world under random motion."""
    run = RunConfig().with_overrides(world_factory=engine)
    world = run.factory(run.world, run.world_params)
    try:
        lo, hi = world.velocity_limits()
        motion = RandomMotion(lo, hi, *world.position_limits(), seed=seed)
        for _ in range(5):  # compile / warm caches
            world.step(motion(world.time, world.q))
        n = max(1, round(seconds / world.config.dt))
        t0 = time.perf_counter()
        for _ in range(n):
            world.step(motion(world.time, world.q))
        return n * world.config.dt / (time.perf_counter() - t0)
    finally:
        world.close()


def _median(values: list[float]) -> float:
    a = np.array([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    return float(np.median(a)) if a.size else float("nan")


def engine_rows(engine: str, records: list[dict[str, Any]], controllers: list[str]) -> list[dict]:
    """One table row per controller from ``engine``'s benchmark records."""
    rows = []
    for c in controllers:
        recs = [r for r in records if r["controller"] == c]
        ran = [r for r in recs if r.get("error") is None]
        ok = [r for r in ran if r.get("success")]
        rtf = []
        for r in ran:
            ms = (r.get("ms_per_step_median") or {}).get("physics")
            dt = r["sim_time_s"] / r["steps"] if r.get("steps") else None
            if ms and dt:
                rtf.append(1e3 * dt / ms)
        rows.append(
            {
                "engine": engine,
                "controller": c,
                "n": len(recs),
                "errors": len(recs) - len(ran),
                "success": f"{len(ok)}/{len(recs)}",
                "t_conv_s": _median([r["time_to_converge_s"] for r in ok]),
                "final_px": _median([r["final_rms_px"] for r in ran]),
                "wall_s": _median([r["wall_s"] for r in ran]),
                "physics_rtf": _median(rtf),
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--controllers", default="smc,classic,mpc")
    ap.add_argument("--duration", type=float, default=20.0, help="time budget per episode, s")
    ap.add_argument("--perfect-perception", action="store_true")
    ap.add_argument("--engines", default=",".join(ENGINES))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--speed-seconds", type=float, default=10.0, help="engine_rtf run, s")
    ap.add_argument("--out", default="results/engines")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    for e in engines:
        load_factory(e)  # a missing extra fails here, before any work
    rows: list[dict[str, Any]] = []
    speed: list[dict[str, Any]] = []
    for engine in engines:
        run = RunConfig().with_overrides(
            world_factory=engine,
            loop_duration=args.duration,
            loop_frame_every=0,
            loop_perfect_perception=True if args.perfect_perception else None,
        )
        cfg = BenchConfig(
            n_targets=args.targets,
            controllers=tuple(controllers),
            run=run,
            episode_logs="none",
            timing_steps=0,
        )
        res = run_bench(cfg, out / engine, workers=args.workers, verbose=True)
        rows += engine_rows(engine, res.records, controllers)
        speed.append(
            {
                "engine": engine,
                "engine_rtf": engine_rtf(engine, args.speed_seconds),
                "bench_wall_s": res.wall_s,
            }
        )
    perception = "perfect" if args.perfect_perception else "image"
    text = "\n".join(
        [
            "# Two engines, the same controllers",
            "",
            f"{args.targets} targets per engine, {args.duration:g} s budget, {perception} "
            f"perception, controllers {', '.join(controllers)} (their default estimators).",
            "",
            format_table(rows, floatfmt=".3g"),
            "",
            format_table(speed, floatfmt=".3g"),
            "",
        ]
    )
    atomic_write_text(out / "engines.md", text)
    print(text)


if __name__ == "__main__":
    main()
