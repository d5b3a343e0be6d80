"""``--world ur-sim``: the UR adapter, unchanged, on a simulated controller.

:func:`make_world` builds the MuJoCo cable world of the scene, puts the simulated UR
controller of :mod:`shapeservo.sim.rtde_double` in front of it and returns the very
:class:`~shapeservo.ur.world.URWorld` that drives a real arm, talking to the doubles of
ur-rtde's interfaces. Everything the real arm does runs: ``speedJ`` once per period with
its acceleration ramp, the watchdog, the stops, the position and tool-box checks, the
pacing on a clock, the robot-mode checks. Only the camera (the scene's renderer) and the
ground truth (the simulator's, for scoring) come from the simulation.

``clock = "sim"`` (default) runs on simulated time, as fast as the CPU allows and
deterministic; ``clock = "wall"`` paces the loop by the wall clock, as a real arm does
(deadline misses then count the CPU's real lateness), less the time the simulation itself
takes (:class:`SimulationFreeClock`: a real controller costs the loop nothing).
"""

from __future__ import annotations

import itertools
import time
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.loop.pacing import SimClock, WallClock
from shapeservo.robot.ur5e import tool_position
from shapeservo.sim.config import WorldConfig
from shapeservo.sim.rtde_double import RTDEControlDouble, RTDEReceiveDouble, SimulatedUR
from shapeservo.sim.world import CableWorld
from shapeservo.ur.config import URConfig
from shapeservo.ur.world import URWorld

__all__ = ["URSimWorld", "make_world", "tool_box_of"]


class _SyncedView:
    """The simulator seen through the controller's clock: the camera and the truth
    always show the arm where the simulated controller has brought it by now."""

    def __init__(self, robot: SimulatedUR, sim: CableWorld) -> None:
        self.robot, self.sim = robot, sim

    def render(self, camera: int | str = 0) -> NDArray[np.uint8]:
        self.robot.sync()
        return self.sim.render(camera)

    def centreline_px(self, camera: int | str = 0) -> NDArray[np.float64]:
        self.robot.sync()
        return self.sim.centreline_px(camera)

    def centreline_3d(self) -> NDArray[np.float64]:
        self.robot.sync()
        return self.sim.centreline_3d()

    def close(self) -> None:
        self.sim.close()


class SimulationFreeClock(WallClock):
    """The wall clock without the time spent simulating the controller and the cable
    (``hide``): a real controller runs beside the loop, not inside it, so only the loop's
    own work (rendering, perception, control, the adapter) counts against its periods."""

    def __init__(self) -> None:
        self.hidden = 0.0

    def now(self) -> float:
        return time.monotonic() - self.hidden

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t + self.hidden)

    def hide(self, seconds: float) -> None:
        self.hidden += seconds


class URSimWorld(URWorld):
    """A :class:`URWorld` on the simulated controller; adds the simulated cameras'
    geometry, which target generation needs (the controller never sees it)."""

    robot: SimulatedUR
    sim: CableWorld

    def camera_index(self, camera: int | str) -> int:
        return self.sim.camera_index(camera)

    @property
    def camera_names(self) -> tuple[str, ...]:
        return self.sim.camera_names

    def image_size(self, camera: int | str = 0) -> tuple[int, int]:
        return self.sim.image_size(camera)

    def camera_intrinsics(self, camera: int | str = 0) -> NDArray[np.float64]:
        return self.sim.camera_intrinsics(camera)

    def camera_pose(self, camera: int | str = 0) -> NDArray[np.float64]:
        return self.sim.camera_pose(camera)

    def centreline_px(self, camera: int | str = 0) -> NDArray[np.float64]:
        """The true centreline in ``camera`` (px), for perfect perception and scoring."""
        return self._truth.centreline_px(camera)

    def centreline_3d(self) -> NDArray[np.float64]:
        """The true centreline (m, world frame)."""
        return self._truth.centreline_3d()


def tool_box_of(scene: WorldConfig, margin: float = 0.1) -> tuple[tuple[float, ...], ...]:
    """The box (m) the tool point spans over the corners of the scene's joint box, grown
    by ``margin`` m: a tool box the scene's own targets never leave."""
    corners = np.array(list(itertools.product(*zip(scene.q_min, scene.q_max, strict=True))))
    pts = np.array([tool_position(q, scene.tool_length) for q in (*corners, np.array(scene.q0))])
    return tuple((pts.min(0) - margin).tolist()), tuple((pts.max(0) + margin).tolist())


def _check_scene(scene: WorldConfig) -> list[str]:
    # the actuator disturbances model a real arm's; here the simulated controller is that arm
    bad = [
        k
        for k in ("command_latency", "accel_limit", "tracking_tau")
        if getattr(scene, k, 0) not in (0, 0.0)
    ]
    return [f"{k} (the simulated UR controller has its own dynamics)" for k in bad]


def make_world(
    scene: WorldConfig,
    clock: Literal["sim", "wall"] = "sim",
    **settings: Any,
) -> URSimWorld:
    """The world factory ``"ur-sim"``: :class:`URSimWorld` on a MuJoCo scene.

    ``settings`` are :class:`~shapeservo.ur.config.URConfig` keys; the joint limits,
    home, control period, velocity limits and tool length come from the scene (so they
    cannot be set here), and the tool box defaults to :func:`tool_box_of` the scene.
    """
    if clock not in ("sim", "wall"):
        raise ConfigError(f"ur-sim clock must be 'sim' or 'wall', got {clock!r}")
    taken = sorted(
        {"q_home", "q_min", "q_max", "dt", "u_min", "u_max", "tool_length"} & set(settings)
    )
    if taken:
        raise ConfigError(f"ur-sim takes {taken} from the scene ([world] keys of the MuJoCo scene)")
    box_min, box_max = tool_box_of(scene)
    kw: dict[str, Any] = {
        "tool_box_min": box_min,
        "tool_box_max": box_max,
        "host": "ur-sim",
        **settings,
    }
    cfg = URConfig(
        q_home=scene.q0,
        q_min=scene.q_min,
        q_max=scene.q_max,
        dt=scene.dt,
        u_min=scene.u_min,
        u_max=scene.u_max,
        tool_length=scene.tool_length,
        **kw,
    )
    sim = CableWorld(scene)
    try:
        ticks = SimClock() if clock == "sim" else SimulationFreeClock()
        robot = SimulatedUR(sim, ticks)
        view = _SyncedView(robot, sim)
        world = URSimWorld(
            RTDEControlDouble(robot), RTDEReceiveDouble(robot), cfg, view, ticks, truth=view
        )
    except BaseException:
        sim.close()
        raise
    world.robot, world.sim = robot, sim
    return world


make_world.takes_scene = True  # type: ignore[attr-defined]
make_world.check_scene = _check_scene  # type: ignore[attr-defined]
