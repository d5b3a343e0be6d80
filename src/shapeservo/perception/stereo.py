"""Two uncalibrated RGB cameras: perception for 3-D shape servoing without depth.

:class:`StereoPerception` tracks the cable's ordered centreline in two colour views and
returns them side by side (an (N, 4) measurement, px); the features are each view's own
2-D features (:class:`~shapeservo.features.two_view.TwoViewFeatures`; ``fourier1`` for
``--features points3d``), reduced to ``p = q`` on the range of the exploratory Jacobian.
Neither perception nor the controller uses intrinsics, poses, a fundamental matrix or point
correspondences: the two cameras only have to see the cable.

The simulator's default second camera is :data:`shapeservo.sim.config.SIDE_CAMERA`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo.features.two_view import stack_views
from shapeservo.perception.perceivers import ImagePerception, Measurement
from shapeservo.polyline import resample

__all__ = ["PerfectStereoPerception", "StereoPerception"]


class StereoPerception:
    """The ordered centreline in two colour views, side by side: (N, 4) px.

    The loop hands over view ``cameras[0]``'s frame; view ``cameras[1]`` is rendered here.
    A frame is usable when both views are (``ok`` or ``gap``); otherwise the status names
    the view that failed.
    """

    needs_frame = True

    def __init__(
        self,
        n_points: int = 32,
        cameras: tuple[int | str, int | str] = (0, 1),
        start_hints: tuple[Any, Any] = (None, None),
    ) -> None:
        self.cameras = cameras
        self.views = (
            ImagePerception(n_points, start_hint=start_hints[0]),
            ImagePerception(n_points, start_hint=start_hints[1]),
        )

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        ma = self.views[0](frame, world)
        if ma.centreline is None:
            return Measurement(None, f"view a: {ma.status}", ma.confidence)
        mb = self.views[1](world.render(self.cameras[1]), world)
        if mb.centreline is None:
            return Measurement(None, f"view b: {mb.status}", mb.confidence)
        status = "ok" if ma.status == mb.status == "ok" else "gap"
        return Measurement(
            stack_views(ma.centreline, mb.centreline),
            status,
            min(ma.confidence, mb.confidence),
            centreline_px=ma.centreline,
        )


class PerfectStereoPerception:
    """The simulator's projected ground truth in both views: the two-view upper bound."""

    needs_frame = False

    def __init__(self, cameras: tuple[int | str, int | str] = (0, 1), n_points: int = 32) -> None:
        self.cameras, self.n_points = cameras, n_points

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        a, b = (resample(world.centreline_px(c), self.n_points) for c in self.cameras)
        return Measurement(stack_views(a, b), centreline_px=a)
