"""One camera frame and the small interface every camera source has."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["CameraSource", "Frame", "SourceBase"]


@dataclass(frozen=True)
class Frame:
    """One time-stamped frame of a camera source.

    Attributes
    ----------
    rgb : ndarray (H, W, 3) uint8
        The colour image, RGB.
    t : float
        The frame's own time stamp, s: the camera's clock (RealSense), the video's position,
        the image index / fps of a folder, the recorded stamp of a bag; for a device
        without one, ``host_t`` minus the time the source was opened.
    host_t : float
        When the frame reached this process, s on the ``time.perf_counter()`` clock (what
        the loop measures the time from frame to command against).
    index : int
        0, 1, 2, ... in the order the source delivered its frames.
    depth : ndarray (H, W) float32, optional
        Depth aligned to ``rgb``, m, NaN where unknown (RGB-D sources only).
    """

    rgb: NDArray[np.uint8]
    t: float
    host_t: float
    index: int
    depth: NDArray[np.float32] | None = None


@runtime_checkable
class CameraSource(Protocol):
    """Frames, one after the other, until the source ends.

    ``fps`` is the nominal frame rate (Hz) and ``n_frames`` the number of frames when
    known (files, folders, recordings; ``None`` for a live camera). ``intrinsics`` is the
    colour camera's 3 x 3 matrix (px) when the source knows it (RealSense, a recording of
    one), else ``None``: perception may use it to lift depth, the controller never
    receives it.
    """

    fps: float
    n_frames: int | None

    @property
    def intrinsics(self) -> NDArray[np.float64] | None: ...

    def read(self) -> Frame | None:
        """The next frame, or ``None`` when the source has ended."""
        ...

    def close(self) -> None:
        """Release the device or file; later reads return ``None``."""
        ...


class SourceBase:
    """What every source shares: iteration, ``with`` blocks, the frame counter."""

    fps: float = 30.0
    n_frames: int | None = None
    name: str = "camera"

    def __init__(self) -> None:
        self._index = 0
        self._opened = time.perf_counter()
        self.closed = False

    @property
    def intrinsics(self) -> NDArray[np.float64] | None:
        """The colour camera's 3 x 3 intrinsic matrix (px), ``None`` when unknown."""
        return None

    def _frame(
        self, rgb: NDArray[np.uint8], t: float | None, depth: NDArray[np.float32] | None = None
    ) -> Frame:
        host_t = time.perf_counter()
        f = Frame(rgb, host_t - self._opened if t is None else float(t), host_t, self._index, depth)
        self._index += 1
        return f

    def read(self) -> Frame | None:  # pragma: no cover - every source overrides it
        raise NotImplementedError

    def close(self) -> None:
        self.closed = True

    def __iter__(self) -> Iterator[Frame]:
        while (f := self.read()) is not None:
            yield f

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"
