"""The closed loop: one episode of render -> perceive -> features -> estimate J -> control
-> safety -> apply, logged per step in a table that loads in pandas.

The loop runs at the camera rate (``world.config.dt``, 30 Hz by default; the world integrates
the physics in substeps). The package reads top to bottom:

- :mod:`.config`: :class:`LoopConfig`, the settings of one episode;
- :mod:`.capture`: render only what a period needs; wait for the next usable frame;
- :mod:`.exploration`: the initial Jacobian by exploratory moves (:func:`explore`);
- :mod:`.safety`: the safety rules between the controller and the arm, one job each;
- :mod:`.task`: :class:`Task` (the target, its features, scheduled events, the ground
  truth that scores the run) and :class:`Start` (the initial Jacobian or exploration);
- :mod:`.runner`: :func:`run_episode` (world, task, controller, perceiver, config, start),
  one step as named stages; it asks the controller and its estimator for their
  ``diagnostics()``, ``counters()`` and Lyapunov monitor instead of probing them;
- :mod:`.pacing`: clocks and the pacer of a world on a real-time clock (deadline misses);
- :mod:`.stopping`: every way out of an episode stops a real arm;
- :mod:`.result`: :class:`Episode` and its summary.

The perceivers (:class:`PerfectPerception`, :class:`ImagePerception`, ...) live beside
perception, in :mod:`shapeservo.perception.perceivers`; they are re-exported here.

Safe behaviour, in order of precedence:

1. a frame whose centreline is unusable (status other than ``ok``) holds the arm: zero
   velocity is applied and the controller is not called (the estimator learns nothing);
2. when no valid frame has arrived for ``watchdog_s`` the episode stops (``stopped_by =
   "watchdog"``);
3. the safety rules of :mod:`.safety`, in order, on whatever the controller returned: the
   velocity limits (the violation, should be 0, is logged), a non-finite command becomes
   zero, near a joint position limit the speed towards it is capped (the controller is
   given the same limits and the joint positions, so it plans inside this box and the rule
   only acts as a safety net), and stalls at a limit and the conditioning guard are
   reported as events. Whatever was executed is reported back to the controller
   (``u_applied``), so its estimator and its anti-windup integral see the executed input.
"""

from __future__ import annotations

from shapeservo.loop.config import LoopConfig
from shapeservo.loop.exploration import Exploration, explore, initial_jacobian
from shapeservo.loop.result import Episode
from shapeservo.loop.runner import run_episode
from shapeservo.loop.safety import limit_position
from shapeservo.loop.task import GroundTruth, ScheduledEvent, Start, Task
from shapeservo.perception.perceivers import (
    DepthPerception,
    ImagePerception,
    Measurement,
    Perceiver,
    PerfectPerception,
    PerfectPerception3D,
)

__all__ = [
    "DepthPerception",
    "Episode",
    "Exploration",
    "GroundTruth",
    "ImagePerception",
    "LoopConfig",
    "Measurement",
    "Perceiver",
    "PerfectPerception",
    "PerfectPerception3D",
    "ScheduledEvent",
    "Start",
    "Task",
    "explore",
    "initial_jacobian",
    "limit_position",
    "run_episode",
]
