"""MJCF (MuJoCo XML) of the default scene, generated from a :class:`WorldConfig`.

The arm bodies are built from the UR5e standard DH parameters at the home configuration
``q0`` (every joint has ``ref = q0[i]``, so MuJoCo's reference pose ``qpos0`` is home). The
cable is a chain of capsule bodies on spring ball joints (``CableConfig.model = "chain"``,
MuJoCo 3 and 4; see :func:`_cable_chain_xml`), created inside the gripper body (its first
segment is rigid in the gripper); under MuJoCo 3 it can instead be the
``<composite type="cable">`` with the ``mujoco.elasticity.cable`` plugin that it reproduces.
Its initial vertices trace a smooth bow from the gripper to the post; the stress-free shape is
straight, so the settled shape is the elastic equilibrium under gravity. Compile a scene with
:meth:`SceneInfo.compile` (the chain's initial bow is set there). The far end
is welded to the post (``cable.end == "post"``) or left free. The post is a *mocap* body, so
the world can move it at runtime (``WorldConfig.post_drift``); while it stays put it behaves
exactly like a static body (bit-identical trajectories). Occluders
(``WorldConfig.occluders``) are static world geoms that never collide.

Contacts are disabled: the arm is kinematic, the cable hangs clear of the floor and the arm,
and contact-free physics is both faster and free of stiff contact impulses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.robot.kinematics import dh_transform
from shapeservo.robot.ur5e import JOINT_NAMES, UR5E
from shapeservo.sim.config import CameraConfig, OccluderConfig, WorldConfig
from shapeservo.sim.rotations import euler_xyz_deg_to_matrix, matrix_to_quat

#: Name prefix of the cable composite (bodies are ``cable_B_first`` ... ``cable_B_last``).
CABLE_PREFIX = "cable_"
#: Major version of the MuJoCo in use (the cable composite exists only before 4).
_MUJOCO_MAJOR = int(mujoco.__version__.split(".")[0])
#: Name of the weld equality clamping the far end to the post.
POST_WELD = "post_clamp"
#: Name prefix of the occluder geoms (``occluder_0``, ``occluder_1``, ...).
OCCLUDER_PREFIX = "occluder_"
#: Colours (RGBA) of the scene; neutral greys/blues so a hue threshold isolates the cable.
ARM_RGBA = (0.62, 0.66, 0.74, 1.0)
JOINT_RGBA = (0.28, 0.32, 0.42, 1.0)
GRIPPER_RGBA = (0.25, 0.25, 0.28, 1.0)
POST_RGBA = (0.38, 0.40, 0.45, 1.0)
FLOOR_RGBA = (0.52, 0.55, 0.60, 1.0)

LINK_RADIUS = 0.038
#: Rotor inertia of the arm joints (kg m^2): large, so the cable cannot accelerate the arm
#: within a physics step (its joint positions are then overwritten kinematically anyway).
ARM_ARMATURE = 100.0
JOINT_RADIUS = 0.048


@dataclass(frozen=True)
class SceneInfo:
    """Names and geometry of a generated scene.

    Attributes
    ----------
    xml : str
        The MJCF text.
    joint_names : tuple of str
        The six arm joints, base to wrist.
    flange_body, tool_site : str
        Body name of the tool flange (DH frame 6) and site at the gripper end of the cable.
    post_body : str or None
        Body the far end is welded to (``None`` when the end is free).
    vertices : ndarray, shape (n_segments + 1, 3)
        Initial cable vertices (m, world frame) at the home configuration.
    tool : ndarray, shape (4, 4)
        Flange -> gripper (tool) transform.
    cable_joints : tuple of str
        Ball joints of the chain cable (empty for the composite).
    cable_qpos0 : ndarray, shape (len(cable_joints), 4)
        Their initial orientations (w x y z): the bow, relative to the straight rest pose.
        MJCF cannot state a ball joint's ``qpos0``; :meth:`compile` sets it.
    """

    xml: str
    joint_names: tuple[str, ...]
    flange_body: str
    tool_site: str
    post_body: str | None
    vertices: NDArray[np.float64]
    tool: NDArray[np.float64]
    cable_joints: tuple[str, ...] = ()
    cable_qpos0: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))

    def compile(self) -> mujoco.MjModel:
        """The scene's model: :attr:`xml` compiled, with the chain cable's initial bow.

        The chain's bodies are defined straight (its stress-free pose, the ball joints'
        spring reference). This sets ``qpos0`` of the cable joints to the initial bow, then
        recomputes what MuJoCo derives from ``qpos0`` as its compiler would have done for a
        model defined in that pose: the constants of ``mj_setConst`` and the relative pose
        of the weld to the post (the composite's model defines both at the bow).
        """
        try:
            model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:  # pragma: no cover - a bug in the generator
            raise ConfigError(f"MuJoCo rejected the generated scene: {exc}") from exc
        if not self.cable_joints:
            return model
        for name, quat in zip(self.cable_joints, self.cable_qpos0, strict=True):
            adr = int(model.jnt_qposadr[model.joint(name).id])
            model.qpos0[adr : adr + 4] = quat
        data = mujoco.MjData(model)
        mujoco.mj_setConst(model, data)
        if self.post_body is not None:
            # (mj_setConst of MuJoCo 3.17 and 4.1 also does this; older ones may not)
            data.qpos[:] = model.qpos0
            mujoco.mj_kinematics(model, data)
            eq = model.equality(POST_WELD).id
            b1, b2 = int(model.eq_obj1id[eq]), int(model.eq_obj2id[eq])
            R1 = data.xmat[b1].reshape(3, 3)
            model.eq_data[eq, 3:6] = R1.T @ (data.xpos[b2] - data.xpos[b1])
            model.eq_data[eq, 6:10] = _quat_mul(_quat_conj(data.xquat[b1]), data.xquat[b2])
        return model


def tool_transform(tool_length: float) -> NDArray[np.float64]:
    """Flange -> tool transform: a translation of ``tool_length`` (m) along the flange ``z``."""
    T = np.eye(4)
    T[2, 3] = tool_length
    return T


def _fmt(v: NDArray[np.float64] | tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def _mat2quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix -> unit quaternion (w, x, y, z)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q


def _polyline_length(p: NDArray[np.float64]) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def resample_polyline(p: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Resample a polyline (M x D) to ``n`` points equally spaced in arc length."""
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0.0:
        return np.repeat(p[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, p[:, k]) for k in range(p.shape[1])], axis=1)


