"""``shapeservo perf world``: how fast the default scene simulates, with and without a camera.

The realtime factor is simulated seconds per wall-clock second, measured on one process
(MuJoCo is single-threaded here; EGL rendering may be software rendering on CPU-only hosts).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path
from typing import Any

import mujoco

from shapeservo._validate import check_positive
from shapeservo.perf.output import publish
from shapeservo.sim.config import WorldConfig
from shapeservo.sim.motion import RandomMotion
from shapeservo.sim.world import CableWorld

#: The goal of the issue: at least this realtime factor with one 640x480 camera at 30 Hz.
GOAL_REALTIME_FACTOR = 3.0


def _run(world: CableWorld, seconds: float, render: bool, seed: int) -> dict[str, float]:
    cfg = world.config
    lo, hi = world.velocity_limits()
    q_lo, q_hi = world.position_limits()
    motion = RandomMotion(lo, hi, q_lo, q_hi, seed=seed)
    world.reset()
    n = max(1, round(seconds / cfg.dt))
    t_render = 0.0
    t0 = time.perf_counter()
    for _ in range(n):
        world.step(motion(world.time, world.q))
        if render:
            t1 = time.perf_counter()
            world.render(0)
            t_render += time.perf_counter() - t1
    wall = time.perf_counter() - t0
    sim = n * cfg.dt
    return {
        "sim_s": sim,
        "wall_s": wall,
        "realtime_factor": sim / wall,
        "step_ms": 1e3 * (wall - t_render) / n,
        "render_ms": 1e3 * t_render / n if render else 0.0,
    }


def perf_world(
    json_path: Path | None = None,
    seconds: float = 10.0,
    config: WorldConfig | None = None,
    seed: int = 0,
    quiet: bool = False,
) -> dict[str, Any]:
    """Measure the realtime factor of the world with and without rendering.

    Runs ``seconds`` of seeded random in-limit motion at the control period ``config.dt``
    (1/30 s by default) twice: physics only, then rendering camera 0 (640x480 by default)
    once per control period. Prints a table and optionally writes JSON atomically.

    Parameters
    ----------
    json_path : Path, optional
        Where to write the numbers as JSON.
    seconds : float
        Simulated seconds per measurement.
    config : WorldConfig, optional
        The scene (default scene when omitted).
    seed : int
        Seed of the random motion.
    quiet : bool
        Do not print the table.

    Returns
    -------
    dict
        ``realtime_factor_with_camera``, ``realtime_factor_physics_only`` (simulated s per
        wall s) and details (per-step and per-frame times, scene size, versions).
    """
    secs = check_positive(seconds, "seconds")
    cfg = WorldConfig() if config is None else config
    t0 = time.perf_counter()
    with CableWorld(cfg) as world:
        t_build = time.perf_counter() - t0
        world.render(0)  # warm-up: creates the renderer
        phys = _run(world, secs, render=False, seed=seed)
        cam = _run(world, secs, render=True, seed=seed)
        t1 = time.perf_counter()
        world.reset()
        t_reset = time.perf_counter() - t1
    c0 = cfg.cameras[0]
    result: dict[str, Any] = {
        "realtime_factor_with_camera": cam["realtime_factor"],
        "realtime_factor_physics_only": phys["realtime_factor"],
        "goal_realtime_factor_with_camera": GOAL_REALTIME_FACTOR,
        "meets_goal": bool(cam["realtime_factor"] >= GOAL_REALTIME_FACTOR),
        "sim_seconds": phys["sim_s"],
        "step_ms_per_control_period": phys["step_ms"],
        "render_ms_per_frame": cam["render_ms"],
        "camera": {"name": c0.name, "width": c0.width, "height": c0.height},
        "camera_rate_hz": 1.0 / cfg.dt,
        "control_period_s": cfg.dt,
        "physics_timestep_s": cfg.dt / cfg.n_substeps,
        "substeps_per_control_period": cfg.n_substeps,
        "cable_segments": cfg.cable.n_segments,
        "build_and_settle_s": t_build,
        "cached_reset_s": t_reset,
        "mujoco_version": mujoco.__version__,
        "mujoco_gl": os.environ.get("MUJOCO_GL", ""),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }
    rows = [
        {
            "mode": "physics only",
            "sim s": phys["sim_s"],
            "wall s": phys["wall_s"],
            "x realtime": phys["realtime_factor"],
            "step ms": phys["step_ms"],
            "render ms": "-",
        },
        {
            "mode": f"+ {c0.width}x{c0.height} camera @ {1.0 / cfg.dt:.0f} Hz",
            "sim s": cam["sim_s"],
            "wall s": cam["wall_s"],
            "x realtime": cam["realtime_factor"],
            "step ms": cam["step_ms"],
            "render ms": cam["render_ms"],
        },
    ]
    verdict = "meets" if result["meets_goal"] else "MISSES"
    publish(
        result,
        rows,
        notes=[
            f"goal >= {GOAL_REALTIME_FACTOR:g}x realtime with the camera: {verdict} "
            f"({cam['realtime_factor']:.2f}x)"
        ],
        json_path=json_path,
        say=None if quiet else print,
        floatfmt=".4g",
    )
    return result
