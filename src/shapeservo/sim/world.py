"""The simulated world: a kinematic UR5e holding an elastic cable, watched by cameras.

Execution model (as in the paper): the commanded joint velocity is executed exactly. Each
``step(u, dt)`` runs ``n = ceil(dt / timestep)`` physics substeps of ``h = dt / n``; in every
substep the arm joints are set kinematically, ``q <- q + u h`` with joint velocity ``u``, and
MuJoCo integrates the cable, which reacts physically (elastic rod, gravity, damping, clamp).

Disturbances (all off by default, see ``docs/world.md``): the post holding the clamped end can
drift at a constant velocity (``WorldConfig.post_drift``), cameras can be moved at runtime
(:meth:`CableWorld.move_camera`, or scheduled by ``WorldConfig.camera_moves``) and occluders
can hide part of the cable (``WorldConfig.occluders``). ``reset()`` undoes the first two.
"""

from __future__ import annotations

import atexit
import hashlib
import json
import weakref
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, ShapeError, SimulationError
from shapeservo.robot.ur5e import UR5E
from shapeservo.roi import ROI
from shapeservo.sim import camera as cam
from shapeservo.sim.arm_world import ACTUATOR_STATE, ARM_REACH, ArmWorld, tool_position
from shapeservo.sim.config import CameraMoveConfig, WorldConfig
from shapeservo.sim.render import FrameRenderer
from shapeservo.sim.rotations import matrix_to_quat
from shapeservo.sim.scene import CABLE_PREFIX, SceneInfo, build_scene, resample_polyline

#: Largest cable joint speed (rad/s) considered physical; above it the run is declared unstable.
MAX_CABLE_SPEED = 500.0


def _quiet_mujoco() -> None:
    """MuJoCo's own warnings neither go to the console nor to ``MUJOCO_LOG.TXT`` in the
    working directory: the world reads them from ``data.warning`` and reports them itself
    (an unstable simulation is a :class:`~shapeservo.errors.SimulationError`)."""
    log_config = getattr(mujoco, "MjLogConfig", None)  # MuJoCo >= 3.4
    if log_config is None:
        mujoco.set_mju_user_warning(lambda msg: None)
        return
    cfg = log_config.get()
    cfg.logto_file = False
    cfg.logto_console = False
    cfg.set()


_quiet_mujoco()


def _close_renderers(renderers: dict[tuple[int, int], FrameRenderer]) -> None:
    for r in renderers.values():
        r.close()
    renderers.clear()


#: Python-side state that :meth:`CableWorld.snapshot` keeps beside MuJoCo's state.
_SNAPSHOT_ATTRS = (
    "_time",
    "_active",
    "_next_move",
    "n_clipped_steps",
    "clip_counts",
    "n_position_limited",
    "n_reach_limited",
    "n_drift_limited",
    "n_camera_moves",
    *ACTUATOR_STATE,
)


