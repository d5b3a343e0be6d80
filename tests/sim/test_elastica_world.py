"""The PyElastica world: the CableWorld interface, kinematics, physics, cameras, closed loop."""

from __future__ import annotations

import pickle
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("elastica")

from shapeservo.control import make_controller
from shapeservo.errors import ConfigError, ShapeError, SimulationError
from shapeservo.experiments.config import RunConfig
from shapeservo.features import make_features
from shapeservo.frames import world_to_camera
from shapeservo.loop import DepthPerception, ImagePerception, Task, run_episode
from shapeservo.polyline import resample
from shapeservo.robot.interface import GroundTruthWorld, World
from shapeservo.sim import CableConfig, CableWorld, CameraConfig, OccluderConfig, WorldConfig
from shapeservo.sim.camera import project
from shapeservo.sim.elastica_world import ElasticaWorld, RodConfig, make_world
from shapeservo.sim.motion import RandomMotion
from shapeservo.sim.targets import make_targets
from shapeservo.worlds import ground_truth_of

U = np.array([0.1, -0.2, 0.15, -0.3, 0.25, -0.4])


@pytest.fixture(scope="module")
def world() -> Iterator[ElasticaWorld]:
    w = ElasticaWorld()
    yield w
    w.close()


@pytest.fixture
def fresh(world: ElasticaWorld) -> ElasticaWorld:
    world.reset()
    return world


def test_implements_the_interface(fresh: ElasticaWorld) -> None:
    assert isinstance(fresh, World) and isinstance(fresh, GroundTruthWorld)
    assert fresh.camera_names == ("main",) and fresh.image_size() == (640, 480)
    assert "ElasticaWorld(" in repr(fresh) and fresh.time == 0.0
    assert fresh.n_elements == fresh.config.cable.n_segments  # the default: MuJoCo's segments
    assert ground_truth_of(fresh) is fresh and fresh.cable_radius == fresh.config.cable.radius


def test_config_errors() -> None:
    with pytest.raises(ConfigError, match="n_elements"):
        RodConfig(n_elements=2)
    assert RodConfig().n_elements is None
    with pytest.raises(ConfigError, match="stretch_scale"):
        RodConfig(stretch_scale=2.0)
    with pytest.raises(ConfigError, match="time_step"):
        RodConfig(time_step=0.1)
    with pytest.raises(ConfigError, match="unknown key"):
        RodConfig.from_dict({"elements": 10})
    with pytest.raises(ConfigError, match="occluders"):
        ElasticaWorld(WorldConfig(occluders=(OccluderConfig(),)))
    with pytest.raises(ConfigError, match="post_drift"):
        ElasticaWorld(WorldConfig(post_drift=(0.01, 0.0, 0.0)))
    with pytest.raises(ConfigError, match="unknown key"):
        make_world({"bogus": 1})
    with pytest.raises(ConfigError, match="unknown key"):
        make_world(rod={"bogus": 1})
    with pytest.raises(ConfigError):
        ElasticaWorld(rod={"n_elements": 8})  # type: ignore[arg-type]


def test_make_world_takes_a_world_table() -> None:
    scene = {"settle_time": 0.5, "cable": {"length": 0.6}}
    with make_world(scene, rod={"n_elements": 12}) as w:
        assert isinstance(w, ElasticaWorld) and w.dt == w.config.dt
        assert w.n_elements == 12 and w.config.cable.length == 0.6
        assert w.cable_vertices().shape == (13, 3)
    with pytest.raises(SimulationError, match="closed"):
        w.step(np.zeros(6))


def test_missing_extra_gives_the_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "elastica", None)  # import elastica -> ImportError
    monkeypatch.delitem(sys.modules, "shapeservo.sim.elastica_rod", raising=False)
    with pytest.raises(ConfigError, match=r"shapeservo\[elastica\]"):
        make_world()


