"""Every way out of a UR episode stops the arm; a stalled loop is stopped by the watchdog."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from ur_helpers import Scripted, episode, stop_reasons, ur_sim

from shapeservo.loop import Measurement
from shapeservo.ur.rtde import RobotConnectionError, RobotFault


def test_stalled_loop_is_stopped_by_the_watchdog_within_two_periods() -> None:
    with ur_sim() as w:
        w.step(np.full(6, 0.1))
        last = w.robot.last_input
        w.clock.advance(1.0)  # the loop stalls for 30 periods
        w.robot.sync()
        t, why = w.robot.stops[-1]
        assert why == "watchdog" and t - last <= 2 * w.dt + 1e-9
        assert not np.any(w.robot.target) and not w.robot.running
        with pytest.raises(RobotFault, match="no longer runs"):
            w.step(np.zeros(6))


def test_stalled_loop_on_the_wall_clock_is_stopped_within_two_periods() -> None:
    with ur_sim(clock="wall") as w:
        for _ in range(3):
            w.step(np.full(6, 0.1))
        last = w.robot.last_input
        time.sleep(0.3)  # the process hangs (9 periods)
        w.robot.sync()
        t, why = w.robot.stops[-1]
        assert why == "watchdog" and t - last <= 2 * w.dt + 1e-6
        assert w.pacer.n_misses == 0  # the three periods before it were on time


def test_an_exception_mid_episode_stops_the_arm() -> None:
    def boom(world: object) -> None:
        raise RuntimeError("perception crashed")

    with ur_sim() as w:
        with pytest.raises(RuntimeError, match="perception crashed"):
            episode(w, Scripted(10, boom))
        assert stop_reasons(w)[-1] == "speedStop"
        assert w.robot.n_speedj >= 8  # it was moving
        w.clock.advance(0.5)
        w.robot.sync()
        assert not np.any(w.robot.v)  # and came to rest


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_episode_stops_the_arm(sig: int) -> None:
    def kill(world: object) -> None:
        os.kill(os.getpid(), sig)

    expected = KeyboardInterrupt if sig == signal.SIGINT else SystemExit
    before = signal.getsignal(signal.SIGTERM)
    # Python's own SIGINT handler, as in the shapeservo process (a test worker may ignore it)
    sigint = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with ur_sim() as w:
            with pytest.raises(expected) as info:
                episode(w, Scripted(10, kill))
            assert stop_reasons(w)[-1] == "speedStop"
    finally:
        signal.signal(signal.SIGINT, sigint)
    if sig == signal.SIGTERM:
        assert info.value.code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is put back


def test_perception_failing_past_watchdog_s_ends_the_episode_and_stops_the_arm() -> None:
    class Blind(Scripted):
        def __call__(self, frame: object, world: object) -> Measurement:
            self.k += 1
            if self.k >= 5:
                return Measurement(None, status="no_object")
            return self.inner(frame, world)

    with ur_sim() as w:
        ep = episode(w, Blind(0, None), duration=3.0, watchdog_s=0.3)
        assert ep.summary["stopped_by"] == "watchdog"
        assert stop_reasons(w)[-1] == "speedStop"
        assert ep.summary["t_end"] < 1.0 if "t_end" in ep.summary else len(ep.log) < 30


def test_a_deadline_overrun_past_the_limit_ends_the_episode_and_stops_the_arm() -> None:
    def stall(world: object) -> None:
        world.clock.advance(1.2 * world.dt)  # 0.2 periods late: within max_late_periods

    def long_stall(world: object) -> None:
        world.clock.advance(1.8 * world.dt)  # 0.8 periods late, before the watchdog's 2

    with ur_sim(max_late_periods=0.5) as w:
        ep = episode(w, Scripted(5, stall), duration=0.5)
        assert ep.summary["stopped_by"] != "deadline"
        assert ep.summary["deadline_misses"] == 1
        assert ep.log["late_ms"].max() == pytest.approx(0.2e3 * w.dt, rel=1e-6)
    with ur_sim(max_late_periods=0.5) as w:
        ep = episode(w, Scripted(5, long_stall), duration=1.0)
        assert ep.summary["stopped_by"] == "deadline"
        assert len(ep.log) == 5
        assert "watchdog" not in stop_reasons(w)  # the loop stopped it, not the controller
        assert stop_reasons(w)[-1] == "speedStop"


def test_the_robot_leaving_normal_mode_stops_the_arm_with_one_line() -> None:
    def protective_stop(world: object) -> None:
        world.robot.safety_mode = 3  # e.g. a collision detected by the controller

    with ur_sim() as w:
        with pytest.raises(RobotFault) as info:
            episode(w, Scripted(6, protective_stop))
        assert "protective stop" in str(info.value) and "\n" not in str(info.value)
        assert stop_reasons(w)[-1] == "speedStop"


def test_a_frozen_connection_is_a_read_timeout() -> None:
    with ur_sim(read_timeout_s=0.2) as w:
        w.step(np.zeros(6))
        w.robot.freeze()
        with pytest.raises(RobotConnectionError, match="no data from the controller"):
            for _ in range(20):
                w.step(np.zeros(6))
        assert stop_reasons(w)[-1] == "speedStop"


def test_a_refused_connection_is_one_clean_line(tmp_path) -> None:
    cfg = tmp_path / "lab.toml"
    cfg.write_text(
        "[world]\n"
        'factory = "ur"\n'
        'host = "127.0.0.1"\n'
        "connect_timeout_s = 1.0\n"
        "q_home = [0, -1.6, 1.6, 0, 1.57, 0]\n"
        "q_min = [-0.5, -2.0, 1.2, -0.5, 1.0, -0.5]\n"
        "q_max = [0.5, -1.2, 2.0, 0.5, 2.1, 0.5]\n"
        "tool_box_min = [0.2, -0.4, 0.1]\n"
        "tool_box_max = [0.7, 0.4, 0.6]\n"
        "[world.camera]\n"
        'source = "0"\n'
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-m", "shapeservo.cli", "run", "--config", str(cfg), "--out",
         str(tmp_path / "out"), "--no-progress"],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("shapeservo: error:"), out.stderr
    assert "127.0.0.1" in lines[0] and "Traceback" not in out.stderr
    assert time.monotonic() - t0 < 60


def test_a_silent_host_is_one_line_within_the_connect_timeout() -> None:
    pytest.importorskip("rtde_receive", reason="ur-rtde is not installed")
    from shapeservo.ur.rtde import connect

    t0 = time.monotonic()
    with pytest.raises(RobotConnectionError) as info:
        connect("10.255.255.1", timeout_s=0.3)  # a non-routable address: nobody answers
    assert time.monotonic() - t0 < 3.0
    assert "10.255.255.1" in str(info.value) and "\n" not in str(info.value)
