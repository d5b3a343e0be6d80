"""Recording an episode or a tracked video into a ROS 2 bag (MCAP storage).

:class:`BagRecorder` is a :class:`~shapeservo.loop.observer.StepObserver`: handed to
:func:`~shapeservo.loop.run_episode` it writes, every step, the camera frame, the joint
states, the perceived centreline and the target, and the commanded and applied joint
velocities (:mod:`shapeservo.ros2bag` lists the topics and types), and once, at the start,
the episode's description (the initial Jacobian, the limits, the target, the caller's run
configuration), which is what an offline replay needs. ``shapeservo track --record`` writes
the frames and centrelines through :meth:`BagRecorder.frame`.

Stamps are the wall clock when the recording started plus the loop time of the step (ns),
so a real-time run's stamps are its wall-clock times.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo import ros2bag as rb
from shapeservo.loop.observer import StepView

__all__ = ["BagRecorder"]


class BagRecorder:
    """Writes an episode's steps (or tracked frames) into a bag; see the module doc.

    Parameters
    ----------
    path : path
        ``FILE.mcap`` (checked with :func:`shapeservo.ros2bag.check_bag_path`).
    info : mapping, optional
        More of the episode's description for the :data:`~shapeservo.ros2bag.EPISODE`
        message (JSON values; ``shapeservo run`` gives its configuration as ``config``).
    joint_names : sequence of str, optional
        The joints' names in ``JointState`` messages (default ``joint_1``, ``joint_2``, ...).
    frame_id : str
        The camera's frame in the message headers.
    threaded : bool
        Serialise and write in a background thread (see :class:`~shapeservo.ros2bag.BagWriter`);
        the images are then copied, since the caller may reuse its buffer before the thread
        serialises them (unthreaded, a message is serialised before the call returns).
    overwrite : bool
        Replace a bag already at ``path`` (else it is refused).
    """

    wants_frames = True

    def __init__(
        self,
        path: str | Path,
        info: Mapping[str, Any] | None = None,
        joint_names: Sequence[str] | None = None,
        frame_id: str = "camera",
        threaded: bool = True,
        overwrite: bool = False,
    ) -> None:
        self.bag = rb.BagWriter(path, threaded=threaded, overwrite=overwrite)
        self.threaded = threaded
        self.path = self.bag.path
        self.info = dict(info or {})
        self.joint_names = None if joint_names is None else list(joint_names)
        self.frame_id = frame_id
        self.t0_ns = time.time_ns()
        self.step_ms: list[float] = []  # the recorder's time in the loop, per step
        self._started = False

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        """Close the bag; as incomplete when an exception leaves the block, and not at all
        (nothing is left) when that happens before the first step."""
        if exc_type is None:
            self.close()
        elif not self.step_ms:
            self.bag.discard()
        else:
            self.close(complete=False, reason=f"{exc_type.__name__}: {exc}")

    def stamp(self, t: float) -> int:
        """The stamp (ns) of loop time ``t`` (s)."""
        return self.t0_ns + round(1e9 * float(t))

    def _kept(self, image: NDArray[Any]) -> NDArray[Any]:
        """``image`` as the bag's message may hold it: a copy when a thread writes it later."""
        return image.copy() if self.threaded else image

    def _names(self, n: int) -> list[str]:
        if self.joint_names is None:
            self.joint_names = [f"joint_{i + 1}" for i in range(n)]
        return self.joint_names

    def started(self, info: Mapping[str, Any]) -> None:
        """Write the episode's description (:data:`~shapeservo.ros2bag.EPISODE`)."""
        n = int(np.asarray(info["u_min"]).size)
        doc = {
            **{k: _plain(v) for k, v in info.items()},
            "joint_names": self._names(n),
            "t0_ns": self.t0_ns,
            **self.info,
        }
        self.bag.write(rb.EPISODE, self.t0_ns, rb.string_msg(json.dumps(doc)))
        self._started = True

    def step(self, view: StepView) -> None:
        """Write one step: frame, joint states, centreline, target, commanded and applied
        velocities (all stamped at the frame)."""
        t0 = time.perf_counter()
        ns, names, fid, bag = self.stamp(view.t), self._names(view.q.size), self.frame_id, self.bag
        if view.frame is not None:
            bag.write(rb.IMAGE, ns, rb.image_msg(self._kept(view.frame), ns, fid))
        bag.write(rb.JOINTS, ns, rb.joint_state(ns, names, position=view.q))
        bag.write(rb.CENTRELINE, ns, rb.line_marker(ns, view.centreline_px, "centreline"))
        bag.write(rb.TARGET, ns, rb.line_marker(ns, view.target_px, "target", (0.9, 0.2, 0.9, 1.0)))
        bag.write(rb.COMMANDED, ns, rb.joint_state(ns, names, velocity=view.v))
        bag.write(rb.APPLIED, ns, rb.joint_state(ns, names, velocity=view.u))
        self.step_ms.append(1e3 * (time.perf_counter() - t0))

    def frame(
        self,
        t: float,
        rgb: NDArray[np.uint8],
        centreline_px: NDArray[np.float64] | None,
        depth: NDArray[np.float32] | None = None,
    ) -> None:
        """Write one tracked frame (``shapeservo track``): the image (and depth) and the
        centreline, stamped at the recording's start plus the frame's time ``t`` (s) since
        the first frame's (the source's own origin, e.g. a bag's epoch stamps, is kept in
        the episode message as ``t0_source_s``)."""
        t0 = time.perf_counter()
        if not self._started:
            doc = {"kind": "track", "t0_ns": self.t0_ns, "t0_source_s": float(t), **self.info}
            self.bag.write(rb.EPISODE, self.t0_ns, rb.string_msg(json.dumps(doc)))
            self._started, self._t_first = True, float(t)
        ns = self.stamp(t - self._t_first)
        self.bag.write(rb.IMAGE, ns, rb.image_msg(self._kept(rgb), ns, self.frame_id))
        if depth is not None:
            self.bag.write(rb.DEPTH, ns, rb.depth_msg(self._kept(depth), ns, self.frame_id))
        self.bag.write(rb.CENTRELINE, ns, rb.line_marker(ns, centreline_px, "centreline"))
        self.step_ms.append(1e3 * (time.perf_counter() - t0))

    def close(self, complete: bool = True, reason: str = "", **extra: Any) -> Path:
        """Finish the bag (complete, or incomplete with ``reason``); returns its path.
        The end message also gives the recorder's median and largest time per step in the
        loop (``loop_ms_median``, ``loop_ms_max``)."""
        ms = np.asarray(self.step_ms)
        stats = (
            {"loop_ms_median": float(np.median(ms)), "loop_ms_max": float(ms.max())}
            if ms.size
            else {}
        )
        return self.bag.close(complete, reason, **stats, **extra)


def _plain(v: Any) -> Any:
    """A JSON value of ``v`` (arrays as nested lists, NaN as ``None``)."""
    if isinstance(v, np.ndarray | np.generic):
        v = v.tolist()
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return v
