"""A world that raises mid-episode ends ``shapeservo run`` safely and says so in one line; a
user segmenter that raises on every frame is named, once, in the summary."""

from __future__ import annotations

import functools
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from shapeservo.cli import main
from shapeservo.errors import ConfigError, EpisodeError, ShapeServoError
from shapeservo.experiments.config import RunConfig

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: The world raises at this loop time (s): after the exploration, during the servoing.
RAISE_AT_S = 3.0


@pytest.fixture(autouse=True)
def _planar(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLES))  # examples/planar_world.py


def _planar_world() -> Any:
    from planar_world import PlanarWorld

    return PlanarWorld


#: Every world the factories below made, for the checks.
MADE: list[Any] = []


@functools.cache
def _raising_class() -> type:
    """A planar world whose step raises once, at ``RAISE_AT_S`` of simulated time: the
    episode's world (the first one made), or with ``twins`` the others (the worlds the
    episode is set up in: the nominal scene's exploration, the target's measurement)."""

    class Raising(_planar_world()):  # type: ignore[misc]
        twins = False

        def reset(self, seed: int | None = None) -> None:
            super().reset(seed)
            self.commands: list[np.ndarray] = []
            self.raised = False

        def step(self, u: Any, dt: float | None = None) -> None:
            chosen = (self is MADE[0]) != self.twins
            if chosen and self.time >= RAISE_AT_S and not self.raised:
                self.raised = True
                raise RuntimeError("joint 2 encoder lost")
            self.commands.append(np.array(u, dtype=float))
            super().step(u, dt)

    return Raising


def raising_world(twins: bool = False, **table: Any) -> Any:
    """A world of :func:`_raising_class`, one class for all (as a factory's worlds are)."""
    world = _raising_class()(**table)
    world.twins = twins
    MADE.append(world)
    return world


def setup_world(**table: Any) -> Any:
    """:func:`raising_world` whose twins raise, while the episode is set up."""
    return raising_world(twins=True, **table)


def stopping_world(**table: Any) -> Any:
    """:func:`raising_world` with a ``stop()`` (a real arm's speed stop)."""
    world = raising_world(**table)
    world.stops = 0

    def stop() -> None:
        world.stops += 1

    world.stop = stop
    return world


