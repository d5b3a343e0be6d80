"""``shapeservo run --record`` on the simulated arm, replayed; ``track`` on the bag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shapeservo import ros2bag as rb
from shapeservo.cli import main
from shapeservo.episode.replay import replay


def test_a_recorded_run_replays_to_the_same_commands_and_tracks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "run.mcap"
    args = ["run", "--duration", "1", "--out", str(tmp_path / "run"), "--no-progress"]
    assert main([*args, "--record", str(bag)]) == 0
    out = capsys.readouterr().out
    assert f"recorded 30 steps into {bag} (complete" in out
    counts = rb.topic_counts(bag)
    for topic in (rb.IMAGE, rb.JOINTS, rb.CENTRELINE, rb.TARGET, rb.COMMANDED, rb.APPLIED):
        assert counts[topic][1] == 30, topic
    info = rb.episode_info(bag)
    assert info is not None and info["config"]["loop"]["duration"] == 1.0
    r = replay(bag)
    assert r.steps == 30 and np.abs(r.recorded_u).max() > 0.01
    assert r.max_abs_diff == 0.0  # the same frames, perception and controller: bit-identical
    np.testing.assert_array_equal(r.replayed_v, r.recorded_v)
    assert main(["replay", str(bag)]) == 0
    assert "largest difference 0 rad/s (the same commands)" in capsys.readouterr().out
    # the bag as track's source, recorded again
    again = tmp_path / "track.mcap"
    track = ["track", str(bag), "--out", str(tmp_path / "t"), "--no-progress", "--no-overlay"]
    config = str(Path(__file__).parents[2] / "examples" / "run.toml")
    assert main([*track, "--config", config, "--record", str(again)]) == 0
    out = capsys.readouterr().out
    assert "30 frames, 30 usable" in out and "recorded 30 frames" in out
    assert rb.bag_status(again)["complete"] and rb.topic_counts(again)[rb.IMAGE][1] == 30
    # a second recording to the same name is refused before any work
    other = ["run", "--out", str(tmp_path / "run2"), "--no-progress", "--record", str(bag)]
    assert main(other) == 2
    assert "--record" in capsys.readouterr().err and not (tmp_path / "run2" / "log.csv").exists()


def test_a_bag_that_is_not_a_recorded_run_is_not_replayed(tmp_path: Path) -> None:
    from shapeservo.errors import ConfigError

    path = tmp_path / "x.mcap"
    with rb.BagWriter(path) as bag:
        bag.write(rb.IMAGE, 1, rb.image_msg(np.zeros((4, 4, 3), np.uint8), 1))
    with pytest.raises(ConfigError, match="not a recorded episode"):
        replay(path)
