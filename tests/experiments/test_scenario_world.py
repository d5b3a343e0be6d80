"""Disturbance scenarios end to end in the MuJoCo world."""

from __future__ import annotations

import numpy as np

from shapeservo.experiments.config import RunConfig
from shapeservo.experiments.episode import run_configured
from shapeservo.experiments.scenario import parse_disturbance


def configured(text: str, **loop: object) -> RunConfig:
    return RunConfig().with_overrides(
        disturbance=parse_disturbance(text)[1],
        loop_frame_every=0,
        loop_duration=30.0,
        **{f"loop_{k}": v for k, v in loop.items()},
    )


def test_camera_moved_mid_run_converges_again() -> None:
    ep, _ = run_configured(configured("camera=5", perfect_perception=True, hold_s=0.0))
    log = ep.log
    s = log[[f"s_{i}" for i in range(6)]].to_numpy()
    k = int(np.searchsorted(log.t.to_numpy(), 3.0))
    step_change = np.abs(s[k] - s[k - 1]).max()
    typical = np.abs(np.diff(s[k - 20 : k - 1], axis=0)).max()
    assert step_change > 5.0 * typical  # the move shows in the image
    assert ep.summary["final_rms_px"] <= 2.0, ep.summary
    assert ep.summary["max_limit_violation"] == 0.0


def test_occluded_fifth_of_the_cable_converges_from_images() -> None:
    ep, _ = run_configured(configured("occlusion=0.2"))
    log = ep.log
    assert (log.status == "gap").mean() > 0.1  # the occluder really splits the cable
    assert ep.summary["converged"], ep.summary
    u = log[[f"u_{j}" for j in range(6)]].to_numpy()
    assert np.all(np.isfinite(u))
