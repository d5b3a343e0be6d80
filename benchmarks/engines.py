"""The same controllers on two physics engines: the MuJoCo cable and the PyElastica rod.

Runs ``shapeservo bench`` (:func:`shapeservo.bench.driver.run_bench`) once per engine
(``--world mujoco`` and ``--world elastica``) with the same controllers, their default
estimators, features, perception and time budget on ``--targets`` seeded reachable targets
drawn in each world, then times each engine alone (seeded random joint motion at the
velocity limits, no rendering). Diagnostics follow (``--no-diagnostics`` skips them):
the rod's speed and settled-shape error for a few ``RodConfig`` settings against the stiff
rod, how far the two engines' settled home shapes are apart, and image perception on each
engine's home frame. Prints the tables and writes them to ``--table`` (default
``results/engines.md``, atomically); the benchmarks themselves are in ``OUT/<engine>/``
(resumable: a second call reuses their episodes).

    python benchmarks/engines.py --targets 10 --out results/engines   # -> results/engines.md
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

from shapeservo.bench.driver import BenchConfig, run_bench
from shapeservo.errors import SimulationError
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


#: Rod settings compared with the stiff reference (the first) by :func:`rod_settings`.
ROD_SETTINGS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("24 el, stretch 1, 1e-4 s (stiff)", dict(stretch_scale=1.0, time_step=1e-4)),
    ("24 el, stretch 0.05, 1e-3 s (default)", {}),
    ("24 el, stretch 0.1, 1e-3 s", dict(stretch_scale=0.1)),
    ("16 el, stretch 0.05, 1.4e-3 s", dict(n_elements=16, time_step=1.4e-3)),
    ("48 el, stretch 0.05, 5e-4 s", dict(n_elements=48, time_step=5e-4)),
)


def rod_settings(seconds: float) -> list[dict[str, Any]]:
    """Speed and settled-shape error (vs the stiff rod) of :data:`ROD_SETTINGS`."""
    from shapeservo.sim.elastica_world import ElasticaWorld, RodConfig

    rows, ref = [], None
    for label, kw in ROD_SETTINGS:
        try:
            w = ElasticaWorld(rod=RodConfig(**kw))
        except SimulationError as exc:
            rows.append({"rod": label, "rtf": "unstable", "home_vs_stiff_mm": str(exc)[:40]})
            continue
        with w:
            home = w.centreline_3d()
            length = float(np.sum(np.linalg.norm(np.diff(w.cable_vertices(), axis=0), axis=1)))
            lo, hi = w.velocity_limits()
            motion = RandomMotion(lo, hi, *w.position_limits(), seed=0)
            n = max(1, round(seconds / w.config.dt))
            t0 = time.perf_counter()
            for _ in range(n):
                w.step(motion(w.time, w.q))
            rtf = n * w.config.dt / (time.perf_counter() - t0)
        ref = home if ref is None else ref
        rows.append(
            {
                "rod": label,
                "rtf": rtf,
                "home_vs_stiff_mm": 1e3 * float(np.linalg.norm(home - ref, axis=1).max()),
                "length_change_pct": 100.0 * (length / w.config.cable.length - 1.0),
            }
        )
    for r in rows:  # the same columns in every row (format_table takes the first row's)
        r.setdefault("length_change_pct", "")
    return rows


def home_shapes() -> list[dict[str, Any]]:
    """The two engines' settled home shapes, and the same with the rod's far clamp turned to
    where MuJoCo's post weld lets the cable's last segment go (a diagnostic: it reaches into
    the rod's private drive)."""
    from shapeservo.sim import CableWorld
    from shapeservo.sim.elastica_world import ElasticaWorld

    def row(label: str, a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
        d = np.linalg.norm(a - b, axis=1)
        return {"home shapes": label, "rms_px": float(np.sqrt(np.mean(d**2))), "max_px": d.max()}

    with CableWorld() as m, ElasticaWorld() as e:
        ref = m.centreline_px()
        rows = [row("as configured (both ends clamped)", e.centreline_px(), ref)]
        V, V0 = m.cable_vertices(), m.scene.vertices
        t, t0 = V[-1] - V[-2], V0[-1] - V0[-2]
        t, t0 = t / np.linalg.norm(t), t0 / np.linalg.norm(t0)
        turn = float(np.degrees(np.arccos(np.clip(t @ t0, -1.0, 1.0))))
        drive = e._sys.drive
        seg = e.config.cable.length / e.n_elements
        drive.far_x = np.stack([V[-1] - seg * t, V[-1]]).T
        Q = drive.far_Q.copy()
        Q[2] = t
        Q[1] = np.cross(t, Q[0])
        drive.far_Q = Q
        e._sys.set_state(e._initial_state)
        e.settle(e.config.settle_time + 1.0)
        label = f"rod far clamp turned {turn:.1f} deg as MuJoCo's weld lets it"
        rows.append(row(label, e.centreline_px(), ref))
    return rows


def perception_check(engines: list[str]) -> list[dict[str, Any]]:
    """Image perception on each engine's home frame against its projected ground truth."""
    from shapeservo.loop import ImagePerception
    from shapeservo.polyline import resample

    rows = []
    for engine in engines:
        run = RunConfig().with_overrides(world_factory=engine)
        world = run.factory(run.world, run.world_params)
        try:
            truth = resample(world.centreline_px(), 32)
            m = ImagePerception(32, start_hint=truth[0])(world.render(), world)
            d = np.linalg.norm(np.asarray(m.centreline) - truth, axis=1)
            t0 = time.perf_counter()
            for _ in range(10):
                world.render()
            ms = 100.0 * (time.perf_counter() - t0)
        finally:
            world.close()
        rows.append(
            {
                "perception on the home frame": engine,
                "status": m.status,
                "rms_px": float(np.sqrt(np.mean(d**2))),
                "max_px": float(d.max()),
                "render_ms": ms,
            }
        )
    return rows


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
    ap.add_argument("--no-diagnostics", action="store_true", help="skip the rod/home tables")
    ap.add_argument("--out", default="results/engines", help="folder of the benchmarks")
    ap.add_argument("--table", default="results/engines.md", help="where the tables go")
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
    extra: list[str] = []
    if not args.no_diagnostics and "elastica" in engines:
        extra = [
            format_table(rod_settings(args.speed_seconds), floatfmt=".3g"),
            "",
            format_table(home_shapes(), floatfmt=".3g"),
            "",
            format_table(perception_check(engines), floatfmt=".3g"),
            "",
        ]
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
            *extra,
        ]
    )
    Path(args.table).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.table, text)
    print(text)


if __name__ == "__main__":
    main()
