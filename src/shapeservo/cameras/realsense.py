"""Intel RealSense colour and depth aligned to it, live or from a RealSense recording.

Needs ``pyrealsense2`` (``pip install "shapeservo[realsense]"``), which needs the system's
libusb (``apt-get install libusb-1.0-0``); it is imported when a source is opened, so the
rest of shapeservo never needs it. A recording (``.db3`` from librealsense 2.57 and later,
``.bag`` from earlier ones, as the RealSense Viewer or ``rs.recorder`` write them) plays
back frame by frame, not in real time, so every recorded frame is delivered, pixel-exact.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo.cameras.base import Frame, SourceBase
from shapeservo.errors import ConfigError

__all__ = ["RECORDING_SUFFIXES", "RealSenseCamera", "load_pyrealsense2"]

RECORDING_SUFFIXES = (".bag", ".db3")


def load_pyrealsense2() -> Any:
    """The ``pyrealsense2`` module; :class:`ConfigError` saying why when it cannot load."""
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        hint = (
            "install the system's libusb (apt-get install libusb-1.0-0)"
            if "libusb" in str(exc)
            else 'pip install "shapeservo[realsense]"'
        )
        raise ConfigError(f"the RealSense source needs pyrealsense2 ({exc}); {hint}") from None
    return rs


class RealSenseCamera(SourceBase):
    """A RealSense camera's colour stream and its depth aligned to the colour image.

    ``t`` is the camera's frame time stamp (s); ``depth`` is in m (NaN where the camera
    has no reading); :attr:`intrinsics` is the colour stream's (perception may lift depth
    with it; the controller never sees it).

    Parameters
    ----------
    serial : str, optional
        The camera's serial number (default: the first one connected).
    width, height, fps : int
        The stream mode (colour and depth alike).
    depth : bool
        Also stream depth, aligned to the colour image.
    recording : path, optional
        Play this RealSense recording instead of a live camera (every frame, as fast as
        it is read; ``width``, ``height`` and ``fps`` are the recording's).
    timeout_s : float
        How long :meth:`read` waits for a frame before it raises (live) or ends (a
        recording).
    """

    def __init__(
        self,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        depth: bool = True,
        recording: str | Path | None = None,
        timeout_s: float = 2.0,
    ) -> None:
        super().__init__()
        rs = load_pyrealsense2()
        self._rs = rs
        self.timeout_ms = max(1, round(1000 * float(timeout_s)))
        cfg = rs.config()
        if recording is not None:
            p = Path(recording)
            if not p.is_file() or p.suffix.lower() not in RECORDING_SUFFIXES:
                raise ConfigError(
                    f"no RealSense recording ({', '.join(RECORDING_SUFFIXES)}) at {str(p)!r}"
                )
            self.name = str(p)
            cfg.enable_device_from_file(str(p), repeat_playback=False)
        else:
            self.name = f"realsense {serial or ''}".strip()
            if serial:
                cfg.enable_device(str(serial))
            cfg.enable_stream(rs.stream.color, int(width), int(height), rs.format.rgb8, int(fps))
            if depth:
                cfg.enable_stream(rs.stream.depth, int(width), int(height), rs.format.z16, int(fps))
        self._pipe = rs.pipeline()
        try:
            profile = self._pipe.start(cfg)
        except RuntimeError as exc:
            raise ConfigError(f"cannot start the RealSense {self.name!r}: {exc}") from None
        self.live = recording is None
        if not self.live:
            profile.get_device().as_playback().set_real_time(False)
        streams = {s.stream_type(): s for s in profile.get_streams()}
        if rs.stream.color not in streams:
            self._pipe.stop()
            raise ConfigError(f"the RealSense {self.name!r} has no colour stream")
        colour = streams[rs.stream.color].as_video_stream_profile()
        self.fps = float(colour.fps())
        i = colour.get_intrinsics()
        self._K = np.array([[i.fx, 0.0, i.ppx], [0.0, i.fy, i.ppy], [0.0, 0.0, 1.0]])
        self.has_depth = bool(depth) and rs.stream.depth in streams
        self._align = rs.align(rs.stream.color) if self.has_depth else None

    @property
    def intrinsics(self) -> NDArray[np.float64]:
        """The colour stream's 3 x 3 intrinsic matrix (px)."""
        return self._K.copy()

    def read(self) -> Frame | None:
        if self.closed:
            return None
        ok, frames = self._pipe.try_wait_for_frames(self.timeout_ms)
        if not ok:
            if self.live:
                raise ConfigError(
                    f"the RealSense {self.name!r} gave no frame in {self.timeout_ms} ms"
                )
            return None  # the recording has ended
        if self._align is not None:
            frames = self._align.process(frames)
        colour = frames.get_color_frame()
        if not colour:
            return self.read()
        rgb = np.asanyarray(colour.get_data())
        fmt = colour.get_profile().format()
        rgb = np.ascontiguousarray(rgb[..., ::-1] if fmt == self._rs.format.bgr8 else rgb)
        depth = None
        if self._align is not None:
            d = frames.get_depth_frame()
            if d:
                z = np.asanyarray(d.get_data()).astype(np.float32) * np.float32(d.get_units())
                depth = np.where(z > 0, z, np.float32(np.nan)).astype(np.float32)
        return self._frame(rgb.copy(), colour.get_timestamp() / 1e3, depth)

    def close(self) -> None:
        if not self.closed:
            try:
                self._pipe.stop()
            except RuntimeError:
                pass
        super().close()
