"""UR5e DH kinematics: published values, finite differences, MuJoCo agreement."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import shapeservo.sim  # noqa: F401  (selects the headless GL backend before mujoco renders)
from shapeservo.errors import ConfigError, ShapeError
from shapeservo.robot.kinematics import DHChain, dh_transform, numeric_jacobian, rotation_log
from shapeservo.robot.ur5e import UR5E, fk, jacobian
from shapeservo.sim.config import WorldConfig
from shapeservo.sim.scene import build_scene, tool_transform


def test_zero_configuration_matches_published_ur5e_geometry() -> None:
    # At q = 0 the UR5e is stretched out along -x: x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    T = fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)


def test_dh_transform_is_rz_tz_tx_rx() -> None:
    th, d, a, al = 0.3, 0.2, -0.1, 0.7
    c, s = np.cos, np.sin
    Rz = np.array([[c(th), -s(th), 0, 0], [s(th), c(th), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    Tz = np.eye(4)
    Tz[2, 3] = d
    Tx = np.eye(4)
    Tx[0, 3] = a
    Rx = np.array([[1, 0, 0, 0], [0, c(al), -s(al), 0], [0, s(al), c(al), 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(dh_transform(th, d, a, al), Rz @ Tz @ Tx @ Rx, atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_jacobian_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, 6)
    tool = tool_transform(0.06) if seed % 2 else None
    J = jacobian(q, tool)
    assert J.shape == (6, 6)
    np.testing.assert_allclose(J, numeric_jacobian(UR5E, q, tool, eps=1e-6), atol=1e-7)


def test_jacobian_predicts_small_motion() -> None:
    rng = np.random.default_rng(7)
    q = rng.uniform(-2, 2, 6)
    dq = 1e-5 * rng.standard_normal(6)
    dp = fk(q + dq)[:3, 3] - fk(q)[:3, 3]
    np.testing.assert_allclose(dp, jacobian(q)[:3] @ dq, atol=1e-9)


def test_rotation_log_roundtrip() -> None:
    for w in ([0.1, -0.2, 0.3], [0.0, 0.0, 3.1], [1e-12, 0.0, 0.0]):
        R = np.zeros(9)
        quat = np.zeros(4)
        wv = np.array(w)
        mujoco.mju_axisAngle2Quat(quat, wv / max(np.linalg.norm(wv), 1e-300), np.linalg.norm(wv))
        mujoco.mju_quat2Mat(R, quat)
        np.testing.assert_allclose(rotation_log(R.reshape(3, 3)), wv, atol=1e-9)


def test_fk_matches_mujoco_body_poses() -> None:
    cfg = WorldConfig()
    scene = build_scene(cfg)
    m = mujoco.MjModel.from_xml_string(scene.xml)
    d = mujoco.MjData(m)
    qadr = [m.jnt_qposadr[m.joint(n).id] for n in scene.joint_names]
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # needed by mj_jacSite
        frames = UR5E.frames(q, scene.tool)
        # Body k+1 (link k+1) is DH frame k turned by joint k+1 about its z axis (from home);
        # "flange" is frame 6 and the tool site the tool frame.
        for k, name in enumerate(scene.joint_names):
            b = m.body(name).id
            turn = dh_transform(q[k] - cfg.q0[k], 0.0, 0.0, 0.0)[:3, :3]
            np.testing.assert_allclose(d.xpos[b], frames[k][:3, 3], atol=1e-9)
            np.testing.assert_allclose(d.xmat[b].reshape(3, 3), frames[k][:3, :3] @ turn, atol=1e-9)
        fl = m.body(scene.flange_body).id
        np.testing.assert_allclose(d.xpos[fl], frames[6][:3, 3], atol=1e-9)
        np.testing.assert_allclose(d.xmat[fl].reshape(3, 3), frames[6][:3, :3], atol=1e-9)
        s = m.site(scene.tool_site).id
        np.testing.assert_allclose(d.site_xpos[s], frames[7][:3, 3], atol=1e-9)
        np.testing.assert_allclose(d.site_xmat[s].reshape(3, 3), frames[7][:3, :3], atol=1e-9)
        # MuJoCo's own Jacobian of the tool site agrees with the numpy one.
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, s)
        vadr = [m.jnt_dofadr[m.joint(n).id] for n in scene.joint_names]
        J = jacobian(q, scene.tool)
        np.testing.assert_allclose(jacp[:, vadr], J[:3], atol=1e-9)
        np.testing.assert_allclose(jacr[:, vadr], J[3:], atol=1e-9)


def test_chain_validation() -> None:
    with pytest.raises(ConfigError, match="equal length"):
        DHChain(d=(0.1,), a=(0.0, 0.1), alpha=(0.0,))
    with pytest.raises(ShapeError, match="length 6"):
        fk(np.zeros(5))
    with pytest.raises(ShapeError, match="finite"):
        jacobian([0, 0, 0, 0, 0, np.nan])
    with pytest.raises(ShapeError, match="homogeneous"):
        fk(np.zeros(6), np.zeros((4, 4)))