def test_importing_shapeservo_does_not_import_elastica() -> None:
    import subprocess
    import sys

    code = (
        "import sys, shapeservo, shapeservo.sim, shapeservo.worlds, shapeservo.cli, "
        "shapeservo.sim.elastica_world; print('elastica' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_step_executes_the_command_and_the_gripper_follows_the_fk(fresh: ElasticaWorld) -> None:
    q0 = fresh.q
    fresh.step(U)
    np.testing.assert_allclose(fresh.q, q0 + U * fresh.config.dt, rtol=0, atol=1e-12)
    fresh.step(U, dt=0.0123)
    np.testing.assert_allclose(fresh.q, q0 + U * (fresh.config.dt + 0.0123), atol=1e-12)
    assert fresh.time == pytest.approx(fresh.config.dt + 0.0123)
    T = fresh.fk()
    np.testing.assert_allclose(fresh.tool_pose(), T, atol=1e-12)
    v = fresh.cable_vertices()
    np.testing.assert_allclose(v[0], T[:3, 3], atol=1e-12)
    # the first element rides rigidly in the gripper: fixed in the tool frame
    seg = T[:3, :3].T @ (v[1] - v[0])
    fresh.reset()
    T0, v0 = fresh.fk(), fresh.cable_vertices()
    np.testing.assert_allclose(seg, T0[:3, :3].T @ (v0[1] - v0[0]), atol=1e-12)
    assert fresh.n_clipped_steps == 0


def test_same_tool_pose_as_the_mujoco_world() -> None:
    with CableWorld() as m, ElasticaWorld(WorldConfig(settle_time=0.0)) as e:
        q = m.q + np.array([0.1, -0.05, 0.1, 0.2, -0.2, 0.3])
        np.testing.assert_allclose(e.fk(q), m.fk(q), atol=1e-12)
        np.testing.assert_allclose(e.fk(), m.tool_pose(), atol=1e-9)
        np.testing.assert_allclose(e.camera_intrinsics(), m.camera_intrinsics(), atol=1e-12)
        np.testing.assert_allclose(e.camera_pose(), m.camera_pose(), atol=1e-9)
        np.testing.assert_allclose(e.post_position(), m.post_position(), atol=1e-9)


def test_commands_beyond_the_limits_are_clipped_and_counted(fresh: ElasticaWorld) -> None:
    lo, hi = fresh.velocity_limits()
    q0 = fresh.q
    u = np.array([10.0, -10.0, 0.0, 0.0, 0.0, 0.0])
    fresh.step(u)
    np.testing.assert_allclose(fresh.q - q0, np.clip(u, lo, hi) * fresh.config.dt, atol=1e-12)
    assert fresh.n_clipped_steps == 1 and fresh.clip_counts.tolist() == [1, 1, 0, 0, 0, 0]
    with pytest.raises(ShapeError):
        fresh.step(np.full(6, np.nan))


def test_joints_stop_at_their_position_limits(fresh: ElasticaWorld) -> None:
    _, q_max = fresh.position_limits()
    _, u_max = fresh.velocity_limits()
    u = np.zeros(6)
    u[5] = u_max[5]
    for _ in range(int(np.ceil((q_max[5] - fresh.q[5]) / (u[5] * fresh.config.dt))) + 5):
        fresh.step(u)
    assert fresh.q[5] == pytest.approx(q_max[5]) and fresh.n_position_limited > 0
    with pytest.raises(ConfigError, match="outside"):
        fresh.move_to(q_max + 0.1)


def test_hangs_under_gravity_and_settles(fresh: ElasticaWorld) -> None:
    c = fresh.centreline_3d()
    assert c.shape == (fresh.config.n_centreline, 3)
    length = float(np.sum(np.linalg.norm(np.diff(fresh.cable_vertices(), axis=0), axis=1)))
    # the clamped, buckled rod is compressed by ~1.4 % at the default stretch_scale = 0.05
    assert length == pytest.approx(fresh.config.cable.length, rel=0.02)
    ends = max(c[0, 2], c[-1, 2])
    assert c[:, 2].min() < ends - 0.1  # it sags well below both clamps
    # the settled home state is still, and a motion settles again within a few seconds
    np.testing.assert_allclose(fresh.home_centreline_3d(), c, atol=0)
    fresh.settle(0.5)
    assert np.abs(fresh.centreline_3d() - c).max() < 2e-4
    fresh.move_to(fresh.q + np.array([0.1, 0.08, -0.1, 0.2, 0.2, 0.3]))
    assert fresh.wait_until_still(tol=1e-4, max_seconds=6.0) < 6.0


def test_free_end_hangs_down() -> None:
    cfg = WorldConfig(cable=CableConfig(end="free"), settle_time=4.0)
    with ElasticaWorld(cfg) as w:
        v = w.cable_vertices()
        assert v[-1, 2] < v[0, 2] - 0.3
        with pytest.raises(ConfigError, match="free"):
            w.post_position()


def test_stable_under_full_speed_random_motion() -> None:
    with ElasticaWorld() as w:
        lo, hi = w.velocity_limits()
        motion = RandomMotion(lo, hi, *w.position_limits(), seed=3, p_burst=0.5)
        for _ in range(150):
            w.step(motion(w.time, w.q))
        assert np.all(np.isfinite(w.centreline_3d()))


def test_projection_matches_the_camera_model(fresh: ElasticaWorld) -> None:
    cam = CameraConfig(name="side", position=(0.62, -0.6, 0.5), lookat=(0.62, 0.13, 0.35))
    cfg = WorldConfig(cameras=(CameraConfig(), cam), settle_time=0.0)
    with ElasticaWorld(cfg) as w, CableWorld(cfg) as m:
        for c in (0, "side"):
            np.testing.assert_allclose(w.camera_pose(c), m.camera_pose(c), atol=1e-9)
            px, depth = project(w.centreline_3d(), w.camera_intrinsics(c), w.camera_pose(c))
            np.testing.assert_allclose(w.centreline_px(c), px, atol=1e-12)
            assert np.all(depth > 0)
        T = w.move_camera("side", (0.01, 0.0, 0.0), (0.0, 2.0, 0.0))
        np.testing.assert_allclose(w.camera_pose("side"), T)
        assert w.n_camera_moves == 1
        w.reset()
        np.testing.assert_allclose(w.camera_pose("side"), w.configured_camera_pose("side"))
        with pytest.raises(ConfigError):
            w.camera_index("nope")
    moves = ({"time": 0.1, "camera": "side", "translation": (0.0, 0.0, 0.02)},)
    cfg2 = replace(cfg, camera_moves=moves)
    with ElasticaWorld(cfg2) as w:
        T0 = w.camera_pose("side")
        w.step(np.zeros(6), dt=0.05)
        assert w.n_camera_moves == 0
        w.step(np.zeros(6), dt=0.06)
        assert w.n_camera_moves == 1
        np.testing.assert_allclose(w.camera_pose("side")[:3, 3], T0[:3, 3] + [0, 0, 0.02])
        w.reset()
        np.testing.assert_allclose(w.camera_pose("side"), T0)


def test_rendered_rod_is_found_by_image_perception(fresh: ElasticaWorld) -> None:
    fresh.move_to(fresh.q + np.array([0.05, 0.05, -0.05, 0.1, 0.1, 0.2]))
    fresh.settle(1.0)
    img = fresh.render()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    truth = resample(fresh.centreline_px(), 32)
    m = ImagePerception(32, start_hint=truth[0])(img, fresh)
    assert m.status == "ok"
    err = np.linalg.norm(m.centreline - truth, axis=1)
    assert err.max() < 1.0, err
    # the tube is as wide as the rod's projected diameter
    depth = project(fresh.cable_vertices(), fresh.camera_intrinsics(), fresh.camera_pose())[1]
    width = 2 * fresh.config.cable.radius * fresh.camera_intrinsics()[1, 1] / depth
    x, y = np.rint(truth[16]).astype(int)
    col = img[:, x].astype(int)
    cable = (col[:, 0] - col[:, 2]) > 60
    assert abs(int(cable.sum()) - float(np.median(width))) < 3.0
    roi = (x - 40, y - 40, x + 40, y + 40)
    part = fresh.render(roi=roi)
    assert np.array_equal(
        part[y - 40 : y + 40, x - 40 : x + 40], img[y - 40 : y + 40, x - 40 : x + 40]
    )
    assert not part[: y - 40].any()


def test_depth_image_lifts_the_centreline(fresh: ElasticaWorld) -> None:
    depth = fresh.render_depth()
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    with CableWorld(WorldConfig(settle_time=0.0)) as m:  # the same floor plane and camera
        np.testing.assert_allclose(depth[:40, :40], m.render_depth()[:40, :40], atol=1e-5)
    truth = resample(fresh.centreline_px(), 32)
    r = fresh.config.cable.radius
    m3 = DepthPerception(32, start_hint=truth[0], radius=r)(fresh.render(), fresh)
    t3 = resample(world_to_camera(fresh.centreline_3d(), fresh.camera_pose()), 32)
    err = np.linalg.norm(m3.centreline - t3, axis=1)
    assert m3.status == "ok" and float(np.sqrt(np.mean(err**2))) < 4e-3, err
    # the rod's near surface is in front of the floor, a radius nearer than its axis
    x, y = np.rint(truth[16]).astype(int)
    z_axis = world_to_camera(resample(fresh.centreline_3d(), 32), fresh.camera_pose())[16, 2]
    assert depth[y, x] == pytest.approx(z_axis - r, abs=2e-3) and depth[y, x] < depth[5, 5]
    assert not fresh.render_depth(roi=(0, 0, 10, 10))[20:].any()


def test_snapshot_restore_continues_bit_identically() -> None:
    rng = np.random.default_rng(1)
    cmds = [rng.uniform(-0.05, 0.05, 6) for _ in range(20)]
    with ElasticaWorld() as a:
        for u in cmds[:10]:
            a.step(u)
        snap = pickle.loads(pickle.dumps(a.snapshot()))
        for u in cmds[10:]:
            a.step(u)
        ref = (a.q, a.centreline_3d(), a.render(0), a.time)
    with ElasticaWorld() as b:
        b.step(np.full(6, 0.05))
        b.restore(snap)
        for u in cmds[10:]:
            b.step(u)
        assert np.array_equal(ref[0], b.q) and np.array_equal(ref[1], b.centreline_3d())
        assert np.array_equal(ref[2], b.render(0)) and ref[3] == b.time
    with ElasticaWorld(rod=RodConfig(damping=2.0)) as c, pytest.raises(ConfigError):
        c.restore(snap)


def test_reset_noise_is_seeded() -> None:
    cfg = WorldConfig(reset_noise=0.05, settle_time=1.0)
    with ElasticaWorld(cfg) as w:
        w.reset(seed=4)
        a = w.q
        w.reset(seed=4)
        assert np.array_equal(a, w.q) and not np.allclose(a, cfg.q0)


def test_smc_servos_to_a_nearby_target() -> None:
    with ElasticaWorld(WorldConfig(settle_time=1.5)) as w:
        target = make_targets(None, 1, seed=2, min_rms_px=15.0, max_rms_px=40.0, world=w)[0]
        cfg = RunConfig()
        fmap = make_features(cfg.features, **dict(cfg.feature_params))
        lo, hi = w.velocity_limits()
        ctl = make_controller(
            "smc",
            n_features=fmap.dim,
            n_joints=6,
            dt=w.config.dt,
            u_min=tuple(lo),
            u_max=tuple(hi),
            estimator=cfg.estimator_name,
            controller_params=cfg.resolved_controller_params,
            estimator_params=cfg.resolved_estimator_params,
        )
        loop = replace(cfg.loop, duration=6.0, perfect_perception=True, frame_every=0)
        w.reset()
        ep = run_episode(w, Task(target.centreline_px, fmap), ctl, None, loop)
        s = ep.summary
        assert s["final_rms_px"] < 0.5 * s["initial_rms_px"], s
        assert s["max_limit_violation"] == 0.0
