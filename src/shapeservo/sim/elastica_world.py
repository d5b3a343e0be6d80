"""A second world: the same arm and cameras holding a Cosserat rod simulated by PyElastica.

:class:`ElasticaWorld` has the public interface of :class:`~shapeservo.sim.CableWorld` (the
loop, the perceivers, target generation and the episode driver use it unchanged) and takes
the same :class:`~shapeservo.sim.config.WorldConfig`: the same UR5e kinematics, tool, joint
and velocity limits, control period, cameras (intrinsics and poses, so pixels compare), and
the cable's length, radius, mass, Young's and shear moduli, post offset, far end and initial
bow. What only the rod model needs is a :class:`RodConfig`.

Execution model (as :class:`CableWorld`): ``step(u, dt)`` clips ``u`` to the velocity limits,
then in ``ceil(dt / timestep)`` arm substeps sets ``q <- q + u h`` kinematically (position
limits and the reach guard as in CableWorld). During each arm substep the gripper pose moves
from ``fk(q)`` to ``fk(q + u h)`` (position linearly, orientation along the geodesic) and the
rod's first element and its two nodes are held rigidly in it; the rod integrates
``ceil(h / rod.time_step)`` PositionVerlet steps. The far end's element is clamped at the
post (``cable.end == "post"``) or free. The rest shape is straight (as MuJoCo's
``flat="true"`` cable); the rod starts from the same bow as the MuJoCo cable and settles
under gravity.

Needs the optional extra: ``pip install "shapeservo[elastica]"`` (PyElastica 1.0). Importing
this module does not import PyElastica; building a world does.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError, ShapeError, SimulationError
from shapeservo.robot.ur5e import UR5E
from shapeservo.roi import ROI, black_outside
from shapeservo.sim import camera as cam
from shapeservo.sim.arm_world import ACTUATOR_STATE, ARM_REACH, ArmWorld, tool_position
from shapeservo.sim.config import WorldConfig
from shapeservo.sim.scene import camera_xyaxes, initial_vertices, resample_polyline, tool_transform
from shapeservo.sim.tube_render import floor_depth, render_tube, render_tube_depth

__all__ = ["INSTALL_HINT", "ElasticaWorld", "RodConfig", "make_world"]

#: How to get the optional dependency.
INSTALL_HINT = 'pip install "shapeservo[elastica]"'
#: Largest node speed (m/s) considered physical; above it the run is declared unstable.
MAX_ROD_SPEED = 50.0

#: Python-side state that :meth:`ElasticaWorld.snapshot` keeps beside the rod's arrays.
_SNAPSHOT_ATTRS = (
    "_q",
    "_active",
    "_next_move",
    "_time",
    "n_clipped_steps",
    "clip_counts",
    "n_position_limited",
    "n_reach_limited",
    "n_camera_moves",
    *ACTUATOR_STATE,
    "_cam_T",
)


@dataclass(frozen=True)
class RodConfig:
    """What only the Cosserat rod needs (the physics is in ``WorldConfig.cable``).

    Parameters
    ----------
    n_elements : int or None
        Number of rod elements (4..200); ``None`` takes ``cable.n_segments`` (24), so the
        rigid first element (in the gripper) and the clamped last one are as long as the
        MuJoCo cable's end segments. Shapes depend on it, mostly through those lengths: with
        ``stretch_scale = 0.05`` the settled home shape is 4.6 mm from the stiff 24-element
        rod's with 24 elements, 4.9 mm with 16 and 7.7 mm with 48 (docs/world.md).
    time_step : float
        Largest integration step (s). Each arm substep runs ``ceil(h / time_step)`` equal
        PositionVerlet steps. Explicit: larger steps are faster but blow up beyond a
        stability limit set by ``stretch_scale``, the element length and the inertia
        (raised as :class:`~shapeservo.errors.SimulationError`).
    damping : float
        Rate (1/s) of the velocity damper: every step multiplies node velocities and element
        angular velocities by ``exp(-damping * step)``. It plays the role of MuJoCo's joint
        damping (``cable.damping``, which has no counterpart here) and sets how fast the rod
        settles; settled shapes do not depend on it.
    stretch_scale : float
        Factor in (0, 1] on the stretch and shear stiffnesses ``E A`` and ``G A``. The MuJoCo
        cable is inextensible and unshearable; the Cosserat rod is both, and its stiff
        stretch modes bound the time step: with 24 elements, ``1`` needs steps of about
        ``1e-4`` s; the default ``0.05`` runs ``1e-3`` s steps (where ``0.1`` blows up with a
        free end and ``0.15`` with a clamped one), about 8 x faster; it compresses the
        clamped rod by 1.4 % at home and moves the settled home shape by 4.6 mm from the
        stiff rod's (docs/world.md).
    filter_order : int
        Order of PyElastica's ``LaplaceDissipationFilter`` on the velocities (0: off; lower
        is stronger). It damps the element-scale zig-zag modes a rod with softened shear
        develops when released from its initial bow, which otherwise blow up below about
        ``damping = 3``; smooth shapes are left alone.
    rotational_inertia : float or None
        Added rotational inertia (kg m^2) of every element; ``None`` takes
        ``cable.armature`` (MuJoCo's added joint inertia, which regularises the stiff bending
        modes the same way).
    """

    n_elements: int | None = None
    time_step: float = 1.0e-3
    damping: float = 3.0
    stretch_scale: float = 0.05
    filter_order: int = 3
    rotational_inertia: float | None = None

    def __post_init__(self) -> None:
        n = self.n_elements
        if n is not None:
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 4 <= n <= 200:
                raise ConfigError(
                    f"rod.n_elements must be an integer in [4, 200] or None, got {n!r}"
                )
            object.__setattr__(self, "n_elements", int(n))
        ts = check_positive(self.time_step, "rod.time_step")
        if ts > 0.01:
            raise ConfigError(f"rod.time_step must be <= 0.01 s, got {self.time_step}")
        object.__setattr__(self, "time_step", ts)
        object.__setattr__(self, "damping", check_positive(self.damping, "rod.damping", True))
        sc = check_positive(self.stretch_scale, "rod.stretch_scale")
        if sc > 1.0:
            raise ConfigError(f"rod.stretch_scale must be in (0, 1], got {self.stretch_scale}")
        object.__setattr__(self, "stretch_scale", sc)
        fo = self.filter_order
        if isinstance(fo, bool) or not isinstance(fo, int | np.integer) or not 0 <= fo <= 20:
            raise ConfigError(f"rod.filter_order must be an integer in [0, 20], got {fo!r}")
        object.__setattr__(self, "filter_order", int(fo))
        if self.rotational_inertia is not None:
            ri = check_positive(self.rotational_inertia, "rod.rotational_inertia", True)
            object.__setattr__(self, "rotational_inertia", ri)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RodConfig:
        """Build from a mapping (a TOML ``[world.rod]`` table); unknown keys raise ConfigError."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"rod must be a table/mapping, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"unknown key(s) in rod: {unknown}; expected some of {sorted(known)}")
        return cls(**dict(d))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (``from_dict(c.to_dict()) == c``)."""
        return asdict(self)


def _unsupported(config: WorldConfig) -> list[str]:
    """The features of ``config`` this world cannot honour (empty when none)."""
    out = []
    if config.occluders:
        out.append("occluders (the tube renderer draws only the rod)")
    if any(v != 0.0 for v in config.post_drift):
        out.append("post_drift (the far clamp is fixed)")
    return out


def _fast_fk(q: NDArray[np.float64], tool_length: float) -> NDArray[np.float64]:
    """Unvalidated UR5e tool poses: ``UR5E.fk(q, tool_transform(tool_length))`` of each row of
    ``q`` (M, 6) as (M, 4, 4), or of one ``q`` (6,) as (4, 4)."""
    Q = np.atleast_2d(q)
    T = np.broadcast_to(np.eye(4), (Q.shape[0], 4, 4)).copy()
    for i in range(6):
        ct, st = np.cos(Q[:, i]), np.sin(Q[:, i])
        ca, sa = math.cos(UR5E.alpha[i]), math.sin(UR5E.alpha[i])
        A = np.zeros((Q.shape[0], 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, UR5E.a[i] * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, UR5E.a[i] * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3], A[:, 3, 3] = sa, ca, UR5E.d[i], 1.0
        T = T @ A
    T[:, :3, 3] += tool_length * T[:, :3, 2]
    return T if np.ndim(q) == 2 else T[0]


def _log_so3(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vectors (M, 3), rad, of rotation matrices (M, 3, 3) (angles below pi)."""
    c = np.clip(0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    th = np.arccos(c)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    small = th < 1e-9
    f = np.where(small, 0.5, th / (2.0 * np.where(small, 1.0, np.sin(th))))
    return w * f[:, None]


def _exp_so3(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices (M, 3, 3) of rotation vectors (M, 3) (Rodrigues)."""
    th = np.linalg.norm(w, axis=1)
    K = np.zeros((w.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    safe = np.where(th > 1e-12, th, 1.0)
    a = np.where(th > 1e-12, np.sin(th) / safe, 1.0)
    b = np.where(th > 1e-12, (1.0 - np.cos(th)) / safe**2, 0.5)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def _bow_directors(vertices: NDArray[np.float64]) -> NDArray[np.float64]:
    """Twist-free directors (3, 3, n) of a planar polyline: ``d1`` the plane normal,
    ``d3`` along each element, ``d2 = d3 x d1`` (Elastica layout ``[i, :, e]``)."""
    t = np.diff(vertices, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    chord = vertices[-1] - vertices[0]
    # the bow's plane: the chord and the most off-chord vertex
    off = vertices - vertices[0]
    off = off - np.outer(off @ chord, chord) / float(chord @ chord)
    b = np.cross(chord, off[int(np.argmax(np.linalg.norm(off, axis=1)))])
    if np.linalg.norm(b) < 1e-9:  # a straight rod: any normal of the chord
        b = np.cross(chord, [0.0, 0.0, 1.0])
        if np.linalg.norm(b) < 1e-9:
            b = np.cross(chord, [1.0, 0.0, 0.0])
    d1 = b / np.linalg.norm(b)
    D = np.empty((3, 3, t.shape[0]))
    D[0] = d1[:, None]
    D[2] = t.T
    D[1] = np.cross(t, d1).T
    return D


def _load_rod_system() -> Any:
    try:
        from shapeservo.sim.elastica_rod import RodSystem
    except ImportError as exc:
        raise ConfigError(
            f"the elastica world needs PyElastica, which is not installed: {INSTALL_HINT} ({exc})"
        ) from exc
    return RodSystem


class ElasticaWorld(ArmWorld):
    """A UR5e-like arm holding a PyElastica Cosserat rod, watched by pinhole cameras.

    Parameters
    ----------
    config : WorldConfig, optional
        The scene (``WorldConfig()`` when omitted). Occluders and a drifting post are not
        supported (ConfigError).
    rod : RodConfig, optional
        Rod discretisation and integration (``RodConfig()`` when omitted).

    Attributes
    ----------
    config : WorldConfig
    rod_config : RodConfig
    n_elements : int
        Number of rod elements (``rod.n_elements``, else ``cable.n_segments``).
    n_clipped_steps, clip_counts, n_position_limited, n_reach_limited, n_camera_moves
        As in :class:`~shapeservo.sim.CableWorld`.
    rng : numpy.random.Generator
        Seeded by :meth:`reset` (the start perturbation).

    Notes
    -----
    Deterministic: the same configuration, seed and commands give bit-identical
    trajectories, and :meth:`restore` of a :meth:`snapshot` continues bit-identically.
    """

    def __init__(self, config: WorldConfig | None = None, rod: RodConfig | None = None) -> None:
        if config is None:
            config = WorldConfig()
        if not isinstance(config, WorldConfig):
            raise ConfigError(f"config must be a WorldConfig, got {type(config).__name__}")
        if rod is None:
            rod = RodConfig()
        if not isinstance(rod, RodConfig):
            raise ConfigError(f"rod must be a RodConfig, got {type(rod).__name__}")
        bad = _unsupported(config)
        if bad:
            raise ConfigError(
                "the elastica world does not support: " + "; ".join(bad) + " (use CableWorld)"
            )
        RodSystem = _load_rod_system()
        self.config, self.rod_config = config, rod
        cable = config.cable
        self._tool = tool_transform(config.tool_length)
        self._u_min, self._u_max = np.array(config.u_min), np.array(config.u_max)
        self._q_min, self._q_max = np.array(config.q_min), np.array(config.q_max)
        q0 = np.array(config.q0)
        T0 = _fast_fk(q0, config.tool_length)
        start = T0[:3, 3]
        end = start + np.array(cable.post_offset)
        self.n_elements = cable.n_segments if rod.n_elements is None else rod.n_elements
        verts = initial_vertices(start, end, cable.length, self.n_elements, cable.initial_sag)
        D = _bow_directors(verts)
        # the first element rides rigidly in the tool frame
        R0 = T0[:3, :3]
        self._a1 = R0.T @ (verts[1] - verts[0])  # node 1 in the tool frame (node 0 at origin)
        self._Qtool = D[..., 0] @ R0  # element 0 directors (rows) = Qtool R^T
        self._sys = RodSystem(
            verts,
            D,
            length=cable.length,
            radius=cable.radius,
            mass=cable.mass,
            young_modulus=cable.young_modulus,
            shear_modulus=cable.shear_modulus,
            stretch_scale=rod.stretch_scale,
            rotational_inertia=cable.armature
            if rod.rotational_inertia is None
            else rod.rotational_inertia,
            gravity=config.gravity,
            damping=rod.damping,
            clamp_far=cable.end == "post",
            filter_order=rod.filter_order,
        )
        self._initial_state = self._sys.get_state()
        self._post: NDArray[np.float64] | None = None
        if cable.end == "post":
            self._post = verts[-1].copy()
            self._max_reach = cable.max_stretch * cable.length
        self._cam_T0 = np.stack([self._configured_pose(c) for c in config.cameras])
        self._cam_T = self._cam_T0.copy()
        self._K = [cam.intrinsics(c.width, c.height, c.fovy) for c in config.cameras]
        self._floor: NDArray[np.float32] | None = None
        self._floor_key: tuple[int, bytes] | None = None
        self._moves = tuple(sorted(config.camera_moves, key=lambda mv: mv.time))
        self._next_move = 0
        self._active = False  # disturbances act only during an episode, not while resetting
        self._q = q0.copy()
        self._time = 0.0
        self.n_clipped_steps = 0
        self.clip_counts = np.zeros(6, dtype=int)
        self.n_position_limited = 0
        self.n_reach_limited = 0
        self.n_camera_moves = 0
        self._home: dict[str, Any] | None = None
        self._digest: str | None = None
        self._closed = False
        self.rng = np.random.default_rng(None)
        self.reset()

    @staticmethod
    def _configured_pose(c: Any) -> NDArray[np.float64]:
        x, y = camera_xyaxes(c)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, -y, -np.cross(x, y)])
        T[:3, 3] = c.position
        return T

    # ------------------------------------------------------------------ state
    @property
    def q(self) -> NDArray[np.float64]:
        """Joint positions (rad), shape (6,); a copy."""
        return self._q.copy()

    @property
    def cable_radius(self) -> float:
        """The rod's radius (m)."""
        return self.config.cable.radius

    # ---------------------------------------------------------------- running
    def reset(self, seed: int | None = None) -> None:
        """Put the arm at home (``q0``, perturbed when ``config.reset_noise > 0``) and settle.

        The rod starts from its initial bow and is simulated at rest for
        ``config.settle_time`` seconds; the settled home state is cached, so later resets
        without noise are cheap and bit-identical. Afterwards ``time == 0``, the counters are
        zero, the cameras are at their configured poses and the scheduled camera moves
        (``config.camera_moves``, applied at the end of the first advance after their time)
        are re-armed.

        Parameters
        ----------
        seed : int, optional
            Seeds :attr:`rng` (the start perturbation).
        """
        self._check_open()
        self._active = False
        self.rng = np.random.default_rng(seed)
        self._cam_T = self._cam_T0.copy()
        if self._home is None:
            self._sys.set_state(self._initial_state)
            self._q = np.array(self.config.q0)
            self.settle(self.config.settle_time)
            self._home = self._sys.get_state()
        else:
            self._sys.set_state(self._home)
            self._q = np.array(self.config.q0)
        self._start()

    def _advance(self, u: NDArray[np.float64], duration: float) -> None:
        cfg = self.config
        n = max(1, int(np.ceil(duration / cfg.timestep - 1e-9)))
        h = duration / n
        k = max(1, int(np.ceil(h / self.rod_config.time_step - 1e-9)))
        qs = self._arm_path(u, duration, n, h)
        if np.any(u != 0.0):
            T = _fast_fk(qs, cfg.tool_length)  # (n + 1, 4, 4): the gripper at each substep
        else:
            T = np.broadcast_to(_fast_fk(qs[0], cfg.tool_length), (n + 1, 4, 4))
        R, p = T[:, :3, :3], T[:, :3, 3]
        # the tool-frame rotation over each substep, then the half steps s = m / 2k within it
        w = _log_so3(np.swapaxes(R[:-1], 1, 2) @ R[1:])  # (n, 3)
        s = np.arange(2 * k + 1) / (2 * k)
        dR = _exp_so3((s[None, :, None] * w[:, None, :]).reshape(-1, 3))
        Rs = R[:-1, None] @ dR.reshape(n, 2 * k + 1, 3, 3)  # (n, 2k + 1, 3, 3)
        x0 = p[:-1, None] + s[None, :, None] * (p[1:] - p[:-1])[:, None]  # (n, 2k + 1, 3)
        x1 = x0 + Rs @ self._a1
        Qs = self._Qtool @ np.swapaxes(Rs, 2, 3)
        v0 = (p[1:] - p[:-1]) / h
        v1 = (x1[:, -1] - x1[:, 0]) / h
        om = (w / h) @ self._Qtool.T
        drive, hr = self._sys.drive, h / k
        for i in range(n):
            drive.x0, drive.x1, drive.Q = x0[i], x1[i], Qs[i]
            drive.v0, drive.v1, drive.omega = v0[i], v1[i], om[i]
            self._sys.advance(hr, k)
        self._q = qs[-1].copy()
        self._time += duration
        if not np.all(np.isfinite(self._sys.rod.position_collection)):
            raise SimulationError(f"the rod produced NaN/inf at t = {self._time:.3f} s")
        vmax = self._sys.max_speed()
        if not vmax <= MAX_ROD_SPEED:
            raise SimulationError(
                f"the rod blew up at t = {self._time:.3f} s (node speed {vmax:.3g} m/s > "
                f"{MAX_ROD_SPEED} m/s); lower rod.time_step"
            )
        if self._active and self._next_move < len(self._moves):
            self._apply_due_camera_moves()

    def _arm_path(
        self, u: NDArray[np.float64], duration: float, n: int, h: float
    ) -> NDArray[np.float64]:
        """Joint positions (n + 1, 6) at the substeps: ``q + u h`` each, stopped at the
        position limits and by the reach guard as in :class:`CableWorld` (and counted)."""
        cfg = self.config
        q = self._q.copy()
        qs = q + np.arange(n + 1)[:, None] * (u * h)
        check_limits = bool(np.any(qs[-1] < self._q_min) or np.any(qs[-1] > self._q_max))
        check_reach = self._post is not None and (
            float(np.linalg.norm(tool_position(q, cfg.tool_length) - self._post))
            + float(np.abs(u).sum()) * duration * (ARM_REACH + cfg.tool_length)
            >= self._max_reach
        )
        if not (check_limits or check_reach):
            return qs  # exact shortcut: no substep leaves the limits or trips the guard
        for i in range(n):
            q_next = q + u * h
            if check_limits and (np.any(q_next < self._q_min) or np.any(q_next > self._q_max)):
                q_next = np.clip(q_next, self._q_min, self._q_max)
                self.n_position_limited += 1
            if check_reach and not self._reach_ok(q, q_next):
                q_next = q
                self.n_reach_limited += 1
            qs[i + 1] = q = q_next
        return qs

    # -------------------------------------------------------- snapshot/restore
    def snapshot(self) -> dict[str, Any]:
        """Everything the simulation's future depends on, as plain picklable values
        (:meth:`restore` continues bit-identically in a world of the same configuration)."""
        self._check_open()
        return {
            "config_hash": self._config_digest(),
            "rod_state": self._sys.get_state(),
            "rng": self.rng.bit_generator.state,
            "py": {
                k: getattr(self, k).copy()
                if isinstance(getattr(self, k), np.ndarray)
                else getattr(self, k)
                for k in _SNAPSHOT_ATTRS
            },
        }

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Put the world in the state of :meth:`snapshot` (same configuration), else
        ConfigError."""
        self._check_open()
        if snapshot.get("config_hash") != self._config_digest():
            raise ConfigError("the snapshot was taken from a world of another configuration")
        self._sys.set_state(snapshot["rod_state"])
        self.rng.bit_generator.state = snapshot["rng"]
        for k, v in snapshot["py"].items():
            setattr(self, k, v.copy() if isinstance(v, np.ndarray) else v)

    def _config_digest(self) -> str:
        if self._digest is None:
            doc = {"world": self.config.to_dict(), "rod": self.rod_config.to_dict()}
            text = json.dumps(doc, sort_keys=True, default=str)
            self._digest = hashlib.sha256(text.encode()).hexdigest()
        return self._digest

    # ----------------------------------------------------------- ground truth
    def cable_vertices(self) -> NDArray[np.float64]:
        """Rod nodes (n_elements + 1 x 3, m, world frame), gripper end first."""
        return self._sys.nodes()

    def centreline_3d(self) -> NDArray[np.float64]:
        """Centreline: ``n_centreline`` points equally spaced in arc length, (N, 3) m, world
        frame, gripper end first."""
        return resample_polyline(self._sys.nodes(), self.config.n_centreline)

    def home_centreline_3d(self) -> NDArray[np.float64]:
        """Centreline (n_centreline x 3, m) of the settled home state (the state is kept)."""
        self._check_open()
        assert self._home is not None
        key = next(k for k in self._home if k.endswith(".position_collection"))
        nodes = self._home[key][:, : self._sys.n_elements + 1].T
        return resample_polyline(nodes, self.config.n_centreline)

    def post_position(self) -> NDArray[np.float64]:
        """Position (m) of the clamped far end; ConfigError when the end is free."""
        if self._post is None:
            raise ConfigError("the cable has no post: cable.end is 'free'")
        return self._post.copy()

    def tool_pose(self) -> NDArray[np.float64]:
        """Pose (4x4, world frame) that holds the rod's gripper end (the FK of :attr:`q`)."""
        return _fast_fk(self._q, self.config.tool_length)

    def fk(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """Tool pose (4x4) from the DH model (the base is the world origin)."""
        return UR5E.fk(self._q if q is None else q, self._tool)

    def jacobian(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """Geometric Jacobian J_r (6x6) of the tool point, world frame."""
        return UR5E.jacobian(self._q if q is None else q, self._tool)

    # ---------------------------------------------------------------- cameras
    def camera_intrinsics(self, camera: int | str = 0) -> NDArray[np.float64]:
        """Intrinsic matrix K (3x3, px) of ``camera`` (that of the MuJoCo camera)."""
        return self._K[self.camera_index(camera)].copy()

    def camera_pose(self, camera: int | str = 0) -> NDArray[np.float64]:
        """``T_world_cam`` (4x4) of ``camera``, OpenCV axes (x right, y down, z forward)."""
        return self._cam_T[self.camera_index(camera)].copy()

    def configured_camera_pose(self, camera: int | str = 0) -> NDArray[np.float64]:
        """``T_world_cam`` (4x4, OpenCV axes) of ``camera`` as configured, ignoring moves."""
        return self._cam_T0[self.camera_index(camera)].copy()

    def set_camera_pose(self, camera: int | str, T_world_cam: ArrayLike) -> None:
        """Place ``camera`` at ``T_world_cam`` (4x4 rigid, OpenCV axes) until the next reset;
        counts as a camera move."""
        self._check_open()
        i = self.camera_index(camera)
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ShapeError(f"T_world_cam must be a finite 4x4 matrix, got shape {T.shape}")
        R = T[:3, :3]
        if (
            not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            or np.linalg.det(R) < 0
            or not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0])
        ):
            raise ShapeError(
                "T_world_cam must be a rigid transform (orthonormal rotation with det +1, "
                f"last row 0 0 0 1), got {np.round(T, 4).tolist()}"
            )
        self._cam_T[i] = T
        self.n_camera_moves += 1

    def render(self, camera: int | str = 0, roi: ROI | None = None) -> NDArray[np.uint8]:
        """Colour image of ``camera``, (H, W, 3) RGB uint8: the rod as a shaded tube of its
        projected width over the floor colour (:mod:`shapeservo.sim.tube_render`).

        ``roi = (x0, y0, x1, y1)`` (px) keeps columns ``x0 <= x < x1`` and rows
        ``y0 <= y < y1`` (the same pixels as the whole frame there) and blacks out the rest,
        as :meth:`CableWorld.render`.
        """
        self._check_open()
        i = self.camera_index(camera)
        nodes = self._sys.nodes()
        px, depth = cam.project(nodes, self._K[i], self._cam_T[i])
        with np.errstate(divide="ignore", invalid="ignore"):
            r_px = np.where(depth > 0, self.config.cable.radius * self._K[i][1, 1] / depth, np.nan)
        px = np.where((depth > 0)[:, None], px, np.nan)
        img = render_tube(self.image_size(i), px, r_px, self.config.cable.rgba)
        return img if roi is None else black_outside(img, roi)

    def render_depth(self, camera: int | str = 0, roi: ROI | None = None) -> NDArray[np.float32]:
        """Depth image of ``camera``, (H, W) float32, metres along the optical axis: the
        rod's near surface over the floor plane ``z = 0`` (0 where a ray meets neither, and
        outside ``roi`` when one is given, as :meth:`CableWorld.render_depth`)."""
        self._check_open()
        i = self.camera_index(camera)
        T, K = self._cam_T[i], self._K[i]
        key = (i, T.tobytes())
        if self._floor_key != key:
            self._floor = floor_depth(self.image_size(i), K, T)
            self._floor_key = key
        nodes = self._sys.nodes()
        pts = resample_polyline(nodes, 4 * (nodes.shape[0] - 1) + 1)  # finer depth steps
        px, depth = cam.project(pts, K, T)
        dist = np.linalg.norm(pts - T[:3, 3], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            r_px = np.where(depth > 0, self.config.cable.radius * K[1, 1] / depth, np.nan)
        img = render_tube_depth(self._floor, px, depth, dist, r_px, self.config.cable.radius)
        return img if roi is None else black_outside(img, roi)

    # -------------------------------------------------------------- lifecycle
    def _check_open(self) -> None:
        if self._closed:
            raise SimulationError("this ElasticaWorld is closed")

    def close(self) -> None:
        """Release the world; it cannot be used afterwards. Idempotent."""
        self._closed = True

    def __repr__(self) -> str:
        c, r = self.config, self.rod_config
        return (
            f"ElasticaWorld(t={self._time:.3f} s, q={np.round(self._q, 3).tolist()}, "
            f"rod={c.cable.length} m/{self.n_elements} el, dt={r.time_step:g} s, "
            f"end={c.cable.end!r}, cameras={list(self.camera_names)})"
        )


def make_world(
    scene: WorldConfig | Mapping[str, Any] | None = None,
    rod: RodConfig | Mapping[str, Any] | None = None,
) -> ElasticaWorld:
    """The built-in world factory ``"elastica"`` (a scene factory, see :mod:`shapeservo.worlds`).

    Parameters
    ----------
    scene : WorldConfig or mapping, optional
        The ``[world]`` table's :class:`~shapeservo.sim.config.WorldConfig` keys (a mapping
        is read with ``WorldConfig.from_dict``); ``WorldConfig()`` when omitted.
    rod : RodConfig or mapping, optional
        The ``[world.rod]`` table (:class:`RodConfig` keys); ``RodConfig()`` when omitted.

    Raises
    ------
    ConfigError
        On unknown keys, bad values, unsupported features, or when PyElastica is missing
        (``pip install "shapeservo[elastica]"``).
    """
    rod_cfg = rod if isinstance(rod, RodConfig) else RodConfig.from_dict(rod or {})
    if scene is None:
        scene = WorldConfig()
    elif not isinstance(scene, WorldConfig):
        scene = WorldConfig.from_dict(scene)
    _load_rod_system()  # the clear error before any other work
    return ElasticaWorld(scene, rod_cfg)


make_world.takes_scene = True  # type: ignore[attr-defined]
make_world.check_scene = _unsupported  # type: ignore[attr-defined]
