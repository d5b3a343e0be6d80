"""The generated scene: the chain cable's rest pose, its elastic torques, and the composite."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.sim import CableConfig, CableWorld, WorldConfig
from shapeservo.sim.scene import CABLE_PREFIX, build_scene

MUJOCO_MAJOR = int(mujoco.__version__.split(".")[0])


def _cable_vertices(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    ids = [i for i in range(m.nbody) if m.body(i).name.startswith(CABLE_PREFIX + "B_")]
    last = m.site(CABLE_PREFIX + "S_last").id
    return np.vstack([d.xpos[ids], d.site_xpos[last]])


def _chain(**cable: float) -> tuple[mujoco.MjModel, list[int]]:
    m = build_scene(WorldConfig(cable=CableConfig(**cable))).compile()
    joints = [j for j in range(m.njnt) if m.joint(j).name.startswith(CABLE_PREFIX)]
    return m, joints


def test_chain_starts_in_the_bow_and_rests_straight() -> None:
    cfg = WorldConfig()
    scene = build_scene(cfg)
    m, joints = _chain()
    assert len(joints) == cfg.cable.n_segments - 1
    assert all(m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL for j in joints)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # qpos0: the initial bow of the scene
    np.testing.assert_allclose(_cable_vertices(m, d), scene.vertices, atol=1e-6)
    # The far end is welded where it starts: no weld violation at qpos0.
    mujoco.mj_forward(m, d)
    assert np.abs(d.efc_pos).max() < 1e-6
    # At the spring reference the rod is straight, of the configured length, stress-free.
    for j in joints:
        adr = m.jnt_qposadr[j]
        d.qpos[adr : adr + 4] = m.qpos_spring[adr : adr + 4]
    mujoco.mj_forward(m, d)
    v = _cable_vertices(m, d)
    sv = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)
    assert sv[1] < 1e-9 * sv[0]
    assert np.sum(np.linalg.norm(np.diff(v, axis=0), axis=1)) == pytest.approx(0.7, rel=1e-6)
    dofs = [m.jnt_dofadr[j] + k for j in joints for k in range(3)]
    assert np.abs(d.qfrc_passive[dofs]).max() < 1e-12


@pytest.mark.parametrize("shear_modulus", [5e6, 2.5e6, 8e6])
def test_chain_joint_torques_are_the_elastic_rod_torques(shear_modulus: float) -> None:
    """At every joint: -(R^T K omega) / L, the torque of MuJoCo 3's cable plugin.

    ``omega`` is the rotation vector of the joint (segment k relative to k - 1, the straight
    rod being the rest), ``K = diag(G J, E I, E I)`` in the parent's frame, ``L`` the rest
    distance of the two segment origins, the torque expressed in the child's frame.
    """
    cable = CableConfig(shear_modulus=shear_modulus)
    K = np.diag([cable.twist_stiffness, cable.bending_stiffness, cable.bending_stiffness])
    m, joints = _chain(shear_modulus=shear_modulus)
    assert m.nu == (0 if shear_modulus == 5e6 else len(joints))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for j in joints:
        w = rng.normal(size=3) * 0.3
        q = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q, w / np.linalg.norm(w), np.linalg.norm(w))
        d.qpos[m.jnt_qposadr[j] : m.jnt_qposadr[j] + 4] = q
    mujoco.mj_forward(m, d)
    for j in joints:
        adr, dof = m.jnt_qposadr[j], m.jnt_dofadr[j]
        q = d.qpos[adr : adr + 4]
        omega, R = np.zeros(3), np.zeros(9)
        mujoco.mju_quat2Vel(omega, q, 1.0)
        mujoco.mju_quat2Mat(R, q)
        L = np.linalg.norm(m.body_pos[m.jnt_bodyid[j]])
        expected = -(R.reshape(3, 3).T @ K @ omega) / L
        got = d.qfrc_passive[dof : dof + 3] + d.qfrc_actuator[dof : dof + 3]
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_cable_model_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"cable\.model"):
        CableConfig(model="flex")  # type: ignore[arg-type]


@pytest.mark.skipif(MUJOCO_MAJOR < 4, reason="MuJoCo 3 has the composite")
def test_composite_needs_mujoco_3() -> None:
    with pytest.raises(ConfigError, match="MuJoCo 3"):
        build_scene(WorldConfig(cable=CableConfig(model="composite")))


@pytest.mark.skipif(MUJOCO_MAJOR >= 4, reason="MuJoCo 4 has no composite cable")
@pytest.mark.parametrize("shear_modulus", [5e6, 2.5e6])
def test_chain_matches_the_composite_cable(shear_modulus: float) -> None:
    """Same bodies and inertias; settled shapes within 0.05 px (measured: 0.013 px, 20 q)."""

    def world(model: str) -> CableWorld:
        return CableWorld(WorldConfig(cable=CableConfig(model=model, shear_modulus=shear_modulus)))

    with world("composite") as a, world("chain") as b:
        ids = [i for i in range(a.model.nbody) if a.model.body(i).name.startswith(CABLE_PREFIX)]
        assert [a.model.body(i).name for i in ids] == [b.model.body(i).name for i in ids]
        np.testing.assert_allclose(a.model.body_mass[ids], b.model.body_mass[ids], rtol=1e-7)
        np.testing.assert_allclose(a.model.body_inertia[ids], b.model.body_inertia[ids], rtol=1e-7)
        np.testing.assert_allclose(a.model.eq_data, b.model.eq_data, atol=1e-9)
        np.testing.assert_allclose(a.centreline_px(), b.centreline_px(), atol=0.05)
        q = a.q + np.array([0.2, -0.1, 0.15, 0.3, -0.3, 0.6])
        a.set_joint_positions(q)
        b.set_joint_positions(q)
        np.testing.assert_allclose(a.centreline_px(), b.centreline_px(), atol=0.05)
        np.testing.assert_allclose(a.centreline_3d(), b.centreline_3d(), atol=1e-4)
