"""ROS 2 bags without ROS: what is written is read back, a bag is complete or says why
not, a killed recording never looks complete, and bad paths are refused first."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from shapeservo import ros2bag as rb
from shapeservo.errors import ConfigError

NAMES = [f"joint_{i + 1}" for i in range(6)]


def _write(bag: rb.BagWriter, n: int, shape=(48, 64, 3)) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    imgs = []
    for k in range(n):
        ns = 1_000_000_000 + k * 50_000_000
        img = rng.integers(0, 256, shape, dtype=np.uint8)
        imgs.append(img)
        bag.write(rb.IMAGE, ns, rb.image_msg(img, ns))
        bag.write(rb.DEPTH, ns, rb.depth_msg(np.full(shape[:2], 0.5 + k, np.float32), ns))
        bag.write(rb.JOINTS, ns, rb.joint_state(ns, NAMES, position=np.full(6, k / 10)))
        pts = None if k == 1 else rng.uniform(0, 60, (32, 2))
        bag.write(rb.CENTRELINE, ns, rb.line_marker(ns, pts, "centreline"))
    return imgs


@pytest.mark.parametrize("threaded", [True, False])
def test_what_is_written_is_read_back(tmp_path: Path, threaded: bool) -> None:
    path = tmp_path / "a.mcap"
    with rb.BagWriter(path, threaded=threaded) as bag:
        imgs = _write(bag, 5)
    assert path.is_file() and not (tmp_path / "a.mcap.partial").exists()
    counts = rb.topic_counts(path)
    assert {t: n for t, (_, n) in counts.items()} == {
        rb.IMAGE: 5,
        rb.DEPTH: 5,
        rb.JOINTS: 5,
        rb.CENTRELINE: 5,
        rb.END: 1,
    }
    status = rb.bag_status(path)
    assert status["complete"] and status["reason"] == ""
    got = [rb.image_of(m) for _, _, m in rb.messages(path, [rb.IMAGE])]
    assert all(np.array_equal(a, b) for a, b in zip(got, imgs, strict=True))
    depth = [rb.image_of(m) for _, _, m in rb.messages(path, [rb.DEPTH])]
    assert depth[2].dtype == np.float32 and np.all(depth[2] == 2.5)
    marks = [rb.points_of(m) for _, _, m in rb.messages(path, [rb.CENTRELINE])]
    assert marks[1] is None and marks[0].shape == (32, 2)
    q = [m.position for _, _, m in rb.messages(path, [rb.JOINTS])]
    np.testing.assert_array_equal(q[3], np.full(6, 0.3))


def test_an_exception_closes_the_bag_as_incomplete(tmp_path: Path) -> None:
    path = tmp_path / "b.mcap"
    with pytest.raises(KeyboardInterrupt), rb.BagWriter(path) as bag:
        _write(bag, 3)
        raise KeyboardInterrupt
    status = rb.bag_status(path)
    assert not status["complete"] and "KeyboardInterrupt" in status["reason"]
    assert rb.topic_counts(path)[rb.IMAGE][1] == 3


def test_messages_the_disk_cannot_take_are_dropped_counted_and_marked(tmp_path: Path) -> None:
    bag = rb.BagWriter(tmp_path / "c.mcap", max_queue=2)
    slow = bag._put

    def put(*a):  # type: ignore[no-untyped-def]
        time.sleep(0.02)
        slow(*a)

    bag._put = put  # type: ignore[method-assign]
    t0 = time.perf_counter()
    _write(bag, 10)
    assert time.perf_counter() - t0 < 0.4  # never waits for the disk (0.8 s if it did)
    bag._put = slow  # type: ignore[method-assign]
    bag.close()
    status = rb.bag_status(tmp_path / "c.mcap")
    assert bag.dropped > 0 and status["dropped"] == bag.dropped
    assert not status["complete"] and "dropped" in status["reason"]
    total = sum(n for t, (_, n) in rb.topic_counts(tmp_path / "c.mcap").items() if t != rb.END)
    assert total == 40 - bag.dropped


def test_a_killed_recording_is_left_as_partial_never_as_the_bag(tmp_path: Path) -> None:
    path = tmp_path / "k.mcap"
    code = (
        "import os, numpy as np\n"
        "from shapeservo import ros2bag as rb\n"
        f"b = rb.BagWriter({str(path)!r}, threaded=False)\n"
        "for k in range(3):\n"
        "    b.write(rb.IMAGE, k, rb.image_msg(np.zeros((8, 8, 3), np.uint8), k))\n"
        "os._exit(9)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert r.returncode == 9, r.stderr.decode()
    assert not path.exists() and (tmp_path / "k.mcap.partial").is_dir()
    # the next recording to that name clears the stale partial one
    with rb.BagWriter(path) as bag:
        _write(bag, 1)
    assert rb.bag_status(path)["complete"] and not (tmp_path / "k.mcap.partial").exists()


def test_bad_bag_paths_are_refused_before_any_work(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"must name a \.mcap file"):
        rb.check_bag_path(tmp_path / "x.bag")
    with pytest.raises(ConfigError, match="is a folder"):
        (tmp_path / "d.mcap").mkdir()
        rb.check_bag_path(tmp_path / "d.mcap")
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(ConfigError, match="exists"):
        rb.BagWriter(tmp_path / "e.mcap")
    assert rb.check_bag_path(tmp_path / "e.mcap", overwrite=True) == tmp_path / "e.mcap"
    with pytest.raises(ConfigError, match="no bag"):
        rb.topic_counts(tmp_path / "missing.mcap")
    with pytest.raises(ConfigError, match="must be"):
        rb.image_msg(np.zeros((4, 4), np.uint8), 0)


@pytest.mark.parametrize("threaded", [True, False])
def test_a_recorder_keeps_each_frame_of_a_reused_buffer(tmp_path: Path, threaded: bool) -> None:
    """A camera may fill one buffer every frame: each frame is in the bag as it was when
    recorded (copied only for the writer's thread; unthreaded it is written at once)."""
    from shapeservo.record import BagRecorder

    buf = np.zeros((6, 8, 3), np.uint8)
    depth = np.zeros((6, 8), np.float32)
    with BagRecorder(tmp_path / "a.mcap", threaded=threaded) as rec:
        for k in range(4):
            buf[:] = 10 * k
            depth[:] = k
            rec.frame(0.1 * k, buf, None, depth)
        assert rec._kept(buf) is not buf if threaded else rec._kept(buf) is buf
    got = [rb.image_of(m) for _, _, m in rb.messages(tmp_path / "a.mcap", [rb.IMAGE])]
    assert [int(g.max()) for g in got] == [0, 10, 20, 30]
    got = [rb.image_of(m) for _, _, m in rb.messages(tmp_path / "a.mcap", [rb.DEPTH])]
    assert [float(g.max()) for g in got] == [0.0, 1.0, 2.0, 3.0]
