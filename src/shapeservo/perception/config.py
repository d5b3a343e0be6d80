"""The ``[perception]`` section of a run configuration, and learning a colour range.

Example (TOML)::

    [perception]
    segmenter = "hsv"              # hsv, lab, background, learned, or "package.module:function"
    lower = [170, 110, 50]         # colour box (OpenCV HSV or 8-bit Lab), inclusive
    upper = [22, 255, 255]         # hue lower > upper wraps through red
    min_confidence = 0.5           # any ExtractorConfig field may be set here
    min_length_px = 0.0
    roi_margin_px = 30.0           # the tracker segments only near the last centreline

``shapeservo perception calibrate IMAGE --roi X,Y,W,H --out FILE.toml`` writes such a
section from a sample image with the cable inside the region (:func:`learn_colour_range`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.perception.calibrate import learn_colour_range
from shapeservo.perception.centreline import DEFAULT_CONFIG, ExtractorConfig
from shapeservo.perception.segment import (
    DEFAULT_LOWER,
    DEFAULT_UPPER,
    BackgroundSegmenter,
    HSVSegmenter,
    LabSegmenter,
    Segmenter,
    load_segmenter,
)

__all__ = ["SEGMENTERS", "PerceptionConfig", "learn_colour_range", "read_image"]

#: The registry of built-in segmenters (:meth:`PerceptionConfig.make_segmenter` builds each);
#: ``"package.module:function"`` names a user's own.
SEGMENTERS = ("hsv", "lab", "background", "learned")
_TRACKER_KEYS = ("max_slide_px", "max_motion_px", "max_misses", "min_length_fraction")


def read_image(path: str | Path) -> NDArray[np.uint8]:
    """Read an image file as (H, W, 3) uint8 RGB; :class:`ConfigError` when it cannot be read."""
    p = Path(path)
    img = cv2.imread(str(p), cv2.IMREAD_COLOR) if p.is_file() else None
    if img is None:
        raise ConfigError(f"cannot read the image {str(p)!r} (missing or not an image file)")
    return np.ascontiguousarray(img[..., ::-1])


def _triple(v: Any, name: str) -> tuple[int, int, int] | None:
    if v is None:
        return None
    try:
        t = tuple(int(x) for x in v)
    except (TypeError, ValueError):
        raise ConfigError(f"perception.{name} must be three integers, got {v!r}") from None
    if len(t) != 3:
        raise ConfigError(f"perception.{name} must be three integers, got {v!r}")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class PerceptionConfig:
    """How camera frames become centrelines (validated on construction).

    Attributes
    ----------
    segmenter : str
        ``"hsv"`` or ``"lab"`` (a colour box, :class:`HSVSegmenter` / :class:`LabSegmenter`),
        ``"background"`` (difference to an image of the empty scene,
        :class:`BackgroundSegmenter`), ``"learned"`` (the shipped network marking every
        cable whatever its colour, :class:`~shapeservo.perception.learned.LearnedSegmenter`;
        the default of ``shapeservo track`` on a real camera), or
        ``"package.module:function"``, a user function
        ``function(rgb (H, W, 3) uint8) -> mask (H, W)``.
    lower, upper : (3,) int or None
        The colour box, inclusive: HSV (h 0..179, s, v 0..255; ``lower[0] > upper[0]`` wraps
        through red) or 8-bit Lab (0..255 each). ``None`` with ``"hsv"``: the simulated
        orange-red cable's range. With ``"background"`` an optional extra colour test, in
        ``space``; with ``"learned"``, the calibrated cable's colour, in ``space``: the
        tracker picks among the cables the network marks the one of mostly that colour
        (``pick_colour`` of :class:`~shapeservo.perception.CentrelineTracker`).
    space : str
        ``"hsv"`` or ``"lab"``: the space of ``lower``/``upper`` with ``"background"`` or
        ``"learned"``.
    background : str or None
        Image file of the empty scene (``"background"`` only).
    model : str or None
        ONNX file of the network with ``"learned"``; ``None``: the shipped one.
    background_threshold : int
        0..255: a pixel differing from the background by more than this in some channel is
        foreground.
    open_px : int
        Morphological opening of the mask (px, 0: none) against hairs of noise.
    roi_margin_px : float
        The tracker segments and extracts only within the previous centreline's box grown
        by this margin plus a cable width (px); the whole frame when the cable touches the
        box's border, when the result there is not usable, or when 0.
    max_slide_px, max_motion_px, max_misses, min_length_fraction : float, float, int, float
        :class:`~shapeservo.perception.CentrelineTracker` checks against the last frame
        (px, px, frames, fraction of the last length).
    several_cables : bool
        Several cables in view: separate them and follow the manipulated one (picked by
        the gripper-end hint, then by the previous frame).
    extractor : ExtractorConfig
        Centreline extraction settings; in a file, its fields are written directly in the
        ``[perception]`` table (``min_confidence``, ``min_length_px``, ``max_components``...).
    """

    segmenter: str = "hsv"
    lower: tuple[int, int, int] | None = None
    upper: tuple[int, int, int] | None = None
    space: str = "hsv"
    background: str | None = None
    model: str | None = None
    background_threshold: int = 30
    open_px: int = 0
    roi_margin_px: float = 30.0
    max_slide_px: float = 25.0
    max_motion_px: float = 60.0
    max_misses: int = 5
    min_length_fraction: float = 0.5
    several_cables: bool = True
    extractor: ExtractorConfig = field(default_factory=lambda: DEFAULT_CONFIG)

    def __post_init__(self) -> None:
        seg = self.segmenter
        if not isinstance(seg, str) or (seg not in SEGMENTERS and ":" not in seg):
            raise ConfigError(
                f"perception.segmenter must be one of {list(SEGMENTERS)} or "
                f"'package.module:function', got {seg!r}"
            )
        object.__setattr__(self, "lower", _triple(self.lower, "lower"))
        object.__setattr__(self, "upper", _triple(self.upper, "upper"))
        if (self.lower is None) != (self.upper is None):
            raise ConfigError("perception.lower and perception.upper must be given together")
        if self.space not in ("hsv", "lab"):
            raise ConfigError(f"perception.space must be 'hsv' or 'lab', got {self.space!r}")
        if seg == "lab" and self.lower is None:
            raise ConfigError(
                "perception.segmenter = 'lab' needs lower and upper (L, a, b), e.g. from "
                "`shapeservo perception calibrate`"
            )
        if seg == "background" and not self.background:
            raise ConfigError("perception.segmenter = 'background' needs perception.background")
        if self.model is not None and (seg != "learned" or not isinstance(self.model, str)):
            raise ConfigError(
                f"perception.model (a file name) goes with segmenter = 'learned', got "
                f"model={self.model!r} with segmenter={seg!r}"
            )
        for name in ("background_threshold", "open_px", "max_misses"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"perception.{name} must be an integer >= 0, got {v!r}")
        if self.background_threshold > 255 or self.max_misses < 1:
            raise ConfigError(
                "perception.background_threshold must be <= 255 and max_misses >= 1, got "
                f"{self.background_threshold} and {self.max_misses}"
            )
        for name in ("roi_margin_px", "max_slide_px", "max_motion_px", "min_length_fraction"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"perception.{name} must be a finite number, got {v!r}")
            if v < 0 or (name != "roi_margin_px" and name != "min_length_fraction" and v == 0):
                raise ConfigError(f"perception.{name} must be > 0, got {v!r}")
        if self.min_length_fraction > 1:
            raise ConfigError(
                f"perception.min_length_fraction must be in [0, 1], got {self.min_length_fraction}"
            )
        if not isinstance(self.several_cables, bool):
            raise ConfigError(
                f"perception.several_cables must be true or false, got {self.several_cables!r}"
            )
        if not isinstance(self.extractor, ExtractorConfig):
            raise ConfigError(
                f"perception.extractor must be an ExtractorConfig, got {self.extractor!r}"
            )
        self._colour()  # validates the box in its space

    # ------------------------------------------------------------------ building the parts
    def _colour(self) -> HSVSegmenter | LabSegmenter | None:
        space = self.segmenter if self.segmenter in ("hsv", "lab") else self.space
        if self.lower is None:
            if self.segmenter == "hsv":
                return HSVSegmenter(DEFAULT_LOWER, DEFAULT_UPPER, 0, 0, self.open_px)
            return None
        cls = HSVSegmenter if space == "hsv" else LabSegmenter
        try:
            return cls(self.lower, self.upper, 0, 0, self.open_px)
        except ConfigError as exc:
            raise ConfigError(f"perception: {exc}") from None

    def make_segmenter(self) -> Segmenter:
        """The configured :class:`~shapeservo.perception.Segmenter` (raw mask: the extractor
        removes specks and fills holes)."""
        if self.segmenter in ("hsv", "lab"):
            seg = self._colour()
            assert seg is not None
            return seg
        if self.segmenter == "background":
            return BackgroundSegmenter(
                read_image(str(self.background)),
                self.background_threshold,
                self._colour(),
                open_px=self.open_px,
            )
        if self.segmenter == "learned":
            from shapeservo.perception.learned import DEFAULT_MODEL, LearnedSegmenter

            return LearnedSegmenter(self.model or DEFAULT_MODEL, open_px=self.open_px)
        return load_segmenter(self.segmenter)

    def make_tracker(
        self, n_points: int = 32, start_hint: Any = None, hint_locates: bool = True
    ) -> Any:
        """A :class:`~shapeservo.perception.CentrelineTracker` with these settings
        (``hint_locates``: see the tracker)."""
        from shapeservo.perception.tracker import CentrelineTracker

        return CentrelineTracker(
            n_points,
            self.make_segmenter(),
            start_hint,
            max_slide_px=self.max_slide_px,
            max_motion_px=self.max_motion_px,
            max_misses=self.max_misses,
            config=self.extractor,
            min_length_fraction=self.min_length_fraction,
            roi_margin_px=self.roi_margin_px,
            several_cables=self.several_cables,
            hint_locates=hint_locates,
            pick_colour=self._colour() if self.segmenter == "learned" else None,
        )

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """Flat mapping, as in a ``[perception]`` table (``None`` values left out)."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extractor"}
        d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}
        d.update(asdict(self.extractor))
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> PerceptionConfig:
        """Build from a ``[perception]`` table; unknown keys raise :class:`ConfigError`."""
        if d is None:
            return cls()
        if not isinstance(d, Mapping):
            raise ConfigError(f"[perception] must be a table, got {type(d).__name__}")
        own = {f.name for f in fields(cls)} - {"extractor"}
        ext = {f.name for f in fields(ExtractorConfig)}
        unknown = sorted(set(d) - own - ext)
        if unknown:
            raise ConfigError(
                f"unknown key(s) in [perception]: {unknown}; expected some of {sorted(own | ext)}"
            )
        try:
            extractor = ExtractorConfig(**{k: v for k, v in d.items() if k in ext})
        except ConfigError as exc:
            raise ConfigError(f"[perception] {exc}") from None
        return cls(**{k: v for k, v in d.items() if k in own}, extractor=extractor)

    def to_toml(self) -> str:
        """The ``[perception]`` table as TOML text (only the settings that differ from the
        defaults, plus ``segmenter``)."""
        default = PerceptionConfig(segmenter="hsv").to_dict()
        lines = ["[perception]"]
        for k, v in self.to_dict().items():
            if k != "segmenter" and default.get(k, object()) == v:
                continue
            lines.append(f"{k} = {_toml_value(v)}")
        return "\n".join(lines) + "\n"

    def with_colour(
        self, space: str, lower: Sequence[int], upper: Sequence[int]
    ) -> PerceptionConfig:
        """A copy segmenting by the colour box ``lower..upper`` in ``space``."""
        return replace(self, segmenter=space, space=space, lower=tuple(lower), upper=tuple(upper))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ConfigError(f"cannot write {v!r} to TOML")
