"""Intel RealSense colour and depth aligned to it, live or from a RealSense recording.

Needs ``pyrealsense2`` (``pip install "shapeservo[realsense]"``), which needs the system's
libusb (``apt-get install libusb-1.0-0``); it is imported when a source is opened, so the
rest of shapeservo never needs it.

- A live camera streams through a ``pipeline`` (colour and depth matched by its syncer)
  and its depth is aligned to the colour image with ``rs.align``.
- A recording (``.db3`` from librealsense 2.57 and later, ``.bag`` from earlier ones, as
  the RealSense Viewer or ``rs.recorder`` write them) plays frame by frame, not in real
  time, from one playback device whose frames are copied out at once (a pipeline, a
  syncer or a processing block in playback drops or stalls frames when the reader falls
  behind), so every recorded colour frame is delivered, pixel-exact; each gets the depth
  frame nearest to it in time (within half a frame period, else none), aligned to the
  colour image by :func:`align_depth` (``rs.align``'s mapping, without lens distortion).
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo.cameras.base import Frame, SourceBase
from shapeservo.errors import ConfigError

__all__ = ["RECORDING_SUFFIXES", "RealSenseCamera", "align_depth", "load_pyrealsense2"]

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


def _K(intr: Any) -> NDArray[np.float64]:
    return np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])


def align_depth(
    depth: NDArray[np.float32],
    K_depth: NDArray[np.float64],
    K_colour: NDArray[np.float64],
    R: NDArray[np.float64],
    t: NDArray[np.float64],
    shape: tuple[int, int],
) -> NDArray[np.float32]:
    """Depth (m, NaN unknown) re-expressed in the colour image of ``shape`` (H, W).

    As ``rs.align`` does: each depth pixel's two corners are lifted with its depth, moved
    into the colour camera (``x_c = R x_d + t``, m) and projected; the colour pixels
    between them get that depth (pinhole models, no lens distortion).
    """
    H, W = shape
    out = np.full((H, W), np.nan, dtype=np.float32)
    ys, xs = np.nonzero(np.isfinite(depth) & (depth > 0))
    if not ys.size:
        return out
    z = depth[ys, xs].astype(np.float64)

    def corner(dx: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        X = (xs + dx - K_depth[0, 2]) / K_depth[0, 0] * z
        Y = (ys + dx - K_depth[1, 2]) / K_depth[1, 1] * z
        P = R @ np.vstack([X, Y, z]) + np.asarray(t, dtype=np.float64).reshape(3, 1)
        u = K_colour[0, 0] * P[0] / P[2] + K_colour[0, 2]
        v = K_colour[1, 1] * P[1] / P[2] + K_colour[1, 2]
        return np.floor(u + 0.5).astype(np.int64), np.floor(v + 0.5).astype(np.int64)

    x0, y0 = corner(-0.5)
    x1, y1 = corner(0.5)
    ok = (x0 >= 0) & (y0 >= 0) & (x1 < W) & (y1 < H) & (x1 >= x0) & (y1 >= y0)
    x0, y0, x1, y1, zf = x0[ok], y0[ok], x1[ok], y1[ok], z[ok].astype(np.float32)
    if not zf.size:
        return out
    for dy in range(int((y1 - y0).max()) + 1):
        for dx in range(int((x1 - x0).max()) + 1):
            m = (x0 + dx <= x1) & (y0 + dy <= y1)
            out[y0[m] + dy, x0[m] + dx] = zf[m]
    return out


class RealSenseCamera(SourceBase):
    """A RealSense camera's colour stream and its depth aligned to the colour image.

    ``t`` is the camera's frame time stamp (s); ``depth`` is in m (NaN where the camera
    has no reading); :attr:`intrinsics` is the colour stream's (perception may lift depth
    with it; the controller never sees it). See the module doc for live and recorded.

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
        self.live = recording is None
        if self.live:
            self._live = _Live(
                rs, serial, int(width), int(height), int(fps), depth, self.timeout_ms
            )
            self.name, src = self._live.name, self._live
        else:
            p = Path(recording)  # type: ignore[arg-type]
            if not p.is_file() or p.suffix.lower() not in RECORDING_SUFFIXES:
                raise ConfigError(
                    f"no RealSense recording ({', '.join(RECORDING_SUFFIXES)}) at {str(p)!r}"
                )
            self.name = str(p)
            self._rec = _Recording(rs, p, depth, self.timeout_ms)
            src = self._rec
        self.fps, self._K, self.has_depth = src.fps, src.K_colour, src.has_depth

    @property
    def intrinsics(self) -> NDArray[np.float64]:
        """The colour stream's 3 x 3 intrinsic matrix (px)."""
        return self._K.copy()

    def read(self) -> Frame | None:
        """The next colour frame, once, with its aligned depth (``None`` at the end)."""
        if self.closed:
            return None
        got = self._live.next() if self.live else self._rec.next()
        if got is None:
            return None
        ts_ms, rgb, depth = got
        return self._frame(rgb, ts_ms / 1e3, depth)

    def close(self) -> None:
        if not self.closed:
            (self._live if self.live else self._rec).close()
        super().close()


