"""A recorded ROS 2 bag (``shapeservo run/track --record``, or any bag with a
``sensor_msgs/msg/Image`` topic) as a camera source."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo import ros2bag
from shapeservo.cameras.base import Frame, SourceBase
from shapeservo.errors import ConfigError

__all__ = ["BagSource"]


class BagSource(SourceBase):
    """The images of one topic of a ROS 2 bag, in time order; ``t`` is the message's stamp
    (s), ``depth`` the depth image of the same stamp when the bag has one.

    Parameters
    ----------
    path : path
        The bag: a ``.mcap`` file or a rosbag2 folder.
    topic : str
        The image topic (default :data:`shapeservo.ros2bag.IMAGE`, else the bag's only
        ``sensor_msgs/msg/Image`` topic).
    depth_topic : str or None
        Depth images paired with the colour ones by stamp (default
        :data:`shapeservo.ros2bag.DEPTH` when the bag has it).
    """

    def __init__(
        self, path: str | Path, topic: str | None = None, depth_topic: str | None = ros2bag.DEPTH
    ) -> None:
        super().__init__()
        self.name = str(path)
        topics = ros2bag.topic_counts(path)
        images = [t for t, (ty, _) in topics.items() if ty == "sensor_msgs/msg/Image"]
        if topic is None:
            colour = [t for t in images if t != ros2bag.DEPTH]
            topic = ros2bag.IMAGE if ros2bag.IMAGE in topics else (colour[0] if colour else None)
            if topic is None or (topic != ros2bag.IMAGE and len(colour) > 1):
                raise ConfigError(
                    f"the bag {self.name!r} has no {ros2bag.IMAGE} topic; image topics: "
                    f"{images or 'none'} (name one)"
                )
        elif topic not in images:
            raise ConfigError(
                f"the bag {self.name!r} has no image topic {topic!r}; image topics: {images}"
            )
        self.topic = topic
        self.depth_topic = depth_topic if depth_topic in images else None
        self.n_frames = topics[topic][1]
        self._it = self._pairs(path)
        first = zip(range(30), ros2bag.messages(path, [topic]), strict=False)
        stamps = [m[1] for _, m in first]
        self.fps = float(1e9 / np.median(np.diff(stamps))) if len(stamps) > 1 else 30.0

    def _pairs(self, path: str | Path) -> Iterator[tuple[int, Any, Any]]:
        """``(stamp, colour, depth or None)``: each colour image with the depth image of
        its stamp, which a bag may store just before or just after it."""
        want = [self.topic] + ([self.depth_topic] if self.depth_topic else [])
        held: tuple[int, Any] | None = None  # a colour image waiting for its depth
        depth: dict[int, Any] = {}
        for t, stamp, msg in ros2bag.messages(path, want):
            if held is not None and (t == self.topic or stamp != held[0]):
                yield held[0], held[1], depth.pop(held[0], None)
                held = None
            if t == self.depth_topic:
                if held is not None:  # same stamp: its depth
                    yield held[0], held[1], msg
                    held = None
                else:
                    depth[stamp] = msg
                continue
            if self.depth_topic is None or stamp in depth:
                yield stamp, msg, depth.pop(stamp, None)
            else:
                held = (stamp, msg)
            depth = {s: m for s, m in depth.items() if s >= stamp}
        if held is not None:
            yield held[0], held[1], None

    def read(self) -> Frame | None:
        if self.closed:
            return None
        nxt = next(self._it, None)
        if nxt is None:
            return None
        stamp, colour, depth = nxt
        d = None if depth is None else ros2bag.image_of(depth)
        return self._frame(ros2bag.image_of(colour), stamp / 1e9, d)

    def close(self) -> None:
        self._it.close()  # type: ignore[attr-defined]
        super().close()
