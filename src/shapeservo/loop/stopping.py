"""Every way out of an episode stops the arm.

A world that moves a real arm has a ``stop()`` method (``speedStop`` on a UR arm). While
:func:`arm_stopped` holds, leaving the block by any path calls it: the episode's end
(converged, out of time, the perception watchdog, a deadline overrun), an exception raised
anywhere in the loop, Ctrl-C (``KeyboardInterrupt``) and ``SIGTERM`` (turned into
``SystemExit(143)`` so that the ``finally`` runs; Python's default would end the process
on the spot, the arm still moving until the controller's watchdog fires).
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["arm_stopped"]

log = logging.getLogger("shapeservo.loop")


def _terminate(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)


@contextmanager
def arm_stopped(world: Any) -> Iterator[None]:
    """Call ``world.stop()`` however the block is left (nothing for a world without it)."""
    stop = getattr(world, "stop", None)
    if stop is None:
        yield
        return
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        try:
            stop()
        except Exception as exc:  # the way out goes on; the controller's watchdog is last
            log.error("stopping the arm failed: %s: %s", type(exc).__name__, exc)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