def initial_vertices(
    start: NDArray[np.float64],
    end: NDArray[np.float64],
    length: float,
    n_segments: int,
    sag: str = "down",
) -> NDArray[np.float64]:
    """Vertices of a smooth bow of arc length ``length`` from ``start`` to ``end`` (m).

    The curve is ``start + tau (end - start) + b sin^2(pi tau) n`` with ``n`` the unit vector
    of world ``-z`` (``sag="down"``) or ``+z`` orthogonal to the chord; ``b`` is found by
    bisection so that the ``n_segments``-segment polyline has the requested length. Both end
    tangents are along the chord.
    """
    chord = end - start
    dist = float(np.linalg.norm(chord))
    c = chord / dist
    g = np.array([0.0, 0.0, -1.0 if sag == "down" else 1.0])
    nrm = g - np.dot(g, c) * c
    if np.linalg.norm(nrm) < 1e-6:  # vertical chord: bow sideways
        nrm = np.array([1.0, 0.0, 0.0]) - c[0] * c
    nrm /= np.linalg.norm(nrm)
    tau = np.linspace(0.0, 1.0, 2001)[:, None]

    def verts(b: float) -> NDArray[np.float64]:
        dense = start + tau * chord + b * np.sin(np.pi * tau) ** 2 * nrm
        return resample_polyline(dense, n_segments + 1)

    lo, hi = 0.0, length
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if _polyline_length(verts(mid)) < length:
            lo = mid
        else:
            hi = mid
    return verts(0.5 * (lo + hi))


