"""End to end on the simulator's render, when shapeservo.sim is available."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.perception import extract_centreline, lift_depth, segment_hsv
from shapeservo.perception.metrics import point_to_curve

sim_world = pytest.importorskip("shapeservo.sim.world")


@pytest.fixture(scope="module")
def world():
    if not hasattr(sim_world, "CableWorld"):
        pytest.skip("shapeservo.sim has no CableWorld")
    try:
        w = sim_world.CableWorld()
        w.render()
    except Exception as exc:  # no GL context on this machine, ...
        pytest.skip(f"cannot render the simulated scene: {exc}")
    yield w
    close = getattr(w, "close", None)
    if close is not None:
        close()


def _dense(p: np.ndarray, n: int = 3000) -> np.ndarray:
    t = np.linspace(0, 1, len(p))
    u = np.linspace(0, 1, n)
    return np.stack([np.interp(u, t, p[:, i]) for i in range(p.shape[1])], 1)


def test_rendered_cable_centreline_and_depth(world) -> None:
    rgb = world.render()
    truth = world.centreline_px()
    r = extract_centreline(segment_hsv(rgb), 32, start_hint=truth[0])
    assert r.ok, r.message
    assert point_to_curve(r.points, _dense(truth)).mean() < 1.0
    assert np.hypot(*(r.points[0] - truth[0])) < np.hypot(*(r.points[0] - truth[-1]))
    # 3-D from the depth image, compared with the true centreline in the camera frame
    xyz = lift_depth(r.points, world.render_depth(), world.camera_intrinsics())
    t_cw = np.linalg.inv(world.camera_pose())
    c3 = world.centreline_3d() @ t_cw[:3, :3].T + t_cw[:3, 3]
    ok = np.isfinite(xyz).all(1)
    assert ok.mean() > 0.8
    from scipy.spatial import cKDTree

    err = cKDTree(_dense(c3)).query(xyz[ok])[0]
    radius = 0.5 * r.width_px * np.nanmedian(xyz[ok][:, 2]) / world.camera_intrinsics()[0, 0]
    assert np.median(err) < radius + 0.005  # the depth camera sees the surface
