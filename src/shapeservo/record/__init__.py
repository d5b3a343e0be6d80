"""Record and replay: an episode or a tracked video as a ROS 2 bag (MCAP storage, no ROS
needed), and a recorded episode as a world to replay it through perception and the
controller.

- :class:`~.recorder.BagRecorder`: the observer that writes the bag
  (:mod:`shapeservo.ros2bag` has the topics, the message types and the writer);
- :class:`~.replay_world.ReplayWorld`: a recorded episode as a
  :class:`~shapeservo.robot.interface.World` that shows the recorded frames and joint
  positions and keeps the commands it is given.
"""

from __future__ import annotations

from shapeservo.record.recorder import BagRecorder
from shapeservo.record.replay_world import ReplayWorld

__all__ = ["BagRecorder", "ReplayWorld"]
