"""Perception: camera image -> ordered cable centreline, in 2-D and 3-D.

Main entry points
-----------------
:func:`extract_centreline`
    binary mask (H, W) -> :class:`CentrelineResult` (N ordered subpixel points, status,
    confidence). A plain function: any image source can use it.
:func:`extract_centrelines`, :func:`pick_cable`
    several cables in one mask: each one's ordered centreline; the manipulated one.
:func:`segment_hsv`, :class:`HSVSegmenter`, :class:`LabSegmenter`,
:class:`BackgroundSegmenter`, :func:`load_segmenter`, :class:`Segmenter`
    RGB -> mask (default: the simulated orange-red cable); plug in any other segmenter;
:class:`LearnedSegmenter`
    RGB -> mask of every cable whatever its colour (a small shipped network, CPU);
    :mod:`shapeservo.perception.config` holds the ``[perception]`` settings.
:class:`CentrelineTracker`
    frame after frame, keeps the orientation and rejects flips and jumps.
:func:`lift_depth`, :func:`triangulate`, :func:`match_epipolar`
    3-D from a depth image or from two views.
:mod:`shapeservo.perception.synth`
    generated masks with known centrelines, for tests and the benchmark.

Pixel coordinates are ``(x, y) = (column, row)``, centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

from shapeservo.perception.centreline import (
    DEFAULT_CONFIG,
    ExtractorConfig,
    extract_centreline,
    resample,
)
from shapeservo.perception.learned import LearnedSegmenter
from shapeservo.perception.lift import (
    fundamental_from_projections,
    lift_depth,
    match_epipolar,
    project,
    triangulate,
)
from shapeservo.perception.multi import CablesResult, extract_centrelines, pick_cable
from shapeservo.perception.segment import (
    DEFAULT_LOWER,
    DEFAULT_UPPER,
    BackgroundSegmenter,
    FunctionSegmenter,
    HSVSegmenter,
    LabSegmenter,
    Segmenter,
    clean_mask,
    load_segmenter,
    segment_hsv,
)
from shapeservo.perception.tracker import CentrelineTracker
from shapeservo.perception.types import WITH_POINTS, CentrelineResult, Status

__all__ = [
    "DEFAULT_CONFIG",
    "DEFAULT_LOWER",
    "DEFAULT_UPPER",
    "WITH_POINTS",
    "BackgroundSegmenter",
    "CablesResult",
    "CentrelineResult",
    "CentrelineTracker",
    "ExtractorConfig",
    "FunctionSegmenter",
    "HSVSegmenter",
    "LabSegmenter",
    "LearnedSegmenter",
    "Segmenter",
    "Status",
    "clean_mask",
    "extract_centreline",
    "extract_centrelines",
    "fundamental_from_projections",
    "lift_depth",
    "load_segmenter",
    "match_epipolar",
    "pick_cable",
    "project",
    "resample",
    "segment_hsv",
    "triangulate",
]
