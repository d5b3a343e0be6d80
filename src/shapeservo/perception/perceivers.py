"""The closed loop's perceivers: one camera frame (and, in simulation, the world) -> a
:class:`Measurement` of the cable's centreline.

- :class:`PerfectPerception`, :class:`PerfectPerception3D`: the simulator's ground truth,
  projected (px) or in the camera frame (m): the upper bounds of perception;
- :class:`ImagePerception`: segmentation and the ordered-centreline tracker on the rendered
  image, looking only at a region of interest around the last centreline;
- :class:`DepthPerception`: the image centreline lifted to 3-D with a depth image.

Any callable with the :class:`Perceiver` signature can replace them in
:func:`shapeservo.loop.run_episode`; two-view perception is in :mod:`shapeservo.perception.stereo`,
disturbed measurements in :mod:`shapeservo.perception.disturbed`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError
from shapeservo.frames import world_to_camera
from shapeservo.perception.config import PerceptionConfig
from shapeservo.perception.lift import lift_depth
from shapeservo.polyline import resample

__all__ = [
    "DepthPerception",
    "ImagePerception",
    "Measurement",
    "Perceiver",
    "PerfectPerception",
    "PerfectPerception3D",
]


@dataclass(frozen=True)
class Measurement:
    """What perception made of one frame.

    Attributes
    ----------
    centreline : ndarray (N, 2), (N, 3) or (N, 4), or None
        Ordered centreline, gripper end first: px for 2-D perception, m in the camera frame
        for depth perception, two views' px side by side for two-view perception
        (:mod:`shapeservo.perception.stereo`); ``None`` when unusable.
    status : str
        ``"ok"`` or the reason it is unusable.
    confidence : float
        In [0, 1].
    centreline_px : ndarray (N, 2), optional
        The same centreline in pixels, when ``centreline`` is 3-D.
    """

    centreline: NDArray[np.float64] | None
    status: str = "ok"
    confidence: float = 1.0
    centreline_px: NDArray[np.float64] | None = None

    @property
    def pixels(self) -> NDArray[np.float64] | None:
        """The centreline in pixels (the measurement itself for 2-D perception)."""
        if self.centreline_px is not None:
            return self.centreline_px
        if self.centreline is not None and self.centreline.shape[1] == 2:
            return self.centreline
        return None


class Perceiver(Protocol):
    """Turns the current camera frame (and, in simulation, the world) into a measurement."""

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement: ...


class PerfectPerception:
    """The simulator's projected ground truth (no image processing): an upper bound."""

    def __init__(self, camera: int | str = 0, n_points: int = 32) -> None:
        self.camera, self.n_points = camera, n_points

    needs_frame = False

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        return Measurement(resample(world.centreline_px(self.camera), self.n_points))


class ImagePerception:
    """Segmentation + the ordered-centreline tracker on each rendered frame.

    A result is used when its status is ``ok`` or ``gap`` (a short occluded stretch bridged
    smoothly between the visible pieces, at or above the confidence threshold);
    ``low_confidence``, ``no_object``, ``several_objects`` and ``bad_input`` hold the arm.
    Any exception raised while perceiving a frame is reported as ``bad_input`` (the arm is
    held), never propagated.

    The next frame only needs the neighbourhood of the cable: :meth:`roi` is the tracker's
    region of interest (the last centreline's bounding box with a margin) grown by
    ``render_margin_px``, and the loop renders only that rectangle (black elsewhere). When
    the tracker would need the rest of the frame (the cable leaves its region) such a frame
    is ``low_confidence`` and the next one is rendered whole.

    Parameters
    ----------
    n_points : int
        Points per centreline.
    start_hint : (2,) px, optional
        Pixel of the gripper end (orients the first frame; in the closed loop it is the
        target's gripper end, so it only orients and never refuses a frame for being far
        from the cable: ``hint_locates=False`` of the tracker).
    roi_margin_px : float
        Margin of the rendered region of interest, px.
    perception : PerceptionConfig, optional
        Segmenter, extractor and tracker settings (the run configuration's
        ``[perception]`` section); default: the simulated orange cable's colour range.
    segmenter : Segmenter, optional
        Overrides the configuration's segmenter: any callable ``rgb -> mask``.
    render_margin_px : float
        Extra margin (px) of the rendered region around the tracker's region of interest.
    """

    needs_frame = True
    usable = frozenset({"ok", "gap"})

    def __init__(
        self,
        n_points: int = 32,
        start_hint: NDArray[np.float64] | None = None,
        perception: Any = None,
        segmenter: Any = None,
        render_margin_px: float = 16.0,
    ) -> None:
        check_positive(render_margin_px, "render_margin_px", allow_zero=True)
        cfg = perception if perception is not None else PerceptionConfig()
        self.tracker = cfg.make_tracker(n_points, start_hint, hint_locates=False)
        if segmenter is not None:
            if not callable(segmenter):
                raise ConfigError(f"segmenter must be callable rgb -> mask, got {segmenter!r}")
            self.tracker.segmenter = segmenter
        self.render_margin_px = float(render_margin_px)
        self._shape: tuple[int, int] | None = None  # (H, W) of the last frame
        self._valid: tuple[int, int, int, int] | None = None  # what the next frame holds

    def roi(self) -> tuple[int, int, int, int] | None:
        """``(x0, y0, x1, y1)`` (px) the next frame needs, or ``None`` for the whole frame.

        The caller promises that the next frame holds real pixels at least there.
        """
        last = self.tracker.last
        self._valid = None
        if self._shape is None or last is None or last.status.value not in self.usable:
            return None
        box = self.tracker.roi(self._shape)
        if box is None:
            return None
        m = math.ceil(self.render_margin_px)
        self._valid = (box[0] - m, box[1] - m, box[2] + m, box[3] + m)
        return self._valid

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        if frame is None:
            return Measurement(None, "no frame", 0.0)
        valid, self._valid = self._valid, None
        self._shape = frame.shape[:2]
        try:
            res = self.tracker.update(frame, valid=valid)
        except Exception:  # a bad frame holds the arm, it never ends the episode
            return Measurement(None, "bad_input", 0.0)
        status = res.status.value
        if status not in self.usable:
            return Measurement(None, status, float(res.confidence))
        return Measurement(np.asarray(res.points, dtype=np.float64), status, float(res.confidence))


