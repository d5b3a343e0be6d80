"""Recording an episode through the loop's observer, reading the bag back, and replaying
it through the same perception and controller: the commands come out the same."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_loop import Q_GOAL, build

from shapeservo import ros2bag as rb
from shapeservo.features import make_features
from shapeservo.loop import LoopConfig, Start, Task, run_episode
from shapeservo.perception.perceivers import ImagePerception
from shapeservo.record import BagRecorder, ReplayWorld
from shapeservo.testing import FakeWorld

ORANGE = (242, 89, 25)


class DrawnWorld(FakeWorld):
    """The fake world's cable drawn into a 640 x 480 image (orange on grey)."""

    def render(self, camera: int | str = 0) -> np.ndarray:
        img = np.full((480, 640, 3), 90, np.uint8)
        pts = np.round(self.shape(self.qpos) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], False, ORANGE, 9, cv2.LINE_AA, shift=4)
        return img


CFG = LoopConfig(duration=1.5, frame_every=0, explore_settle=0.0, hold_s=0.0)
J0_SEED = 3


TARGET = FakeWorld().shape(0.3 * Q_GOAL)


def _episode(world, observer=None):  # type: ignore[no-untyped-def]
    target = TARGET
    task = Task(target, make_features("bezier3"))
    perceiver = ImagePerception(32, start_hint=target[0])
    J0 = np.random.default_rng(J0_SEED).normal(0, 50, (6, 6))
    return run_episode(
        world, task, build(world), perceiver, CFG, start=Start(J0=J0), observer=observer
    )


def _values(ep):  # the log without the wall-clock columns
    return ep.log[[c for c in ep.log.columns if not c.startswith("ms_")]]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):  # type: ignore[no-untyped-def]
    path = tmp_path_factory.mktemp("bag") / "run.mcap"
    with BagRecorder(path, info={"note": "test"}) as rec:
        ep = _episode(DrawnWorld(), rec)
    return path, ep, rec


def test_the_bag_has_every_topic_and_message_count(recorded) -> None:  # type: ignore[no-untyped-def]
    path, ep, _ = recorded
    steps = len(ep.log)
    assert steps == 45 and ep.log["valid"].all()
    assert ep.log[[f"u_{j}" for j in range(6)]].abs().to_numpy().max() > 0.05  # it moves
    counts = rb.topic_counts(path)
    per_step = (rb.IMAGE, rb.JOINTS, rb.CENTRELINE, rb.TARGET, rb.COMMANDED, rb.APPLIED)
    assert {t: n for t, (_, n) in counts.items()} == {
        **{t: steps for t in per_step},
        rb.EPISODE: 1,
        rb.END: 1,
    }
    assert counts[rb.IMAGE][0] == "sensor_msgs/msg/Image"
    assert counts[rb.JOINTS][0] == "sensor_msgs/msg/JointState"
    assert counts[rb.CENTRELINE][0] == "visualization_msgs/msg/ImageMarker"
    end = rb.bag_status(path)
    assert end["complete"] and end["dropped"] == 0 and end["loop_ms_max"] > 0
    info = rb.episode_info(path)
    assert info is not None and info["note"] == "test" and info["dt"] == pytest.approx(1 / 30)
    # what the bag holds is what the loop did, step by step
    v = {topic: [] for topic in (rb.JOINTS, rb.COMMANDED, rb.APPLIED)}
    stamps = []
    for topic, stamp, msg in rb.messages(path, v):
        v[topic].append(msg.position if topic == rb.JOINTS else msg.velocity)
        stamps.append(stamp)
    cols = lambda p: [f"{p}_{j}" for j in range(6)]  # noqa: E731
    np.testing.assert_array_equal(np.array(v[rb.JOINTS]), ep.log[cols("q")].to_numpy())
    np.testing.assert_array_equal(np.array(v[rb.COMMANDED]), ep.log[cols("v")].to_numpy())
    np.testing.assert_array_equal(np.array(v[rb.APPLIED]), ep.log[cols("u")].to_numpy())
    dt_ns = np.diff(sorted(set(stamps)))
    assert np.allclose(dt_ns, 1e9 / 30, atol=1)
    # the frames are the world's renders, exactly
    first = next(rb.messages(path, [rb.IMAGE]))[2]
    w = DrawnWorld()
    np.testing.assert_array_equal(rb.image_of(first), w.render())


