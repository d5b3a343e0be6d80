"""ROS 2 bags in MCAP storage without ROS: the topics shapeservo records, their standard
message types, a writer that costs the control loop almost nothing, and a reader.

A bag is one ``.mcap`` file that ``ros2 bag info FILE.mcap``, Foxglove and
:mod:`rosbags` read. The writer (:class:`BagWriter`) serialises and writes in a background
thread; the caller only hands over messages (their arrays must not change afterwards). A
bag is written as ``FILE.mcap.partial/`` and renamed to ``FILE.mcap`` when it is closed, so
a process killed while recording leaves a ``.partial`` folder, never a file that looks
complete. Every closed bag ends with one :data:`END` message saying whether it is complete
(``{"complete": true}``) or why not (an exception in the loop, messages dropped because
the disk could not keep up, a failed write): see :func:`bag_status`.

Topics (:data:`TOPICS`): the colour image (``sensor_msgs/msg/Image``, ``rgb8``), the
aligned depth (``sensor_msgs/msg/Image``, ``32FC1``, m), the joint states
(``sensor_msgs/msg/JointState``: position rad), the perceived centreline and the target
(``visualization_msgs/msg/ImageMarker``, a line strip in px, which Foxglove draws on the
image), the commanded and the applied joint velocities (``sensor_msgs/msg/JointState``:
velocity rad/s), one JSON description of the episode at the start (``std_msgs/msg/String``)
and the end message. Stamps are nanoseconds.
"""

from __future__ import annotations

import json
import queue
import shutil
import threading
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError, ShapeServoError

__all__ = [
    "APPLIED",
    "CENTRELINE",
    "COMMANDED",
    "DEPTH",
    "END",
    "EPISODE",
    "IMAGE",
    "JOINTS",
    "TARGET",
    "TOPICS",
    "BagWriter",
    "bag_status",
    "check_bag_path",
    "depth_msg",
    "episode_info",
    "image_msg",
    "image_of",
    "joint_state",
    "line_marker",
    "messages",
    "points_of",
    "string_msg",
    "topic_counts",
]

IMAGE = "/camera/color/image_raw"
DEPTH = "/camera/aligned_depth_to_color/image_raw"
JOINTS = "/joint_states"
CENTRELINE = "/shapeservo/centreline"
TARGET = "/shapeservo/target"
COMMANDED = "/shapeservo/commanded_velocity"
APPLIED = "/shapeservo/applied_velocity"
EPISODE = "/shapeservo/episode"
END = "/shapeservo/end"
TOPICS = (IMAGE, DEPTH, JOINTS, CENTRELINE, TARGET, COMMANDED, APPLIED, EPISODE, END)

_STORE: Any = None


def typestore() -> Any:
    """The ROS 2 Humble message types of :mod:`rosbags` (loaded once)."""
    global _STORE
    if _STORE is None:
        try:
            from rosbags.typesys import Stores, get_typestore
        except ImportError as exc:  # pragma: no cover - rosbags is a dependency
            raise ConfigError(
                f"recording needs the rosbags package (pip install rosbags): {exc}"
            ) from None
        _STORE = get_typestore(Stores.ROS2_HUMBLE)
    return _STORE


def _t(name: str) -> Any:
    return typestore().types[name]