class PerfectPerception3D:
    """Ground-truth 3-D centreline in the camera frame (m): the 3-D variant's upper bound."""

    needs_frame = False

    def __init__(self, camera: int | str = 0, n_points: int = 32) -> None:
        self.camera, self.n_points = camera, n_points

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        c3 = world_to_camera(world.centreline_3d(), world.camera_pose(self.camera))
        return Measurement(
            resample(c3, self.n_points),
            centreline_px=resample(world.centreline_px(self.camera), self.n_points),
        )


class DepthPerception(ImagePerception):
    """The 3-D variant: the image centreline lifted to 3-D with the depth image (m, camera).

    Lifting needs the depth camera's intrinsics (an RGB-D sensor reports them); they stay
    inside perception (the controller still only sees features). Depth sees the near surface
    of the cable: each point is pushed back along its viewing ray by the cable ``radius`` (m)
    to estimate the axis. Points without a valid depth reading (missing pixels at the
    cable's edges and ends, dropouts) take their depth from their neighbours along the
    centreline; a frame where more than ``1 - min_valid`` of the points lack one holds the
    arm (status ``no_depth``). ``sensor`` (a :class:`~shapeservo.sim.depth_sensor.DepthSensor`)
    turns a simulator's exact depth into a sensor's reading; a real RGB-D camera's
    ``render_depth`` needs none.
    """

    def __init__(
        self,
        n_points: int = 32,
        start_hint: NDArray[np.float64] | None = None,
        camera: int | str = 0,
        radius: float = 0.0,
        perception: Any = None,
        segmenter: Any = None,
        sensor: Any = None,
        min_valid: float = 0.75,
    ) -> None:
        super().__init__(n_points, start_hint, perception=perception, segmenter=segmenter)
        self.camera = camera
        self.radius = float(radius)
        self.sensor = sensor
        self.min_valid = float(min_valid)

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        m = super().__call__(frame, world)
        if m.centreline is None:
            return m
        depth = world.render_depth(self.camera)
        if self.sensor is not None:
            depth = self.sensor.apply(depth)
        K = world.camera_intrinsics(self.camera)
        pts = lift_depth(m.centreline, depth, K)
        z = pts[:, 2]
        ok = np.isfinite(z)
        if ok.mean() < self.min_valid:
            return Measurement(None, "no_depth", m.confidence)
        if not ok.all():  # fill the gaps along the centreline (z varies smoothly along it)
            idx = np.arange(len(z))
            z = np.interp(idx, idx[ok], z[ok])
            rays = np.linalg.solve(K, np.vstack([m.centreline.T, np.ones(len(z))])).T
            pts = rays / rays[:, 2:3] * z[:, None]
        if self.radius:
            pts = pts + self.radius * pts / np.linalg.norm(pts, axis=1, keepdims=True)
        pts = resample(pts, len(pts))  # equal spacing along the 3-D arc, not the image arc
        return Measurement(pts, m.status, m.confidence, centreline_px=m.centreline)
