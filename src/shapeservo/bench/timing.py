"""The side-by-side SMC / MPC step-time micro-benchmark of ``shapeservo bench``: the
controllers' steps on one synthetic plant, interleaved, so they share the machine's load."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import shapeservo.sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)
from shapeservo.bench.config import BenchConfig
from shapeservo.bench.worker import controller_run_config

__all__ = ["time_step_micro"]


def time_step_micro(
    config: BenchConfig, n_steps: int = 2000, controllers: Sequence[str] = ("smc", "mpc")
) -> dict[str, Any]:
    """Per-step time of ``controllers`` on a linear plant (p = q = 6), the bench's limits.

    Each controller (with the bench's parameters and estimator) servoes a
    :class:`~shapeservo.plants.LinearPlant` with a fixed well-conditioned ``J`` from random
    starts (a new one every 300 steps, large enough to saturate); only ``step()`` is timed.
    The controllers alternate in blocks of 100 steps so that both see the same machine load.

    Returns
    -------
    dict
        Per controller ``median_us`` and ``p99_us``, and ``mpc_over_smc`` (ratio of medians)
        when both are timed.
    """
    import numpy as np

    from shapeservo.episode import parts
    from shapeservo.plants import LinearPlant

    r = config.run
    lo, hi = (np.array(r.world.u_min), np.array(r.world.u_max))
    dt = r.world.dt
    rng = np.random.default_rng(0)
    Uq, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    Vq, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    J = Uq @ np.diag(np.linspace(200.0, 50.0, 6)) @ Vq.T
    times: dict[str, list[float]] = {c: [] for c in controllers}
    ctls = {}
    plants = {}
    for c in controllers:
        ctls[c] = parts.controller(controller_run_config(config, c), 6, lo, hi, dt)
    starts = [rng.normal(size=6) * 20.0 for _ in range(n_steps // 300 + 2)]
    state: dict[str, Any] = {c: None for c in controllers}
    clock = time.perf_counter_ns
    block = 100
    for b0 in range(0, n_steps, block):
        for c in controllers:
            ctl = ctls[c]
            for k in range(b0, min(b0 + block, n_steps)):
                if k % 300 == 0:
                    plants[c] = LinearPlant(J, starts[k // 300], dt)
                    state[c] = plants[c].reset()
                    ctl.reset(state[c], np.zeros(6), J * 0.8)
                t0 = clock()
                out = ctl.step(state[c])
                times[c].append((clock() - t0) / 1000.0)
                state[c] = plants[c].step(out.u)
    res: dict[str, Any] = {
        "what": "controller.step() on a LinearPlant, p = q = 6, bench limits, parameters and "
        "estimators",
        "n_steps": int(n_steps),
    }
    for c in controllers:
        t = np.asarray(times[c][50:])
        res[c] = {"median_us": float(np.median(t)), "p99_us": float(np.quantile(t, 0.99))}
    if "smc" in res and "mpc" in res:
        res["mpc_over_smc"] = res["mpc"]["median_us"] / res["smc"]["median_us"]
    return res
