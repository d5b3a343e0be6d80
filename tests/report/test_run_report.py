"""The run report: overlays that explain themselves, a full-size animation, honest plots,
a folder owned by its run."""

from __future__ import annotations

import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from shapeservo.control import make_controller
from shapeservo.errors import ConfigError
from shapeservo.features import make_features
from shapeservo.loop import LoopConfig, Task, run_episode
from shapeservo.report import run_report
from shapeservo.report.run_report import (
    CURRENT_RGB,
    RUN_FILES,
    TARGET_RGB,
    draw_centrelines,
    write_run_report,
)
from shapeservo.testing import FakeWorld

Q_GOAL = np.array([0.5, -0.4, 0.3, -0.5, 0.4, 0.3])


class GreyWorld(FakeWorld):
    def render(self, camera: int | str = 0) -> np.ndarray:
        return np.full((480, 640, 3), 120, np.uint8)


@pytest.fixture(scope="module")
def episode():
    w = GreyWorld()
    lo, hi = w.velocity_limits()
    ctl = make_controller(
        "smc",
        n_features=6,
        n_joints=6,
        dt=1 / 30,
        u_min=tuple(lo),
        u_max=tuple(hi),
        controller_params={"eps1": 1.0, "eta1_max": 1.0},
        estimator_params={"lambda2": 9.0, "k2": 0.0, "deadzone": 0.003},
    )
    cfg = LoopConfig(duration=3.0, perfect_perception=True, frame_every=10, explore_settle=0.0)
    return run_episode(w, Task(w.shape(Q_GOAL), make_features("bezier3"), truth=w), ctl, None, cfg)


def _has(img: np.ndarray, rgb: tuple[int, int, int]) -> bool:
    return bool(np.any(np.all(img == np.array(rgb, np.uint8), axis=-1)))


def test_overlay_has_a_legend_and_the_error() -> None:
    img = np.full((480, 640, 3), 120, np.uint8)
    far = np.array([[500.0, 400.0], [600.0, 450.0]])  # both curves far from the legend
    out = draw_centrelines(img, far, far + 5.0, "t = 1.00 s", error_px=3.21)
    legend = out[:110, :320]
    assert _has(legend, TARGET_RGB) and _has(legend, CURRENT_RGB)  # the colour key
    assert (legend < 120).any() and (legend == 255).any()  # darkened box, white text
    assert out.shape == img.shape and (img == 120).all()  # the input is not modified


def test_report_files_full_size_animation_and_stale_files(episode, tmp_path: Path) -> None:
    (tmp_path / "animation.gif").write_bytes(b"old")
    (tmp_path / "notes.txt").write_text("mine")
    files = write_run_report(
        episode,
        tmp_path,
        {"controller_params": {"eta1_max": 1.0}, "estimator_params": {"eta2_max": 1.0}},
    )
    names = {p.name for p in files.values()}
    assert names <= set(RUN_FILES)
    anim = files["animation"]
    frames = iio.imread(anim, index=None)
    assert frames.shape[0] == len(episode.frames)
    assert frames.shape[1:3] == (480, 640)  # full size, not 320 x 240
    assert (tmp_path / "notes.txt").read_text() == "mine"  # never touches other files

    episode.frames.clear()  # a run without frames: the old animation must go
    files = write_run_report(episode, tmp_path)
    assert not (tmp_path / "animation.gif").exists() and not (tmp_path / "animation.mp4").exists()
    assert (tmp_path / "notes.txt").exists() and "config" not in files
    assert not (tmp_path / "config.json").exists()  # stale config of the first report removed


def test_gain_titles_say_when_a_gain_sits_at_its_cap() -> None:
    eta = np.r_[np.linspace(0.0, 1.0, 10), np.ones(90)]
    assert run_report._at_cap("eta1", eta, 1.0) == "eta1 at its cap 1 for 91 % of the run"
    assert run_report._at_cap("eta1", eta * 0.5, 1.0) == "eta1 below its cap 1 throughout"
    assert run_report._at_cap("eta1", eta, None) == "eta1"


def test_video_format_follows_the_installed_writers(monkeypatch) -> None:
    import importlib.util

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert run_report.video_format() == "gif"
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name: object() if name == "av" else None
    )
    assert run_report.video_format() == "mp4"


# ----------------------------------------------------------------- a run owns its folder
def test_claim_run_folder(tmp_path: Path) -> None:
    from shapeservo.episode.run import claim_run_folder

    out = tmp_path / "run"
    assert claim_run_folder(out) == out and out.is_dir()
    (out / "summary.json").write_text("{}")
    (out / "start.png").write_bytes(b"")
    with pytest.raises(ConfigError, match=r"holds a previous run \(2 files.*--overwrite"):
        claim_run_folder(out)
    assert claim_run_folder(out, overwrite=True) == out
    (out / "thesis.tex").write_text("")
    with pytest.raises(ConfigError, match=r"holds files that are not a run's \(thesis.tex\)"):
        claim_run_folder(out, overwrite=True)


def test_run_refuses_a_used_folder_before_any_work(tmp_path: Path, monkeypatch) -> None:
    import shapeservo.episode.run as run_mod
    from shapeservo.experiments.config import RunConfig

    def boom(*a: object, **k: object) -> None:
        raise AssertionError("work started")

    monkeypatch.setattr(run_mod, "run_configured", boom)
    (tmp_path / "end.png").write_bytes(b"")
    with pytest.raises(ConfigError, match="--overwrite"):
        run_mod.run(RunConfig(), tmp_path, progress=False, verbose=False)


