"""Frozen, validated configuration of the simulated world (arm + cable + cameras).

Every field has a default, so ``WorldConfig()`` is the default scene. ``WorldConfig.from_dict``
accepts the nested mapping of a TOML table (unknown keys are errors) and ``to_dict`` returns
the same structure, so ``WorldConfig.from_dict(c.to_dict()) == c``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

import numpy as np

from shapeservo._validate import check_limits, check_positive
from shapeservo.errors import ConfigError

CableEnd = Literal["post", "free"]
CableModel = Literal["chain", "composite"]
#: Largest allowed post drift speed (m/s).
MAX_POST_DRIFT = 0.1


def _floats(value: Any, name: str, size: int | None = None) -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats of the given size, or raise ConfigError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a sequence of numbers, got {value!r}") from exc
    if arr.ndim != 1 or (size is not None and arr.size != size):
        want = f"{size} numbers" if size is not None else "a flat sequence"
        raise ConfigError(f"{name} must be {want}, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


def _tuple_of(value: Any, cls: type, name: str) -> tuple[Any, ...]:
    """``value`` as a tuple of ``cls`` instances (mappings are converted), or ConfigError."""
    if isinstance(value, cls | Mapping):
        value = (value,)
    if isinstance(value, str) or not isinstance(value, list | tuple):
        raise ConfigError(f"{name} must be a sequence of {cls.__name__}, got {value!r}")
    out = tuple(cls.from_dict(v) if isinstance(v, Mapping) else v for v in value)
    for k, v in enumerate(out):
        if not isinstance(v, cls):
            raise ConfigError(f"{name}[{k}] must be a {cls.__name__}, got {type(v).__name__}")
    return out


def _check_keys(cls: type, d: Mapping[str, Any], where: str) -> None:
    if not isinstance(d, Mapping):
        raise ConfigError(f"{where} must be a table/mapping, got {type(d).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ConfigError(f"unknown key(s) in {where}: {unknown}; expected some of {sorted(known)}")


@dataclass(frozen=True)
class CableConfig:
    """Physical parameters of the elastic cable: a chain of rigid capsules with elastic joints.

    Parameters
    ----------
    length : float
        Rest length (m).
    radius : float
        Cross-section radius (m).
    mass : float
        Total mass (kg).
    young_modulus : float
        Young's modulus E (Pa); bending stiffness is ``E * pi r^4 / 4`` (N m^2).
    shear_modulus : float
        Shear modulus G (Pa); twist stiffness is ``G * pi r^4 / 2`` (N m^2).
    damping : float
        Viscous damping of every inter-segment joint (N m s / rad).
    armature : float
        Added rotor inertia of every inter-segment joint (kg m^2); regularises the stiff
        bending modes so the explicit elastic forces stay stable at the physics timestep.
    n_segments : int
        Number of rigid capsule segments.
    rgba : tuple of 4 floats
        Colour in [0, 1]; a saturated colour keeps the cable easy to segment.
    end : {"post", "free"}
        Far end clamped to a fixed post (``"post"``) or free (``"free"``).
    post_offset : tuple of 3 floats
        Position (m, world axes) of the clamped far end relative to the gripper end of the
        cable at the home configuration. Its norm must be smaller than ``length``.
    initial_sag : {"down", "up"}
        Side towards which the initial (pre-settle) shape bows; the settled shape is the
        equilibrium reached from it.
    max_stretch : float
        Reach guard (clamped end only): the arm is stopped for a physics substep rather than
        bring the gripper end farther than ``max_stretch * length`` from the post, because
        pulling an inextensible clamped rod taut makes it singular. In (0.5, 1).
    model : {"chain", "composite"}
        How the cable is built. ``"chain"`` (default, any MuJoCo >= 3.2): capsule bodies
        whose joints carry the bending and twist springs of the discrete elastic rod.
        ``"composite"``: MuJoCo 3's ``<composite type="cable">`` with the
        ``mujoco.elasticity.cable`` plugin, which computes the same torques (MuJoCo 3 only;
        kept for comparison, see docs/world.md).
    """

    length: float = 0.7
    radius: float = 0.008
    mass: float = 0.08
    young_modulus: float = 1.0e7
    shear_modulus: float = 5.0e6
    damping: float = 1.0e-2
    armature: float = 2.0e-5
    n_segments: int = 24
    rgba: tuple[float, float, float, float] = (0.95, 0.35, 0.1, 1.0)
    end: CableEnd = "post"
    post_offset: tuple[float, float, float] = (0.42, 0.0, 0.0)
    initial_sag: Literal["down", "up"] = "down"
    max_stretch: float = 0.92
    model: CableModel = "chain"

    def __post_init__(self) -> None:
        if self.model not in ("chain", "composite"):
            raise ConfigError(f"cable.model must be 'chain' or 'composite', got {self.model!r}")
        for name in ("length", "radius", "mass", "young_modulus", "shear_modulus"):
            object.__setattr__(self, name, check_positive(getattr(self, name), f"cable.{name}"))
        for name in ("damping", "armature"):
            value = check_positive(getattr(self, name), f"cable.{name}", allow_zero=True)
            object.__setattr__(self, name, value)
        if isinstance(self.n_segments, bool) or not isinstance(self.n_segments, int | np.integer):
            raise ConfigError(f"cable.n_segments must be an integer, got {self.n_segments!r}")
        if not 4 <= int(self.n_segments) <= 200:
            raise ConfigError(f"cable.n_segments must be in [4, 200], got {self.n_segments}")
        object.__setattr__(self, "n_segments", int(self.n_segments))
        rgba = _floats(self.rgba, "cable.rgba", 4)
        if not all(0.0 <= c <= 1.0 for c in rgba):
            raise ConfigError(f"cable.rgba components must be in [0, 1], got {rgba}")
        object.__setattr__(self, "rgba", rgba)
        if self.end not in ("post", "free"):
            raise ConfigError(f"cable.end must be 'post' or 'free', got {self.end!r}")
        if self.initial_sag not in ("down", "up"):
            raise ConfigError(f"cable.initial_sag must be 'down' or 'up', got {self.initial_sag!r}")
        ms = check_positive(self.max_stretch, "cable.max_stretch")
        if not 0.5 < ms < 1.0:
            raise ConfigError(f"cable.max_stretch must be in (0.5, 1), got {self.max_stretch}")
        object.__setattr__(self, "max_stretch", ms)
        off = _floats(self.post_offset, "cable.post_offset", 3)
        dist = math.sqrt(sum(c * c for c in off))
        if not 0.2 * self.length <= dist < ms * self.length:
            raise ConfigError(
                f"|cable.post_offset| = {dist:.3f} m must be in [0.2, max_stretch = {ms}) x "
                f"cable.length ({self.length} m) so the clamped cable is neither folded nor taut"
            )
        object.__setattr__(self, "post_offset", off)
        if 2 * self.radius >= self.length / self.n_segments * 2.0:
            raise ConfigError(
                f"cable.radius = {self.radius} m is too large for segments of "
                f"{self.length / self.n_segments:.4f} m (expected radius < segment length)"
            )

    @property
    def segment_length(self) -> float:
        """Length of one rigid segment (m)."""
        return self.length / self.n_segments

    @property
    def bending_stiffness(self) -> float:
        """Bending stiffness ``E I`` (N m^2)."""
        return self.young_modulus * math.pi * self.radius**4 / 4.0

    @property
    def twist_stiffness(self) -> float:
        """Torsional stiffness ``G J`` (N m^2)."""
        return self.shear_modulus * math.pi * self.radius**4 / 2.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CableConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys raise ConfigError."""
        _check_keys(cls, d, "cable")
        return cls(**dict(d))


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera looking from ``position`` at ``lookat``.

    Parameters
    ----------
    name : str
        Unique camera name.
    width, height : int
        Image size (px).
    fovy : float
        Vertical field of view (degrees).
    position, lookat : tuple of 3 floats
        Camera centre and a point on the optical axis (m, world frame).
    up : tuple of 3 floats
        World direction that appears upwards in the image.
    depth : bool
        Whether depth images are expected from this camera (``render_depth`` works on every
        camera; this flag is informational for pipelines).
    """

    name: str = "main"
    width: int = 640
    height: int = 480
    fovy: float = 45.0
    position: tuple[float, float, float] = (0.63, -0.22, 0.95)
    lookat: tuple[float, float, float] = (0.62, 0.12, 0.34)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    depth: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ConfigError(f"camera.name must be an identifier string, got {self.name!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 16 <= v <= 4096:
                raise ConfigError(f"camera.{name} must be an integer in [16, 4096] px, got {v!r}")
            object.__setattr__(self, name, int(v))
        fovy = check_positive(self.fovy, "camera.fovy")
        if not fovy < 170.0:
            raise ConfigError(f"camera.fovy must be in (0, 170) degrees, got {self.fovy}")
        object.__setattr__(self, "fovy", fovy)
        pos = _floats(self.position, "camera.position", 3)
        look = _floats(self.lookat, "camera.lookat", 3)
        up = _floats(self.up, "camera.up", 3)
        fwd = np.subtract(look, pos)
        if np.linalg.norm(fwd) < 1e-6:
            raise ConfigError(f"camera.lookat must differ from camera.position, got {pos}")
        if np.linalg.norm(np.cross(fwd, up)) < 1e-6 * np.linalg.norm(fwd) * max(
            np.linalg.norm(up), 1e-12
        ):
            raise ConfigError(f"camera.up {up} must not be parallel to the viewing direction")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "lookat", look)
        object.__setattr__(self, "up", up)
        object.__setattr__(self, "depth", bool(self.depth))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CameraConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys raise ConfigError."""
        _check_keys(cls, d, "camera")
        return cls(**dict(d))


