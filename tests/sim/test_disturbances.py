"""World-side disturbances: camera moves, post drift, perturbed cable, occluders."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.sim import (
    CableConfig,
    CableWorld,
    CameraConfig,
    CameraMoveConfig,
    OccluderConfig,
    WorldConfig,
    occluder_hiding,
    perturbed,
)
from shapeservo.sim.motion import RandomMotion
from shapeservo.sim.rotations import (
    euler_xyz_deg_to_matrix,
    matrix_to_euler_xyz_deg,
    matrix_to_quat,
    rotvec_deg_to_matrix,
)


def _cable_mask(img: np.ndarray) -> np.ndarray:
    """Saturated orange-red pixels (what an HSV threshold on the cable colour keeps)."""
    rgb = img.astype(float) / 255.0
    mx, mn = rgb.max(axis=2), rgb.min(axis=2)
    sat = (mx - mn) / np.maximum(mx, 1e-9)
    red_dominant = (rgb[..., 0] >= rgb[..., 1]) & (rgb[..., 1] >= rgb[..., 2])
    return (sat > 0.5) & (mx > 0.3) & red_dominant


def _on_cable(world: CableWorld, camera: int | str = 0) -> float:
    """Share of the projected ground-truth points (gripper face skipped) on cable pixels."""
    mask = _cable_mask(world.render(camera))
    px = world.centreline_px(camera)[1:]
    h, w = mask.shape
    cols, rows = np.round(px[:, 0]).astype(int), np.round(px[:, 1]).astype(int)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    on = np.zeros(len(px), dtype=bool)
    on[inside] = mask[rows[inside], cols[inside]]
    return float(on.mean())


@pytest.fixture(scope="module")
def nominal() -> Iterator[CableWorld]:
    w = CableWorld()
    yield w
    w.close()


# ------------------------------------------------------------------------- config


def test_defaults_have_no_disturbances() -> None:
    c = WorldConfig()
    assert c.post_drift == (0.0, 0.0, 0.0) and c.camera_moves == () and c.occluders == ()
    assert not c.has_disturbances


def test_new_fields_round_trip_through_toml_like_dicts() -> None:
    c = WorldConfig(
        post_drift=(0.001, -0.002, 0.0),
        post_drift_start=1.5,
        camera_moves=(
            CameraMoveConfig(time=2.0, translation=(0.01, 0, 0), rotation_deg=(0, 3, 0)),
            CameraMoveConfig(time=4.0, camera="main", rotation_frame="world"),
        ),
        occluders=(
            OccluderConfig(),
            OccluderConfig(shape="capsule", size=(0.01, 0.05), euler_deg=(90, 0, 0)),
        ),
    )
    assert c.has_disturbances
    d = json.loads(json.dumps(c.to_dict()))
    assert isinstance(d["occluders"], list) and isinstance(d["occluders"][0], dict)
    assert WorldConfig.from_dict(d) == c
    # a single table is accepted for a one-element list
    one = WorldConfig.from_dict({"occluders": {"position": [0.5, 0.0, 0.7]}})
    assert one.occluders == (OccluderConfig(position=(0.5, 0.0, 0.7)),)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"post_drift": (0.2, 0.0, 0.0)}, r"post_drift.*0\.1 m/s"),
        ({"post_drift": (0.0, 0.0)}, "post_drift must be 3 numbers"),
        ({"post_drift": (0.001, 0, 0), "cable": CableConfig(end="free")}, "clamped far end"),
        ({"post_drift_start": -1.0}, "post_drift_start"),
        ({"camera_moves": (CameraMoveConfig(camera="side"),)}, r"camera_moves\[0\].camera"),
        ({"camera_moves": (CameraMoveConfig(camera=3),)}, "out of range"),
        ({"camera_moves": "x"}, "camera_moves must be a sequence"),
        ({"occluders": (CameraConfig(),)}, r"occluders\[0\] must be a OccluderConfig"),
    ],
)
def test_world_config_disturbance_errors(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        WorldConfig(**kwargs)


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (OccluderConfig, {"shape": "sphere"}, "occluder.shape"),
        (OccluderConfig, {"size": (0.1, 0.1)}, r"box must be 3 half-extents"),
        (OccluderConfig, {"shape": "capsule", "size": (0.1, 0.1, 0.1)}, "radius, half-length"),
        (OccluderConfig, {"size": (0.1, 0.0, 0.1)}, r"occluder.size must be > 0"),
        (OccluderConfig, {"rgba": (1.0, 0.5, 0.2, 2.0)}, "occluder.rgba"),
        (OccluderConfig, {"position": (0.0, np.nan, 0.0)}, "occluder.position must be finite"),
        (CameraMoveConfig, {"time": -0.1}, "camera_move.time"),
        (CameraMoveConfig, {"rotation_deg": (0, 190, 0)}, "shorter than 180"),
        (CameraMoveConfig, {"rotation_frame": "tool"}, "rotation_frame"),
        (CameraMoveConfig, {"camera": True}, "camera_move.camera"),
        (CameraMoveConfig, {"translation": (1, 2)}, "camera_move.translation"),
    ],
)
def test_disturbance_config_errors(cls: type, kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        cls(**kwargs)
    with pytest.raises(ConfigError, match="unknown key"):
        cls.from_dict({"colour": 1})


def test_rotation_helpers_agree() -> None:
    e = np.array([20.0, -35.0, 110.0])
    R = euler_xyz_deg_to_matrix(e)
    Rx = rotvec_deg_to_matrix([e[0], 0, 0])
    Ry = rotvec_deg_to_matrix([0, e[1], 0])
    Rz = rotvec_deg_to_matrix([0, 0, e[2]])
    np.testing.assert_allclose(R, Rx @ Ry @ Rz, atol=1e-12)  # intrinsic x-y-z
    np.testing.assert_allclose(matrix_to_euler_xyz_deg(R), e, atol=1e-9)
    q = matrix_to_quat(R)
    assert q[0] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)


# ------------------------------------------------------------------- camera moves


def test_camera_move_keeps_ground_truth_on_the_rendered_cable(nominal: CableWorld) -> None:
    w = nominal
    w.reset()
    T0 = w.camera_pose()
    px0 = w.centreline_px()
    img0 = w.render()
    assert _on_cable(w) >= 0.95
    T1 = w.move_camera(0, translation=(0.03, -0.02, 0.01), rotation_deg=(2.0, 4.0, -3.0))
    np.testing.assert_allclose(w.camera_pose(), T1, atol=1e-9)
    np.testing.assert_allclose(T1[:3, 3], T0[:3, 3] + [0.03, -0.02, 0.01], atol=1e-12)
    # rotation about the camera's own axes: R1 = R0 dR
    np.testing.assert_allclose(T1[:3, :3], T0[:3, :3] @ rotvec_deg_to_matrix([2, 4, -3]), 1e-9)
    px1 = w.centreline_px()
    assert np.sqrt(np.mean(np.sum((px1 - px0) ** 2, axis=1))) > 20.0  # the view changed
    assert np.mean(np.abs(w.render().astype(int) - img0.astype(int))) > 1.0
    assert _on_cable(w) >= 0.95  # ... and the ground truth follows the rendered cable
    assert w.n_camera_moves == 1
    # the pose persists through stepping and accumulates
    w.step(np.zeros(6))
    np.testing.assert_allclose(w.camera_pose(), T1, atol=1e-9)
    w.move_camera(0, rotation_deg=(0.0, 0.0, 5.0), rotation_frame="world")
    T2 = w.camera_pose()
    np.testing.assert_allclose(T2[:3, :3], rotvec_deg_to_matrix([0, 0, 5]) @ T1[:3, :3], 1e-9)
    np.testing.assert_allclose(T2[:3, 3], T1[:3, 3], atol=1e-12)  # about the camera centre
    assert _on_cable(w) >= 0.95
    np.testing.assert_allclose(w.configured_camera_pose(), T0, atol=1e-12)
    # reset restores the configured pose
    w.reset()
    np.testing.assert_allclose(w.camera_pose(), T0, atol=1e-12)
    np.testing.assert_array_equal(w.centreline_px(), px0)
    np.testing.assert_array_equal(w.render(), img0)
    assert w.n_camera_moves == 0


def test_camera_pan_right_shifts_the_image_left(nominal: CableWorld) -> None:
    nominal.reset()
    px0 = nominal.centreline_px()
    nominal.move_camera(rotation_deg=(0.0, 5.0, 0.0))  # pan right (about image y, down)
    shift = nominal.centreline_px() - px0
    f = nominal.camera_intrinsics()[0, 0]
    assert np.all(shift[:, 0] < 0)
    assert np.median(shift[:, 0]) == pytest.approx(-f * np.tan(np.radians(5.0)), rel=0.25)
    nominal.reset()


def test_set_camera_pose_and_move_errors(nominal: CableWorld) -> None:
    nominal.reset()
    with pytest.raises(ShapeError, match="rigid transform"):
        nominal.set_camera_pose(0, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ShapeError, match="4x4"):
        nominal.set_camera_pose(0, np.eye(3))
    with pytest.raises(ShapeError, match="translation"):
        nominal.move_camera(0, translation=(0.0, 0.0))
    with pytest.raises(ConfigError, match="180"):
        nominal.move_camera(0, rotation_deg=(0.0, 200.0, 0.0))
    with pytest.raises(ConfigError, match="rotation_frame"):
        nominal.move_camera(0, rotation_frame="tool")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="unknown camera"):
        nominal.move_camera("side")
    assert nominal.n_camera_moves == 0


def test_scheduled_camera_move_happens_once_at_its_time() -> None:
    mv = CameraMoveConfig(time=0.5, translation=(0.0, 0.02, 0.0), rotation_deg=(3.0, 0, 0))
    cfg = WorldConfig(camera_moves=(mv,), settle_time=1.0)
    with CableWorld(cfg) as w:
        T0 = w.camera_pose()
        while w.time < 0.5 - 1e-9:
            np.testing.assert_array_equal(w.camera_pose(), T0)
            w.step(np.zeros(6))
        assert w.n_camera_moves == 1
        T1 = w.camera_pose()
        np.testing.assert_allclose(T1[:3, 3], T0[:3, 3] + [0.0, 0.02, 0.0], atol=1e-12)
        w.step(np.zeros(6), dt=1.0)
        assert w.n_camera_moves == 1
        np.testing.assert_array_equal(w.camera_pose(), T1)
        w.reset()
        np.testing.assert_allclose(w.camera_pose(), T0, atol=1e-12)
        for _ in range(20):
            w.step(np.zeros(6))
        np.testing.assert_array_equal(w.camera_pose(), T1)  # re-armed, deterministic


# ---------------------------------------------------------------------- post drift


def test_post_drift_moves_the_clamped_end_and_stays_stable() -> None:
    v = np.array([-0.003, 0.004, 0.0])  # 5 mm/s
    start = 2.0
    cfg = WorldConfig(post_drift=tuple(v), post_drift_start=start)
    with CableWorld(cfg) as w, CableWorld() as ref:
        post0 = w.post_position()
        end0 = w.cable_vertices()[-1].copy()
        np.testing.assert_array_equal(w.centreline_3d(), ref.centreline_3d())  # reset: no drift
        lo, hi = w.velocity_limits()
        motion = RandomMotion(lo, hi, *w.position_limits(), seed=7, p_burst=0.2)
        L = cfg.cable.length
        worst_speed = 0.0
        while w.time < 30.0 - 1e-9:
            w.step(0.5 * motion(w.time, w.q))
            drift_t = max(0.0, w.time - start)
            np.testing.assert_allclose(w.post_position(), post0 + v * drift_t, atol=1e-9)
            worst_speed = max(worst_speed, float(np.abs(w.data.qvel[w._cable_dofs]).max()))
        verts = w.cable_vertices()
        # the far end followed the post (the clamp is a soft weld: ~1 mm)
        assert np.linalg.norm(verts[-1] - (end0 + v * (30.0 - start))) < 2e-3
        assert abs(np.sum(np.linalg.norm(np.diff(verts, axis=0), axis=1)) - L) < 1e-3 * L
        assert worst_speed < 50.0
        assert w.n_drift_limited == 0
        w.reset()
        np.testing.assert_array_equal(w.post_position(), post0)
        np.testing.assert_array_equal(w.cable_vertices()[-1], end0)


def test_post_drift_is_held_back_before_the_cable_is_taut() -> None:
    cfg = WorldConfig(post_drift=(0.1, 0.0, 0.0), settle_time=1.0)
    with CableWorld(cfg) as w:
        max_reach = cfg.cable.max_stretch * cfg.cable.length
        w.step(np.zeros(6), dt=3.5)  # 0.35 m of drift wanted, ~0.22 m possible
        assert w.n_drift_limited > 0
        gap = np.linalg.norm(w.post_position() - w.fk()[:3, 3])
        assert max_reach - 0.002 < gap <= max_reach + 1e-9
        assert w.state()["n_drift_limited"] == w.n_drift_limited


def test_free_end_has_no_post(nominal: CableWorld) -> None:
    with CableWorld(WorldConfig(cable=CableConfig(end="free"), settle_time=0.2)) as w:
        with pytest.raises(ConfigError, match="no post"):
            w.post_position()
    np.testing.assert_allclose(
        nominal.post_position(),
        nominal.fk(nominal.config.q0)[:3, 3] + nominal.config.cable.post_offset,
        atol=1e-9,
    )


# ------------------------------------------------------------------ perturbed cable


def test_perturbed_scales_the_cable_and_validates() -> None:
    base = WorldConfig()
    p = perturbed(base, stiffness_scale=2.0, length_scale=1.2)
    c0, c = base.cable, p.cable
    assert c.young_modulus == pytest.approx(2 * c0.young_modulus)
    assert c.shear_modulus == pytest.approx(2 * c0.shear_modulus)
    assert c.length == pytest.approx(1.2 * c0.length)
    assert c.mass == pytest.approx(1.2 * c0.mass)
    np.testing.assert_allclose(c.post_offset, np.array(c0.post_offset) * 1.2)
    assert c.armature == pytest.approx(c0.armature * 2 / 1.2)
    assert p.cameras == base.cameras and p.q0 == base.q0
    assert perturbed(base) == base
    kept = perturbed(base, length_scale=1.1, scale_post_offset=False, scale_mass=False)
    assert kept.cable.post_offset == c0.post_offset and kept.cable.mass == c0.mass
    with pytest.raises(ConfigError, match="stiffness_scale"):
        perturbed(base, stiffness_scale=0.0)
    with pytest.raises(ConfigError, match=r"length_scale must be in \[0.1, 10"):
        perturbed(base, length_scale=20.0)
    with pytest.raises(ConfigError, match=r"invalid cable.*post_offset"):
        perturbed(base, length_scale=0.6, scale_post_offset=False)
    assert WorldConfig.from_dict(json.loads(json.dumps(p.to_dict()))) == p


@pytest.mark.parametrize(("ks", "ls"), [(3.0, 1.0), (0.4, 1.15), (8.0, 0.85)])
def test_perturbed_cable_settles_stably_to_a_different_shape(
    nominal: CableWorld, ks: float, ls: float
) -> None:
    nominal.reset()
    home, home_px = nominal.centreline_3d(), nominal.centreline_px()
    cfg = perturbed(nominal.config, stiffness_scale=ks, length_scale=ls)
    with CableWorld(cfg) as w:
        a = w.centreline_3d()
        # a different shape (stiffness alone changes it least: ~4 px RMS for 3x)
        assert np.abs(a - home).max() > 0.005
        assert np.sqrt(np.mean(np.sum((w.centreline_px() - home_px) ** 2, axis=1))) > 3.0
        w.settle(0.5)
        assert np.abs(w.centreline_3d() - a).max() < 5e-4  # settled at reset
        lo, hi = w.velocity_limits()
        motion = RandomMotion(lo, hi, *w.position_limits(), seed=3, p_burst=0.3)
        while w.time < 4.0:
            w.step(motion(w.time, w.q))
        v = w.cable_vertices()
        assert abs(np.sum(np.linalg.norm(np.diff(v, axis=0), axis=1)) - cfg.cable.length) < 1e-3
        assert float(np.abs(w.data.qvel[w._cable_dofs]).max()) < 50.0


# ------------------------------------------------------------------------ occluders


def test_occluder_hides_about_the_requested_fraction(nominal: CableWorld) -> None:
    nominal.reset()
    n0 = int(_cable_mask(nominal.render()).sum())
    occ = occluder_hiding(nominal, fraction=0.2, where=0.5)
    assert occluder_hiding(nominal.config, fraction=0.2, where=0.5) == occ  # config == world
    cfg = dataclasses.replace(nominal.config, occluders=(occ,))
    with CableWorld(cfg) as w:
        # purely visual: the physics is bit-identical
        np.testing.assert_array_equal(w.centreline_3d(), nominal.centreline_3d())
        gid = w.model.geom("occluder_0").id
        assert w.model.geom_contype[gid] == 0 and w.model.geom_conaffinity[gid] == 0
        mask = _cable_mask(w.render())
        hidden = 1.0 - mask.sum() / n0
        assert 0.1 <= hidden <= 0.3, hidden
        # the hidden part is around the middle of the cable, the ends stay visible
        px = w.centreline_px()
        rows, cols = np.round(px[:, 1]).astype(int), np.round(px[:, 0]).astype(int)
        on = mask[rows, cols]
        n = len(px)
        assert not on[n // 2]
        assert on[1 : n // 4].all() and on[3 * n // 4 : -1].all()
        # the occluder itself is not segmented as cable and is far from it
        assert np.linalg.norm(np.array(occ.position) - w.centreline_3d(), axis=1).min() > 0.1
        # the camera still sees the rest after stepping (static world geom)
        w.step(np.full(6, 0.1))
        assert _cable_mask(w.render()).sum() > 0.5 * n0


@pytest.mark.parametrize(("fraction", "where"), [(0.1, 0.25), (0.3, 0.8), (0.2, 0.0)])
def test_occluder_fraction_grows_with_the_request(
    nominal: CableWorld, fraction: float, where: float
) -> None:
    nominal.reset()
    n0 = int(_cable_mask(nominal.render()).sum())
    occ = occluder_hiding(nominal, fraction=fraction, where=where)
    with CableWorld(dataclasses.replace(nominal.config, occluders=(occ,))) as w:
        hidden = 1.0 - _cable_mask(w.render()).sum() / n0
    assert 0.4 * fraction <= hidden <= 1.6 * fraction, (fraction, where, hidden)


def test_occluder_hiding_errors(nominal: CableWorld) -> None:
    for kwargs, match in (
        ({"fraction": 0.0}, "fraction"),
        ({"fraction": 1.5}, "fraction"),
        ({"where": -0.1}, "where"),
        ({"where": 2.0}, "where"),
        ({"depth_fraction": 0.95}, "depth_fraction"),
        ({"margin_px": -1.0}, "margin_px"),
        ({"thickness": 0.0}, "thickness"),
        ({"camera": "side"}, "unknown camera"),
    ):
        with pytest.raises(ConfigError, match=match):
            occluder_hiding(nominal, **kwargs)
    with pytest.raises(ConfigError, match="world_or_config"):
        occluder_hiding("world")  # type: ignore[arg-type]


def test_capsule_occluder_builds_and_renders() -> None:
    occ = OccluderConfig(shape="capsule", position=(0.6, 0.0, 0.7), size=(0.02, 0.1))
    with CableWorld(WorldConfig(occluders=(occ,), settle_time=0.2)) as w:
        assert w.model.geom("occluder_0").size[:2].tolist() == pytest.approx([0.02, 0.1])
        assert w.render().shape == (480, 640, 3)


# ---------------------------------------------------------------------- performance
