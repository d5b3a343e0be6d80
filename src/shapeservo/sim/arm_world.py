"""What every simulated world of this package shares, whatever engine moves its cable.

:class:`ArmWorld` is the engine-independent half of :class:`~shapeservo.sim.world.CableWorld`
(MuJoCo) and :class:`~shapeservo.sim.elastica_world.ElasticaWorld` (PyElastica): the
kinematic UR5e's limits and guarded motions (clipping and counting commands, straight
joint-space moves, settling, waiting until the cable is still), the start perturbation and
counters of ``reset``, the cameras' bookkeeping (names, indices, sizes, relative and scheduled
moves) and the projection of the true centreline. An engine supplies the rest:

- state: ``config`` (a :class:`~shapeservo.sim.config.WorldConfig`), ``_u_min``, ``_u_max``,
  ``_q_min``, ``_q_max`` (arrays), ``_time``, ``_moves``/``_next_move`` (the scheduled camera
  moves), ``_post`` and ``_max_reach`` (the reach guard, with a clamped end);
- ``_advance(u, duration)``: integrate the cable while the arm moves at ``u`` (rad/s);
- ``centreline_3d()``, ``camera_intrinsics(camera)``, ``camera_pose(camera)``,
  ``set_camera_pose(camera, T)``, ``_check_open()``, ``close()``.
"""

from __future__ import annotations

from types import TracebackType
from typing import Any, Literal, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_vector, check_positive
from shapeservo.errors import ConfigError
from shapeservo.robot.ur5e import UR5E, tool_position
from shapeservo.sim import camera as cam
from shapeservo.sim.actuator import actuate
from shapeservo.sim.rotations import rotvec_deg_to_matrix

__all__ = ["ACTUATOR_STATE", "ARM_REACH", "ArmWorld", "tool_position"]

#: The attributes holding the actuator model's state (:mod:`shapeservo.sim.actuator`), which
#: a world's snapshot keeps.
ACTUATOR_STATE = ("_v_actual", "_pending")

#: Upper bound (m) on the distance from any arm joint axis to the flange: the sum of the
#: UR5e's link lengths and offsets (the tool point adds ``tool_length``).
ARM_REACH = float(sum(abs(v) for v in UR5E.a) + sum(abs(v) for v in UR5E.d))


