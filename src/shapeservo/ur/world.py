"""A Universal Robots arm as a :class:`~shapeservo.robot.interface.World`, through ur-rtde.

Each :meth:`URWorld.step` is one control period, in this order:

1. the robot is checked: connected, fresh data (``getTimestamp`` advanced within
   ``read_timeout_s``), running (robot mode 7), in normal safety mode, the control script
   alive; otherwise the arm is stopped and :class:`~shapeservo.ur.rtde.RobotFault` (or
   :class:`~shapeservo.ur.rtde.RobotConnectionError`) is raised;
2. the command is made safe *before* it is sent: clipped to the velocity limits, scaled
   down so that no joint passes its position limit within the period plus the distance
   the arm needs to stop (at the smaller of ``acceleration`` and ``stop_deceleration``),
   and replaced by zero when it would
   take the tool point out of the tool box (or further out);
3. one ``speedJ(u, acceleration, dt)`` and a watchdog kick (in a dry run: the command is
   logged instead, nothing is sent); the first command arms the controller's RTDE
   watchdog (``setWatchdog``), so the set-up before it (targets, homing) cannot trip it;
4. the world waits on its :class:`~shapeservo.loop.pacing.Pacer` for the end of the
   period (ur-rtde's ``initPeriod``/``waitPeriod`` pattern), counting deadline misses,
   and kicks the watchdog as the next period begins. Waits at rest (settling after a
   ``moveJ``) kick it every period.

The arm stops (``speedStop``) on every way out: :meth:`URWorld.stop` (the loop calls it
when an episode ends, by any path: convergence, time, the perception watchdog, a deadline
overrun, an exception, a signal), :meth:`URWorld.close`, a fault found in step 1, and, on
the controller's side, the RTDE watchdog when no command arrives for
``watchdog_periods`` periods (a stalled or killed process).

The world knows no camera of its own: it renders through the camera given to it (any
object with ``render(camera) -> (H, W, 3) uint8``), and it has no ground truth unless one
is given (a simulated arm's, see :mod:`shapeservo.ur.sim`).
"""

from __future__ import annotations

import logging
import math
from types import TracebackType
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_vector, check_positive
from shapeservo.errors import ConfigError, ShapeServoError
from shapeservo.loop.pacing import Clock, Pacer, WallClock
from shapeservo.robot.ur5e import tool_position
from shapeservo.ur.config import URConfig
from shapeservo.ur.rtde import (
    ROBOT_MODE_RUNNING,
    ROBOT_MODES,
    SAFETY_MODE_NORMAL,
    SAFETY_MODES,
    RobotConnectionError,
    RobotFault,
)

__all__ = ["SourceCamera", "URWorld", "make_world"]

log = logging.getLogger("shapeservo.ur")

Array = NDArray[np.float64]


