"""What the UR adapter adds to a control step: its own Python, apart from the robot.

:meth:`shapeservo.ur.world.URWorld.step` checks the robot (five reads), makes the command
safe (clip, the position-limit scaling, two forward kinematics for the tool box), sends one
``speedJ`` and kicks the watchdog, then waits on its pacer. This measures that work with
interfaces that answer at once (a :class:`Null` controller: what ur-rtde's calls cost
on top, a few microseconds each through pybind11 plus the socket write of ``speedJ``,
needs a controller to measure) on a simulated clock, so the wait costs nothing.

Prints the per-step times (median, 95th percentile, max) and writes them to
``OUT/ur_adapter_overhead.md``:

    python benchmarks/ur_adapter_overhead.py --steps 5000 --out results/ur
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from shapeservo.io import atomic_write_text, format_table
from shapeservo.loop.pacing import SimClock
from shapeservo.robot.ur5e import tool_position
from shapeservo.ur.config import URConfig
from shapeservo.ur.world import URWorld

Q0 = (np.pi, -1.9, 1.9, 0.0, np.pi / 2, 0.0)


class Null:
    """Both RTDE interfaces, answering at once (a running arm at rest at ``Q0``)."""

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.q = list(Q0)

    def getActualQ(self) -> list[float]:
        return self.q

    def getActualTCPPose(self) -> list[float]:
        return [*tool_position(np.array(self.q), 0.06).tolist(), 0.0, 0.0, 0.0]

    def getRobotMode(self) -> int:
        return 7

    def getSafetyMode(self) -> int:
        return 1

    def getTimestamp(self) -> float:
        return self.clock.now()

    def isConnected(self) -> bool:
        return True

    def isProgramRunning(self) -> bool:
        return True

    def speedJ(self, qd: list[float], acceleration: float = 0.5, time: float = 0.0) -> bool:
        return True

    def speedStop(self, a: float = 10.0) -> bool:
        return True

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:
        return True

    def kickWatchdog(self) -> bool:
        return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--out", default="results/ur")
    args = ap.parse_args()
    clock = SimClock()
    robot = Null(clock)
    cfg = URConfig(
        q_home=Q0,
        q_min=tuple(q - 0.5 for q in Q0),
        q_max=tuple(q + 0.5 for q in Q0),
        tool_box_min=(-1.0, -1.0, -0.5),
        tool_box_max=(1.0, 1.0, 1.5),
        tool_length=0.06,
    )
    world = URWorld(robot, robot, cfg, camera=None, clock=clock)
    rng = np.random.default_rng(0)
    lo, hi = world.velocity_limits()
    u = rng.uniform(lo, hi, size=(args.steps, 6))
    times = np.empty(args.steps)
    for k in range(args.steps):
        t0 = time.perf_counter()
        world.step(u[k])
        times[k] = time.perf_counter() - t0
    us = 1e6 * times
    rows = [
        {
            "steps": args.steps,
            "median_us": f"{np.median(us):.0f}",
            "p95_us": f"{np.percentile(us, 95):.0f}",
            "max_us": f"{us.max():.0f}",
            "goal_us": 500,
        }
    ]
    table = format_table(rows)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "ur_adapter_overhead.md", table + "\n")


if __name__ == "__main__":
    main()