#: Default colour of occluders: a dull blue-grey (HSV saturation ~0.38, hue ~220 deg), far
#: from the orange-red cable in hue and below the cable segmenter's saturation threshold.
OCCLUDER_RGBA = (0.30, 0.36, 0.48, 1.0)
OccluderShape = Literal["box", "capsule"]
RotationFrame = Literal["camera", "world"]


@dataclass(frozen=True)
class OccluderConfig:
    """A static, purely visual object that hides part of the cable from the cameras.

    Occluders have no mass and never collide (``contype = conaffinity = 0``), so they change
    the images but not the physics.

    Parameters
    ----------
    position : tuple of 3 floats
        Centre (m, world frame).
    size : tuple of floats
        ``"box"``: 3 half-extents (m) along the local x, y, z axes. ``"capsule"``: radius and
        half-length (m) of the cylinder part, along the local z axis.
    shape : {"box", "capsule"}
        Geometry type.
    euler_deg : tuple of 3 floats
        Orientation of the local axes: intrinsic rotations (degrees) about x, then the new y,
        then the new z (``R = Rx Ry Rz``; MuJoCo's ``eulerseq="xyz"``).
    rgba : tuple of 4 floats
        Colour in [0, 1]. The default is a dull blue-grey that a hue/saturation threshold on
        the orange cable rejects; a saturated red/orange would be segmented as cable.
    """

    position: tuple[float, float, float] = (0.6, 0.0, 0.6)
    size: tuple[float, ...] = (0.05, 0.05, 0.002)
    shape: OccluderShape = "box"
    euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = OCCLUDER_RGBA

    def __post_init__(self) -> None:
        if self.shape not in ("box", "capsule"):
            raise ConfigError(f"occluder.shape must be 'box' or 'capsule', got {self.shape!r}")
        object.__setattr__(self, "position", _floats(self.position, "occluder.position", 3))
        n = 3 if self.shape == "box" else 2
        what = "3 half-extents" if n == 3 else "(radius, half-length)"
        try:
            size = _floats(self.size, "occluder.size", n)
        except ConfigError as exc:
            raise ConfigError(
                f"occluder.size of a {self.shape} must be {what} in m, got {self.size!r}"
            ) from exc
        if not all(v > 0.0 for v in size):
            raise ConfigError(f"occluder.size must be > 0 (m), got {size}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "euler_deg", _floats(self.euler_deg, "occluder.euler_deg", 3))
        rgba = _floats(self.rgba, "occluder.rgba", 4)
        if not all(0.0 <= c <= 1.0 for c in rgba):
            raise ConfigError(f"occluder.rgba components must be in [0, 1], got {rgba}")
        object.__setattr__(self, "rgba", rgba)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> OccluderConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys raise ConfigError."""
        _check_keys(cls, d, "occluder")
        return cls(**dict(d))


@dataclass(frozen=True)
class CameraMoveConfig:
    """A scheduled, instantaneous change of a camera pose during an episode.

    The move is applied by :meth:`CableWorld.move_camera` at the end of the first physics
    advance (``step``, ``settle``, ``move_to``...) after which ``world.time >= time``, so the
    next rendered image already shows the new view. ``reset()`` restores the configured pose
    and re-arms the schedule.

    Parameters
    ----------
    time : float
        Simulated time after ``reset()`` (s), >= 0.
    camera : int or str
        Camera index or name.
    translation : tuple of 3 floats
        Displacement of the camera centre (m, world frame).
    rotation_deg : tuple of 3 floats
        Rotation vector (axis times angle, degrees) of the change of orientation, about the
        camera centre; its axes are those of ``rotation_frame``.
    rotation_frame : {"camera", "world"}
        ``"camera"``: the camera's own OpenCV axes (x right, y down, z forward), so
        ``(0, 5, 0)`` pans 5 degrees to the right and ``(5, 0, 0)`` tilts 5 degrees up.
        ``"world"``: the world axes.
    """

    time: float = 0.0
    camera: int | str = 0
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_frame: RotationFrame = "camera"

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", check_positive(self.time, "camera_move.time", True))
        cam = self.camera
        if isinstance(cam, bool) or not isinstance(cam, int | np.integer | str):
            raise ConfigError(f"camera_move.camera must be an index or a name, got {cam!r}")
        if not isinstance(cam, str):
            if cam < 0:
                raise ConfigError(f"camera_move.camera index must be >= 0, got {cam}")
            object.__setattr__(self, "camera", int(cam))
        tr = _floats(self.translation, "camera_move.translation", 3)
        object.__setattr__(self, "translation", tr)
        rot = _floats(self.rotation_deg, "camera_move.rotation_deg", 3)
        if math.sqrt(sum(r * r for r in rot)) >= 180.0:
            raise ConfigError(
                f"camera_move.rotation_deg must be a rotation vector shorter than 180 degrees, "
                f"got {rot}"
            )
        object.__setattr__(self, "rotation_deg", rot)
        if self.rotation_frame not in ("camera", "world"):
            raise ConfigError(
                f"camera_move.rotation_frame must be 'camera' or 'world', "
                f"got {self.rotation_frame!r}"
            )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CameraMoveConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys raise ConfigError."""
        _check_keys(cls, d, "camera_move")
        return cls(**dict(d))


#: Default home configuration (rad): gripper at ~0.5 m height, tool axis horizontal.
DEFAULT_Q0 = (math.pi, -1.9, 1.9, 0.0, math.pi / 2, 0.0)
#: Default half-width of the joint position window around home (rad).
DEFAULT_Q_RANGE = (0.3, 0.2, 0.25, 0.5, 0.5, 0.8)


@dataclass(frozen=True)
class WorldConfig:
    """Configuration of the simulated world.

    Parameters
    ----------
    dt : float
        Control period (s); the default duration of :meth:`CableWorld.step`.
    timestep : float
        Largest physics timestep (s). Each ``step(u, dt)`` runs ``ceil(dt / timestep)``
        equal substeps, so simulated time advances by exactly ``dt``.
    settle_time : float
        Simulated time (s) spent at rest after :meth:`CableWorld.reset`.
    u_min, u_max : tuple of 6 floats
        Per-joint asymmetric velocity limits (rad/s), ``u_min < 0 < u_max``.
    q0 : tuple of 6 floats
        Home joint configuration (rad).
    q_min, q_max : tuple of 6 floats
        Joint position limits (rad); must contain ``q0``. The default is a window around home
        in which the gripper can neither stretch the clamped cable nor leave the camera view.
    cable : CableConfig
        The cable.
    cameras : tuple of CameraConfig
        One or more cameras; the first is the default.
    n_centreline : int
        Number of equally spaced centreline points of the ground truth.
    tool_length : float
        Distance (m) from the flange to the gripper end of the cable along the tool axis.
    gravity : float
        Gravitational acceleration (m/s^2), pointing along world ``-z``.
    reset_noise : float
        Half-width (rad) of a seeded uniform perturbation of the start configuration applied
        by ``reset(seed)``; 0 (default) starts exactly at ``q0``.
    post_drift : tuple of 3 floats
        Disturbance: constant velocity (m/s, world frame) of the post holding the clamped far
        end, from ``post_drift_start`` seconds after ``reset()`` on; zero (default) is off.
        At most 0.1 m/s in norm; needs ``cable.end == "post"``.
    post_drift_start : float
        Simulated time after ``reset()`` (s) at which the post starts drifting.
    camera_moves : tuple of CameraMoveConfig
        Disturbance: scheduled camera moves during an episode (default none).
    occluders : tuple of OccluderConfig
        Disturbance: static visual objects hiding part of the cable (default none).
    command_latency : int
        A real arm's actuators (:mod:`shapeservo.sim.actuator`): the command of a step acts
        this many steps (control periods) later; 0 (default): at once.
    accel_limit : float
        Largest change of the joint speeds, rad/s^2 on the leading axis (every joint
        arriving together, as a UR ``speedj``); 0 (default): unbounded.
    tracking_tau : float
        Time constant (s) of the joints' first-order lag behind the command; 0 (default):
        none.
    """

    dt: float = 1.0 / 30.0
    timestep: float = 1.0 / 240.0
    settle_time: float = 3.0
    u_min: tuple[float, ...] = (-0.25, -0.35, -0.3, -0.45, -0.55, -0.5)
    u_max: tuple[float, ...] = (0.3, 0.3, 0.35, 0.5, 0.5, 0.6)
    q0: tuple[float, ...] = DEFAULT_Q0
    q_min: tuple[float, ...] = tuple(
        q - r for q, r in zip(DEFAULT_Q0, DEFAULT_Q_RANGE, strict=True)
    )
    q_max: tuple[float, ...] = tuple(
        q + r for q, r in zip(DEFAULT_Q0, DEFAULT_Q_RANGE, strict=True)
    )
    cable: CableConfig = field(default_factory=CableConfig)
    cameras: tuple[CameraConfig, ...] = (CameraConfig(),)
    n_centreline: int = 25
    tool_length: float = 0.06
    gravity: float = 9.81
    reset_noise: float = 0.0
    post_drift: tuple[float, float, float] = (0.0, 0.0, 0.0)
    post_drift_start: float = 0.0
    camera_moves: tuple[CameraMoveConfig, ...] = ()
    occluders: tuple[OccluderConfig, ...] = ()
    command_latency: int = 0
    accel_limit: float = 0.0
    tracking_tau: float = 0.0

    def __post_init__(self) -> None:
        dt = check_positive(self.dt, "dt")
        ts = check_positive(self.timestep, "timestep")
        if ts > 0.01:
            raise ConfigError(f"timestep must be <= 0.01 s for a stable cable, got {ts}")
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "timestep", ts)
        st = check_positive(self.settle_time, "settle_time", allow_zero=True)
        object.__setattr__(self, "settle_time", st)
        lo, hi = check_limits(self.u_min, self.u_max)
        if lo.size != 6:
            raise ConfigError(f"u_min/u_max must have 6 entries (one per joint), got {lo.size}")
        object.__setattr__(self, "u_min", tuple(float(v) for v in lo))
        object.__setattr__(self, "u_max", tuple(float(v) for v in hi))
        q0 = _floats(self.q0, "q0", 6)
        qmin = _floats(self.q_min, "q_min", 6)
        qmax = _floats(self.q_max, "q_max", 6)
        for i in range(6):
            if not qmin[i] < qmax[i]:
                raise ConfigError(f"q_min[{i}] = {qmin[i]} must be < q_max[{i}] = {qmax[i]} (rad)")
            if not qmin[i] <= q0[i] <= qmax[i]:
                raise ConfigError(
                    f"q0[{i}] = {q0[i]} rad must lie within [q_min, q_max] = [{qmin[i]}, {qmax[i]}]"
                )
        object.__setattr__(self, "q0", q0)
        object.__setattr__(self, "q_min", qmin)
        object.__setattr__(self, "q_max", qmax)
        if isinstance(self.cable, Mapping):
            object.__setattr__(self, "cable", CableConfig.from_dict(self.cable))
        if not isinstance(self.cable, CableConfig):
            raise ConfigError(f"cable must be a CableConfig, got {type(self.cable).__name__}")
        cams = self.cameras
        if isinstance(cams, CameraConfig):
            cams = (cams,)
        try:
            cams = tuple(CameraConfig.from_dict(c) if isinstance(c, Mapping) else c for c in cams)
        except TypeError as exc:
            raise ConfigError(f"cameras must be a sequence of CameraConfig, got {cams!r}") from exc
        if not cams or not all(isinstance(c, CameraConfig) for c in cams):
            raise ConfigError(f"cameras must be a non-empty sequence of CameraConfig, got {cams!r}")
        names = [c.name for c in cams]
        if len(set(names)) != len(names):
            raise ConfigError(f"camera names must be unique, got {names}")
        object.__setattr__(self, "cameras", cams)
        n = self.n_centreline
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 2 <= n <= 1000:
            raise ConfigError(f"n_centreline must be an integer in [2, 1000], got {n!r}")
        object.__setattr__(self, "n_centreline", int(n))
        tl = check_positive(self.tool_length, "tool_length", allow_zero=True)
        object.__setattr__(self, "tool_length", tl)
        g = check_positive(self.gravity, "gravity", allow_zero=True)
        object.__setattr__(self, "gravity", g)
        rn = check_positive(self.reset_noise, "reset_noise", allow_zero=True)
        object.__setattr__(self, "reset_noise", rn)
        drift = _floats(self.post_drift, "post_drift", 3)
        speed = math.sqrt(sum(v * v for v in drift))
        if speed > MAX_POST_DRIFT:
            raise ConfigError(
                f"|post_drift| = {speed:.4g} m/s must be <= {MAX_POST_DRIFT} m/s (a slow drift)"
            )
        if speed > 0.0 and self.cable.end != "post":
            raise ConfigError(
                f"post_drift = {drift} m/s needs a clamped far end (cable.end = 'post'), "
                f"got cable.end = {self.cable.end!r}"
            )
        object.__setattr__(self, "post_drift", drift)
        pds = check_positive(self.post_drift_start, "post_drift_start", allow_zero=True)
        object.__setattr__(self, "post_drift_start", pds)
        moves = _tuple_of(self.camera_moves, CameraMoveConfig, "camera_moves")
        for k, mv in enumerate(moves):
            if isinstance(mv.camera, str):
                if mv.camera not in names:
                    raise ConfigError(
                        f"camera_moves[{k}].camera = {mv.camera!r} is not a camera; "
                        f"expected one of {names}"
                    )
            elif not mv.camera < len(cams):
                raise ConfigError(
                    f"camera_moves[{k}].camera = {mv.camera} out of range [0, {len(cams) - 1}]"
                )
        object.__setattr__(self, "camera_moves", moves)
        occ = _tuple_of(self.occluders, OccluderConfig, "occluders")
        object.__setattr__(self, "occluders", occ)
        lat = self.command_latency
        if isinstance(lat, bool) or not isinstance(lat, int | np.integer) or not 0 <= lat <= 100:
            raise ConfigError(
                f"command_latency must be a whole number of periods in [0, 100], got {lat!r}"
            )
        object.__setattr__(self, "command_latency", int(lat))
        for name in ("accel_limit", "tracking_tau"):
            object.__setattr__(self, name, check_positive(getattr(self, name), name, True))

    @property
    def has_disturbances(self) -> bool:
        """True if a post drift, a camera move or an occluder is configured."""
        return any(v != 0.0 for v in self.post_drift) or bool(self.camera_moves or self.occluders)

    @property
    def n_substeps(self) -> int:
        """Physics substeps per control period ``dt``."""
        return max(1, math.ceil(self.dt / self.timestep - 1e-9))

    def to_dict(self) -> dict[str, Any]:
        """Return a plain nested dict (lists for tuples) suitable for TOML/JSON."""
        d = asdict(self)

        def lists(x: Any) -> Any:
            if isinstance(x, dict):
                return {k: lists(v) for k, v in x.items()}
            if isinstance(x, list | tuple):
                return [lists(v) for v in x]
            return x

        return lists(d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> WorldConfig:
        """Build from a nested mapping (e.g. a TOML ``[world]`` table).

        ``cable`` is a mapping of :class:`CableConfig` fields, ``cameras`` a list of mappings
        of :class:`CameraConfig` fields. Missing keys take their defaults; unknown keys raise
        :class:`~shapeservo.errors.ConfigError`.
        """
        _check_keys(cls, d, "world")
        kw = dict(d)
        if "cable" in kw:
            kw["cable"] = CableConfig.from_dict(kw["cable"])
        if "cameras" in kw:
            cams = kw["cameras"]
            if isinstance(cams, Mapping):
                cams = [cams]
            kw["cameras"] = tuple(CameraConfig.from_dict(c) for c in cams)
        for key in ("u_min", "u_max", "q0", "q_min", "q_max", "post_drift"):
            if key in kw:
                kw[key] = _floats(kw[key], key)
        for key, sub in (("camera_moves", CameraMoveConfig), ("occluders", OccluderConfig)):
            if key in kw:
                items = kw[key]
                if isinstance(items, Mapping):
                    items = [items]
                if isinstance(items, str) or not isinstance(items, list | tuple):
                    raise ConfigError(f"{key} must be a list of tables, got {items!r}")
                kw[key] = tuple(sub.from_dict(x) if isinstance(x, Mapping) else x for x in items)
        return cls(**kw)


#: The second camera of the two-view scene (m, world frame; see docs/closed-loop.md): it looks
#: at the cable from the side, about 80 degrees from the main camera's viewing direction, so
#: that what the main camera sees along its rays the side camera sees across its image.
SIDE_CAMERA = CameraConfig(
    name="side", position=(0.62, 0.80, 0.62), lookat=(0.62, 0.12, 0.36), fovy=50.0
)


def with_side_camera(world: WorldConfig) -> WorldConfig:
    """``world`` with :data:`SIDE_CAMERA` added when it has a single camera."""
    from dataclasses import replace

    if len(world.cameras) >= 2:
        return world
    return replace(world, cameras=(*world.cameras, SIDE_CAMERA))
