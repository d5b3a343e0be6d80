"""Disturbance scenarios end to end in the MuJoCo world."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shapeservo.episode.assemble import run_configured
from shapeservo.experiments.config import DEFAULT_ESTIMATOR_PARAMS, RunConfig
from shapeservo.experiments.scenario import parse_disturbance

#: noise-free (perfect) perception: the paper's frame-to-frame pairing (window 1) learns best
FRAME = {**DEFAULT_ESTIMATOR_PARAMS["paper"], "window": 1}


def configured(text: str, controller: str = "smc", **loop: object) -> RunConfig:
    return RunConfig(controller=controller).with_overrides(
        disturbance=parse_disturbance(text)[1],
        loop_frame_every=0,
        loop_duration=30.0,
        **{f"loop_{k}": v for k, v in loop.items()},
    )


def test_camera_moved_mid_run_converges_again() -> None:
    cfg = configured("camera=5", perfect_perception=True, hold_s=0.0)
    ep, _ = run_configured(replace(cfg, estimator_params=FRAME))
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
    assert (log.status == "gap").sum() >= 10  # the occluder really splits the cable
    s = ep.summary
    # one episode of the paper's SMC from images is not a success rate (see the
    # robustness benchmark); here: the loop keeps servoing through the occlusion
    assert s["perception_failures"] == 0 and s["stopped_by"] != "watchdog"
    assert s["final_rms_px"] < 0.5 * s["initial_rms_px"], s
    assert s["max_limit_violation"] == 0.0
    u = log[[f"u_{j}" for j in range(6)]].to_numpy()
    assert np.all(np.isfinite(u))


def test_3d_variant_converges_in_image_and_in_space() -> None:
    cfg = RunConfig(features="points3d", estimator_params=FRAME).with_overrides(
        loop_perfect_perception=True, loop_frame_every=0, loop_duration=30.0
    )
    ep, _ = run_configured(cfg)
    s = ep.summary
    assert s["features"] == "points3d" and s["converged"], s
    assert s["final_rms_mm"] < 10.0  # the 2-D variant leaves ~25 mm along the optical axis


def test_depth_lifting_recovers_the_axis() -> None:
    from shapeservo.loop import DepthPerception, PerfectPerception3D
    from shapeservo.polyline import resample
    from shapeservo.sim import CableWorld, WorldConfig

    with CableWorld(WorldConfig()) as w:
        w.reset()
        hint = w.centreline_px()[0]
        truth = PerfectPerception3D(0, 32)(None, w).centreline
        m = DepthPerception(32, start_hint=hint, radius=w.config.cable.radius)(w.render(0), w)
    assert m.status == "ok" and m.pixels is not None
    err_mm = 1000 * np.linalg.norm(resample(m.centreline, 32) - truth, axis=1)
    assert err_mm.mean() < 3.0 and err_mm.max() < 6.0
