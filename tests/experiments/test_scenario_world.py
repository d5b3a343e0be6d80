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
    loop = {"frame_every": 0, "duration": 30.0, **loop}
    return RunConfig(controller=controller).with_overrides(
        disturbance=parse_disturbance(text)[1], **{f"loop_{k}": v for k, v in loop.items()}
    )


def test_camera_moved_mid_run_converges_again_on_most_targets() -> None:
    """A population, not one chaotic episode: 5 targets, the camera moved at 3 s; the move
    shows in every image, no limit is exceeded, and at least 4 of 5 converge again after
    it (the episode runs past the move and holds 1 s after it)."""
    again = 0
    for seed in range(5):
        cfg = configured("camera=5", perfect_perception=True, duration=20.0)
        ep, _ = run_configured(replace(cfg, seed=seed, estimator_params=FRAME))
        log, s = ep.log, ep.summary
        sv = log[[f"s_{i}" for i in range(6)]].to_numpy()
        k = int(np.searchsorted(log.t.to_numpy(), 3.0))
        assert len(log) > k + 1, s  # it ran past the move
        step_change = np.abs(sv[k] - sv[k - 1]).max()
        typical = np.abs(np.diff(sv[k - 20 : k - 1], axis=0)).max()
        assert step_change > 5.0 * typical  # the move shows in the image
        assert s["max_limit_violation"] == 0.0
        again += bool(s["converged"] and s["final_rms_px"] <= 2.0)
    assert again >= 4, again


def test_occluded_fifth_of_the_cable_converges_from_images() -> None:
    ep, _ = run_configured(configured("occlusion=0.2"))
    log = ep.log
    # the occluder really splits the cable (8 frames with the issue-22 SMC, which leaves
    # the occluded region in about 1 s; 10+ before)
    assert (log.status == "gap").sum() >= 5
    s = ep.summary
    # one episode of the paper's SMC from images is not a success rate (see the
    # robustness benchmark); here: the loop keeps servoing through the occlusion
    assert s["perception_failures"] == 0 and s["stopped_by"] != "watchdog"
    assert s["final_rms_px"] < 0.5 * s["initial_rms_px"], s
    assert s["max_limit_violation"] == 0.0
    u = log[[f"u_{j}" for j in range(6)]].to_numpy()
    assert np.all(np.isfinite(u))


def test_3d_variant_converges_in_image_and_in_space_on_most_targets() -> None:
    """3 targets, at least 2 converge, each of those within 10 mm in space (the 2-D variant
    leaves ~25 mm along the optical axis)."""
    ok = 0
    for seed in range(3):
        cfg = RunConfig(features="points3d", seed=seed, estimator_params=FRAME).with_overrides(
            loop_perfect_perception=True, loop_frame_every=0, loop_duration=30.0
        )
        ep, _ = run_configured(cfg)
        s = ep.summary
        assert s["features"] == "points3d" and s["max_limit_violation"] == 0.0
        ok += bool(s["converged"] and s["final_rms_mm"] < 10.0)
    assert ok >= 2, ok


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
