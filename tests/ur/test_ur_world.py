"""The UR adapter on the simulated controller: one paced speedJ per period, the limits and
the tool box enforced before sending, the dry run, the kinematics check."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from ur_helpers import SCENE, ur_sim

from shapeservo.errors import ConfigError
from shapeservo.loop.pacing import SimClock
from shapeservo.robot.interface import GroundTruthWorld, SettlingWorld, World
from shapeservo.sim.rtde_double import RTDEControlDouble, RTDEReceiveDouble, SimulatedUR
from shapeservo.sim.world import CableWorld
from shapeservo.ur.config import URConfig
from shapeservo.ur.world import URWorld


def test_one_speedj_per_period_paced_on_the_clock_with_the_acceleration_ramp() -> None:
    with ur_sim(acceleration=1.0) as w:
        assert isinstance(w, World) and isinstance(w, SettlingWorld)
        assert isinstance(w, GroundTruthWorld)
        q0, t0 = w.q, w.clock.now()
        u = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
        for _ in range(12):
            w.step(u)
        assert w.robot.n_speedj == 12
        assert w.clock.now() - t0 == pytest.approx(12 * w.dt)
        assert w.pacer.n_misses == 0
        # ramp 0.2 s at 1 rad/s^2, then 0.2 rad/s: 0.2 * 0.4 - 0.2^2 / 2 = 0.06 rad
        assert w.q[0] - q0[0] == pytest.approx(0.06, abs=1e-9)
        assert np.allclose(w.q[1:], q0[1:])


def test_no_command_carries_a_joint_past_its_limit() -> None:
    with ur_sim() as w:
        q_max = w.position_limits()[1]
        q = w.q
        q[0] = q_max[0] - 0.05
        w.set_joint_positions(q)
        u = np.zeros(6)
        u[0] = w.velocity_limits()[1][0]
        for _ in range(40):
            w.step(u)
        w.stop()
        w.clock.advance(1.0)
        assert w.q[0] <= q_max[0] + 1e-9  # still inside once it has come to rest
        assert w.n_position_scaled > 0


def test_a_command_leaving_the_tool_box_is_replaced_by_zero() -> None:
    probe = ur_sim()
    p = probe.tool_position()
    probe.close()
    box = {"tool_box_min": tuple(p - 0.02), "tool_box_max": tuple(p + 0.02)}
    with ur_sim(**box) as w:
        u = np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])  # the shoulder swings the tool out
        for _ in range(60):
            w.step(u)
        gap = np.maximum(w.tool_position() - w.config.tool_box_max, 0) + np.maximum(
            w.config.tool_box_min - w.tool_position(), 0
        )
        assert w.n_box_holds > 0
        assert float(np.linalg.norm(gap)) < 1e-9
        holds = w.n_box_holds
        w.step(-u)  # back towards the inside: allowed
        assert w.n_box_holds == holds and w.robot.target[1] < 0


def test_a_dry_run_moves_nothing_and_logs_each_command(caplog: pytest.LogCaptureFixture) -> None:
    with ur_sim(dry_run=True) as w, caplog.at_level(logging.INFO, logger="shapeservo.ur"):
        q0 = w.q
        for _ in range(5):
            w.step(np.full(6, 0.1))
        assert w.robot.n_speedj == 0 and not np.any(w.robot.v)
        assert np.array_equal(w.q, q0)
        assert len(w.commands) == 5 and w.commands[0][1] == pytest.approx([0.1] * 6)
        assert sum("dry run, not sent: speedJ" in r.message for r in caplog.records) == 5
        frame = w.render(0)  # the camera still runs
        assert frame.shape == (480, 640, 3)


def test_a_tcp_the_kinematics_disagree_with_is_refused() -> None:
    sim = CableWorld(SCENE)
    robot = SimulatedUR(sim, SimClock())
    cfg = URConfig(
        q_home=SCENE.q0,
        q_min=SCENE.q_min,
        q_max=SCENE.q_max,
        tool_box_min=(-2, -2, -2),
        tool_box_max=(2, 2, 2),
        tool_length=SCENE.tool_length + 0.05,
    )
    with pytest.raises(ConfigError, match="TCP"):
        URWorld(RTDEControlDouble(robot), RTDEReceiveDouble(robot), cfg, sim)
    sim.close()


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"q_home": (9.0, 0, 0, 0, 0, 0)}, "q_home"),
        ({"tool_box_min": (1, 1, 1)}, "tool_box_min"),
        ({"watchdog_periods": 0.5}, "watchdog_periods"),
        ({"acceleration": 0.0}, "acceleration"),
    ],
)
def test_the_config_refuses_bad_values(change: dict, match: str) -> None:
    base = {
        "q_home": (0.0,) * 6,
        "q_min": (-1.0,) * 6,
        "q_max": (1.0,) * 6,
        "tool_box_min": (0.0, 0.0, 0.0),
        "tool_box_max": (0.5, 0.5, 0.5),
    }
    with pytest.raises(ConfigError, match=match):
        URConfig(**{**base, **change})


def test_the_config_has_no_default_limits() -> None:
    with pytest.raises(ConfigError, match="tool_box_min"):
        URConfig.from_dict({"q_home": [0] * 6, "q_min": [-1] * 6, "q_max": [1] * 6})
    with pytest.raises(ConfigError, match="unknown key"):
        URConfig.from_dict({"q_hom": [0] * 6})


def test_a_camera_source_renders_its_frames_and_an_ended_source_is_an_error() -> None:
    from types import SimpleNamespace

    from shapeservo.errors import ShapeServoError
    from shapeservo.ur.world import SourceCamera

    class Two:
        def __init__(self) -> None:
            self.frames = [SimpleNamespace(rgb=np.full((4, 4, 3), k, np.uint8)) for k in (1, 2)]
            self.closed = False

        def read(self) -> object:
            return self.frames.pop(0) if self.frames else None

        def close(self) -> None:
            self.closed = True

    src = Two()
    cam = SourceCamera(src)
    assert cam.render()[0, 0, 0] == 1 and cam.render(0)[0, 0, 0] == 2
    with pytest.raises(ShapeServoError, match="no frame"):
        cam.render()
    cam.close()
    assert src.closed


def test_the_lab_example_configuration_is_a_valid_ur_arm() -> None:
    import tomllib
    from pathlib import Path

    from shapeservo.experiments.config import load_config
    from shapeservo.robot.ur5e import tool_position

    path = Path(__file__).parents[2] / "examples" / "lab.toml"
    config = load_config(path)
    assert config.world_factory == "ur"
    table = dict(tomllib.loads(path.read_text())["world"])
    table.pop("factory")
    assert "source" in table.pop("camera")
    cfg = URConfig.from_dict(table)
    assert cfg.dry_run  # the first run moves nothing
    home = tool_position(np.array(cfg.q_home), cfg.tool_length)
    assert np.all(home > cfg.tool_box_min) and np.all(home < cfg.tool_box_max)


def test_the_arms_camera_table_opens_a_camera_source(tmp_path) -> None:
    import cv2

    from shapeservo.errors import ShapeServoError
    from shapeservo.ur.world import _camera_source

    for k in range(2):
        cv2.imwrite(str(tmp_path / f"{k}.png"), np.full((6, 8, 3), 10 * k, np.uint8))
    cam = _camera_source({"source": str(tmp_path)})
    assert cam.render().shape == (6, 8, 3) and cam.render()[0, 0, 0] == 10
    with pytest.raises(ShapeServoError, match="no frame"):
        cam.render()
    cam.close()
    with pytest.raises(ConfigError, match="source"):
        _camera_source({"device": 0})