class URWorld:
    """A UR arm commanded by joint speeds once per period (see the module docstring).

    Parameters
    ----------
    control : RTDEControl or None
        ``rtde_control.RTDEControlInterface`` (or the double); ``None`` only in a dry run.
    receive : RTDEReceive
        ``rtde_receive.RTDEReceiveInterface`` (or the double).
    config : URConfig
        Limits and safety settings.
    camera : object with ``render(camera)``
        The camera(s) watching the cable; closed with the world when it has ``close()``.
    clock : Clock, optional
        The wall clock (default); a simulated arm passes its simulated clock.
    truth : object, optional
        The true cable (``centreline_px(camera)``, ``centreline_3d()``), for a simulated arm.

    Attributes
    ----------
    pacer : Pacer
        The period schedule; the loop logs its lateness and misses.
    commands : list of (float, list of float)
        In a dry run, ``(time s, u rad/s)`` of every command that would have been sent.
    n_clipped, n_position_scaled, n_box_holds, n_stops : int
        Commands clipped to the velocity limits, scaled down before a position limit,
        replaced by zero at the tool box; ``speedStop`` calls.
    """

    def __init__(
        self,
        control: Any,
        receive: Any,
        config: URConfig,
        camera: Any,
        clock: Clock | None = None,
        truth: Any = None,
    ) -> None:
        if not isinstance(config, URConfig):
            raise ConfigError(f"config must be a URConfig, got {type(config).__name__}")
        if control is None and not config.dry_run:
            raise ConfigError("a UR world without a control interface must be a dry run")
        self.config = config
        self._control = None if config.dry_run else control
        self._receive = receive
        self._camera = camera
        self._truth = truth
        self.clock: Clock = WallClock() if clock is None else clock
        self.pacer = Pacer(self.clock, config.dt, config.max_late_periods * config.dt)
        self._u_min, self._u_max = np.array(config.u_min), np.array(config.u_max)
        self._q_min, self._q_max = np.array(config.q_min), np.array(config.q_max)
        self._box_min, self._box_max = np.array(config.tool_box_min), np.array(config.tool_box_max)
        self.commands: list[tuple[float, list[float]]] = []
        self.n_clipped = self.n_position_scaled = self.n_box_holds = self.n_stops = 0
        self._closed = False
        self._t0 = self.clock.now()
        self._ts = (math.nan, self._t0)  # (last RTDE timestamp, when it last changed)
        self._armed = False  # the RTDE watchdog, armed by the first step
        self._check_kinematics()

    # ----------------------------------------------------------------- state
    @property
    def q(self) -> Array:
        """Joint positions (rad), from the receive interface; a new array."""
        return np.asarray(self._receive.getActualQ(), dtype=np.float64)

    @property
    def time(self) -> float:
        """Seconds on the world's clock since the last :meth:`reset` (or creation)."""
        return self.clock.now() - self._t0

    @property
    def dt(self) -> float:
        """Control period, s."""
        return self.config.dt

    def velocity_limits(self) -> tuple[Array, Array]:
        """``(u_min, u_max)`` (rad/s); copies."""
        return self._u_min.copy(), self._u_max.copy()

    def position_limits(self) -> tuple[Array, Array]:
        """``(q_min, q_max)`` (rad); copies."""
        return self._q_min.copy(), self._q_max.copy()

    def ground_truth(self) -> Any:
        """The true cable when one was given (a simulated arm), else ``None``."""
        return self._truth

    def tool_position(self, q: ArrayLike | None = None) -> Array:
        """The tool point (m, base frame) at ``q`` (default: now), UR5e kinematics."""
        qv = self.q if q is None else as_vector(q, "q", size=6)
        return tool_position(qv, self.config.tool_length)

    def state(self) -> dict[str, Any]:
        """Counters for the logs: commands made safe, stops, deadline misses."""
        p = self.pacer
        return {
            "time": self.time,
            "dry_run": self.config.dry_run,
            "n_clipped": self.n_clipped,
            "n_position_scaled": self.n_position_scaled,
            "n_box_holds": self.n_box_holds,
            "n_stops": self.n_stops,
            "n_periods": p.n_periods,
            "deadline_misses": p.n_misses,
            "worst_late_ms": 1e3 * p.worst_late_s,
        }

    # ---------------------------------------------------------------- safety
    def _check_kinematics(self) -> None:
        """Refuse an arm whose TCP the package's kinematics would place elsewhere."""
        tcp = np.asarray(self._receive.getActualTCPPose(), dtype=np.float64)[:3]
        mine = self.tool_position()
        gap = float(np.linalg.norm(tcp - mine))
        if not gap <= self.config.fk_tolerance_m:
            raise ConfigError(
                f"the controller puts the TCP at {np.round(tcp, 4).tolist()} m but the UR5e "
                f"kinematics with tool_length = {self.config.tool_length} m at "
                f"{mine.round(4).tolist()} ({gap * 1e3:.1f} mm apart > fk_tolerance_m): set "
                "the TCP offset on the controller to (0, 0, tool_length) or fix tool_length"
            )

    def _check_robot(self) -> None:
        """Connected, fresh, running, normal: else stop the arm and raise."""
        r = self._receive
        if not r.isConnected():
            self.stop()
            raise RobotConnectionError("the RTDE receive connection to the controller was lost")
        now, ts = self.clock.now(), float(r.getTimestamp())
        if ts != self._ts[0]:
            self._ts = (ts, now)
        elif now - self._ts[1] > self.config.read_timeout_s:
            self.stop()
            raise RobotConnectionError(
                f"no data from the controller for {now - self._ts[1]:.2f} s "
                f"(> read_timeout_s = {self.config.read_timeout_s} s)"
            )
        mode, safety = int(r.getRobotMode()), int(r.getSafetyMode())
        if mode != ROBOT_MODE_RUNNING or safety != SAFETY_MODE_NORMAL:
            self.stop()
            raise RobotFault(
                f"the robot left normal operation: robot mode {mode} "
                f"({ROBOT_MODES.get(mode, '?')}), safety mode {safety} "
                f"({SAFETY_MODES.get(safety, '?')}); the arm was told to stop"
            )
        c = self._control
        if c is not None and not c.isProgramRunning():
            raise RobotFault(
                "the control script no longer runs on the controller (stopped by the RTDE "
                "watchdog, a protective stop or the pendant)"
            )

    def safe_command(self, q: Array, u: Array) -> Array:
        """``u`` (rad/s) made safe at ``q`` (rad): clipped, scaled before the position
        limits, zero at the tool box (see the module docstring); counts each."""
        cfg = self.config
        safe = np.clip(u, self._u_min, self._u_max)
        if np.any(safe != u):
            self.n_clipped += 1
        speed = float(np.max(np.abs(safe)))
        if speed == 0.0:
            return safe
        # q + s u (dt + s speed / (2 a)) stays inside the limits: the largest s in [0, 1];
        # a: the slower of the two ways the arm is brought to rest (a zero speedJ, speedStop)
        a, dt = min(cfg.acceleration, cfg.stop_deceleration), cfg.dt
        room = np.where(safe > 0, self._q_max - q, q - self._q_min).clip(min=0.0)
        au = np.abs(safe)
        A, B = au * speed / (2.0 * a), au * dt
        need = A + B > room
        if np.any(need):
            s = (-B[need] + np.sqrt(B[need] ** 2 + 4.0 * A[need] * room[need])) / (2.0 * A[need])
            safe = safe * float(np.clip(s.min(), 0.0, 1.0))
            self.n_position_scaled += 1
            speed = float(np.max(np.abs(safe)))
        horizon = dt + speed / (2.0 * a)
        p_next = tool_position(q + safe * horizon, cfg.tool_length)
        out_next = self._outside(p_next)
        if out_next > 0.0 and out_next >= self._outside(tool_position(q, cfg.tool_length)):
            self.n_box_holds += 1
            return np.zeros(6)
        return safe

    def _outside(self, p: Array) -> float:
        """How far (m) ``p`` lies outside the tool box (0 inside)."""
        gap = np.maximum(self._box_min - p, 0.0) + np.maximum(p - self._box_max, 0.0)
        return float(np.linalg.norm(gap))

    # --------------------------------------------------------------- running
    def step(self, u: ArrayLike, dt: float | None = None) -> None:
        """Command joint velocity ``u`` (rad/s) for one period and wait for its end.

        A ``dt`` (s) longer than the control period holds the command for
        ``ceil(dt / period)`` periods (the watchdog is kicked every period meanwhile).

        Raises
        ------
        RobotFault, RobotConnectionError
            If the robot is not in normal operation or the connection is lost (the arm
            has been told to stop).
        """
        self._check_open()
        uv = as_vector(u, "u", size=6)
        period = self.config.dt if dt is None else check_positive(dt, "dt")
        self._check_robot()
        self._arm_watchdog()
        safe = self.safe_command(self.q, uv)
        self._send(safe)
        for _ in range(max(1, math.ceil(period / self.config.dt - 1e-9))):
            self.pacer.wait()
            self._kick()  # a new period begins: the watchdog counts from here

    def _arm_watchdog(self) -> None:
        """Arm the controller's RTDE watchdog (once, at the first command: from then on a
        silence of ``watchdog_periods`` periods stops the arm)."""
        if self._armed or self._control is None:
            return
        rate = 1.0 / (self.config.watchdog_periods * self.config.dt)
        if not self._control.setWatchdog(rate):
            self.stop()
            raise RobotFault(f"the controller refused setWatchdog({rate:.3g} Hz)")
        self._armed = True

    def _kick(self) -> None:
        if self._control is not None and not self._control.kickWatchdog():
            self.stop()
            raise RobotFault("the controller refused a watchdog kick; the arm was told to stop")

    def _hold(self, seconds: float) -> None:
        """Wait ``seconds`` at rest, kicking the watchdog every period."""
        end = self.clock.now() + seconds
        while self.clock.now() < end - 1e-12:
            self.clock.sleep_until(min(end, self.clock.now() + self.config.dt))
            self._kick()

    def _send(self, u: Array) -> None:
        cfg = self.config
        if self._control is None:
            self.commands.append((self.time, u.tolist()))
            log.info(
                "dry run, not sent: speedJ(%s, %g, %g)",
                np.round(u, 4).tolist(),
                cfg.acceleration,
                cfg.dt,
            )
            return
        if not self._control.speedJ(u.tolist(), cfg.acceleration, cfg.dt):
            self.stop()
            raise RobotFault("the controller refused speedJ; the arm was told to stop")
        self._kick()

    def stop(self) -> bool:
        """``speedStop`` at ``stop_deceleration``; never raises (it runs on the way out of
        every error). Returns whether the controller accepted it."""
        self.n_stops += 1
        if self._control is None:
            log.info("dry run, not sent: speedStop(%g)", self.config.stop_deceleration)
            return True
        try:
            ok = bool(self._control.speedStop(self.config.stop_deceleration))
        except Exception as exc:  # the connection may be gone; the watchdog stops the arm
            log.error("speedStop failed: %s: %s", type(exc).__name__, exc)
            return False
        if not ok:
            log.error("the controller refused speedStop")
        return ok

    def _move(self, q: Array, what: str) -> None:
        """``moveJ`` to ``q`` (blocking), then rest ``settle_s``."""
        cfg = self.config
        self.stop()
        if self._control is None:
            log.info("dry run, not sent: moveJ(%s) to %s", np.round(q, 4).tolist(), what)
        elif not self._control.moveJ(q.tolist(), cfg.move_speed, cfg.move_acceleration, False):
            self.stop()
            raise RobotFault(f"the controller refused moveJ to {what}; the arm was told to stop")
        self._hold(cfg.settle_s)

    def reset(self, seed: int | None = None) -> None:
        """Stop, ``moveJ`` to ``q_home``, rest ``settle_s``; the clock starts again.
        ``seed`` is ignored (a real arm starts where it is sent)."""
        self._check_open()
        self._check_robot()
        self._move(np.array(self.config.q_home), "home")
        self.pacer.restart()
        self._t0 = self.clock.now()

    def set_joint_positions(self, q: ArrayLike, settle: float | None = None) -> None:
        """``moveJ`` to ``q`` (rad, inside the position limits and with the tool in its
        box), then rest ``settle`` s (default ``settle_s``)."""
        self._check_open()
        qv = as_vector(q, "q", size=6)
        if np.any(qv < self._q_min - 1e-9) or np.any(qv > self._q_max + 1e-9):
            raise ConfigError(f"q = {np.round(qv, 4).tolist()} rad is outside the position limits")
        if self._outside(tool_position(qv, self.config.tool_length)) > 0.0:
            raise ConfigError(f"q = {np.round(qv, 4).tolist()} rad puts the tool outside its box")
        self._check_robot()
        self._move(qv, f"q = {np.round(qv, 4).tolist()}")
        if settle is not None and settle != self.config.settle_s:
            extra = check_positive(settle, "settle", allow_zero=True) - self.config.settle_s
            self._hold(max(extra, 0.0))
        self.pacer.begin_period()

    def wait_until_still(
        self, tol: float = 2e-4, chunk: float = 0.25, max_seconds: float = 10.0
    ) -> float:
        """Hold still in chunks of ``chunk`` s until the true cable (when known) moved less
        than ``tol`` m in a chunk, or for ``max_seconds`` without one; the seconds waited."""
        check_positive(tol, "tol")
        check_positive(chunk, "chunk")
        limit = check_positive(max_seconds, "max_seconds")
        self.stop()
        waited, prev = 0.0, None if self._truth is None else self._truth.centreline_3d()
        while waited < limit:
            self._hold(chunk)
            waited += chunk
            if prev is not None:
                cur = self._truth.centreline_3d()
                if float(np.abs(cur - prev).max()) < tol:
                    break
                prev = cur
        self.pacer.begin_period()
        return waited

    def render(self, camera: int | str = 0) -> NDArray[np.uint8]:
        """The camera's latest colour image, (H, W, 3) RGB uint8."""
        self._check_open()
        return self._camera.render(camera)

    def frame_time(self, camera: int | str = 0) -> float | None:
        """When the latest rendered frame reached this process (s, ``time.perf_counter()``;
        ``None`` when the camera does not say): the loop logs the time from it to the
        command (``ms_frame_to_command``)."""
        stamp = getattr(self._camera, "frame_time", None)
        return None if stamp is None else stamp(camera)

    # ------------------------------------------------------------- lifecycle
    def _check_open(self) -> None:
        if self._closed:
            raise ShapeServoError("this URWorld is closed")

    def close(self) -> None:
        """Stop the arm, end the control script, disconnect, close the camera. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        for end in (
            getattr(self._control, "stopScript", None),
            getattr(self._control, "disconnect", None),
            getattr(self._receive, "disconnect", None),
            getattr(self._camera, "close", None),
        ):
            if end is None:
                continue
            try:
                end()
            except Exception as exc:  # closing goes on: each part is released
                log.error("closing the UR world: %s: %s", type(exc).__name__, exc)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        dry = ", dry run" if self.config.dry_run else ""
        return f"URWorld(host={self.config.host!r}, dt={self.config.dt:.4g} s{dry})"


def make_world(**table: Any) -> URWorld:
    """The world factory ``"ur"``: a real arm at ``host`` (the ``[world]`` table holds
    :class:`~shapeservo.ur.config.URConfig`'s keys and ``camera``, a table for the camera
    source). Connects within ``connect_timeout_s`` or fails with one line."""
    from shapeservo.ur.rtde import connect

    camera = table.pop("camera", None)
    cfg = URConfig.from_dict(table)
    if not cfg.host:
        raise ConfigError("the UR arm's [world] table must set host (the controller's address)")
    if not isinstance(camera, dict):
        raise ConfigError(
            "the UR arm's [world] table must describe its camera in a [world.camera] table "
            f"(see docs/lab.md), got {camera!r}"
        )
    # a dry run opens no control interface: no script is uploaded, nothing can move
    control, receive = connect(cfg.host, not cfg.dry_run, timeout_s=cfg.connect_timeout_s)
    try:
        return URWorld(control, receive, cfg, _camera_source(camera))
    except BaseException:
        for end in (getattr(control, "disconnect", None), receive.disconnect):
            if end is not None:
                end()
        raise


class SourceCamera:
    """A camera source (:mod:`shapeservo.cameras`: ``read() -> Frame | None``) as the
    world's ``render``: each render is the source's next frame; a source that ends (or
    returns nothing) is an error, the arm being stopped on the way out."""

    def __init__(self, source: Any) -> None:
        self.source = source
        self.last: Any = None

    def render(self, camera: int | str = 0) -> NDArray[np.uint8]:
        frame = self.source.read()
        if frame is None:
            raise ShapeServoError(f"the camera {self.source!r} delivered no frame (it ended)")
        self.last = frame
        return frame.rgb

    def frame_time(self, camera: int | str = 0) -> float | None:
        """When the last frame rendered reached this process (s, ``time.perf_counter()``)."""
        return None if self.last is None else float(self.last.host_t)

    def close(self) -> None:
        self.source.close()


def _camera_source(spec: dict[str, Any]) -> SourceCamera:
    """The camera of a real arm from its ``[world.camera]`` table: ``source`` as
    ``shapeservo track`` takes it (``"0"``, ``"realsense"``, a video, ...), the other keys
    the source's options."""
    options = dict(spec)
    source = options.pop("source", None)
    if source is None:
        raise ConfigError(
            '[world.camera] must name its source, e.g. source = "0" (a camera device) or '
            'source = "realsense"'
        )
    try:
        from shapeservo.cameras import open_source
    except ImportError as exc:
        raise ConfigError(f"this installation has no camera sources ({exc})") from None
    return SourceCamera(open_source(str(source), **options))
