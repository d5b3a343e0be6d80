"""Camera sources read with OpenCV: a camera device, a video file, a folder of images."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.cameras.base import Frame, SourceBase
from shapeservo.errors import ConfigError

__all__ = ["IMAGE_SUFFIXES", "DeviceCamera", "ImageFolder", "VideoFile"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def _rgb(bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
    if bgr.ndim == 2:
        return np.repeat(bgr[..., None], 3, axis=2)
    return np.ascontiguousarray(bgr[..., 2::-1])


class DeviceCamera(SourceBase):
    """A live camera (``cv2.VideoCapture(index)``); ``t`` is the time since it was opened
    (s, host clock), as the driver gives no usable stamp.

    Parameters
    ----------
    index : int
        The device (0, 1, ...).
    width, height, fps : optional
        Ask the driver for this mode (it may give another; ``fps`` reports what it gives).
    """

    def __init__(
        self,
        index: int,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
    ) -> None:
        super().__init__()
        self.name = f"camera {index}"
        self._cap = cv2.VideoCapture(int(index))
        if not self._cap.isOpened():
            raise ConfigError(f"cannot open camera {index} (no such device, or it is busy)")
        for prop, v in ((cv2.CAP_PROP_FRAME_WIDTH, width), (cv2.CAP_PROP_FRAME_HEIGHT, height)):
            if v is not None:
                self._cap.set(prop, int(v))
        if fps is not None:
            self._cap.set(cv2.CAP_PROP_FPS, float(fps))
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS) or fps or 30.0)

    def read(self) -> Frame | None:
        if self.closed:
            return None
        ok, bgr = self._cap.read()
        return self._frame(_rgb(bgr), None) if ok else None

    def close(self) -> None:
        self._cap.release()
        super().close()


class VideoFile(SourceBase):
    """A video file; ``t`` is the frame's position in the video (s)."""

    def __init__(self, path: str | Path) -> None:
        super().__init__()
        p = Path(path)
        self.name = str(p)
        if not p.is_file():
            raise ConfigError(f"no video file {str(p)!r}")
        self._cap = cv2.VideoCapture(str(p))
        if not self._cap.isOpened():
            raise ConfigError(f"cannot open the video {str(p)!r}")
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 30.0)
        self.n_frames = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None

    def read(self) -> Frame | None:
        if self.closed:
            return None
        ok, bgr = self._cap.read()
        if not ok:
            return None
        ms = self._cap.get(cv2.CAP_PROP_POS_MSEC)
        k = self._index
        return self._frame(_rgb(bgr), ms / 1e3 if ms > 0 or k == 0 else k / self.fps)

    def close(self) -> None:
        self._cap.release()
        super().close()


class ImageFolder(SourceBase):
    """The images of a folder, sorted by name; ``t`` is the index / ``fps`` (s)."""

    def __init__(self, path: str | Path, fps: float = 30.0) -> None:
        super().__init__()
        p = Path(path)
        self.name = str(p)
        if not (isinstance(fps, int | float) and fps > 0):
            raise ConfigError(f"fps must be a number > 0, got {fps!r}")
        if not p.is_dir():
            raise ConfigError(f"no folder {str(p)!r}")
        self._files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        if not self._files:
            raise ConfigError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in the folder {str(p)!r}")
        self.fps, self.n_frames = float(fps), len(self._files)

    def read(self) -> Frame | None:
        if self.closed or self._index >= len(self._files):
            return None
        f = self._files[self._index]
        bgr = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ConfigError(f"cannot read the image {str(f)!r} (not an image file)")
        return self._frame(_rgb(bgr), self._index / self.fps)