def _header(stamp_ns: int, frame_id: str) -> Any:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return _t("std_msgs/msg/Header")(
        stamp=_t("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec), frame_id=frame_id
    )


def _image(pixels: NDArray[Any], encoding: str, stamp_ns: int, frame_id: str) -> Any:
    """``sensor_msgs/msg/Image`` of a C-contiguous little-endian (H, W[, C]) array, its
    bytes not copied (row stride: a row's bytes)."""
    h, w = pixels.shape[:2]
    return _t("sensor_msgs/msg/Image")(
        header=_header(stamp_ns, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=pixels.strides[0],
        data=pixels.reshape(-1).view(np.uint8),
    )


# ------------------------------------------------------------------ messages
def image_msg(rgb: NDArray[np.uint8], stamp_ns: int, frame_id: str = "camera") -> Any:
    """``sensor_msgs/msg/Image`` (``rgb8``) of an (H, W, 3) uint8 RGB frame (not copied)."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ConfigError(f"an image must be (H, W, 3) uint8 RGB, got shape {rgb.shape}")
    return _image(rgb, "rgb8", stamp_ns, frame_id)


def depth_msg(depth: NDArray[Any], stamp_ns: int, frame_id: str = "camera") -> Any:
    """``sensor_msgs/msg/Image`` (``32FC1``, m; NaN where unknown) of an (H, W) depth map."""
    d = np.ascontiguousarray(depth, dtype="<f4")
    if d.ndim != 2:
        raise ConfigError(f"a depth image must be (H, W), got shape {d.shape}")
    return _image(d, "32FC1", stamp_ns, frame_id)


def image_of(msg: Any) -> NDArray[Any]:
    """The array of an ``Image`` message: (H, W, 3) uint8 RGB (``rgb8``, ``bgr8``) or
    (H, W) float32 (``32FC1``, m; ``16UC1`` is read as mm and returned in m)."""
    h, w, enc = int(msg.height), int(msg.width), str(msg.encoding)
    data = np.asarray(msg.data, dtype=np.uint8)
    if enc in ("rgb8", "bgr8"):
        img = data.reshape(h, int(msg.step))[:, : 3 * w].reshape(h, w, 3)
        return np.ascontiguousarray(img[..., ::-1] if enc == "bgr8" else img)
    if enc == "mono8":
        g = data.reshape(h, int(msg.step))[:, :w]
        return np.repeat(g[..., None], 3, axis=2)
    if enc == "32FC1":
        return data.reshape(h, int(msg.step)).view("<f4")[:, :w].copy()
    if enc == "16UC1":
        mm = data.reshape(h, int(msg.step)).view("<u2")[:, :w].astype(np.float32)
        return np.where(mm > 0, mm / 1000.0, np.nan).astype(np.float32)
    raise ConfigError(f"image encoding {enc!r} is not supported (rgb8, bgr8, mono8, 32FC1, 16UC1)")


def joint_state(
    stamp_ns: int,
    names: Sequence[str],
    position: NDArray[np.float64] | None = None,
    velocity: NDArray[np.float64] | None = None,
) -> Any:
    """``sensor_msgs/msg/JointState``: positions (rad) and/or velocities (rad/s)."""
    empty = np.zeros(0, dtype=np.float64)

    def vec(x: Any) -> NDArray[np.float64]:
        return empty if x is None else np.array(x, dtype=np.float64)

    return _t("sensor_msgs/msg/JointState")(
        header=_header(stamp_ns, ""),
        name=list(names),
        position=vec(position),
        velocity=vec(velocity),
        effort=empty,
    )


def line_marker(
    stamp_ns: int,
    points_px: NDArray[np.float64] | None,
    ns: str,
    rgba: tuple[float, float, float, float] = (0.2, 0.8, 0.2, 1.0),
    frame_id: str = "camera",
) -> Any:
    """``visualization_msgs/msg/ImageMarker``: a line strip through ``points_px`` (N x 2,
    px, subpixel); ``None`` (nothing perceived) gives an empty strip with action REMOVE."""
    T = _t("visualization_msgs/msg/ImageMarker")
    P, C = _t("geometry_msgs/msg/Point"), _t("std_msgs/msg/ColorRGBA")
    pts = [] if points_px is None else [P(x=float(x), y=float(y), z=0.0) for x, y in points_px]
    return T(
        header=_header(stamp_ns, frame_id),
        ns=ns,
        id=0,
        type=T.LINE_STRIP,
        action=T.REMOVE if points_px is None else T.ADD,
        position=P(x=0.0, y=0.0, z=0.0),
        scale=2.0,
        outline_color=C(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        filled=0,
        fill_color=C(r=0.0, g=0.0, b=0.0, a=0.0),
        lifetime=_t("builtin_interfaces/msg/Duration")(sec=0, nanosec=0),
        points=pts,
        outline_colors=[],
    )


def points_of(msg: Any) -> NDArray[np.float64] | None:
    """The (N, 2) px points of an ``ImageMarker`` (``None`` for a REMOVE marker)."""
    if int(msg.action) == 1:
        return None
    return np.array([[p.x, p.y] for p in msg.points], dtype=np.float64).reshape(-1, 2)


def string_msg(text: str) -> Any:
    """``std_msgs/msg/String``."""
    return _t("std_msgs/msg/String")(data=text)


# -------------------------------------------------------------------- paths
def check_bag_path(path: str | Path, overwrite: bool = False, what: str = "--record") -> Path:
    """Check, before any work, that a bag can be written at ``path`` (``.mcap``; its folder
    made if missing); a previous bag there is refused unless ``overwrite``."""
    p = Path(path)
    if p.suffix.lower() != ".mcap":
        raise ConfigError(f"{what} must name a .mcap file, got {str(p)!r}")
    if p.is_dir():
        raise ConfigError(f"{what} {str(p)!r} is a folder; name a .mcap file")
    if p.exists() and not overwrite:
        raise ConfigError(f"{what} {str(p)!r} exists; remove it or choose another name")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{what} {str(p)!r}: cannot create its folder: {exc}") from None
    partial = _partial(p)
    if partial.exists():
        shutil.rmtree(partial, ignore_errors=True)
    if partial.exists():
        raise ConfigError(f"{what}: cannot remove the stale {str(partial)!r}")
    return p


def _partial(p: Path) -> Path:
    return p.with_name(p.name + ".partial")


# ------------------------------------------------------------------- writer
_STOP = object()


class BagWriter:
    """Writes messages into a ROS 2 bag (MCAP storage) from a background thread.

    :meth:`write` only queues the message (microseconds; the message's arrays must not
    change afterwards); the thread serialises it (CDR) and writes it. When the queue holds
    ``max_queue`` messages (the disk cannot keep up) further messages are dropped and
    counted, so the control loop never waits for the disk; such a bag is closed as
    incomplete. :meth:`close` (also on leaving a ``with`` block, as incomplete when an
    exception leaves it) drains the queue, writes the :data:`END` message and renames the
    bag to its final name.

    Parameters
    ----------
    path : path
        The bag, ``FILE.mcap`` (see :func:`check_bag_path`).
    threaded : bool
        Write in a background thread (``False``: in :meth:`write` itself).
    max_queue : int
        Messages the queue holds before it drops.
    overwrite : bool
        Replace a bag already at ``path`` (else it is refused).
    """

    def __init__(
        self,
        path: str | Path,
        threaded: bool = True,
        max_queue: int = 600,
        overwrite: bool = False,
    ) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = check_bag_path(path, overwrite)
        typestore()  # loaded here, not on the first write
        self._dir = _partial(self.path)
        self._writer = Writer(self._dir, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.dropped = 0
        self.error: str | None = None
        self.closed = False
        self._last_ns = 0
        self._q: queue.Queue[Any] | None = None
        self._thread: threading.Thread | None = None
        if threaded:
            self._q = queue.Queue(maxsize=int(max_queue))
            self._thread = threading.Thread(target=self._drain, name="bag-writer", daemon=True)
            self._thread.start()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.close(complete=False, reason=f"{exc_type.__name__}: {exc}")

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Queue ``msg`` for ``topic`` at ``stamp_ns`` (ns); dropped (and counted) when the
        queue is full."""
        if self.closed:
            raise ShapeServoError(f"the bag {str(self.path)!r} is closed")
        if self._q is None:
            self._put(topic, int(stamp_ns), msg)
            return
        try:
            self._q.put_nowait((topic, int(stamp_ns), msg))
        except queue.Full:
            self.dropped += 1

    def _drain(self) -> None:
        assert self._q is not None
        while True:
            item = self._q.get()
            if item is _STOP:
                return
            self._put(*item)

    def _put(self, topic: str, stamp_ns: int, msg: Any) -> None:
        if self.error is not None:
            return
        try:
            ts, msgtype = typestore(), msg.__msgtype__
            conn = self._conns.get(topic)
            if conn is None:
                conn = self._writer.add_connection(topic, msgtype, typestore=ts)
                self._conns[topic] = conn
                self.counts[topic] = 0
            self._writer.write(conn, stamp_ns, ts.serialize_cdr(msg, msgtype))
            self.counts[topic] += 1
            self._last_ns = max(self._last_ns, stamp_ns)
        except Exception as exc:  # a failed write marks the bag incomplete, never the loop
            self.error = f"{type(exc).__name__}: {exc}"
            warnings.warn(
                f"recording to {self.path} failed ({self.error}); the bag is incomplete",
                RuntimeWarning,
                stacklevel=2,
            )

    def _stop_thread(self) -> None:
        if self._thread is not None and self._q is not None:
            self._q.put(_STOP)
            self._thread.join()
            self._thread = None

    def discard(self) -> None:
        """Close without a bag: everything written so far is removed."""
        if self.closed:
            return
        self._stop_thread()
        self.closed = True
        self._writer.abort()
        shutil.rmtree(self._dir, ignore_errors=True)

    def close(self, complete: bool = True, reason: str = "", **extra: Any) -> Path:
        """Drain the queue, write the :data:`END` message (``complete`` is false when
        messages were dropped or a write failed, with the reasons) and rename the bag to
        its final name; returns it. ``extra``: more JSON values for the end message."""
        if self.closed:
            return self.path
        self._stop_thread()
        reasons = [reason] if reason else []
        if self.dropped:
            reasons.append(f"{self.dropped} messages dropped (the disk could not keep up)")
        if self.error:
            reasons.append(f"a write failed: {self.error}")
        end = {
            "complete": bool(complete and not self.dropped and not self.error),
            "reason": "; ".join(reasons),
            "dropped": self.dropped,
            "counts": dict(self.counts),
            **extra,
        }
        err = self.error
        self.error = None  # the end message is written even after a failed write
        self._put(END, self._last_ns + 1, string_msg(json.dumps(end, default=_json)))
        self.error = err
        self.closed = True
        self._writer.close()
        mcap = self._dir / f"{self._dir.name}.mcap"
        mcap.replace(self.path)
        shutil.rmtree(self._dir, ignore_errors=True)
        return self.path


def _json(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


# ------------------------------------------------------------------- reader
def _reader(path: str | Path) -> Any:
    from rosbags.rosbag2 import Reader

    p = Path(path)
    if not p.exists():
        raise ConfigError(f"no bag at {str(p)!r}")
    try:
        r = Reader(p)
        r.open()
    except Exception as exc:
        raise ConfigError(f"cannot read the bag {str(p)!r}: {exc}") from None
    return r


def topic_counts(path: str | Path) -> dict[str, tuple[str, int]]:
    """``topic -> (message type, message count)`` of a bag."""
    r = _reader(path)
    try:
        out: dict[str, tuple[str, int]] = {}
        for c in r.connections:
            _, n = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (c.msgtype, n + int(c.msgcount))
        return out
    finally:
        r.close()


def messages(
    path: str | Path, topics: Iterable[str] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """``(topic, stamp_ns, message)`` of a bag in time order, deserialised (only
    ``topics`` when given)."""
    r = _reader(path)
    ts = typestore()
    want = None if topics is None else set(topics)
    try:
        conns = [c for c in r.connections if want is None or c.topic in want]
        if not conns:  # (rosbags reads every connection when given none)
            return
        for c, stamp, raw in r.messages(connections=conns):
            yield c.topic, int(stamp), ts.deserialize_cdr(raw, c.msgtype)
    finally:
        r.close()


def bag_status(path: str | Path) -> dict[str, Any]:
    """The bag's :data:`END` message as a dict (``complete``, ``reason``, ``dropped``,
    ``counts``, ...), or ``{"complete": False, "reason": "no end message"}``."""
    for _, _, msg in messages(path, [END]):
        return dict(json.loads(msg.data))
    return {"complete": False, "reason": "no end message"}


def episode_info(path: str | Path) -> Mapping[str, Any] | None:
    """The bag's :data:`EPISODE` JSON (``None`` when it has none)."""
    for _, _, msg in messages(path, [EPISODE]):
        return dict(json.loads(msg.data))
    return None
