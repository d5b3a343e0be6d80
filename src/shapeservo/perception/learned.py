"""The learned cable-vs-background segmenter: a small network, any cable colour.

A compact U-Net (about 19 000 weights, ``models/cable_seg.onnx``, shipped with the package,
nothing is downloaded) trained only on generated desk scenes
(:func:`shapeservo.perception.desk.desk_scene`: wood, paper, cloth, cast shadows, clutter of
the cable's own colour, highlights, stripes, connectors, blur, JPEG) to mark every cable
pixel, whatever the cable's colour. It runs on the CPU through onnxruntime where that is
installed (the optional extra ``pip install .[fast]``: about 1.3-1.4 times faster on one core),
through OpenCV's ``dnn`` module otherwise (no other run-time dependency); both give the same
logits to about 3e-5. The training script and the data generator are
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

#: ``engine`` values: ``"auto"`` (onnxruntime where importable, else OpenCV), ``"opencv"``,
#: ``"onnxruntime"``
ENGINES = ("auto", "opencv", "onnxruntime")

_NETS: dict[tuple[str, str, int], _Runner] = {}
_LOCK = threading.Lock()


def to_input(rgb: NDArray[np.uint8], out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
    """The network's input for an (H, W, 3) uint8 RGB image, H and W even.

    Space-to-depth by 2: a ``(1, 12, H/2, W/2)`` float32 array in 0..1 whose channel
    ``4 c + 2 dy + dx`` holds colour ``c`` of pixel ``(2 y + dy, 2 x + dx)``; written into
    ``out`` when given (of that shape and dtype).
    """
    h, w = rgb.shape[:2]
    x = rgb.reshape(h // 2, 2, w // 2, 2, 3).transpose(4, 1, 3, 0, 2)
    if out is None:
        out = np.empty((1, 12, h // 2, w // 2), np.float32)
    np.multiply(x.reshape(12, h // 2, w // 2), np.float32(1.0 / 255.0), out=out[0])
    return out


def _has_onnxruntime() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


class _Runner:
    """One loaded network and its input buffer (reused while frames keep their size); not
    re-entrant (the callers hold ``_LOCK``)."""

    def __init__(self, path: Path, engine: str, threads: int) -> None:
        key = str(path)
        self.engine = engine
        self._buf: NDArray[np.float32] | None = None
        try:
            if engine == "onnxruntime":
                import onnxruntime as ort

                so = ort.SessionOptions()
                so.intra_op_num_threads = threads  # as many as OpenCV uses
                so.inter_op_num_threads = 1
                so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
                self._sess = ort.InferenceSession(key, so, providers=["CPUExecutionProvider"])
                self._in = self._sess.get_inputs()[0].name
            else:
                self._net = cv2.dnn.readNetFromONNX(key)
        except cv2.error as exc:
            raise ConfigError(f"cannot read the segmenter model {key!r}: {exc}") from None
        except Exception as exc:  # onnxruntime's own exception types
            if engine != "onnxruntime":
                raise
            raise ConfigError(f"cannot read the segmenter model {key!r}: {exc}") from None

    def __call__(self, img: NDArray[np.uint8]) -> NDArray[np.float32]:
        h, w = img.shape[:2]
        shape = (1, 12, h // 2, w // 2)
        if self._buf is None or self._buf.shape != shape:
            self._buf = np.empty(shape, np.float32)
        x = to_input(img, self._buf)
        if self.engine == "onnxruntime":
            return self._sess.run(None, {self._in: x})[0]
        self._net.setInput(x)
        return self._net.forward()


def _engine(engine: str) -> str:
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "auto":
        return "onnxruntime" if _has_onnxruntime() else "opencv"
    if engine == "onnxruntime" and not _has_onnxruntime():
        raise ConfigError(
            "engine 'onnxruntime' needs the onnxruntime package (pip install shapeservo[fast])"
        )
    return engine


def _net(path: Path, engine: str = "auto") -> _Runner:
    key = str(path)
    eng = _engine(engine)
    threads = max(1, cv2.getNumThreads()) if eng == "onnxruntime" else 0
    with _LOCK:
        net = _NETS.get((key, eng, threads))
        if net is None:
            if not path.is_file():
                raise ConfigError(f"learned segmenter model {key!r} does not exist")
            net = _Runner(path, eng, threads)
            _NETS[(key, eng, threads)] = net
        return net


def cable_logits(
    rgb: NDArray[np.uint8], model: Path | str = DEFAULT_MODEL, engine: str = "auto"
) -> NDArray[np.float32]:
    """Per-pixel cable logits (> 0: cable) of an (H, W, 3) uint8 RGB image, (H, W) float32.

    ``engine``: one of :data:`ENGINES` (``"auto"``: onnxruntime where it is installed, with
    as many threads as ``cv2.getNumThreads()``; OpenCV's ``dnn`` module otherwise).
    """
    img = _check_rgb(rgb)
    h, w = img.shape[:2]
    ph, pw = (-h) % 8, (-w) % 8
    if ph or pw:
        img = cv2.copyMakeBorder(img, 0, ph, 0, pw, cv2.BORDER_REFLECT)
    net = _net(Path(model), engine)
    with _LOCK:  # a network (and its input buffer) is not re-entrant
        out = net(img)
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
    engine : str
        What runs the network (:data:`ENGINES`): ``"auto"`` (onnxruntime where installed,
        OpenCV's ``dnn`` otherwise; the same mask but for pixels within about 3e-5 of the
        threshold), ``"opencv"`` or ``"onnxruntime"``.
    """

    model: str | Path = DEFAULT_MODEL
    threshold: float = 0.0
    min_blob_px: int = 0
    max_hole_px: int = 0
    open_px: int = 0
    engine: str = "auto"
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
        _net(Path(self.model), self.engine)  # refuse a missing or unreadable model, a bad engine

    def __call__(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        m = cable_logits(rgb, self.model, self.engine) > self.threshold
        if self.min_blob_px == 0 and self.max_hole_px == 0 and self.open_px == 0:
            return m  # what _finish returns without a clean-up, with one pass less
        return _finish(m.view(np.uint8), self)