class _Live:
    """A live camera through a pipeline; depth aligned with ``rs.align``."""

    def __init__(
        self, rs: Any, serial: str | None, w: int, h: int, fps: int, depth: bool, timeout_ms: int
    ) -> None:
        self._rs, self.timeout_ms = rs, timeout_ms
        self.name = f"realsense {serial or ''}".strip()
        cfg = rs.config()
        if serial:
            cfg.enable_device(str(serial))
        cfg.enable_stream(rs.stream.color, w, h, rs.format.rgb8, fps)
        if depth:
            cfg.enable_stream(rs.stream.depth, w, h, rs.format.z16, fps)
        self._pipe = rs.pipeline()
        try:
            profile = self._pipe.start(cfg)
        except RuntimeError as exc:
            raise ConfigError(f"cannot start the RealSense {self.name!r}: {exc}") from None
        streams = {s.stream_type(): s for s in profile.get_streams()}
        colour = streams[rs.stream.color].as_video_stream_profile()
        self.fps, self.K_colour = float(colour.fps()), _K(colour.get_intrinsics())
        self.has_depth = bool(depth) and rs.stream.depth in streams
        self.units = (
            profile.get_device().first_depth_sensor().get_depth_scale() if self.has_depth else 0.0
        )
        self._align = rs.align(rs.stream.color) if self.has_depth else None
        self._last: int | None = None

    def next(self) -> tuple[float, NDArray[np.uint8], NDArray[np.float32] | None]:
        while True:
            ok, frames = self._pipe.try_wait_for_frames(self.timeout_ms)
            if not ok:
                raise ConfigError(
                    f"the RealSense {self.name!r} gave no frame in {self.timeout_ms} ms"
                )
            if self._align is not None:
                frames = self._align.process(frames)
            c = frames.get_color_frame()
            if c and c.get_frame_number() != self._last:
                break
        self._last = c.get_frame_number()
        rgb = np.array(np.asanyarray(c.get_data()), copy=True)
        if c.get_profile().format() == self._rs.format.bgr8:
            rgb = np.ascontiguousarray(rgb[..., ::-1])
        depth = None
        d = frames.get_depth_frame() if self._align is not None else None
        if d:
            z = np.asanyarray(d.get_data()).astype(np.float32) * np.float32(self.units)
            depth = np.where(z > 0, z, np.float32(np.nan)).astype(np.float32)
        return c.get_timestamp(), rgb, depth

    def close(self) -> None:
        try:
            self._pipe.stop()
        except RuntimeError:
            pass


