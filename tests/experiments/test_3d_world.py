"""3-D perception in the MuJoCo world: a depth sensor model and two uncalibrated cameras."""

from __future__ import annotations

import numpy as np

from shapeservo.episode.assemble import run_configured
from shapeservo.experiments.config import RunConfig
from shapeservo.loop import DepthPerception, PerfectPerception3D
from shapeservo.perception.stereo import PerfectStereoPerception, StereoPerception
from shapeservo.polyline import resample
from shapeservo.sim import CableWorld
from shapeservo.sim.depth_sensor import DepthSensor, DepthSensorConfig


def test_lifting_through_the_sensor_model_recovers_the_axis() -> None:
    with CableWorld(RunConfig().world) as w:
        w.reset()
        hint = w.centreline_px()[0]
        truth = PerfectPerception3D(0, 32)(None, w).centreline
        sensor = DepthSensor(DepthSensorConfig(), seed=0)
        depth = sensor.apply(w.render_depth(0))
        px = np.round(resample(w.centreline_px(), 32)).astype(int)
        cable = depth[px[:, 1], px[:, 0]]
        assert (cable == 0).mean() < 0.3  # the sensor does lose pixels along the cable...
        per = DepthPerception(32, start_hint=hint, radius=w.config.cable.radius, sensor=sensor)
        m = per(w.render(0), w)
    assert m.status == "ok" and m.centreline is not None
    err_mm = 1000 * np.linalg.norm(m.centreline - truth, axis=1)
    assert err_mm.mean() < 4.0 and err_mm.max() < 10.0  # ...and lifting rides over them


def test_both_views_see_the_cable_in_order() -> None:
    cfg = RunConfig(features="points3d", sensing="stereo")
    with CableWorld(cfg.world) as w:
        w.reset()
        hints = (w.centreline_px(0)[0], w.centreline_px(1)[0])
        m = StereoPerception(32, (0, 1), hints)(w.render(0), w)
        truth = PerfectStereoPerception((0, 1), 32)(None, w).centreline
    assert m.status == "ok" and m.centreline is not None and m.centreline.shape == (32, 4)
    err = np.linalg.norm((m.centreline - truth).reshape(32, 2, 2), axis=2)
    assert np.median(err) < 2.0 and err.max() < 8.0  # px, gripper end first in both views
    np.testing.assert_array_equal(m.pixels, m.centreline[:, :2])


def test_two_views_converge_in_3d_with_perfect_perception() -> None:
    cfg = RunConfig(features="points3d", sensing="stereo").with_overrides(
        loop_perfect_perception=True, loop_frame_every=0, loop_duration=20.0
    )
    ep, _ = run_configured(cfg)
    s = ep.summary
    assert s["success_metric"] == "mm" and s["perception"] == "stereo", s
    assert s["converged"] and s["final_rms_mm"] <= 5.0, s
    assert s["p"] == 6  # 12 image features projected on the arm's 6 directions


def test_the_kernel_warm_up_takes_more_features_than_joints() -> None:
    from shapeservo.episode.warmup import warm_up

    for sensing in ("depth", "stereo"):  # points3d: 9 features, projected on q = 6 in a run
        warm_up(RunConfig(features="points3d", sensing=sensing), image_perception=False)