def test_recording_changes_nothing_and_the_latency_is_logged(recorded) -> None:  # type: ignore[no-untyped-def]
    _, ep, _ = recorded
    plain = _episode(DrawnWorld())
    assert _values(plain).equals(_values(ep))
    lat = ep.log["ms_frame_to_command"]
    assert (lat > 0).all()
    # from the frame to the command: at least render, perception and the controller
    later = ep.log.iloc[1:]
    assert (later["ms_frame_to_command"] >= later["ms_perceive"] + later["ms_control"]).all()


def test_the_replay_reproduces_the_commands(recorded) -> None:  # type: ignore[no-untyped-def]
    path, ep, _ = recorded
    world = ReplayWorld(path)
    again = _episode(world)
    world.close()
    np.testing.assert_array_equal(np.array(world.commands), ep.log[[f"u_{j}" for j in range(6)]])
    assert (
        _values(again)
        .drop(columns=["rms_px_true", "rms_mm_true"])
        .equals(_values(ep).drop(columns=["rms_px_true", "rms_mm_true"]))
    )


def test_an_exception_in_the_loop_leaves_a_bag_marked_incomplete(tmp_path) -> None:  # type: ignore[no-untyped-def]
    class Failing(DrawnWorld):
        def step(self, u, dt=None):  # type: ignore[no-untyped-def]
            super().step(u, dt)
            if len(self.applied) == 10:
                raise RuntimeError("the arm stopped answering")

    path = tmp_path / "bad.mcap"
    with pytest.raises(RuntimeError, match="stopped answering"), BagRecorder(path) as rec:
        _episode(Failing(), rec)
    end = rb.bag_status(path)
    assert not end["complete"] and "stopped answering" in end["reason"]
    counts = rb.topic_counts(path)
    assert counts[rb.IMAGE][1] == 9 and counts[rb.END][1] == 1  # the failed step is not in
    assert not (tmp_path / "bad.mcap.partial").exists()


def test_frame_to_command_counts_from_the_camera_frame(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A world whose camera is a source (as a real arm's is): the loop measures from the
    frame's arrival (its ``frame_time``), not from the render request."""
    import time

    from shapeservo.cameras import ImageFolder
    from shapeservo.ur.world import SourceCamera

    for k in range(50):
        cv2.imwrite(str(tmp_path / f"{k:03d}.png"), DrawnWorld().render()[..., ::-1])

    class Camera(DrawnWorld):
        def __init__(self) -> None:
            super().__init__()
            self.camera = SourceCamera(ImageFolder(tmp_path))

        def render(self, camera: int | str = 0) -> np.ndarray:
            out = self.camera.render(camera)
            time.sleep(0.004)  # the frame waits 4 ms before the loop gets it
            return out

        def frame_time(self, camera: int | str = 0) -> float | None:
            return self.camera.frame_time(camera)

    ep = _episode(Camera())
    later = ep.log.iloc[1:]
    lat = later["ms_frame_to_command"]
    # from the frame's arrival: the 4 ms it waited and perception count, reading the file
    # before it arrived does not
    assert (lat >= 4.0 + later["ms_perceive"] + later["ms_control"]).all()
    stages = ["render", "perceive", "features", "score", "estimate", "command", "safety"]
    # and nothing but the stages: the median gap (a loaded machine preempts single steps)
    gap = lat - later[[f"ms_{s}" for s in stages]].sum(axis=1)
    assert float(gap.median()) <= 1.0