class ArmWorld:
    """The engine-independent part of a simulated world (see the module docstring).

    Not a world on its own: :class:`~shapeservo.sim.world.CableWorld` and
    :class:`~shapeservo.sim.elastica_world.ElasticaWorld` are.
    """

    config: Any
    _u_min: NDArray[np.float64]
    _u_max: NDArray[np.float64]
    _q_min: NDArray[np.float64]
    _q_max: NDArray[np.float64]
    _time: float

    def _advance(self, u: NDArray[np.float64], duration: float) -> None:  # pragma: no cover
        raise NotImplementedError

    def _check_open(self) -> None:  # pragma: no cover
        raise NotImplementedError

    def centreline_3d(self) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def camera_intrinsics(self, camera: int | str = 0) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def camera_pose(self, camera: int | str = 0) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def set_camera_pose(
        self, camera: int | str, T_world_cam: ArrayLike
    ) -> None:  # pragma: no cover
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover
        raise NotImplementedError

    def state(self) -> dict[str, Any]:
        """A small summary of the state (for logs): time, q, clip counters."""
        return {
            "time": self._time,
            "q": self.q.tolist(),
            "n_clipped_steps": self.n_clipped_steps,
            "clip_counts": self.clip_counts.tolist(),
            "n_position_limited": self.n_position_limited,
            "n_reach_limited": self.n_reach_limited,
            "n_camera_moves": self.n_camera_moves,
        }

    def _start(self) -> None:
        """The end of ``reset``: the start perturbation (``config.reset_noise``), then the
        clock and the counters back to zero and the camera moves due at ``t = 0`` applied."""
        if self.config.reset_noise > 0.0:
            r = self.config.reset_noise
            q = np.clip(
                np.array(self.config.q0) + self.rng.uniform(-r, r, size=6), self._q_min, self._q_max
            )
            self.move_to(q)
            self.settle(self.config.settle_time)
        self._time = 0.0
        self._v_actual = np.zeros(6)  # the joints' speed (rad/s) under sim/actuator.py's model
        self._pending = np.zeros((self.config.command_latency, 6))  # commands not yet acting
        self.n_clipped_steps = 0
        self.clip_counts[:] = 0
        self.n_position_limited = 0
        self.n_reach_limited = 0
        self.n_camera_moves = 0
        self._next_move = 0
        self._active = True
        self._apply_due_camera_moves()

    @property
    def time(self) -> float:
        """Simulated time (s) since the end of the last :meth:`reset`."""
        return self._time

    def ground_truth(self) -> Self:
        """The ground truth of this world: itself (the simulator knows the cable)."""
        return self

    @property
    def dt(self) -> float:
        """Control period (s): the default duration of :meth:`step`."""
        return self.config.dt

    def velocity_limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per-joint ``(u_min, u_max)`` (rad/s); copies."""
        return self._u_min.copy(), self._u_max.copy()

    def position_limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per-joint ``(q_min, q_max)`` (rad); copies."""
        return self._q_min.copy(), self._q_max.copy()

    def step(self, u: ArrayLike, dt: float | None = None) -> None:
        """Execute joint velocity ``u`` (rad/s) for ``dt`` seconds.

        The command is clipped to ``[u_min, u_max]`` (counted in :attr:`n_clipped_steps`
        and :attr:`clip_counts`); a joint reaching a position limit stops there (counted in
        :attr:`n_position_limited`). Otherwise ``q(t + dt) = q(t) + u dt`` exactly, unless
        the scene models a real arm's actuators (``command_latency``, ``accel_limit``,
        ``tracking_tau``: :mod:`shapeservo.sim.actuator`), which then execute it.

        Parameters
        ----------
        u : array_like, shape (6,)
            Joint velocity (rad/s).
        dt : float, optional
            Duration (s); ``config.dt`` when omitted.

        Raises
        ------
        ShapeError
            If ``u`` is not 6 finite numbers.
        SimulationError
            If the physics becomes unstable.
        """
        self._check_open()
        uv = as_vector(u, "u", size=6)
        duration = self.config.dt if dt is None else check_positive(dt, "dt")
        over = (uv > self._u_max) | (uv < self._u_min)
        if np.any(over):
            self.n_clipped_steps += 1
            self.clip_counts += over
            uv = np.clip(uv, self._u_min, self._u_max)
        c = self.config
        if c.command_latency:  # the command of this step acts `command_latency` steps later
            queue = self._pending  # oldest first, shifted in place (a snapshot copies it)
            acting = queue[0].copy()
            queue[:-1] = queue[1:]
            queue[-1] = uv
            uv = acting
        if c.accel_limit > 0.0 or c.tracking_tau > 0.0:
            n = max(1, int(np.ceil(duration / c.timestep - 1e-9)))
            h = duration / n
            for _ in range(n):
                v0 = self._v_actual
                self._v_actual = actuate(v0, uv, h, c.accel_limit, c.tracking_tau)
                self._advance(0.5 * (v0 + self._v_actual), h)
        else:
            self._v_actual = uv
            self._advance(uv, duration)

    def settle(self, seconds: float) -> None:
        """Hold the arm still for ``seconds`` of simulated time (the cable relaxes)."""
        self._check_open()
        s = check_positive(seconds, "seconds", allow_zero=True)
        if s > 0.0:
            self._advance(np.zeros(6), s)

    def wait_until_still(
        self, tol: float = 2e-4, chunk: float = 0.25, max_seconds: float = 10.0
    ) -> float:
        """Hold the arm still until the cable stops moving.

        Settles in chunks of ``chunk`` seconds until no centreline point moves more than
        ``tol`` metres during a chunk, or ``max_seconds`` have passed.

        Returns
        -------
        float
            Simulated seconds waited.
        """
        tol_m = check_positive(tol, "tol")
        ch = check_positive(chunk, "chunk")
        limit = check_positive(max_seconds, "max_seconds")
        waited = 0.0
        prev = self.centreline_3d()
        while waited < limit:
            self.settle(ch)
            waited += ch
            cur = self.centreline_3d()
            if float(np.abs(cur - prev).max()) < tol_m:
                break
            prev = cur
        return waited

    def move_to(self, q: ArrayLike, speed: float = 1.0) -> float:
        """Drive the arm along a straight joint-space line to ``q`` within the limits.

        The joint velocity is constant, the largest one for which every joint stays within
        ``speed`` times its velocity limit; the cable reacts physically on the way.

        Parameters
        ----------
        q : array_like, shape (6,)
            Goal joint positions (rad), within the position limits.
        speed : float
            Fraction in (0, 1] of the velocity limits.

        Returns
        -------
        float
            Duration of the motion (s).
        """
        self._check_open()
        goal = self._check_q(q)
        frac = check_positive(speed, "speed")
        if frac > 1.0:
            raise ConfigError(f"speed must be in (0, 1], got {speed}")
        dq = goal - self.q
        lim = np.where(dq >= 0, self._u_max, -self._u_min) * frac
        duration = float(np.max(np.abs(dq) / lim))
        if duration <= 0.0:
            return 0.0
        u = dq / duration
        n_full = int(duration // self.config.dt)
        for _ in range(n_full):
            self._advance(u, self.config.dt)
        rest = duration - n_full * self.config.dt
        if rest > 1e-12:
            self._advance(u, rest)
        return duration

    def set_joint_positions(self, q: ArrayLike, settle: float | None = None) -> None:
        """Bring the arm to ``q`` (rad) and let the cable settle.

        The arm moves there along a straight joint-space line at the velocity limits (see
        :meth:`move_to`) rather than jumping, so the clamped cable is never torn; then it
        rests ``settle`` seconds (default ``config.settle_time``). Time advances.
        """
        self.move_to(q)
        self.settle(self.config.settle_time if settle is None else settle)

    def _check_q(self, q: ArrayLike) -> NDArray[np.float64]:
        qv = as_vector(q, "q", size=6)
        tol = 1e-9
        if np.any(qv < self._q_min - tol) or np.any(qv > self._q_max + tol):
            raise ConfigError(
                f"q = {np.round(qv, 4)} rad is outside the joint position limits "
                f"[{np.round(self._q_min, 4)}, {np.round(self._q_max, 4)}]"
            )
        return np.clip(qv, self._q_min, self._q_max)

    def _apply_due_camera_moves(self) -> None:
        while (
            self._next_move < len(self._moves)
            and self._moves[self._next_move].time <= self._time + 1e-9
        ):
            mv = self._moves[self._next_move]
            self._next_move += 1
            self.move_camera(mv.camera, mv.translation, mv.rotation_deg, mv.rotation_frame)

    def _reach_ok(self, q: NDArray[np.float64], q_next: NDArray[np.float64]) -> bool:
        """False if moving to ``q_next`` takes the gripper beyond the reach guard, outwards."""
        assert self._post is not None
        d_next = float(np.linalg.norm(tool_position(q_next, self.config.tool_length) - self._post))
        if d_next <= self._max_reach:
            return True
        d_now = float(np.linalg.norm(tool_position(q, self.config.tool_length) - self._post))
        return d_next <= d_now

    def centreline_px(self, camera: int | str = 0) -> NDArray[np.float64]:
        """The centreline projected into ``camera``.

        Returns
        -------
        ndarray, shape (n_centreline, 2)
            ``(x, y) = (column, row)`` subpixel coordinates, origin at the centre of the
            top-left pixel, gripper end first.
        """
        px, _ = cam.project(
            self.centreline_3d(), self.camera_intrinsics(camera), self.camera_pose(camera)
        )
        return px

    def camera_index(self, camera: int | str) -> int:
        """Index of ``camera`` (an index or a name); raises ConfigError if unknown."""
        cams = self.config.cameras
        if isinstance(camera, str):
            for i, c in enumerate(cams):
                if c.name == camera:
                    return i
            raise ConfigError(
                f"unknown camera {camera!r}; expected one of {[c.name for c in cams]}"
            )
        if isinstance(camera, bool) or not isinstance(camera, int | np.integer):
            raise ConfigError(f"camera must be an index or a name, got {camera!r}")
        if not 0 <= int(camera) < len(cams):
            raise ConfigError(f"camera index {camera} out of range [0, {len(cams) - 1}]")
        return int(camera)

    @property
    def camera_names(self) -> tuple[str, ...]:
        """Names of the cameras, in configuration order."""
        return tuple(c.name for c in self.config.cameras)

    def move_camera(
        self,
        camera: int | str = 0,
        translation: ArrayLike = (0.0, 0.0, 0.0),
        rotation_deg: ArrayLike = (0.0, 0.0, 0.0),
        rotation_frame: Literal["camera", "world"] = "camera",
    ) -> NDArray[np.float64]:
        """Move ``camera`` relative to its current pose (a bump to an uncalibrated setup).

        The camera centre moves by ``translation`` and the orientation turns about the
        camera centre by the rotation vector ``rotation_deg``. Moves accumulate;
        ``reset()`` restores the configured pose. Takes effect at once for :meth:`render`,
        :meth:`camera_pose` and :meth:`centreline_px` (ground truth stays consistent).

        Parameters
        ----------
        camera : int or str
            Camera index or name.
        translation : array_like, shape (3,)
            Displacement of the camera centre (m, world frame).
        rotation_deg : array_like, shape (3,)
            Rotation vector (unit axis times angle, degrees, < 180) of the change of
            orientation, with axes of ``rotation_frame``.
        rotation_frame : {"camera", "world"}
            ``"camera"``: the camera's own current OpenCV axes (x right, y down, z forward),
            so ``(0, 5, 0)`` pans 5 deg to the right and ``(5, 0, 0)`` tilts 5 deg up;
            ``"world"``: world axes (``(0, 0, 5)`` yaws 5 deg counter-clockwise seen from
            above).

        Returns
        -------
        ndarray, shape (4, 4)
            The new ``T_world_cam``.
        """
        t = as_vector(translation, "translation", size=3)
        rv = as_vector(rotation_deg, "rotation_deg", size=3)
        if float(np.linalg.norm(rv)) >= 180.0:
            raise ConfigError(f"rotation_deg must be shorter than 180 degrees, got {rv}")
        if rotation_frame not in ("camera", "world"):
            raise ConfigError(f"rotation_frame must be 'camera' or 'world', got {rotation_frame!r}")
        T = self.camera_pose(camera)
        dR = rotvec_deg_to_matrix(rv)
        T[:3, :3] = T[:3, :3] @ dR if rotation_frame == "camera" else dR @ T[:3, :3]
        T[:3, 3] += t
        self.set_camera_pose(camera, T)
        return T

    def image_size(self, camera: int | str = 0) -> tuple[int, int]:
        """``(width, height)`` (px) of ``camera``."""
        c = self.config.cameras[self.camera_index(camera)]
        return c.width, c.height

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
