"""The learned cable-vs-background segmenter: a small network, any cable colour.

A compact U-Net (``models/cable_seg.onnx``, shipped with the package, nothing is
downloaded) trained only on generated desk scenes
(:func:`shapeservo.perception.desk.desk_scene`: wood, paper, cloth, cast shadows, clutter of
the cable's own colour, highlights, stripes, connectors, blur, JPEG) to mark every cable
pixel, whatever the cable's colour. It runs on the CPU through OpenCV's ``dnn`` module (no
other run-time dependency). The training script and the data generator are
``training/train_segmenter.py`` (PyTorch, an optional extra, ``pip install .[train]``).

The mask is of **all** cables in the frame; the cable to servo is then picked from it by the
start hint (``extract_centreline(..., start_hint=...)``) or by the tracker.

Pixel coordinates are ``(x, y) = (column, row)``; images are ``(H, W, 3)`` uint8 RGB of any
size (the network sees them padded to a multiple of 8 px, space-to-depth by 2 or 4 as its
input's channel count, 12 or 48, says).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.perception.segment import _check_cleanup, _check_rgb, _finish

#: The shipped weights (ONNX), trained by ``training/train_segmenter.py``.
DEFAULT_MODEL = Path(__file__).with_name("models") / "cable_seg.onnx"

#: each model's network and the block of its space-to-depth input (2 or 4), under _LOCK
_NETS: dict[str, tuple[cv2.dnn.Net, int]] = {}
_LOCK = threading.Lock()


#: the input buffer of each network (reused while the frames keep their size), under _LOCK
_INPUTS: dict[str, NDArray[np.float32]] = {}


def to_input(
    rgb: NDArray[np.uint8], out: NDArray[np.float32] | None = None, block: int = 2
) -> NDArray[np.float32]:
    """The network's input for an (H, W, 3) uint8 RGB image, H and W multiples of ``block``.

    Space-to-depth by ``block`` (2 or 4), ``b``: a ``(1, 3 b^2, H/b, W/b)`` float32 array in
    0..1 whose channel ``b^2 c + b dy + dx`` holds colour ``c`` of pixel
    ``(b y + dy, b x + dx)``; written into ``out`` when given (of that shape, float32).
    """
    h, w = rgb.shape[:2]
    b, c = block, 3 * block * block
    x = rgb.reshape(h // b, b, w // b, b, 3).transpose(4, 1, 3, 0, 2)
    if out is None:
        out = np.empty((1, c, h // b, w // b), np.float32)
    np.multiply(x.reshape(c, h // b, w // b), np.float32(1.0 / 255.0), out=out[0])
    return out


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = buf[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, i


def _fields(buf: bytes) -> Iterator[tuple[int, int | bytes | None]]:
    """``(field number, value)`` of a protobuf message: an int, or the bytes of a message."""
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(buf, i)
        elif wire == 2:
            n, i = _varint(buf, i)
            value, i = buf[i : i + n], i + n
        elif wire in (1, 5):
            value, i = None, i + (8 if wire == 1 else 4)
        else:
            raise ValueError(f"protobuf wire type {wire}")
        yield field, value


def _input_channels(data: bytes) -> int:
    """Channels of the first graph input of an ONNX model (its shape's second dimension)."""
    msg = data
    for field in (7, 11, 2, 1, 2):  # graph, input[0], type, tensor_type, shape
        msg = next(v for f, v in _fields(msg) if f == field and isinstance(v, bytes))
    dims = [v for f, v in _fields(msg) if f == 1]
    return next(v for f, v in _fields(dims[1]) if f == 1 and isinstance(v, int))


def _net(path: Path) -> tuple[cv2.dnn.Net, int]:
    """The network of an ONNX file and the block of its space-to-depth input (2 or 4)."""
    key = str(path)
    with _LOCK:
        got = _NETS.get(key)
        if got is None:
            if not path.is_file():
                raise ConfigError(f"learned segmenter model {key!r} does not exist")
            try:
                net = cv2.dnn.readNetFromONNX(key)
            except cv2.error as exc:
                raise ConfigError(f"cannot read the segmenter model {key!r}: {exc}") from None
            try:
                channels = _input_channels(path.read_bytes())
            except (StopIteration, IndexError, TypeError, ValueError):
                channels = None
            block = {12: 2, 48: 4}.get(channels or 0)
            if block is None:
                raise ConfigError(
                    f"segmenter model {key!r}: its input has {channels} channels, expected 12"
                    " (the frame space-to-depth by 2) or 48 (by 4)"
                )
            got = _NETS[key] = (net, block)
        return got


def cable_logits(rgb: NDArray[np.uint8], model: Path | str = DEFAULT_MODEL) -> NDArray[np.float32]:
    """Per-pixel cable logits (> 0: cable) of an (H, W, 3) uint8 RGB image, (H, W) float32."""
    img = _check_rgb(rgb)
    h, w = img.shape[:2]
    ph, pw = (-h) % 8, (-w) % 8
    if ph or pw:
        img = cv2.copyMakeBorder(img, 0, ph, 0, pw, cv2.BORDER_REFLECT)
    net, b = _net(Path(model))  # the output: (1, 1, H, W), or (1, 16, H/4, W/4) of 4 x 4 cells
    key, shape = str(model), (1, 3 * b * b, img.shape[0] // b, img.shape[1] // b)
    with _LOCK:  # a cv2.dnn.Net (and its input buffer) is not re-entrant
        buf = _INPUTS.get(key)
        if buf is None or buf.shape != shape:  # a new buffer's pages cost more than filling
            buf = _INPUTS[key] = np.empty(shape, np.float32)
        net.setInput(to_input(img, buf, b))
        out = net.forward()
    if out.shape[1] == 16:  # one logit per pixel of each 4 x 4 cell: depth-to-space here
        return _depth_to_space(out[0])[:h, :w]
    return out[0, 0, :h, :w]


def _depth_to_space(cells: NDArray[np.float32]) -> NDArray[np.float32]:
    """(16, h, w) logits of 4 x 4 cells, channel ``4 dy + dx`` at pixel ``(4 y + dy,
    4 x + dx)`` (ONNX ``DepthToSpace``, mode CRD) -> (4 h, 4 w); ``cv2.merge`` interleaves the
    four columns of each cell row, faster than the network's own layer or a numpy transpose."""
    h, w = cells.shape[1:]
    out = np.empty((h, 4, 4 * w), cells.dtype)
    for dy in range(4):
        out[:, dy] = cv2.merge([cells[4 * dy + dx] for dx in range(4)]).reshape(h, 4 * w)
    return out.reshape(4 * h, 4 * w)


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
        return _finish(cable_logits(rgb, self.model) > self.threshold, self)