@pytest.mark.parametrize("factory", ["raising_world", "stopping_world", "setup_world"])
def test_a_world_raising_mid_episode_ends_the_run_safely(
    factory: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    MADE.clear()
    spec = f"{__name__}:{factory}"
    out = tmp_path / "run"
    # hold_s = 0: the whole budget runs, so the world's time reaches RAISE_AT_S however
    # fast the controller converges
    cfg = tmp_path / "hold0.toml"
    cfg.write_text("[loop]\nhold_s = 0.0\n")
    argv = ["run", "--config", str(cfg), "--world", spec, "--out", str(out), "--no-progress"]
    argv.append("--perfect-perception")
    assert main(argv) == 1  # the work started and failed: not bad input (2)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("shapeservo: error: "), err
    assert f"world {spec!r} raised RuntimeError: joint 2 encoder lost " in lines[0]
    assert f"the results in {out} are incomplete" in lines[0]
    assert "Traceback" not in err
    world = next(w for w in MADE if getattr(w, "raised", False))  # the world that raised
    if factory == "stopping_world":
        assert "the arm was stopped (world.stop())" in lines[0] and world.stops >= 1
    else:  # no stop(): one period of zero velocity, the last command it got
        assert "zero velocity was commanded" in lines[0]
        assert not np.any(world.commands[-1])
    # the folder: the configuration, the steps that ran, why it is incomplete; no summary
    names = {p.name for p in out.iterdir()} - {".shapeservo.lock"}
    assert "joint 2 encoder lost" in (out / "INCOMPLETE.txt").read_text()
    if factory == "setup_world":
        assert "while the episode was set up" in lines[0] and world is not MADE[0]
        assert names == {"config.json", "INCOMPLETE.txt"}
        return
    assert names == {"config.json", "log.csv", "INCOMPLETE.txt"}
    n_rows = len((out / "log.csv").read_text().splitlines()) - 1
    assert n_rows > 0 and f"log.csv of {n_rows} steps" in lines[0]
    assert f"after {n_rows} steps" in lines[0]
    assert json.loads((out / "config.json").read_text())["world"]["factory"] == spec


def test_an_error_from_elsewhere_is_not_blamed_on_the_world() -> None:
    from shapeservo.episode.failures import KeptRows, world_errors

    world = _planar_world()()

    def elsewhere() -> None:
        raise ValueError("not the world")

    with pytest.raises(ValueError, match="not the world"):
        with world_errors("w", world, world, KeptRows(), 0.1):
            elsewhere()
    with pytest.raises(EpisodeError, match="world 'w' raised ") as exc:
        with world_errors("w", world, world, KeptRows(), 0.1):
            world.step(np.zeros(5))  # three joints: the world itself refuses
    assert "before the first step; zero velocity was commanded" in str(exc.value)
    assert isinstance(exc.value.__cause__, ValueError) and exc.value.log is not None

    class Refusing:  # bad input stays a ConfigError (one line, exit status 2)
        def step(self, u: Any, dt: float | None = None) -> None:
            raise ConfigError("u must be 6 numbers")

    refusing = Refusing()
    with pytest.raises(ConfigError, match="u must be"):
        with world_errors("w", refusing):
            refusing.step(0)


#: Calls of :func:`flaky_segmenter` so far, and after how many it starts to raise.
SEGMENTER = {"calls": 0, "works": 0}


def flaky_segmenter(rgb: np.ndarray) -> np.ndarray:
    """The default colour segmenter for ``SEGMENTER["works"]`` frames, then an exception."""
    from shapeservo.perception.config import PerceptionConfig

    SEGMENTER["calls"] += 1
    if SEGMENTER["calls"] > SEGMENTER["works"]:
        raise ValueError("the model's weights are not loaded")
    return PerceptionConfig().make_segmenter()(rgb)


def _segmented_run(works: int) -> RunConfig:
    SEGMENTER.update(calls=0, works=works)
    return RunConfig.from_dict(
        {
            "world": {"factory": "planar_world:make_world"},
            "perception": {"segmenter": f"{__name__}:flaky_segmenter"},
            "loop": {"frame_every": 0, "watchdog_s": 0.5},
        }
    )


def test_a_user_segmenter_raising_on_every_frame_is_said_once() -> None:
    from shapeservo.episode.assemble import run_configured
    from shapeservo.report.run_report import format_summary

    # working: nothing is said; it counts the frames segmented before the servoing starts
    ep, _ = run_configured(_segmented_run(works=sys.maxsize))
    assert "perception_error" not in ep.summary
    before = SEGMENTER["calls"] - len(ep.log)  # the target's and the exploration's frames
    assert before > 0
    why = f"segmenter '{__name__}:flaky_segmenter' raised ValueError: the model's weights"
    # works for the target, the exploration and 5 steps, then raises on every frame: the
    # arm is held until the watchdog, and the summary says why
    ep, _ = run_configured(_segmented_run(works=before + 5))
    s = ep.summary
    assert s["stopped_by"] == "watchdog" and len(ep.log) > 5
    assert s["perception_error"].startswith(why)
    assert s["perception_error_frames"] == SEGMENTER["calls"] - before - 5 > 0
    assert (ep.log["status"].iloc[5:] == "bad_input").all() and not ep.log["u_0"].iloc[6:].any()
    text = format_summary(s)
    assert text.count("the model's weights are not loaded") == 1
    assert f"perception error:     {why}" in text
    # raising from the first frame: the episode cannot start, and the error says why
    seen = r"perception (could not see the target|failed \d+ frames in a row): bad_input; "
    with pytest.raises(ShapeServoError, match=seen + re.escape(why)):
        run_configured(_segmented_run(works=0))