def camera_xyaxes(cam: CameraConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Camera ``x`` (image right) and ``y`` (image up) axes in the world frame."""
    pos, look, up = np.array(cam.position), np.array(cam.lookat), np.array(cam.up)
    fwd = (look - pos) / np.linalg.norm(look - pos)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    yax = np.cross(right, fwd)
    return right, yax


def build_scene(config: WorldConfig) -> SceneInfo:
    """Generate the MJCF of the scene described by ``config``.

    Returns
    -------
    SceneInfo
        The XML and the names/geometry needed to drive and observe it.
    """
    cable = config.cable
    q0 = np.array(config.q0)
    tool = tool_transform(config.tool_length)
    T_tool = UR5E.fk(q0, tool)
    start = T_tool[:3, 3]
    end = start + np.array(cable.post_offset)
    verts_world = initial_vertices(start, end, cable.length, cable.n_segments, cable.initial_sag)
    # Composite vertices are expressed in the frame of the body that holds it (the tool).
    R, p = T_tool[:3, :3], T_tool[:3, 3]
    verts_tool = (verts_world - p) @ R
    arm_xml, chain = _arm_xml(config, q0, verts_tool)
    post_xml, equality_xml = _post_xml(end, verts_world) if cable.end == "post" else ("", "")
    xml = _mujoco_xml(config, arm_xml, post_xml, equality_xml, chain)
    return SceneInfo(
        xml=xml,
        joint_names=JOINT_NAMES,
        flange_body="flange",
        tool_site="tool_site",
        post_body="post" if cable.end == "post" else None,
        vertices=verts_world,
        tool=tool,
        cable_joints=() if chain is None else chain.joints,
        cable_qpos0=np.zeros((0, 4)) if chain is None else chain.qpos0,
    )


_IND = "    "


def _arm_xml(
    config: WorldConfig, q0: NDArray[np.float64], verts_tool: NDArray[np.float64]
) -> tuple[str, _CableXml | None]:
    """The arm's nested bodies, the flange with the gripper, the tool and the cable it holds
    (``None`` for the composite cable, else its chain)."""
    lines, A_prev = _link_bodies_xml(config, q0, depth=2)
    depth = 2 + 6
    # flange (DH frame 6) with the gripper and the cable
    pos, quat = A_prev[:3, 3], _mat2quat(A_prev[:3, :3])
    lines.append(
        f"{_IND * depth}<body name='flange' pos='{_fmt(pos)}' quat='{_fmt(quat)}' gravcomp='1'>"
    )
    depth += 1
    tl = config.tool_length
    gl = max(tl, 0.02)
    lines.append(
        f"{_IND * depth}<geom type='box' pos='0 0 {gl / 2:.6g}' size='0.03 0.045 {gl / 2:.6g}' "
        f"rgba='{_fmt(GRIPPER_RGBA)}' mass='0.1'/>"
    )
    lines.append(f"{_IND * depth}<body name='tool' pos='0 0 {tl:.9g}' gravcomp='1'>")
    depth += 1
    lines.append(f"{_IND * depth}<site name='tool_site' size='0.005' group='5'/>")
    if config.cable.model == "composite":
        if _MUJOCO_MAJOR >= 4:
            raise ConfigError(
                f"cable.model = 'composite' needs MuJoCo 3 (the composite and its elasticity "
                f"plugin were removed in MuJoCo 4), found MuJoCo {mujoco.__version__}; "
                "use cable.model = 'chain'"
            )
        chain = None
        lines.append(_cable_composite_xml(config, verts_tool, _IND * depth))
    else:
        chain = _cable_chain_xml(config, verts_tool, _IND * depth)
        lines.append(chain.xml)
    for _ in range(8):
        depth -= 1
        lines.append(f"{_IND * depth}</body>")
    return "\n".join(lines), chain


def _link_bodies_xml(
    config: WorldConfig, q0: NDArray[np.float64], depth: int
) -> tuple[list[str], NDArray[np.float64]]:
    """The six link bodies, opened and left open (nested from ``depth``): body k has DH frame
    k-1 at home and joint k about its z. Also the pose of frame 6 in body 6 (at home)."""
    lines: list[str] = []
    A_prev = np.eye(4)  # pose of body k relative to body k-1 (at home)
    for k in range(6):
        name = JOINT_NAMES[k]
        pos, quat = A_prev[:3, 3], _mat2quat(A_prev[:3, :3])
        lines.append(
            f"{_IND * depth}<body name={quoteattr(name)} pos='{_fmt(pos)}' "
            f"quat='{_fmt(quat)}' gravcomp='1'>"
        )
        depth += 1
        lines.append(
            f"{_IND * depth}<joint name={quoteattr(name)} type='hinge' axis='0 0 1' "
            f"ref='{q0[k]:.12g}' armature='{ARM_ARMATURE}' damping='0' "
            f"range='{config.q_min[k]:.12g} {config.q_max[k]:.12g}'/>"
        )
        # joint housing along the joint axis
        lines.append(
            f"{_IND * depth}<geom type='cylinder' size='{JOINT_RADIUS} 0.06' "
            f"rgba='{_fmt(JOINT_RGBA)}' mass='0.1'/>"
        )
        A = dh_transform(q0[k], UR5E.d[k], UR5E.a[k], UR5E.alpha[k])
        # In body k's frame, frame k is at A(q0) (constant: body k rotates with joint k).
        p1 = np.array([0.0, 0.0, UR5E.d[k]])
        p2 = A[:3, 3]
        for a, b in ((np.zeros(3), p1), (p1, p2)):
            if np.linalg.norm(b - a) > 1e-6:
                lines.append(
                    f"{_IND * depth}<geom type='capsule' fromto='{_fmt(a)} {_fmt(b)}' "
                    f"size='{LINK_RADIUS}' rgba='{_fmt(ARM_RGBA)}' mass='0.1'/>"
                )
        A_prev = A
    return lines, A_prev


def _post_xml(end: NDArray[np.float64], verts_world: NDArray[np.float64]) -> tuple[str, str]:
    """The clamp post at ``end`` (m, a mocap body) and the weld of the cable's last body to
    it: ``(body xml, equality xml)``."""
    h = float(end[2])
    last_dir = verts_world[-1] - verts_world[-2]
    last_dir /= np.linalg.norm(last_dir)
    post_xml = (
        f"    <body name='post' pos='{_fmt(end)}' mocap='true'>\n"
        f"      <geom type='cylinder' pos='{_fmt(0.03 * last_dir - [0, 0, h / 2])}' "
        f"size='0.02 {max(h / 2 - 0.02, 0.01):.6g}' rgba='{_fmt(POST_RGBA)}'/>\n"
        f"      <geom type='box' pos='{_fmt(0.03 * last_dir)}' size='0.03 0.03 0.03' "
        f"rgba='{_fmt(POST_RGBA)}'/>\n"
        "    </body>"
    )
    equality_xml = (
        "  <equality>\n"
        f"    <weld name='{POST_WELD}' body1='{CABLE_PREFIX}B_last' body2='post' "
        "solref='0.01 1'/>\n"
        "  </equality>"
    )
    return post_xml, equality_xml


def _cameras_xml(cameras: tuple[CameraConfig, ...]) -> str:
    """One ``<camera>`` per camera, looking at its ``lookat`` point."""
    out = []
    for cam in cameras:
        xa, ya = camera_xyaxes(cam)
        out.append(
            f"    <camera name={quoteattr(cam.name)} pos='{_fmt(cam.position)}' "
            f"xyaxes='{_fmt(xa)} {_fmt(ya)}' fovy='{cam.fovy:.9g}'/>"
        )
    return "\n".join(out)


def _mujoco_xml(
    config: WorldConfig, arm_xml: str, post_xml: str, equality_xml: str, chain: _CableXml | None
) -> str:
    """The whole model: options, rendering, lights, floor, cameras, arm, post, occluders."""
    occluder_xml = "\n".join(occluder_geom_xml(i, o) for i, o in enumerate(config.occluders))
    offw = max(c.width for c in config.cameras)
    offh = max(c.height for c in config.cameras)
    extension_xml = (
        '  <extension>\n    <plugin plugin="mujoco.elasticity.cable"/>\n  </extension>\n'
        if chain is None
        else ""
    )
    return f"""<mujoco model="shapeservo_cable_world">
  <compiler angle="radian" autolimits="true"/>
{extension_xml}  <option timestep="{config.timestep:.9g}" integrator="implicitfast" solver="CG"
          jacobian="dense"
          gravity="0 0 {-config.gravity:.9g}">
    <flag contact="disable" energy="disable"/>
  </option>
  <visual>
    <global offwidth="{offw}" offheight="{offh}"/>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="6"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0.05 0.05 0.05"/>
    <rgba haze="0 0 0 0" fog="0 0 0 0"/>
  </visual>
  <worldbody>
    <light directional="true" pos="0 0 3" dir="0 0.3 -1" castshadow="false"
           diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <geom name="floor" type="plane" size="2 2 0.5" rgba="{_fmt(FLOOR_RGBA)}"/>
    <geom name="robot_base" type="cylinder" pos="0 0 0.04" size="0.07 0.04"
          rgba="{_fmt(JOINT_RGBA)}"/>
{_cameras_xml(config.cameras)}
{arm_xml}
{post_xml}
{occluder_xml}
  </worldbody>
{equality_xml}
{"" if chain is None else chain.extra_xml}
</mujoco>
"""


def occluder_geom_xml(index: int, occ: OccluderConfig) -> str:
    """MJCF ``<geom>`` of occluder ``index`` (named ``occluder_<index>``): massless, no contact."""
    quat = matrix_to_quat(euler_xyz_deg_to_matrix(occ.euler_deg))
    return (
        f"    <geom name='{OCCLUDER_PREFIX}{index}' type='{occ.shape}' pos='{_fmt(occ.position)}' "
        f"quat='{_fmt(quat)}' size='{_fmt(occ.size)}' rgba='{_fmt(occ.rgba)}' "
        "contype='0' conaffinity='0' mass='0'/>"
    )


def _fmt17(v: NDArray[np.float64] | tuple[float, ...] | list[float]) -> str:
    """Round-trip precision, for the cable frames (the composite computed them in double)."""
    return " ".join(f"{float(x):.17g}" for x in np.ravel(v))


def _quat_mul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    res = np.zeros(4)
    mujoco.mju_mulQuat(res, np.ascontiguousarray(a, float), np.ascontiguousarray(b, float))
    return res


def _quat_conj(q: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def cable_frames(verts: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Segment frames of a cable polyline, as MuJoCo's cable composite builds them.

    The frame of segment ``k`` has ``x`` along the edge ``v[k+1] - v[k]``. The first normal
    is ``b x t`` with the binormal ``b = t0 x t1``; each next normal is the previous one
    parallel-transported (rotated about ``t_prev x t`` by the angle between the edges), which
    is the discrete Bishop frame of MuJoCo 3's ``mjuu_updateFrame``.

    Parameters
    ----------
    verts : ndarray, shape (n + 1, 3)
        Vertices (m) in the frame of the body holding the cable.

    Returns
    -------
    quats : ndarray, shape (n, 4)
        Frame orientations (w, x, y, z) in the holder frame.
    lengths : ndarray, shape (n,)
        Edge lengths (m).
    """
    edges = np.diff(verts, axis=0)
    lengths = np.linalg.norm(edges, axis=1)
    tang = edges / lengths[:, None]
    quats = np.zeros((len(edges), 4))
    normal = np.zeros(3)
    for k, t in enumerate(tang):
        if k == 0:
            b = np.cross(t, tang[1] if len(tang) > 1 else t)
            if np.linalg.norm(b) < 1e-12:  # straight start: any normal orthogonal to t
                b = np.cross(t, [0.0, 0.0, 1.0] if abs(t[2]) < 0.9 else [1.0, 0.0, 0.0])
            b /= np.linalg.norm(b)
            normal = np.cross(b, t)
        else:
            axis = np.cross(tang[k - 1], t)
            s = float(np.linalg.norm(axis))
            angle = math.atan2(s, float(np.dot(tang[k - 1], t)))
            if s > 0.0:
                axis /= s
                # Rodrigues rotation of the normal about the vertex binormal
                normal = (
                    normal * math.cos(angle)
                    + np.cross(axis, normal) * math.sin(angle)
                    + axis * np.dot(axis, normal) * (1.0 - math.cos(angle))
                )
        normal /= np.linalg.norm(normal)
        b = np.cross(t, normal)
        b /= np.linalg.norm(b)
        quats[k] = _mat2quat(np.column_stack([t, normal, b]))
    return quats, lengths


@dataclass(frozen=True)
class _CableXml:
    xml: str
    extra_xml: str
    joints: tuple[str, ...]
    qpos0: NDArray[np.float64]


def _cable_body_names(n: int) -> list[str]:
    """``B_first, B_1, ..., B_{n-2}, B_last``: the names the cable composite gives."""
    return ["B_first"] + [f"B_{k}" for k in range(1, n - 1)] + ["B_last"]


def _cable_chain_xml(config: WorldConfig, verts_tool: NDArray[np.float64], ind: str) -> _CableXml:
    """The cable as a chain of capsule bodies whose joints carry its elasticity.

    It reproduces MuJoCo 3's ``<composite type="cable" initial="none">`` with the
    ``mujoco.elasticity.cable`` plugin (``flat="true"``): the same bodies, geoms, masses,
    names, initial frames and joint damping/armature, and the plugin's elastic torques. At
    the joint between segments ``k-1`` and ``k`` the plugin applies the torque pair
    ``-/+ R_{k-1} K omega / L`` with ``omega`` the rotation vector of the orientation of
    segment ``k`` relative to ``k-1`` (components in frame ``k-1``), ``K = diag(G J, E I,
    E I)`` and ``L`` the rest distance of the two segment origins; the straight rod is
    stress-free. Here the bodies are defined straight, so a joint's ``qpos`` is that
    relative orientation, and

    * a ball joint spring of ``stiffness = E I / L`` gives the isotropic part,
      ``-E I omega / L``, exactly;
    * when ``G J != E I``, an affine actuator on the joint, with its axis the parent's ``x``
      (``jointinparent``, gear ``(1, 0, 0)``) and bias ``-(G J - E I) / L`` times its length
      ``omega_x``, adds the rest, ``-(G J - E I) omega_x e_x / L``, exactly.

    The initial bow is returned apart (``qpos0``, one quaternion per joint) because MJCF
    cannot state it; :meth:`SceneInfo.compile` sets it.
    """
    cable = config.cable
    n = cable.n_segments
    r = cable.radius
    # the vertices as the composite reads them: 9 significant digits in its XML, parsed as
    # float32 (this brings the frames from 5e-7 to 1e-8 rad of the composite's)
    verts_tool = (
        np.array([[float(f"{x:.9g}") for x in v] for v in verts_tool])
        .astype(np.float32)
        .astype(float)
    )
    quats, lengths = cable_frames(verts_tool)
    # one density for every segment (the composite's geom default): the mass of a nominal
    # segment over MuJoCo's capsule volume
    seg_volume = math.pi * r * r * cable.segment_length + 4.0 / 3.0 * math.pi * r**3
    density = float(f"{(cable.mass / n) / seg_volume:.9g}")
    EI, GJ = cable.bending_stiffness, cable.twist_stiffness
    names = [CABLE_PREFIX + b for b in _cable_body_names(n)]
    rgba = _fmt(cable.rgba)
    lines: list[str] = []
    contacts: list[str] = []
    twist: list[str] = []
    joints: list[str] = []
    qpos0: list[NDArray[np.float64]] = []
    depth = 0
    for k in range(n):
        pad = ind + "  " * depth
        if k == 0:
            pos, quat = verts_tool[0], quats[0]
        else:
            pos, quat = np.array([lengths[k - 1], 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])
        lines.append(f"{pad}<body name='{names[k]}' pos='{_fmt17(pos)}' quat='{_fmt17(quat)}'>")
        jpad = pad + "  "
        jattr = f"damping='{cable.damping:.9g}' armature='{cable.armature:.9g}'"
        if k > 0:
            jname = CABLE_PREFIX + ("J_last" if k == n - 1 else f"J_{k}")
            L = float(lengths[k - 1])
            lines.append(
                f"{jpad}<joint name='{jname}' type='ball' stiffness='{EI / L:.17g}' {jattr}/>"
            )
            joints.append(jname)
            qpos0.append(_quat_mul(_quat_conj(quats[k - 1]), quats[k]))
            if GJ != EI:
                twist.append(
                    f"    <general name='{CABLE_PREFIX}twist_{k}' jointinparent='{jname}' "
                    f"gear='1 0 0 0 0 0' gaintype='fixed' gainprm='0' biastype='affine' "
                    f"biasprm='0 {-(GJ - EI) / L:.17g} 0'/>"
                )
        lines.append(
            f"{jpad}<geom name='{CABLE_PREFIX}G{k}' type='capsule' "
            f"fromto='0 0 0 {lengths[k]:.17g} 0 0' size='{r:.9g}' rgba='{rgba}' "
            f"density='{density:.17g}'/>"
        )
        if k == 0:
            lines.append(f"{jpad}<site name='{CABLE_PREFIX}S_first' pos='0 0 0'/>")
        if k == n - 1:
            lines.append(f"{jpad}<site name='{CABLE_PREFIX}S_last' pos='{lengths[k]:.17g} 0 0'/>")
        if k < n - 1:
            contacts.append(f"    <exclude body1='{names[k]}' body2='{names[k + 1]}'/>")
        depth += 1
    for _ in range(n):
        depth -= 1
        lines.append(f"{ind + '  ' * depth}</body>")
    extra = "  <contact>\n" + "\n".join(contacts) + "\n  </contact>"
    if twist:
        extra += "\n  <actuator>\n" + "\n".join(twist) + "\n  </actuator>"
    return _CableXml(
        xml="\n".join(lines),
        extra_xml=extra,
        joints=tuple(joints),
        qpos0=np.array(qpos0).reshape(-1, 4),
    )


def _cable_composite_xml(config: WorldConfig, verts_tool: NDArray[np.float64], ind: str) -> str:
    """MuJoCo 3's ``<composite type="cable">`` with the ``mujoco.elasticity.cable`` plugin."""
    cable = config.cable
    seg = cable.segment_length
    r = cable.radius
    volume = math.pi * r * r * seg + 4.0 / 3.0 * math.pi * r**3  # MuJoCo's capsule volume
    mass_seg = cable.mass / cable.n_segments
    density = mass_seg / volume
    vtx = "\n".join(f"{ind}    {_fmt(v)}" for v in verts_tool)
    return f"""{ind}<composite prefix="{CABLE_PREFIX}" type="cable" initial="none" vertex="
{vtx}">
{ind}  <plugin plugin="mujoco.elasticity.cable">
{ind}    <config key="twist" value="{cable.shear_modulus:.9g}"/>
{ind}    <config key="bend" value="{cable.young_modulus:.9g}"/>
{ind}    <config key="flat" value="true"/>
{ind}    <config key="vmax" value="0"/>
{ind}  </plugin>
{ind}  <joint kind="main" damping="{cable.damping:.9g}" armature="{cable.armature:.9g}"/>
{ind}  <geom type="capsule" size="{r:.9g}" rgba="{_fmt(cable.rgba)}" density="{density:.9g}"/>
{ind}</composite>"""