def test_compile_phase_announces_the_first_run(monkeypatch) -> None:
    from shapeservo import _jit
    from shapeservo.episode.run import compile_phase
    from shapeservo.experiments.config import RunConfig

    cfg = RunConfig().with_overrides(loop_perfect_perception=True)
    said: list[str] = []
    monkeypatch.setattr(_jit, "uncached_modules", lambda: ["shapeservo._kernels"])
    compile_phase(cfg, said.append)
    assert "first run only" in said[0] and said[1].startswith("  compiled in")
    said.clear()
    monkeypatch.setattr(_jit, "uncached_modules", lambda: [])
    compile_phase(cfg, said.append)
    assert said == []  # cached: nothing to announce
    # after the phase, the controller's kernels are compiled in this process
    assert all(
        _jit.kernels(m) and any(d.signatures for d in _jit.kernels(m))
        for m in ("shapeservo._kernels", "shapeservo.control.smc", "shapeservo.estimation.paper")
    )


# ------------------------------------------------ a results folder is complete or says so
def test_summaries_are_written_last(episode, tmp_path: Path, monkeypatch) -> None:
    import shapeservo.io as io_mod

    order: list[str] = []
    real = io_mod.atomic_write_bytes

    def spy(path, data):  # type: ignore[no-untyped-def]
        order.append(Path(path).name)
        return real(path, data)

    monkeypatch.setattr(io_mod, "atomic_write_bytes", spy)
    monkeypatch.setattr(run_report, "atomic_write_bytes", spy)
    write_run_report(episode, tmp_path, {"controller_params": {}})
    assert order[0] == "INCOMPLETE.txt" and order[-2:] == ["summary.txt", "summary.json"]
    assert {"config.json", "log.csv", "gains_lyapunov.png"} <= set(order[1:-2])
    assert not (tmp_path / "INCOMPLETE.txt").exists()


@pytest.mark.parametrize("fails", ["log.csv", "joints.png", "summary.txt", "summary.json"])
def test_a_failed_write_names_the_file_and_marks_the_folder(
    fails: str, episode, tmp_path: Path, monkeypatch
) -> None:
    import errno

    import shapeservo.io as io_mod
    from shapeservo.episode.run import claim_run_folder
    from shapeservo.errors import ShapeServoError

    write_run_report(episode, tmp_path)  # a previous, complete run
    real = io_mod.atomic_write_bytes

    def full(path, data):  # type: ignore[no-untyped-def]
        if Path(path).name == fails:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(io_mod, "atomic_write_bytes", full)
    monkeypatch.setattr(run_report, "atomic_write_bytes", full)
    with pytest.raises(ShapeServoError, match=f"incomplete.*cannot write {fails}: No space"):
        write_run_report(episode, tmp_path)
    # nothing is mistaken for the previous run: no summary, a note saying why
    assert not (tmp_path / "summary.json").exists() and not (tmp_path / "summary.txt").exists()
    assert f"cannot write {fails}" in (tmp_path / "INCOMPLETE.txt").read_text()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    with pytest.raises(ConfigError, match="holds an incomplete run"):
        claim_run_folder(tmp_path)
    monkeypatch.undo()
    claim_run_folder(tmp_path, overwrite=True)  # --overwrite replaces it
    write_run_report(episode, tmp_path)
    assert (tmp_path / "summary.json").is_file() and not (tmp_path / "INCOMPLETE.txt").exists()


_FSIZE_SCRIPT = """
import resource, sys
import sys
from pathlib import Path
sys.path[:0] = [{tests!r}, {loop!r}]
from test_run_report import GreyWorld, Q_GOAL
from shapeservo.control import make_controller
from shapeservo.features import make_features
from shapeservo.loop import LoopConfig, Task, run_episode
from shapeservo.report.run_report import write_run_report
w = GreyWorld()
lo, hi = w.velocity_limits()
ctl = make_controller("classic", n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(lo),
                      u_max=tuple(hi))
cfg = LoopConfig(duration=1.0, perfect_perception=True, frame_every=5, explore_settle=0.0)
ep = run_episode(w, Task(w.shape(Q_GOAL), make_features("bezier3"), truth=w), ctl, None, cfg)
resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
write_run_report(ep, Path(sys.argv[1]), {{"seed": 0}})
"""


def test_a_file_size_limit_leaves_a_folder_that_says_it_is_incomplete(tmp_path: Path) -> None:
    import subprocess

    script = tmp_path / "limited.py"
    here = Path(__file__).parent
    script.write_text(_FSIZE_SCRIPT.format(tests=str(here), loop=str(here.parent / "loop")))
    out = tmp_path / "run"
    res = subprocess.run(
        [sys.executable, str(script), str(out)], capture_output=True, text=True, timeout=300
    )
    assert res.returncode != 0
    last = res.stderr.strip().splitlines()[-1]
    assert "ShapeServoError: the results in" in last and "File too large" in last, res.stderr
    assert not (out / "summary.json").exists()
    assert (out / "INCOMPLETE.txt").is_file() and (out / "config.json").is_file()
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
