"""The simulated world: exact kinematic execution, stability, settling, determinism, cameras."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError, SimulationError
from shapeservo.robot.interface import GroundTruthWorld, World
from shapeservo.sim import CableConfig, CableWorld, CameraConfig, WorldConfig
from shapeservo.sim.camera import backproject, project
from shapeservo.sim.motion import RandomMotion
from shapeservo.sim.targets import inside_image


def _length(p: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _cable_mask(img: np.ndarray) -> np.ndarray:
    """Saturated orange-red pixels (what an HSV threshold on the cable colour keeps)."""
    rgb = img.astype(float) / 255.0
    mx, mn = rgb.max(axis=2), rgb.min(axis=2)
    sat = (mx - mn) / np.maximum(mx, 1e-9)
    red_dominant = (rgb[..., 0] >= rgb[..., 1]) & (rgb[..., 1] >= rgb[..., 2])
    return (sat > 0.5) & (mx > 0.3) & red_dominant


def test_implements_the_interface(fresh: CableWorld) -> None:
    assert isinstance(fresh, World)
    assert isinstance(fresh, GroundTruthWorld)


def test_step_executes_the_command_exactly(fresh: CableWorld) -> None:
    u = np.array([0.1, -0.2, 0.15, -0.3, 0.25, -0.4])
    q0 = fresh.q
    fresh.step(u)
    np.testing.assert_allclose(fresh.q, q0 + u * fresh.config.dt, rtol=0, atol=1e-12)
    assert fresh.time == pytest.approx(fresh.config.dt)
    fresh.step(u, dt=0.0123)  # not a multiple of the physics timestep
    np.testing.assert_allclose(fresh.q, q0 + u * (fresh.config.dt + 0.0123), atol=1e-12)
    assert fresh.time == pytest.approx(fresh.config.dt + 0.0123)
    assert fresh.n_clipped_steps == 0
    # The gripper end of the cable is rigid in the gripper: it follows the tool exactly.
    np.testing.assert_allclose(fresh.cable_vertices()[0], fresh.fk()[:3, 3], atol=1e-9)
    np.testing.assert_allclose(fresh.tool_pose(), fresh.fk(), atol=1e-9)


def test_commands_beyond_the_limits_are_clipped_and_counted(fresh: CableWorld) -> None:
    lo, hi = fresh.velocity_limits()
    q0 = fresh.q
    u = np.array([10.0, -10.0, 0.0, 0.0, 0.0, 0.0])
    fresh.step(u)
    np.testing.assert_allclose(fresh.q - q0, np.clip(u, lo, hi) * fresh.config.dt, atol=1e-12)
    assert fresh.n_clipped_steps == 1
    assert fresh.clip_counts.tolist() == [1, 1, 0, 0, 0, 0]
    with pytest.raises(ShapeError):
        fresh.step(np.full(6, np.nan))
    with pytest.raises(ShapeError):
        fresh.step(np.zeros(5))
    with pytest.raises(ConfigError):
        fresh.step(np.zeros(6), dt=-1.0)


def test_joints_stop_at_their_position_limits(fresh: CableWorld) -> None:
    _, hi = fresh.velocity_limits()
    _, q_hi = fresh.position_limits()
    u = np.zeros(6)
    u[5] = hi[5]
    t_needed = (q_hi[5] - fresh.q[5]) / hi[5]
    fresh.step(u, dt=t_needed + 0.3)
    assert fresh.q[5] == pytest.approx(q_hi[5], abs=1e-12)
    assert fresh.n_position_limited > 0


def test_reset_restores_the_settled_home_shape(fresh: CableWorld) -> None:
    home = fresh.centreline_3d()
    np.testing.assert_allclose(fresh.q, fresh.config.q0, atol=1e-12)
    fresh.step(np.full(6, 0.2), dt=0.5)
    assert np.abs(fresh.centreline_3d() - home).max() > 1e-3
    fresh.reset()
    assert fresh.time == 0.0
    np.testing.assert_array_equal(fresh.centreline_3d(), home)


def test_stable_over_60_s_of_random_in_limit_motion() -> None:
    """Physics only: 60 simulated seconds of random motion, full-speed bursts included."""
    with CableWorld() as w:
        lo, hi = w.velocity_limits()
        q_lo, q_hi = w.position_limits()
        motion = RandomMotion(lo, hi, q_lo, q_hi, seed=123, p_burst=0.3)
        L = w.config.cable.length
        post = w.cable_vertices()[-1].copy()
        worst_length, worst_post, worst_speed = 0.0, 0.0, 0.0
        while w.time < 60.0:
            w.step(motion(w.time, w.q))  # raises SimulationError on NaN / blow-up
            v = w.cable_vertices()
            worst_length = max(worst_length, abs(_length(v) - L) / L)
            worst_post = max(worst_post, float(np.linalg.norm(v[-1] - post)))
            worst_speed = max(worst_speed, float(np.abs(w.data.qvel[w._cable_dofs]).max()))
            assert np.all(np.isfinite(v))
        assert w.n_clipped_steps == 0
        assert worst_length < 1e-3  # inextensible
        assert worst_post < 0.01  # the clamp holds
        assert worst_speed < 50.0  # rad/s: nothing close to a blow-up
        # ... and it comes to rest once the arm stops.
        waited = w.wait_until_still(tol=2e-4, max_seconds=8.0)
        assert waited < 8.0


def test_settles_to_a_quasi_static_shape_after_a_motion(fresh: CableWorld) -> None:
    home = fresh.centreline_3d()
    u = np.array([0.2, -0.2, 0.2, 0.4, -0.4, 0.5])
    fresh.step(u, dt=0.8)
    assert np.abs(fresh.centreline_3d() - home).max() > 0.01  # the motion changed the shape
    q_goal = fresh.q
    fresh.settle(fresh.config.settle_time)
    a = fresh.centreline_3d()
    fresh.settle(0.5)
    assert np.abs(fresh.centreline_3d() - a).max() < 2e-4  # at rest
    # quasi-static: the same configuration reached four times slower gives the same shape
    fresh.reset()
    fresh.move_to(q_goal, speed=0.25)
    fresh.settle(fresh.config.settle_time)
    assert np.abs(fresh.centreline_3d() - a).max() < 2e-3


def test_same_seed_gives_the_same_trajectory() -> None:
    def run(seed: int) -> np.ndarray:
        with CableWorld(WorldConfig(reset_noise=0.05)) as w:
            w.reset(seed=seed)
            lo, hi = w.velocity_limits()
            motion = RandomMotion(lo, hi, *w.position_limits(), seed=seed)
            out = []
            for _ in range(45):
                w.step(motion(w.time, w.q))
                out.append(w.centreline_3d())
            return np.stack(out)

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_projected_ground_truth_lies_on_the_rendered_cable(fresh: CableWorld) -> None:
    for setup in (None, np.array([0.1, -0.08, 0.1, 0.25, -0.25, 0.3])):
        if setup is not None:
            fresh.set_joint_positions(fresh.q + setup)
        img = fresh.render()
        assert img.shape == (480, 640, 3) and img.dtype == np.uint8
        mask = _cable_mask(img)
        px = fresh.centreline_px()
        assert inside_image(px, 640, 480, margin=10)
        cols, rows = np.round(px[:, 0]).astype(int), np.round(px[:, 1]).astype(int)
        # the points are on the cable (the first point sits at the gripper face: skip it)
        on = mask[rows[1:], cols[1:]]
        assert on.mean() >= 0.95, f"only {on.mean():.0%} of the projected points on the cable"
        # and the cable pixels are near the projected centreline (dense polyline)
        dense = np.concatenate(
            [np.linspace(px[i], px[i + 1], 20) for i in range(len(px) - 1)], axis=0
        )
        r, c = np.nonzero(mask)
        sample = np.linspace(0, r.size - 1, min(r.size, 400)).astype(int)
        pts = np.stack([c[sample], r[sample]], axis=1).astype(float)
        dist = np.min(np.linalg.norm(pts[:, None, :] - dense[None, :, :], axis=2), axis=1)
        K = fresh.camera_intrinsics()
        depth = project(fresh.centreline_3d(), K, fresh.camera_pose())[1]
        radius_px = fresh.config.cable.radius * K[0, 0] / depth.min()
        assert np.quantile(dist, 0.98) < radius_px + 2.0
        # the cable is big in the image: it spans a good part of the width
        assert np.ptp(px[:, 0]) > 0.4 * 640


def test_depth_image_agrees_with_the_geometry(fresh: CableWorld) -> None:
    depth = fresh.render_depth()
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    K, T = fresh.camera_intrinsics(), fresh.camera_pose()
    c3 = fresh.centreline_3d()[1:-1]
    px, z = project(c3, K, T)
    d = depth[np.round(px[:, 1]).astype(int), np.round(px[:, 0]).astype(int)]
    r = fresh.config.cable.radius
    # the ray through a centreline point meets the near surface in front of it
    assert np.all(d < z) and np.all(d > z - 3 * r)
    # lifting the pixels with their depth gives points on the cable surface: at one radius
    # (up to the tessellation of the rendered capsules) from the true centreline
    lifted = backproject(px, d, K, T)
    dense = np.concatenate([np.linspace(a, b, 50) for a, b in itertools.pairwise(c3)], axis=0)
    dist = np.min(np.linalg.norm(lifted[:, None, :] - dense[None], axis=2), axis=1)
    np.testing.assert_allclose(dist, r, atol=1.5e-3)


def test_shape_responds_to_every_joint(fresh: CableWorld) -> None:
    home_px = fresh.centreline_px()
    for j in range(6):
        fresh.reset()
        q = fresh.q
        q[j] += 0.15
        fresh.set_joint_positions(q, settle=1.5)
        change = np.sqrt(np.mean(np.sum((fresh.centreline_px() - home_px) ** 2, axis=1)))
        assert change > 3.0, f"joint {j} moves the cable by only {change:.1f} px RMS"


def test_free_end_hangs_and_stays_stable() -> None:
    cfg = WorldConfig(cable=CableConfig(end="free"), settle_time=3.0)
    with CableWorld(cfg) as w:
        v = w.cable_vertices()
        assert v[-1, 2] < v[0, 2] - 0.2  # the free end hangs down
        lo, hi = w.velocity_limits()
        motion = RandomMotion(lo, hi, *w.position_limits(), seed=1, p_burst=0.5)
        while w.time < 5.0:
            w.step(motion(w.time, w.q))
        assert abs(_length(w.cable_vertices()) - cfg.cable.length) < 1e-3 * cfg.cable.length


def test_several_cameras_and_camera_errors() -> None:
    cams = (CameraConfig(), CameraConfig(name="small", width=160, height=120, fovy=60.0))
    with CableWorld(WorldConfig(cameras=cams, settle_time=0.5)) as w:
        assert w.render("small").shape == (120, 160, 3)
        assert w.render(1).shape == (120, 160, 3)
        assert w.centreline_px("small").shape == (w.config.n_centreline, 2)
        K = w.camera_intrinsics("small")
        assert K[0, 2] == pytest.approx(79.5) and K[1, 2] == pytest.approx(59.5)
        with pytest.raises(ConfigError, match="unknown camera"):
            w.render("nope")
        with pytest.raises(ConfigError, match="out of range"):
            w.centreline_px(2)
    with pytest.raises(SimulationError, match="closed"):
        w.step(np.zeros(6))


def test_reach_shortcut_is_exact(monkeypatch: pytest.MonkeyPatch) -> None:
    """Skipping the per-substep reach check where it cannot trip changes nothing: the same
    commands give bit-identical states with the check forced on every substep."""
    from shapeservo.sim import world as world_mod

    rng = np.random.default_rng(3)
    cmds = [rng.uniform(-0.1, 0.1, size=6) for _ in range(40)]

    def run() -> np.ndarray:
        with CableWorld() as w:
            for u in cmds:
                w.step(u)
            return np.concatenate([w.q, w.centreline_3d().ravel()])

    fast = run()
    monkeypatch.setattr(world_mod, "ARM_REACH", 1e9)  # the bound never clears: always check
    np.testing.assert_array_equal(fast, run())


def test_snapshot_restore_continues_bit_identically() -> None:
    import pickle

    rng = np.random.default_rng(1)
    cmds = [rng.uniform(-0.05, 0.05, 6) for _ in range(30)]
    with CableWorld() as a:
        for u in cmds[:15]:
            a.step(u)
        snap = pickle.loads(pickle.dumps(a.snapshot()))
        for u in cmds[15:]:
            a.step(u)
        ref = (a.q, a.centreline_3d(), a.render(0), a.time)
    with CableWorld() as b:
        b.step(np.full(6, 0.05))
        b.restore(snap)
        for u in cmds[15:]:
            b.step(u)
        assert np.array_equal(ref[0], b.q) and np.array_equal(ref[1], b.centreline_3d())
        assert np.array_equal(ref[2], b.render(0)) and ref[3] == b.time
    with CableWorld(WorldConfig(timestep=1 / 300)) as c, pytest.raises(ConfigError):
        c.restore(snap)
