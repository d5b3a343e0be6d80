"""What ``--record`` costs a control step at 640 x 480.

The same closed-loop episode (the analytic arm of :mod:`shapeservo.testing`, its cable
drawn into a 640 x 480 colour image, image perception and the integral SMC) runs with and
without a :class:`~shapeservo.record.BagRecorder`, alternately, ``--repeats`` times each.
Reported per step:

- ``recorder_ms``: the recorder's own time in the loop (building the messages, copying the
  frame, queueing them; the serialising and writing happen in its background thread);
- the writer thread's own work per step (serialising to CDR and writing the MCAP chunk),
  measured by doing it in the caller;
- ``step_ms``: the whole step (sum of the loop's stage times), with and without recording,
  so the background thread's share of the interpreter shows too;
- the bag's size and whether it is complete.

Prints a table and writes it to ``OUT/record_cost.md``:

    python benchmarks/record_cost.py --steps 300 --repeats 3 --out results/record
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from shapeservo import ros2bag
from shapeservo.control import make_controller
from shapeservo.features import make_features
from shapeservo.io import atomic_write_text, format_table
from shapeservo.loop import LoopConfig, Start, Task, run_episode
from shapeservo.perception.perceivers import ImagePerception
from shapeservo.record import BagRecorder
from shapeservo.testing import FakeWorld

STAGES = ("render", "perceive", "features", "score", "estimate", "command", "safety", "physics")


class DrawnWorld(FakeWorld):
    """The analytic arm's cable drawn orange on grey, 640 x 480."""

    def render(self, camera: int | str = 0) -> np.ndarray:
        img = np.full((480, 640, 3), 90, np.uint8)
        pts = np.round(self.shape(self.qpos) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], False, (242, 89, 25), 9, cv2.LINE_AA, shift=4)
        return img


def episode(steps: int, recorder: BagRecorder | None) -> tuple[np.ndarray, float]:
    """One episode of ``steps`` steps; ``(per-step ms of the loop's stages, wall s)``."""
    world = DrawnWorld()
    target = world.shape(0.15 * np.array([0.5, -0.4, 0.3, -0.5, 0.4, 0.3]))
    lo, hi = world.velocity_limits()
    ctl = make_controller(
        "smc", n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(lo), u_max=tuple(hi)
    )
    cfg = LoopConfig(duration=steps / 30, frame_every=0, hold_s=0.0)
    J0 = np.random.default_rng(3).normal(0, 50, (6, 6))
    t0 = time.perf_counter()
    ep = run_episode(
        world,
        Task(target, make_features("bezier3")),
        ctl,
        ImagePerception(32, start_hint=target[0]),
        cfg,
        start=Start(J0=J0),
        observer=recorder,
    )
    wall = time.perf_counter() - t0
    return ep.log[[f"ms_{s}" for s in STAGES]].sum(axis=1).to_numpy()[1:], wall


def write_cost(path: Path, steps: int) -> np.ndarray:
    """The background thread's work per step, done in the caller (``threaded=False``):
    serialising and writing one 640 x 480 frame and the step's five small messages, ms."""
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    names = [f"joint_{i + 1}" for i in range(6)]
    pts = rng.uniform(0, 400, (32, 2))
    out = []
    with ros2bag.BagWriter(path, threaded=False) as bag:
        for k in range(steps):
            ns = k * 33_333_333
            msgs = [
                (ros2bag.IMAGE, ros2bag.image_msg(frame, ns)),
                (ros2bag.JOINTS, ros2bag.joint_state(ns, names, position=np.zeros(6))),
                (ros2bag.CENTRELINE, ros2bag.line_marker(ns, pts, "centreline")),
                (ros2bag.TARGET, ros2bag.line_marker(ns, pts, "target")),
                (ros2bag.COMMANDED, ros2bag.joint_state(ns, names, velocity=np.zeros(6))),
                (ros2bag.APPLIED, ros2bag.joint_state(ns, names, velocity=np.zeros(6))),
            ]
            t0 = time.perf_counter()
            for topic, msg in msgs:
                bag.write(topic, ns, msg)
            out.append(1e3 * (time.perf_counter() - t0))
    return np.asarray(out[1:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="results/record")
    args = ap.parse_args()
    plain, rec, rec_ms, sizes, complete = [], [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            plain.append(episode(args.steps, None)[0])
            path = Path(tmp) / f"r{r}.mcap"
            recorder = BagRecorder(path)
            rec.append(episode(args.steps, recorder)[0])
            t0 = time.perf_counter()
            recorder.close()
            close_s = time.perf_counter() - t0
            rec_ms.append(np.asarray(recorder.step_ms[1:]))
            sizes.append(path.stat().st_size / 1e6)
            complete.append(bool(ros2bag.bag_status(path)["complete"]))
        writer = write_cost(Path(tmp) / "w.mcap", args.steps)
    p, q, m = np.concatenate(plain), np.concatenate(rec), np.concatenate(rec_ms)

    def stats(name: str, x: np.ndarray) -> dict[str, object]:
        return {
            "per step, ms": name,
            "median": float(np.median(x)),
            "p95": float(np.percentile(x, 95)),
            "max": float(x.max()),
        }

    rows = [
        stats("writer thread: serialise + write one step", writer),
        stats("recorder in the loop", m),
        stats("step without recording", p),
        stats("step with recording", q),
    ]
    table = format_table(rows, ".3g")
    notes = (
        f"{args.repeats} x {args.steps} steps each way, 640 x 480 rgb8 frames; bags "
        f"{np.mean(sizes):.0f} MB each, complete: {all(complete)}; the last close drained "
        f"the queue in {close_s:.2f} s.\n"
        f"median step difference with - without: {np.median(q) - np.median(p):+.2f} ms\n"
    )
    text = table + "\n" + notes
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "record_cost.md", "# What --record costs a step\n\n" + text)


if __name__ == "__main__":
    main()
