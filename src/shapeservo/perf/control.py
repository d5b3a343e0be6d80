"""``shapeservo perf control``: time of one controller + estimator step (p = 6, q = 6)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.control import make_controller
from shapeservo.perf.output import publish
from shapeservo.plants import NonlinearPlant

__all__ = ["perf_control", "time_controller"]

_U_MAX = (0.5, 0.5, 0.6, 0.8, 0.8, 1.0)
_U_MIN = (-0.4, -0.6, -0.5, -0.7, -0.9, -0.8)


def time_controller(
    controller: str = "smc", estimator: str = "paper", n_steps: int = 20000, seed: int = 0
) -> dict[str, float]:
    """Time ``n_steps`` closed-loop steps on the nonlinear plant; return median/p99 in us.

    Only the controller's :meth:`step` (estimator update + control law + saturation) is timed,
    not the plant.
    """
    dt = 1.0 / 30.0
    plant = NonlinearPlant(6, 6, dt=dt, seed=seed)
    # the controller as shipped (the factory's law: box allocation, innovation gate, ...)
    ctl = make_controller(
        controller,
        n_features=6,
        n_joints=6,
        dt=dt,
        u_min=_U_MIN,
        u_max=_U_MAX,
        estimator=estimator,
    )
    rng = np.random.default_rng(seed)
    times = np.empty(n_steps)
    clock = time.perf_counter_ns
    episode = 300
    for k in range(n_steps):
        if k % episode == 0:
            s = plant.reset(rng.uniform(-0.5, 0.5, size=6))
            target = plant.features(rng.uniform(-0.5, 0.5, size=6))
            ctl.reset(s, target, plant.jacobian() * 0.8)
        t0 = clock()
        out = ctl.step(s)
        times[k] = clock() - t0
        s = plant.step(out.u)
    times_us = times[200:] / 1000.0  # drop warm-up
    return {
        "median_us": float(np.median(times_us)),
        "p99_us": float(np.percentile(times_us, 99)),
        "mean_us": float(np.mean(times_us)),
    }


def perf_control(json_path: Path | None = None, n_steps: int = 20000) -> dict[str, Any]:
    """Print a table of step times; write the default (SMC + paper law) numbers to JSON."""
    rows = []
    for controller, estimator in [
        ("smc", "paper"),
        ("smc", "broyden"),
        ("smc", "rls"),
        ("smc", "kalman"),
        ("classic", "broyden"),
    ]:
        r = time_controller(controller, estimator, n_steps)
        rows.append({"controller": controller, "estimator": estimator, **r})
    head = rows[0]
    result: dict[str, Any] = {
        "controller": "smc",
        "estimator": "paper",
        "median_us": head["median_us"],
        "p99_us": head["p99_us"],
        "goal_median_us": 30.0,
        "rows": rows,
    }
    publish(
        result,
        rows,
        title=f"one controller + estimator step, p = 6, q = 6, {n_steps} steps, one core",
        notes=[f"goal: median <= 30 us -> {'met' if head['median_us'] <= 30.0 else 'NOT met'}"],
        json_path=json_path,
        floatfmt=".2f",
    )
    return result
