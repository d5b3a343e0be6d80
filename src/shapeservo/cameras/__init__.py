"""Camera sources: time-stamped colour frames (and depth) behind one small interface.

:class:`CameraSource` is what ``shapeservo track`` reads and what a real :class:`World`
renders from: ``read()`` the next :class:`Frame` (``rgb``, ``t`` its own stamp, ``host_t``
when it arrived, ``index``, optional aligned ``depth``) or ``None`` at the end, and
``close()``. The sources:

- :class:`~.opencv.DeviceCamera`: a camera device through OpenCV (``"0"``, ``"1"``, ...);
- :class:`~.opencv.VideoFile`, :class:`~.opencv.ImageFolder`: a video, a folder of images;
- :class:`~.realsense.RealSenseCamera`: a RealSense camera, colour with depth aligned to
  it (``"realsense"``, ``"realsense:SERIAL"``) or a RealSense recording (``.db3``,
  ``.bag``); needs the ``[realsense]`` extra, imported only when opened;
- :class:`~.bag.BagSource`: a recorded ROS 2 bag (``.mcap``, e.g. ``--record``'s).

:func:`open_source` picks one from a string. A source's intrinsics stay with perception;
nothing here reaches the controller.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from shapeservo.cameras.base import CameraSource, Frame, SourceBase
from shapeservo.cameras.opencv import DeviceCamera, ImageFolder, VideoFile
from shapeservo.errors import ConfigError

__all__ = [
    "CameraSource",
    "DeviceCamera",
    "Frame",
    "ImageFolder",
    "SourceBase",
    "VideoFile",
    "open_source",
]

SOURCE_HELP = (
    "a camera index (0, 1, ...), realsense or realsense:SERIAL, a video file, a folder "
    "of images, a ROS 2 bag (.mcap) or a RealSense recording (.db3, .bag)"
)


def open_source(spec: str | Path, fps: float = 30.0, **options: Any) -> CameraSource:
    """The camera source ``spec`` names (see :data:`SOURCE_HELP`).

    ``fps`` is the frame rate of a folder of images; ``options`` go to the source's class
    (e.g. ``width``/``height`` for a device, ``depth=False`` for a RealSense, ``topic``
    for a bag).

    Raises
    ------
    ConfigError
        Nothing is there, or it cannot be opened (one line saying why).
    """
    s = str(spec).strip()
    p = Path(s)
    if s.isdigit() and not p.exists():
        return DeviceCamera(int(s), **options)
    if s == "realsense" or s.startswith("realsense:"):
        from shapeservo.cameras.realsense import RealSenseCamera

        return RealSenseCamera(serial=s.partition(":")[2] or None, **options)
    if p.suffix.lower() == ".mcap" or (p.is_dir() and (p / "metadata.yaml").is_file()):
        from shapeservo.cameras.bag import BagSource

        return BagSource(p, **options)
    if p.is_file() and p.suffix.lower() in (".bag", ".db3"):
        from shapeservo.cameras.realsense import RealSenseCamera

        return RealSenseCamera(recording=p, **options)
    if p.is_dir():
        return ImageFolder(p, fps=fps, **options)
    if p.is_file():
        return VideoFile(p, **options)
    raise ConfigError(f"{s!r} is not a camera source: expected {SOURCE_HELP}")
