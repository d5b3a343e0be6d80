"""Bring your own world: a planar arm with any number of links holding a quasi-static cable.

This file is a world factory for ``shapeservo run``/``bench`` (see docs/world.md)::

    PYTHONPATH=examples shapeservo run --world planar_world:make_world --perfect-perception

or, in a run configuration::

    [world]
    factory = "planar_world:make_world"
    n_links = 4

It shows what the library needs from a world that is not the built-in MuJoCo scene: the
:class:`~shapeservo.robot.interface.World` methods (joint positions, a velocity step, the
limits, a camera image), ground truth for targets and scoring (``centreline_px``,
``centreline_3d``, the camera model) and, to draw targets, ``set_joint_positions`` and
``wait_until_still``. The "physics" here is deliberately simple so the example stays short:
the cable is a cubic Bezier curve clamped at the gripper (leaving along the tool axis) and
at a fixed post, which is its shape at rest for a stiff, light cable; it settles at once.
The arm moves in the vertical x-z plane; the camera looks at that plane along +y.

Run this file to servo it with the paper's controller from its rendered images.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError
from shapeservo.sim.camera import project

#: The camera: 640 x 480 px, focal length 520 px, 1 m in front of the arm's plane.
K = np.array([[520.0, 0.0, 320.0], [0.0, 520.0, 240.0], [0.0, 0.0, 1.0]])
T_WORLD_CAM = np.array(
    [
        [1.0, 0.0, 0.0, 0.9],
        [0.0, 0.0, 1.0, -1.0],
        [0.0, -1.0, 0.0, 0.45],
        [0.0, 0.0, 0.0, 1.0],
    ]
)


class PlanarWorld:
    """An ``n_links``-joint planar arm (x-z plane) holding a cable clamped at a post.

    Units: m, rad, s. Joint 0 is at the base ``(0, 0, base_height)``; the links share the
    arm's ``reach`` (m) equally; the tool axis is the last link's direction; home bends the
    arm by 1.2 rad in all, whatever the number of links.
    """

    def __init__(
        self,
        n_links: int = 3,
        reach: float = 0.9,
        base_height: float = 0.4,
        post: tuple[float, float] = (1.25, 0.25),
        u_max: float = 0.3,
        u_min: float = -0.25,
        dt: float = 1.0 / 30.0,
        n_centreline: int = 25,
    ) -> None:
        if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 2:
            raise ConfigError(f"n_links must be an integer >= 2, got {n_links!r}")
        if not (u_min < 0.0 < u_max):
            raise ConfigError(f"need u_min < 0 < u_max, got u_min = {u_min}, u_max = {u_max}")
        self.dt = float(dt)
        self.link = float(reach) / n_links
        self.base = np.array([0.0, 0.0, float(base_height)])
        self.post = np.array([post[0], 0.0, post[1]])
        self.n = int(n_centreline)
        self.q0 = np.array([0.9] + [-1.2 / (n_links - 1)] * (n_links - 1))
        self._u = (np.full(n_links, float(u_min)), np.full(n_links, float(u_max)))
        self._qlim = (self.q0 - 0.6, self.q0 + 0.6)
        self._q = self.q0.copy()
        self._time = 0.0
        self.camera_names = ("main",)

    # --- World ---------------------------------------------------------------
    @property
    def q(self) -> NDArray[np.float64]:
        """Joint positions (rad); a copy."""
        return self._q.copy()

    @property
    def time(self) -> float:
        """Seconds since the last reset."""
        return self._time

    def reset(self, seed: int | None = None) -> None:
        """Back to home (no start perturbation in this world)."""
        self._q = self.q0.copy()
        self._time = 0.0

    def step(self, u: ArrayLike, dt: float | None = None) -> None:
        """Execute ``u`` (rad/s, clipped to the limits) for ``dt`` s (default: one period)."""
        v = np.clip(np.asarray(u, dtype=float), *self._u)
        h = self.dt if dt is None else float(dt)
        self._q = np.clip(self._q + v * h, *self._qlim)
        self._time += h

    def velocity_limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u_min, u_max)`` per joint, rad/s."""
        return self._u[0].copy(), self._u[1].copy()

    def position_limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(q_min, q_max)`` per joint, rad."""
        return self._qlim[0].copy(), self._qlim[1].copy()

    def render(self, camera: int | str = 0, roi: Any = None) -> NDArray[np.uint8]:
        """The camera image: the cable as an orange tube over a grey background."""
        img = np.full((480, 640, 3), 90, dtype=np.uint8)
        pts = np.round(self.centreline_px() * 8).astype(np.int32)  # 3 fractional bits
        cv2.polylines(img, [pts], False, (240, 90, 25), 9, cv2.LINE_AA, shift=3)
        if roi is not None:
            x0, y0, x1, y1 = roi
            out = np.zeros_like(img)
            out[y0:y1, x0:x1] = img[y0:y1, x0:x1]
            return out
        return img

    def close(self) -> None:
        """Nothing to release."""

    # --- settling and ground truth ------------------------------------------
    def ground_truth(self) -> PlanarWorld:
        """The source of the true cable: this world (it is a simulation)."""
        return self

    def set_joint_positions(self, q: ArrayLike, settle: float | None = None) -> None:
        """Go to ``q`` (rad, within the position limits); the cable settles at once."""
        q = np.asarray(q, dtype=float)
        if q.shape != self._q.shape or np.any(q < self._qlim[0]) or np.any(q > self._qlim[1]):
            raise ConfigError(f"q = {q} is outside the position limits")
        self._q = q.copy()

    def wait_until_still(
        self, tol: float = 2e-4, chunk: float = 0.25, max_seconds: float = 10.0
    ) -> float:
        """The cable is quasi-static: it is always still (0 s waited)."""
        return 0.0

    def centreline_3d(self) -> NDArray[np.float64]:
        """The cable (n x 3, m, world frame), gripper end first."""
        angles = np.cumsum(self._q)
        joints = self.base[[0, 2]] + np.cumsum(
            self.link * np.c_[np.cos(angles), np.sin(angles)], axis=0
        )
        tip = np.array([joints[-1, 0], 0.0, joints[-1, 1]])
        tool = np.array([np.cos(angles[-1]), 0.0, np.sin(angles[-1])])
        span = float(np.linalg.norm(self.post - tip))
        sag = np.array([-0.3, 0.0, -0.4]) * span  # the cable enters the post from below
        ctrl = np.array([tip, tip + 0.4 * span * tool, self.post + sag, self.post])
        s = np.linspace(0.0, 1.0, self.n)[:, None]
        w = np.hstack([(1 - s) ** 3, 3 * s * (1 - s) ** 2, 3 * s**2 * (1 - s), s**3])
        return w @ ctrl

    def camera_index(self, camera: int | str) -> int:
        """The index of ``camera`` (this world has one, ``0`` or ``"main"``)."""
        if camera in (0, "main"):
            return 0
        raise ConfigError(f"unknown camera {camera!r}; this world has 0 ('main')")

    def image_size(self, camera: int | str = 0) -> tuple[int, int]:
        """``(width, height)`` px."""
        return 640, 480

    def camera_intrinsics(self, camera: int | str = 0) -> NDArray[np.float64]:
        """The pinhole matrix K (px) of the camera."""
        return K.copy()

    def camera_pose(self, camera: int | str = 0) -> NDArray[np.float64]:
        """The camera's pose ``T_world_cam`` (4 x 4; x right, y down, z forward)."""
        return T_WORLD_CAM.copy()

    def centreline_px(self, camera: int | str = 0) -> NDArray[np.float64]:
        """The cable projected to the camera (n x 2, ``(column, row)`` px)."""
        return project(self.centreline_3d(), K, T_WORLD_CAM)[0]

    # --- exploration cache ---------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """The whole state (restores bit-identically)."""
        return {"q": self._q.copy(), "time": self._time}

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Continue from a :meth:`snapshot`."""
        self._q = np.array(snapshot["q"], dtype=float)
        self._time = float(snapshot["time"])


#: The factory: the ``[world]`` keys are :class:`PlanarWorld`'s keyword arguments (a class is
#: a callable, and its signature lets the run refuse a mistyped key when the file is read).
make_world = PlanarWorld


if __name__ == "__main__":
    import sys
    from pathlib import Path

    from shapeservo.episode.assemble import run_configured
    from shapeservo.experiments.config import RunConfig

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    config = RunConfig(world_factory="planar_world:make_world", world_params={"n_links": 3})
    episode, target = run_configured(config)
    s = episode.summary
    print(
        f"planar world, {target.q.size} joints, smc from images: "
        f"{s['initial_rms_px']:.1f} px -> {s['final_rms_px']:.2f} px, "
        f"converged {s['converged']}, stopped by {s['stopped_by']}"
    )
