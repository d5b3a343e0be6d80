"""The learned cable-vs-background segmenter: a small network, any cable colour.

A compact U-Net (about 19 000 weights, ``models/cable_seg.onnx``, shipped with the package,
nothing is downloaded) trained only on generated desk scenes
(:func:`shapeservo.perception.desk.desk_scene`: wood, paper, cloth, cast shadows, clutter of
the cable's own colour, highlights, stripes, connectors, blur, JPEG) to mark every cable
pixel, whatever the cable's colour. It runs on the CPU through OpenCV's ``dnn`` module (no
other run-time dependency). The training script and the data generator are
``training/train_segmenter.py`` (PyTorch, an optional extra, ``pip install .[train]``).

The mask is of **all** cables in the frame; the cable to servo is then picked from it by the
start hint (``extract_centreline(..., start_hint=...)``) or by the tracker.

Pixel coordinates are ``(x, y) = (column, row)``; images are ``(H, W, 3)`` uint8 RGB of any
size (the network sees them padded to a multiple of 8 px).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.perception.segment import _check_cleanup, _check_rgb, _finish

#: The shipped weights (ONNX), trained by ``training/train_segmenter.py``.
DEFAULT_MODEL = Path(__file__).with_name("models") / "cable_seg.onnx"

_NETS: dict[str, cv2.dnn.Net] = {}
_LOCK = threading.Lock()


#: the input buffer of each network (reused while the frames keep their size), under _LOCK
_INPUTS: dict[str, NDArray[np.float32]] = {}


def to_input(rgb: NDArray[np.uint8], out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
    """The network's input for an (H, W, 3) uint8 RGB image, H and W even.

    Space-to-depth by 2: a ``(1, 12, H/2, W/2)`` float32 array in 0..1 whose channel
    ``4 c + 2 dy + dx`` holds colour ``c`` of pixel ``(2 y + dy, 2 x + dx)``; written into
    ``out`` when given (of that shape, float32).
    """
    h, w = rgb.shape[:2]
    x = rgb.reshape(h // 2, 2, w // 2, 2, 3).transpose(4, 1, 3, 0, 2)
    if out is None:
        out = np.empty((1, 12, h // 2, w // 2), np.float32)
    np.multiply(x.reshape(12, h // 2, w // 2), np.float32(1.0 / 255.0), out=out[0])
    return out


def _net(path: Path) -> cv2.dnn.Net:
    key = str(path)
    with _LOCK:
        net = _NETS.get(key)
        if net is None:
            if not path.is_file():
                raise ConfigError(f"learned segmenter model {key!r} does not exist")
            try:
                net = cv2.dnn.readNetFromONNX(key)
            except cv2.error as exc:
                raise ConfigError(f"cannot read the segmenter model {key!r}: {exc}") from None
            _NETS[key] = net
        return net


def cable_logits(rgb: NDArray[np.uint8], model: Path | str = DEFAULT_MODEL) -> NDArray[np.float32]:
    """Per-pixel cable logits (> 0: cable) of an (H, W, 3) uint8 RGB image, (H, W) float32."""
    img = _check_rgb(rgb)
    h, w = img.shape[:2]
    ph, pw = (-h) % 8, (-w) % 8
    if ph or pw:
        img = cv2.copyMakeBorder(img, 0, ph, 0, pw, cv2.BORDER_REFLECT)
    net = _net(Path(model))
    key, shape = str(model), (1, 12, img.shape[0] // 2, img.shape[1] // 2)
    with _LOCK:  # a cv2.dnn.Net (and its input buffer) is not re-entrant
        buf = _INPUTS.get(key)
        if buf is None or buf.shape != shape:  # a new buffer's pages cost more than filling
            buf = _INPUTS[key] = np.empty(shape, np.float32)
        net.setInput(to_input(img, buf))
        out = net.forward()
    return out[0, 0, :h, :w]


@dataclass(frozen=True)
class LearnedSegmenter:
    """:class:`~shapeservo.perception.Segmenter` marking every cable pixel (any colour).

    Parameters
    ----------
    model : str or Path
        ONNX file of the network; the shipped :data:`DEFAULT_MODEL` by default.
    threshold : float
        Logit above which a pixel is cable (0 = probability 0.5; higher keeps less).
    min_blob_px, max_hole_px, open_px : int
        Clean-up as in :func:`~shapeservo.perception.segment.clean_mask` (0 = raw mask: the
        centreline extractor cleans it itself).
    """

    model: str | Path = DEFAULT_MODEL
    threshold: float = 0.0
    min_blob_px: int = 0
    max_hole_px: int = 0
    open_px: int = 0
    #: not pixelwise, but convolutional: a crop is segmented as an image of its own, so the
    #: tracker may run it on its region of interest only
    #: (:func:`~shapeservo.perception.segment.segment_region`)
    pixelwise = False
    crops = True
    #: marks every cable whatever its colour: the tracker checks the image's colours along
    #: the picked path (:mod:`shapeservo.perception.colour_path`)
    all_cables = True

    def __post_init__(self) -> None:
        t = self.threshold
        if isinstance(t, bool) or not isinstance(t, int | float) or not np.isfinite(t):
            raise ConfigError(f"threshold must be a finite number (a logit), got {t!r}")
        _check_cleanup(self)
        _net(Path(self.model))  # refuse a missing or unreadable model before any frame

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        m = cable_logits(rgb, self.model) > self.threshold
        if self.min_blob_px == 0 and self.max_hole_px == 0 and self.open_px == 0:
            return m  # what _finish gives without a clean-up, one pass over the frame less
        return _finish(m.view(np.uint8), self)