class _Recording:
    """A RealSense recording played frame by frame (see the module doc)."""

    def __init__(self, rs: Any, path: Path, depth: bool, timeout_ms: int) -> None:
        self._rs, self.timeout_ms = rs, timeout_ms
        self._ctx = rs.context()
        try:
            dev = self._ctx.load_device(str(path))
        except RuntimeError as exc:
            raise ConfigError(f"cannot read the RealSense recording {str(path)!r}: {exc}") from None
        self._pb = dev.as_playback()
        self._pb.set_real_time(False)  # before anything streams
        kinds = {rs.stream.color} | ({rs.stream.depth} if depth else set())
        profiles: dict[Any, Any] = {}
        self.units = 0.001  # m per depth unit (read before streaming)
        self._sensors: list[tuple[Any, list[Any]]] = []
        for s in dev.query_sensors():
            mine = [
                sp
                for sp in s.get_stream_profiles()
                if sp.stream_type() in kinds and sp.stream_type() not in profiles
            ]
            if not mine:
                continue
            if s.is_depth_sensor():
                self.units = float(s.as_depth_sensor().get_depth_scale())
            profiles.update({sp.stream_type(): sp for sp in mine})
            self._sensors.append((s, mine))
        if rs.stream.color not in profiles:
            raise ConfigError(f"the RealSense recording {str(path)!r} has no colour stream")
        colour = profiles[rs.stream.color].as_video_stream_profile()
        self.fps, self.K_colour = float(colour.fps()), _K(colour.get_intrinsics())
        self.shape = (colour.height(), colour.width())
        self.has_depth = rs.stream.depth in profiles
        if self.has_depth:
            dp = profiles[rs.stream.depth].as_video_stream_profile()
            self.K_depth = _K(dp.get_intrinsics())
            ex = dp.get_extrinsics_to(colour)
            self.R = np.array(ex.rotation, dtype=np.float64).reshape(3, 3).T  # column-major
            self.t = np.array(ex.translation, dtype=np.float64)
        self._arrivals: deque[tuple[Any, ...]] = deque()  # copied in the playback's thread
        self._colours: deque[tuple[float, int, NDArray[np.uint8]]] = deque()
        self._depths: deque[tuple[float, NDArray[np.float32]]] = deque()
        self._ended = self._arrived = self._closing = self._paused = False
        self._last: int | None = None
        for s, mine in self._sensors:
            s.open(mine)
        # the playback starts with the first sensor: frames of the others sent before they
        # start would be lost, so it waits until all have
        self._pb.pause()
        for s, _ in self._sensors:
            s.start(self._arrive)
        self._pb.resume()

    def _arrive(self, f: Any) -> None:
        """The playback's callback (its own thread): copy the frame out at once (the
        frame's memory goes back to the playback); never waits (see :meth:`_pace`)."""
        rs = self._rs
        data = np.array(np.asanyarray(f.get_data()), copy=True)
        is_colour = f.get_profile().stream_type() == rs.stream.color
        bgr = is_colour and f.get_profile().format() == rs.format.bgr8
        item = (is_colour, f.get_timestamp(), f.get_frame_number(), data, bgr)
        self._arrivals.append(item)

    def _pull(self) -> bool:
        """Move one more frame to the colour or depth frames read ahead; ``False`` at
        the end."""
        rs, waited = self._rs, 0.0
        while not self._ended:
            self._pace()
            if self._arrivals:
                is_colour, ts, number, data, bgr = self._arrivals.popleft()
                self._arrived, waited = True, 0.0
                if is_colour:
                    rgb = np.ascontiguousarray(data[..., ::-1]) if bgr else data
                    self._colours.append((ts, number, rgb))
                else:
                    z = data.astype(np.float32) * np.float32(self.units)
                    self._depths.append((ts, np.where(z > 0, z, np.float32(np.nan))))
                return True
            time.sleep(0.001)
            waited += 1.0
            stopped = self._pb.current_status() == rs.playback_status.stopped
            if stopped and not self._arrivals and (self._arrived or waited >= self.timeout_ms):
                self._ended = True
        return False

    def _pace(self) -> None:
        """Pause the playback while many frames wait to be read (it does not wait for the
        reader, and its sensors drop frames when their callback waits), resume it when
        few do."""
        n = len(self._arrivals)
        if not self._paused and n >= 48:
            self._pb.pause()
            self._paused = True
        elif self._paused and n < 16:
            self._pb.resume()
            self._paused = False

    def _nearest_depth(self, ts: float) -> NDArray[np.float32] | None:
        """The depth frame nearest in time to ``ts`` (ms), within half a frame period,
        reading on until one is at or after it; earlier ones are dropped."""
        while not self._depths or self._depths[-1][0] < ts:
            if not self._pull():
                break
        if not self._depths:
            return None
        best = min(self._depths, key=lambda d: abs(d[0] - ts))
        while self._depths[0] is not best:
            self._depths.popleft()
        if abs(best[0] - ts) > 500.0 / self.fps:
            return None
        return align_depth(best[1], self.K_depth, self.K_colour, self.R, self.t, self.shape)

    def next(self) -> tuple[float, NDArray[np.uint8], NDArray[np.float32] | None] | None:
        while True:
            while not self._colours:
                if not self._pull():
                    return None
            ts, number, rgb = self._colours.popleft()
            if number != self._last:  # a repeated colour frame is skipped
                break
        self._last = number
        return ts, rgb, self._nearest_depth(ts) if self.has_depth else None

    def close(self) -> None:
        self._closing = True
        if self._paused:
            self._pb.resume()  # a paused playback's sensors do not stop
        self._colours.clear()
        self._depths.clear()
        try:
            for s, _ in self._sensors:
                s.stop()
                s.close()
        except RuntimeError:
            pass
