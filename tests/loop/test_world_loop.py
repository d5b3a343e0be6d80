"""End to end in the MuJoCo world: rendered images -> perception -> SMC -> arm."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from shapeservo.episode.run import run
from shapeservo.experiments.config import RunConfig


def test_default_run_converges_from_images(tmp_path: Path) -> None:
    cfg = RunConfig().with_overrides(loop_duration=25.0, loop_frame_every=10)
    ep = run(cfg, tmp_path, progress=False, verbose=False)
    s = ep.summary
    assert not s["perfect_perception"]
    assert s["initial_rms_px"] >= 20.0
    assert s["converged"] and s["final_rms_px"] <= 2.0, s
    assert s["max_limit_violation"] == 0.0
    assert s["saturated_fraction"] > 0.2
    assert s["perception_failures"] == 0 and s["controller_faults"] == 0
    # every applied command inside the world's limits, on every step
    log = pd.read_csv(tmp_path / "log.csv")
    u = log[[f"u_{j}" for j in range(6)]].to_numpy()
    lo = np.array(cfg.world.u_min)
    hi = np.array(cfg.world.u_max)
    assert np.all(u >= lo) and np.all(u <= hi)
    for name in (
        "error.png",
        "joints.png",
        "gains_lyapunov.png",
        "start.png",
        "end.png",
        "animation.gif",
        "summary.txt",
        "config.json",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in (
        "converged",
        "final_rms_px",
        "time_to_converge_s",
        "max_limit_violation",
        "saturated_fraction",
    ):
        assert key in summary