class CableWorld(ArmWorld):
    """A MuJoCo scene of a UR5e-like arm holding an elastic cable (see module docstring).

    Parameters
    ----------
    config : WorldConfig, optional
        The scene; ``WorldConfig()`` when omitted.

    Attributes
    ----------
    config : WorldConfig
        The configuration (frozen).
    model, data : mujoco.MjModel, mujoco.MjData
        The MuJoCo model and state (exposed for inspection; prefer the methods).
    scene : SceneInfo
        The generated MJCF and names.
    n_clipped_steps : int
        Number of :meth:`step` calls whose command exceeded the velocity limits (clipped).
    clip_counts : ndarray of int, shape (6,)
        Per-joint number of clipped commands.
    n_position_limited : int
        Number of physics substeps in which a joint was stopped at a position limit.
    n_reach_limited : int
        Number of physics substeps in which the reach guard stopped the arm (see
        ``CableConfig.max_stretch``).
    n_drift_limited : int
        Number of physics substeps in which the drifting post was held back because it would
        have pulled the cable beyond ``max_stretch * length`` from the gripper end.
    n_camera_moves : int
        Number of camera moves applied since the last reset (scheduled or by hand).
    rng : numpy.random.Generator
        Generator seeded by :meth:`reset` (used for the start perturbation).

    Notes
    -----
    The world is deterministic: the same configuration, seed and command sequence give
    bit-identical trajectories. It is a context manager; ``close()`` frees the renderers.
    """

    def __init__(self, config: WorldConfig | None = None) -> None:
        if config is None:
            config = WorldConfig()
        if not isinstance(config, WorldConfig):
            raise ConfigError(f"config must be a WorldConfig, got {type(config).__name__}")
        self.config = config
        self.scene: SceneInfo = build_scene(config)
        self.model = self.scene.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.scene.joint_names])
        self._vadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in self.scene.joint_names])
        arm = set(self._vadr.tolist())
        self._cable_dofs = np.array([i for i in range(m.nv) if i not in arm], dtype=int)
        self._cable_bodies = np.array(
            [i for i in range(m.nbody) if m.body(i).name.startswith(CABLE_PREFIX + "B_")]
        )
        if self._cable_bodies.size != config.cable.n_segments:  # pragma: no cover
            raise SimulationError(
                f"expected {config.cable.n_segments} cable bodies, found {self._cable_bodies.size}"
            )
        self._last_geom = int(np.flatnonzero(m.geom_bodyid == self._cable_bodies[-1])[0])
        self._tool_site = m.site(self.scene.tool_site).id
        self._cam_ids = {c.name: m.camera(c.name).id for c in config.cameras}
        self._cam_pos0 = m.cam_pos.copy()
        self._cam_quat0 = m.cam_quat.copy()
        self._moves: tuple[CameraMoveConfig, ...] = tuple(
            sorted(config.camera_moves, key=lambda mv: mv.time)
        )
        self._next_move = 0
        self.n_camera_moves = 0
        self._u_min = np.array(config.u_min)
        self._u_max = np.array(config.u_max)
        self._q_min = np.array(config.q_min)
        self._q_max = np.array(config.q_max)
        self._renderers: dict[tuple[int, int], FrameRenderer] = {}
        # Free GL contexts before interpreter teardown even if close() is never called.
        self._finalizer = weakref.finalize(self, _close_renderers, self._renderers)
        self._closed = False
        self._digest: str | None = None
        self._home_state: NDArray[np.float64] | None = None
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._time = 0.0
        self.n_clipped_steps = 0
        self.clip_counts = np.zeros(6, dtype=int)
        self.n_position_limited = 0
        self.n_reach_limited = 0
        self.n_drift_limited = 0
        self._post: NDArray[np.float64] | None = None
        self._post_home: NDArray[np.float64] | None = None
        self._mocap = -1
        self._drift: NDArray[np.float64] | None = None
        if config.cable.end == "post":
            self._post_home = self.scene.vertices[-1].copy()
            self._post = self._post_home.copy()
            self._max_reach = config.cable.max_stretch * config.cable.length
            assert self.scene.post_body is not None
            self._mocap = int(m.body_mocapid[m.body(self.scene.post_body).id])
            if any(v != 0.0 for v in config.post_drift):
                self._drift = np.array(config.post_drift)
        # False while reset() settles: disturbances act only during an episode.
        self._active = False
        self.rng = np.random.default_rng(None)
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def q(self) -> NDArray[np.float64]:
        """Joint positions (rad), shape (6,); a copy."""
        return self.data.qpos[self._qadr].copy()

    # ---------------------------------------------------------------- running
    def reset(self, seed: int | None = None) -> None:
        """Put the arm at home (``q0``, perturbed when ``config.reset_noise > 0``) and settle.

        The cable starts from its initial bow and is simulated at rest for
        ``config.settle_time`` seconds. Afterwards ``time == 0`` and the clip counters are
        zero. The settled home state is cached, so later resets without noise are cheap and
        bit-identical to the first.

        Parameters
        ----------
        seed : int, optional
            Seeds :attr:`rng` (the start perturbation).
        """
        self._check_open()
        self._active = False
        self.rng = np.random.default_rng(seed)
        m, d = self.model, self.data
        m.cam_pos[:] = self._cam_pos0
        m.cam_quat[:] = self._cam_quat0
        if self._post_home is not None:
            self._post = self._post_home.copy()
        if self._home_state is None:
            mujoco.mj_resetData(m, d)
            mujoco.mj_forward(m, d)
            self.settle(self.config.settle_time)
            self._home_state = np.empty(mujoco.mj_stateSize(m, self._state_spec))
            mujoco.mj_getState(m, d, self._home_state, self._state_spec)
        else:
            mujoco.mj_setState(m, d, self._home_state, self._state_spec)
            mujoco.mj_forward(m, d)
        self._start()
        self.n_drift_limited = 0

    def snapshot(self) -> dict[str, Any]:
        """Everything the simulation's future depends on, as plain picklable values.

        :meth:`restore` of a snapshot into a world of the same configuration continues
        bit-identically to the world it was taken from (physics state, time, counters,
        camera poses, the drifting post, the random generator).
        """
        self._check_open()
        state = np.empty(mujoco.mj_stateSize(self.model, self._state_spec))
        mujoco.mj_getState(self.model, self.data, state, self._state_spec)
        return {
            "config_hash": self._config_digest(),
            "mj_state": state,
            "cam_pos": self.model.cam_pos.copy(),
            "cam_quat": self.model.cam_quat.copy(),
            "rng": self.rng.bit_generator.state,
            "post": None if self._post is None else self._post.copy(),
            "py": {
                k: getattr(self, k).copy()
                if isinstance(getattr(self, k), np.ndarray)
                else getattr(self, k)
                for k in _SNAPSHOT_ATTRS
            },
        }

    def _config_digest(self) -> str:
        if self._digest is None:
            text = json.dumps(self.config.to_dict(), sort_keys=True, default=str)
            self._digest = hashlib.sha256(text.encode()).hexdigest()
        return self._digest

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Put the world in the state of :meth:`snapshot` (taken from the same configuration).

        Raises
        ------
        ConfigError
            If the snapshot comes from a world of another configuration.
        """
        self._check_open()
        if snapshot.get("config_hash") != self._config_digest():
            raise ConfigError("the snapshot was taken from a world of another configuration")
        m, d = self.model, self.data
        mujoco.mj_setState(m, d, np.asarray(snapshot["mj_state"]), self._state_spec)
        m.cam_pos[:] = snapshot["cam_pos"]
        m.cam_quat[:] = snapshot["cam_quat"]
        self.rng.bit_generator.state = snapshot["rng"]
        self._post = None if snapshot["post"] is None else np.array(snapshot["post"])
        for k, v in snapshot["py"].items():
            setattr(self, k, v.copy() if isinstance(v, np.ndarray) else v)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)

    def _advance(self, u: NDArray[np.float64], duration: float) -> None:
        m, d = self.model, self.data
        n = max(1, int(np.ceil(duration / self.config.timestep - 1e-9)))
        h = duration / n
        m.opt.timestep = h
        qa, va = self._qadr, self._vadr
        q = d.qpos[qa].copy()
        drifting = self._active and self._drift is not None
        t0 = self._time
        # Exact shortcuts: q moves on a straight line, so when its end point is inside the
        # position limits no substep leaves them; and the tool moves at most
        # sum_i |u_i| * duration * ARM_REACH, so far enough inside the reach guard no
        # substep can trip it. Either way the per-substep checks below would pass.
        q_end = q + u * duration
        check_limits = bool(np.any(q_end < self._q_min) or np.any(q_end > self._q_max))
        check_reach = self._post is not None and (
            drifting
            or float(np.linalg.norm(tool_position(q, self.config.tool_length) - self._post))
            + float(np.abs(u).sum()) * duration * (ARM_REACH + self.config.tool_length)
            >= self._max_reach
        )
        for i in range(n):
            q_next = q + u * h
            if check_limits and (np.any(q_next < self._q_min) or np.any(q_next > self._q_max)):
                q_next = np.clip(q_next, self._q_min, self._q_max)
                self.n_position_limited += 1
            if check_reach and not self._reach_ok(q, q_next):
                q_next = q
                self.n_reach_limited += 1
            v = (q_next - q) / h
            if drifting:
                self._drift_post(t0 + i * h, h, q_next)
            d.qpos[qa] = q
            d.qvel[va] = v
            mujoco.mj_step(m, d)
            d.qpos[qa] = q_next
            d.qvel[va] = v
            q = q_next
        self._time += duration
        mujoco.mj_kinematics(m, d)
        cv = d.qvel[self._cable_dofs]
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(cv))):
            raise SimulationError(f"the simulation produced NaN/inf at t = {self._time:.3f} s")
        vmax = float(np.max(np.abs(cv))) if cv.size else 0.0
        if vmax > MAX_CABLE_SPEED:
            raise SimulationError(
                f"the cable blew up at t = {self._time:.3f} s (joint speed {vmax:.3g} rad/s > "
                f"{MAX_CABLE_SPEED} rad/s)"
            )
        if self._active and self._next_move < len(self._moves):
            self._apply_due_camera_moves()

    def _drift_post(self, t: float, h: float, q_next: NDArray[np.float64]) -> None:
        """Advance the drifting post over the substep ``[t, t + h]`` (s since reset)."""
        assert self._post is not None and self._drift is not None
        dt_eff = t + h - max(t, self.config.post_drift_start)
        if dt_eff <= 0.0:
            return
        new = self._post + self._drift * dt_eff
        tool = tool_position(q_next, self.config.tool_length)
        d_new = float(np.linalg.norm(new - tool))
        if d_new > self._max_reach and d_new > float(np.linalg.norm(self._post - tool)):
            self.n_drift_limited += 1
            return
        self._post = new
        self.data.mocap_pos[self._mocap] = new

    # ----------------------------------------------------------- ground truth
    def cable_vertices(self) -> NDArray[np.float64]:
        """Raw cable polyline (n_segments + 1 x 3, m, world frame), gripper end first."""
        return self._vertices(self.data)

    def home_centreline_3d(self) -> NDArray[np.float64]:
        """Centreline (n_centreline x 3, m, world frame) of the settled home state.

        The cached state ``reset()`` returns to (at ``q0``, without ``reset_noise``); the
        current state is not touched.
        """
        self._check_open()
        assert self._home_state is not None
        d = mujoco.MjData(self.model)
        mujoco.mj_setState(self.model, d, self._home_state, self._state_spec)
        mujoco.mj_kinematics(self.model, d)
        return resample_polyline(self._vertices(d), self.config.n_centreline)

    def post_position(self) -> NDArray[np.float64]:
        """Current position (m, world frame) of the post holding the clamped end; a copy.

        It is the configured position (home gripper end + ``cable.post_offset``) unless
        ``post_drift`` moves it. Raises ConfigError when the far end is free.
        """
        if self._post is None:
            raise ConfigError("the cable has no post: cable.end is 'free'")
        return self._post.copy()

    def _vertices(self, d: mujoco.MjData) -> NDArray[np.float64]:
        pts = d.xpos[self._cable_bodies]
        end = 2.0 * d.geom_xpos[self._last_geom] - pts[-1]
        return np.vstack([pts, end])

    def centreline_3d(self) -> NDArray[np.float64]:
        """Cable centreline: ``n_centreline`` points equally spaced in arc length.

        Returns
        -------
        ndarray, shape (n_centreline, 3)
            World-frame points (m), gripper end first.
        """
        return resample_polyline(self.cable_vertices(), self.config.n_centreline)

    def tool_pose(self) -> NDArray[np.float64]:
        """Pose (4x4, world frame) of the gripper end of the cable, as MuJoCo computes it."""
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[self._tool_site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[self._tool_site]
        return T

    def fk(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """Tool pose (4x4) from the pure-numpy DH model (the base is the world origin)."""
        return UR5E.fk(self.q if q is None else q, self.scene.tool)

    def jacobian(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """Geometric Jacobian J_r (6x6) of the tool point, world frame (see ur5e.jacobian)."""
        return UR5E.jacobian(self.q if q is None else q, self.scene.tool)

    # ---------------------------------------------------------------- cameras
    def camera_intrinsics(self, camera: int | str = 0) -> NDArray[np.float64]:
        """Intrinsic matrix K (3x3, px) of ``camera`` (ground truth; see ``sim.camera``)."""
        c = self.config.cameras[self.camera_index(camera)]
        return cam.intrinsics(c.width, c.height, c.fovy)

    def camera_pose(self, camera: int | str = 0) -> NDArray[np.float64]:
        """``T_world_cam`` (4x4) of ``camera``, OpenCV axes (x right, y down, z forward)."""
        c = self.config.cameras[self.camera_index(camera)]
        cid = self._cam_ids[c.name]
        return cam.pose_from_mujoco(self.data.cam_xpos[cid], self.data.cam_xmat[cid])

    def configured_camera_pose(self, camera: int | str = 0) -> NDArray[np.float64]:
        """``T_world_cam`` (4x4, OpenCV axes) of ``camera`` as configured, ignoring moves."""
        cid = self._cam_ids[self.config.cameras[self.camera_index(camera)].name]
        xmat = np.zeros(9)
        mujoco.mju_quat2Mat(xmat, self._cam_quat0[cid])
        return cam.pose_from_mujoco(self._cam_pos0[cid], xmat)

    def set_camera_pose(self, camera: int | str, T_world_cam: ArrayLike) -> None:
        """Place ``camera`` at ``T_world_cam`` (4x4, OpenCV axes: x right, y down, z forward).

        Takes effect at once for :meth:`render`, :meth:`camera_pose` and
        :meth:`centreline_px`; ``reset()`` restores the configured pose. Intrinsics are
        unchanged. Counts as a camera move (:attr:`n_camera_moves`).

        Raises
        ------
        ShapeError
            If ``T_world_cam`` is not a finite 4x4 rigid transform.
        """
        self._check_open()
        cid = self._cam_ids[self.config.cameras[self.camera_index(camera)].name]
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
        # MuJoCo cameras look along -z with y up: R_mj = R_cv diag(1, -1, -1).
        self.model.cam_pos[cid] = T[:3, 3]
        self.model.cam_quat[cid] = matrix_to_quat(R @ np.diag([1.0, -1.0, -1.0]))
        mujoco.mj_camlight(self.model, self.data)
        self.n_camera_moves += 1

    def _renderer(self, camera: int | str) -> tuple[FrameRenderer, int, tuple[int, int]]:
        self._check_open()
        c = self.config.cameras[self.camera_index(camera)]
        if not self._renderers:
            w = max(cc.width for cc in self.config.cameras)
            h = max(cc.height for cc in self.config.cameras)
            try:
                r = FrameRenderer(self.model, w, h)
            except (mujoco.FatalError, RuntimeError, ImportError) as exc:
                raise SimulationError(
                    "cannot create an offscreen renderer; set MUJOCO_GL=egl (or osmesa) before "
                    f"mujoco is first imported (import shapeservo.sim first): {exc}"
                ) from exc
            # Runs before mujoco.egl's own exit hook (LIFO), so the contexts are freed
            # while the EGL display is still alive.
            atexit.register(_close_renderers, self._renderers)
            self._renderers[(w, h)] = r
        return next(iter(self._renderers.values())), self._cam_ids[c.name], (c.width, c.height)

    def render(self, camera: int | str = 0, roi: ROI | None = None) -> NDArray[np.uint8]:
        """Colour image of ``camera``, shape (H, W, 3), RGB uint8 (a new array).

        ``roi = (x0, y0, x1, y1)`` (px) rasterises only columns ``x0 <= x < x1`` and rows
        ``y0 <= y < y1`` (the same pixels as the whole frame there); the rest is black.
        Much cheaper when perception only needs the neighbourhood of the cable.
        """
        r, cid, size = self._renderer(camera)
        return r.rgb(self.data, cid, size, roi)

    def render_depth(self, camera: int | str = 0, roi: ROI | None = None) -> NDArray[np.float32]:
        """Depth image of ``camera``, shape (H, W), float32, metres along the optical axis
        (0 outside ``roi`` when one is given, see :meth:`render`)."""
        r, cid, size = self._renderer(camera)
        return r.depth(self.data, cid, size, roi)

    # -------------------------------------------------------------- lifecycle
    def _check_open(self) -> None:
        if self._closed:
            raise SimulationError("this CableWorld is closed")

    def close(self) -> None:
        """Free the renderers; the world cannot be used afterwards. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._finalizer()

    def __repr__(self) -> str:
        c = self.config
        return (
            f"CableWorld(t={self._time:.3f} s, q={np.round(self.q, 3).tolist()}, "
            f"cable={c.cable.length} m/{c.cable.n_segments} seg, end={c.cable.end!r}, "
            f"cameras={list(self.camera_names)})"
        )

    def state(self) -> dict[str, Any]:
        """:meth:`ArmWorld.state` and the drifting post's counter."""
        return {**super().state(), "n_drift_limited": self.n_drift_limited}


def make_world(scene: WorldConfig) -> CableWorld:
    """The built-in world factory ``"mujoco"`` (see :mod:`shapeservo.worlds`).

    It takes no settings beyond the scene: every key of ``[world]`` is a
    :class:`~shapeservo.sim.config.WorldConfig` field.
    """
    return CableWorld(scene)


make_world.takes_scene = True  # type: ignore[attr-defined]
