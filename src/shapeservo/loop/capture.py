"""Getting a frame to perception: render only what this period needs, and wait (holding the
arm still) for the next usable measurement."""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ShapeServoError
from shapeservo.loop.config import LoopConfig
from shapeservo.perception.perceivers import Measurement, Perceiver
from shapeservo.roi import black_outside

__all__ = ["grab", "next_valid"]


def _takes_roi(world: Any) -> bool:
    """Whether ``world.render`` accepts ``roi=`` (renders only a region of interest)."""
    try:
        return "roi" in inspect.signature(world.render).parameters
    except (TypeError, ValueError):
        return False


def grab(
    world: Any, perceiver: Perceiver, camera: int | str, keep: bool
) -> tuple[NDArray[np.uint8] | None, NDArray[np.uint8] | None]:
    """Render what this period needs: ``(whole frame or None, what perception sees or None)``.

    Nothing is rendered when the perceiver needs no frame (``needs_frame = False``) and
    none is kept for the report (``keep``). Perception sees only its region of interest
    (``perceiver.roi()``, black elsewhere), so it computes the same whether or not the whole
    frame is also rendered for the report; without ``keep`` only that rectangle is
    rasterised when the world can.
    """
    needs = bool(getattr(perceiver, "needs_frame", True))
    if not (needs or keep):
        return None, None
    roi_of = getattr(perceiver, "roi", None)
    roi = roi_of() if (needs and roi_of is not None) else None
    if not keep and roi is not None and _takes_roi(world):
        return None, world.render(camera, roi=roi)
    full = world.render(camera)
    return (full if keep else None), (black_outside(full, roi) if needs else None)


def next_valid(
    world: Any,
    perceiver: Perceiver,
    cfg: LoopConfig,
    dt: float,
    keep_frame: bool = False,
    retries: int = 10,
) -> tuple[NDArray[np.uint8] | None, Measurement]:
    """The next frame with a usable centreline, holding the arm still between tries.

    Returns the whole frame (rendered only when ``keep_frame``) and its measurement; raises
    :class:`ShapeServoError` after ``retries`` unusable frames.
    """
    q = world.velocity_limits()[0].size
    for k in range(retries):
        if k:
            world.step(np.zeros(q), dt)
        frame, seen = grab(world, perceiver, cfg.camera, keep_frame)
        m = perceiver(seen, world)
        if m.centreline is not None:
            return frame, m
    raise ShapeServoError(f"perception failed {retries} frames in a row: {m.status}")
