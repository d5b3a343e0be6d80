"""A recorded episode as a world: the recorded frames and joint positions, one step per
command, so the same perception and controller can be run over it at a desk."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo import ros2bag as rb
from shapeservo.errors import ConfigError

__all__ = ["RecordedStep", "ReplayWorld", "recorded_steps"]

Array = NDArray[np.float64]


class RecordedStep:
    """One recorded step: its stamp (ns), frame (RGB), ``q`` (rad) and the commanded
    ``v`` and applied ``u`` joint velocities (rad/s)."""

    __slots__ = ("frame", "q", "stamp", "u", "v")

    def __init__(self, stamp: int) -> None:
        self.stamp = stamp
        self.frame: NDArray[np.uint8] | None = None
        self.q: Array | None = None
        self.v: Array | None = None
        self.u: Array | None = None


def recorded_steps(path: str | Path) -> Iterator[RecordedStep]:
    """The steps of a recorded episode in order (read as they are needed)."""
    topics = (rb.IMAGE, rb.JOINTS, rb.COMMANDED, rb.APPLIED)
    cur: RecordedStep | None = None
    for topic, stamp, msg in rb.messages(path, topics):
        if cur is None or stamp != cur.stamp:
            if cur is not None:
                yield cur
            cur = RecordedStep(stamp)
        if topic == rb.IMAGE:
            cur.frame = rb.image_of(msg)
        elif topic == rb.JOINTS:
            cur.q = np.array(msg.position, dtype=np.float64)
        elif topic == rb.COMMANDED:
            cur.v = np.array(msg.velocity, dtype=np.float64)
        else:
            cur.u = np.array(msg.velocity, dtype=np.float64)
    if cur is not None:
        yield cur


class ReplayWorld:
    """A :class:`~shapeservo.robot.interface.World` that replays a recorded episode.

    ``render`` shows the current step's recorded frame and ``q`` its recorded joint
    positions; ``step(u)`` keeps ``u`` (:attr:`commands`) and moves to the next recorded
    step. After the last one the world stays there and :attr:`ended` is set. The velocity
    and position limits are the recorded episode's.

    Parameters
    ----------
    path : path
        A bag written by :class:`~shapeservo.record.BagRecorder` (``run --record``).
    """

    def __init__(self, path: str | Path) -> None:
        info = rb.episode_info(path)
        if info is None or "u_min" not in info:
            raise ConfigError(
                f"{str(path)!r} is not a recorded episode (no {rb.EPISODE} description); "
                "record one with shapeservo run --record"
            )
        self.info = info
        self.dt = float(info["dt"])
        self._limits = (np.array(info["u_min"], float), np.array(info["u_max"], float))
        if info.get("q_min") is not None:
            q_lim = (np.array(info["q_min"], float), np.array(info["q_max"], float))
            self.position_limits = lambda: (q_lim[0].copy(), q_lim[1].copy())
        self._steps = recorded_steps(path)
        self.recorded: list[RecordedStep] = []
        self.commands: list[Array] = []
        self.ended = False
        self._advance()
        if self.ended:
            raise ConfigError(f"the recording {str(path)!r} holds no steps")

    def _advance(self) -> None:
        nxt = next(self._steps, None)
        if nxt is None:
            self.ended = True
            return
        if nxt.frame is None or nxt.q is None:
            raise ConfigError("a recorded step lacks its frame or joint states")
        self.recorded.append(nxt)

    @property
    def current(self) -> RecordedStep:
        """The step shown now."""
        return self.recorded[-1]

    @property
    def q(self) -> Array:
        q = self.current.q
        assert q is not None
        return q.copy()

    @property
    def time(self) -> float:
        return (self.current.stamp - self.recorded[0].stamp) / 1e9

    def reset(self, seed: int | None = None) -> None:
        """Nothing to do: a recording starts where it started."""

    def step(self, u: ArrayLike, dt: float | None = None) -> None:
        self.commands.append(np.array(u, dtype=np.float64))
        if not self.ended:
            shown = self.recorded[-1]
            self._advance()
            if not self.ended:
                shown.frame = None  # keep only the frame shown

    def velocity_limits(self) -> tuple[Array, Array]:
        return self._limits[0].copy(), self._limits[1].copy()

    def render(self, camera: int | str = 0) -> NDArray[np.uint8]:
        frame = self.current.frame
        assert frame is not None
        return frame.copy()

    def close(self) -> None:
        self._steps.close()  # type: ignore[attr-defined]
