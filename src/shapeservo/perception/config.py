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
from shapeservo.perception.centreline import DEFAULT_CONFIG, ExtractorConfig
from shapeservo.perception.segment import (
    DEFAULT_LOWER,
    DEFAULT_UPPER,
    BackgroundSegmenter,
    HSVSegmenter,
    LabSegmenter,
    Segmenter,
    _check_rgb,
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
        ``space``.
    space : str
        ``"hsv"`` or ``"lab"``: the space of ``lower``/``upper`` with ``"background"``.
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

    def make_tracker(self, n_points: int = 32, start_hint: Any = None) -> Any:
        """A :class:`~shapeservo.perception.CentrelineTracker` with these settings."""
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


# ----------------------------------------------------------------------------- calibration
def learn_colour_range(
    rgb: NDArray[np.uint8],
    roi: Sequence[int],
    space: str = "hsv",
    clusters: int = 4,
) -> tuple[tuple[int, int, int], tuple[int, int, int], dict[str, float]]:
    """Learn the colour box of the cable from a region of a sample image.

    The region ``roi = (x, y, w, h)`` px must contain a stretch of the cable with some
    background around it, and its border must be background. The region's pixels are
    clustered in Lab (k-means, ``clusters`` groups); the cable is made of the groups that are
    rare on the region's border (its shaded body and its highlight may be two). The box spans
    the 2nd..98th percentiles of the cable pixels in
    ``space`` (``"hsv"``: hue circular, a range through red wraps; ``"auto"``: HSV for a
    colourful cable, whose hue holds under changing light, Lab for a black, grey or white
    one) widened by a margin.

    Returns
    -------
    lower, upper : (3,) int
        The box (OpenCV HSV or 8-bit Lab).
    report : dict
        ``cable_fraction`` (of the region), ``recall`` (cable pixels inside the box),
        ``border_leak`` (border pixels inside the box: background taken for cable),
        ``image_fraction`` (of the whole image inside the box), ``space`` (the one used).

    Raises
    ------
    ConfigError
        Bad ``roi`` or ``space``, or no group of pixels that stands out from the border.
    """
    img = _check_rgb(rgb)
    if space not in ("hsv", "lab", "auto"):
        raise ConfigError(f"space must be 'hsv', 'lab' or 'auto', got {space!r}")
    try:
        x, y, w, h = (int(v) for v in roi)
    except (TypeError, ValueError):
        raise ConfigError(f"roi must be four integers X,Y,W,H, got {roi!r}") from None
    H, W = img.shape[:2]
    if w < 8 or h < 8 or x < 0 or y < 0 or x + w > W or y + h > H:
        raise ConfigError(
            f"roi {x},{y},{w},{h} must be at least 8 x 8 px and inside the {W} x {H} image"
        )
    crop = img[y : y + h, x : x + w]
    lab = cv2.cvtColor(crop, cv2.COLOR_RGB2Lab).reshape(-1, 3).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.5)
    cv2.setRNGSeed(0)
    _, lab_idx, _ = cv2.kmeans(lab, int(clusters), None, crit, 3, cv2.KMEANS_PP_CENTERS)
    idx = lab_idx.reshape(h, w)
    border = np.zeros((h, w), bool)
    border[:2, :] = border[-2:, :] = border[:, :2] = border[:, -2:] = True
    # the cable's groups are rare on the border (a cable crossing the region scores ~0.5,
    # the background ~1 or more); a shaded cable and its highlight may be two groups
    scores = []
    for k in range(int(clusters)):
        sel = idx == k
        p_all = sel.mean()
        scores.append((sel & border).sum() / border.sum() / p_all if p_all >= 0.005 else math.inf)
    best = int(np.argmin(scores))
    bg = np.median(lab.reshape(h, w, 3)[border], axis=0)
    cable_any = idx == best
    cb = lab[idx.ravel() == best].mean(axis=0)
    for k in range(int(clusters)):
        if k != best and scores[k] < 0.8:
            c = lab[idx.ravel() == k].mean(axis=0)
            # a shaded part or a highlight of the same cable: nearer the cable's colour than
            # the background's, or the same hue (chroma direction) as the cable with more
            # chroma than the background
            ch, chb, chg = c[1:] - 128.0, cb[1:] - 128.0, bg[1:] - 128.0
            same_hue = (
                np.linalg.norm(chb) > 12.0
                and np.linalg.norm(ch) > np.linalg.norm(chg) + 6.0
                and float(ch @ chb)
                > math.cos(math.radians(25)) * np.linalg.norm(ch) * np.linalg.norm(chb)
            )
            if same_hue or np.linalg.norm(c - cb) < np.linalg.norm(c - bg):
                cable_any |= idx == k
    if scores[best] >= 0.8:
        cable_any[:] = False
    if not cable_any.any() or cable_any.mean() > 0.6:
        raise ConfigError(
            "no colour in the region stands out from its border: draw the region around a "
            "stretch of the cable with background on every side"
        )
    # the groups' core (edge pixels blend with the background)
    cable = cv2.erode(cable_any.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    if cable.sum() < 20:
        cable = cable_any
    if space == "auto":  # hue is robust to lighting, but only for a colourful cable
        sat = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)[..., 1][cable]
        space = "hsv" if float(np.median(sat)) >= 80 else "lab"
    conv = cv2.COLOR_RGB2HSV if space == "hsv" else cv2.COLOR_RGB2Lab
    vals = cv2.cvtColor(crop, conv)[cable].astype(np.int64)
    if space == "hsv":
        hue = vals[:, 0]
        ang = hue * (2 * math.pi / 180.0)
        mean = math.atan2(np.sin(ang).mean(), np.cos(ang).mean()) * 180.0 / (2 * math.pi)
        shift = round(90 - mean) % 180
        hs = (hue + shift) % 180
        h_lo, h_hi = np.percentile(hs, [2, 98])
        margin = 6
        if h_hi - h_lo + 2 * margin >= 179:
            hl, hh = 0, 179
        else:
            hl = math.floor(h_lo - margin - shift) % 180
            hh = math.ceil(h_hi + margin - shift) % 180
        s_lo, v_lo = np.percentile(vals[:, 1:], 2, axis=0)
        lower = (hl, max(0, int(s_lo) - 40), max(0, int(v_lo) - 50))
        upper = (hh, 255, 255)
    else:
        lo = np.percentile(vals, 2, axis=0) - np.array([40, 12, 12])
        hi = np.percentile(vals, 98, axis=0) + np.array([40, 12, 12])
        lower = tuple(int(v) for v in np.clip(np.floor(lo), 0, 255))
        upper = tuple(int(v) for v in np.clip(np.ceil(hi), 0, 255))
    seg = (HSVSegmenter if space == "hsv" else LabSegmenter)(lower, upper, 0, 0, 0)
    m = seg(crop)
    whole = seg(img)
    report = {
        "cable_fraction": float(cable_any.mean()),
        "recall": float(m[cable_any].mean()),
        "border_leak": float(m[border].mean()),
        "image_fraction": float(whole.mean()),
        "space": space,
    }
    return lower, upper, report  # type: ignore[return-value]
