"""The command line: figure, perf control, error reporting, first contact."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from shapeservo.cli import main
from shapeservo.perf.control import perf_control


def test_figure_saturation(tmp_path: Path) -> None:
    out = tmp_path / "fig1.png"
    assert main(["figure", "saturation", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_perf_control_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "perf.json"
    res = perf_control(json_path=path, n_steps=1500)
    data = json.loads(path.read_text())
    assert data["median_us"] == res["median_us"] > 0
    assert data["p99_us"] >= data["median_us"]
    assert "median_us" in capsys.readouterr().out


def test_bad_config_is_a_clean_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "bad.toml"
    p.write_text('controller = "pid"')
    assert main(["run", "--config", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "unknown controller 'pid'" in capsys.readouterr().err


def test_unknown_subcommand_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["fly"])
    assert exc.value.code == 2
    assert "invalid choice: 'fly'" in _one_error_line(capsys)


# ---------------------------------------------------------------- first contact (issue 15)
def _no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make any episode, benchmark or measurement fail loudly: errors must come first."""
    import shapeservo.bench.driver as bench
    import shapeservo.episode.run as run_mod
    import shapeservo.perf.control as perf

    def boom(*a: object, **k: object) -> None:
        raise AssertionError("work started before the inputs were checked")

    monkeypatch.setattr(run_mod, "run_configured", boom)
    monkeypatch.setattr(run_mod, "compile_phase", boom)
    monkeypatch.setattr(bench, "_run_bench", boom)
    monkeypatch.setattr(perf, "perf_control", boom)


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("shapeservo: error: "), err
    return lines[0]


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    import shapeservo

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"shapeservo {shapeservo.__version__}"


def _bad_outs(tmp_path: Path) -> list[tuple[str, str]]:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    return [
        ("", "--out is empty"),
        ("   ", "--out is empty"),
        (str(a_file), "exists and is not a folder"),
        (str(a_file / "sub"), "cannot create the folder"),
        ("/proc/shapeservo-test", "cannot create the folder"),
        ("/proc", "is not writable"),
    ]


@pytest.mark.parametrize("command", ["run", "bench"])
def test_bad_out_is_one_line_before_any_work(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    _no_work(monkeypatch)
    extra = ["--targets", "1", "--controllers", "smc"] if command == "bench" else []
    for out, message in _bad_outs(tmp_path):
        assert main([command, "--out", out, *extra]) == 2, out
        assert message in _one_error_line(capsys), out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing written


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_out_is_refused(tmp_path: Path, monkeypatch, capsys) -> None:
    _no_work(monkeypatch)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["run", "--out", str(ro)]) == 2
        assert "is not writable" in _one_error_line(capsys)
    finally:
        ro.chmod(0o700)


def test_perf_and_figure_outputs_checked_first(tmp_path: Path, monkeypatch, capsys) -> None:
    _no_work(monkeypatch)
    for args, message in [
        (["perf", "control", "--json", ""], "--json is empty"),
        (["perf", "control", "--json", str(tmp_path)], "is a folder"),
        (["perf", "control", "--json", "/proc/x/perf.json"], "cannot create the folder"),
        (["figure", "saturation", "--out", str(tmp_path / "fig.jpeg")], ".png, .pdf, .svg"),
        (["figure", "saturation", "--out", "/proc/fig.png"], "is not writable"),
    ]:
        assert main(args) == 2, args
        assert message in _one_error_line(capsys), args


@pytest.mark.parametrize(
    ("name", "data", "message"),
    [
        ("bin.toml", b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "not a text file"),
        ("nul.toml", b"seed = 0\x00\n", "not a text file"),
        ("broken.yaml", b"seed: [0, 1\nloop: {", "invalid YAML"),
        ("broken.json", b'{"seed": 0,', "invalid JSON"),
        ("list.json", b"[1, 2]", "must be a table"),
        ("dup.toml", b"seed = 1\nseed = 2\n", "invalid TOML"),
    ],
)
def test_bad_config_files_are_one_line(
    name: str, data: bytes, message: str, tmp_path: Path, monkeypatch, capsys
) -> None:
    _no_work(monkeypatch)
    p = tmp_path / name
    p.write_bytes(data)
    for command in (["run", "--out", str(tmp_path / "o")], ["bench", "--out", str(tmp_path / "b")]):
        assert main([*command, "--config", str(p)]) == 2
        assert message in _one_error_line(capsys)
    d = tmp_path / "folder.toml"
    d.mkdir()
    assert main(["run", "--config", str(d), "--out", str(tmp_path / "o")]) == 2
    assert "is not a file" in _one_error_line(capsys)


def test_os_error_during_work_is_one_line(tmp_path: Path, monkeypatch, capsys) -> None:
    import shapeservo.report.figures as figures

    def denied(out: Path) -> Path:
        raise PermissionError(13, "Permission denied", "/data/fig1.png")

    monkeypatch.setattr(figures, "saturation_figure", denied)
    assert main(["figure", "saturation", "--out", str(tmp_path / "f.png")]) == 2
    assert _one_error_line(capsys) == "shapeservo: error: /data/fig1.png: Permission denied"


def test_config_subcommand_prints_template_and_reference(tmp_path: Path, capsys) -> None:
    from shapeservo.experiments.config import RunConfig, load_config

    assert main(["config", "template"]) == 0
    p = tmp_path / "run.toml"
    p.write_text(capsys.readouterr().out)
    assert load_config(p).to_dict() == RunConfig().to_dict()
    assert main(["config", "reference", "--out", str(tmp_path / "ref.md")]) == 0
    assert (tmp_path / "ref.md").read_text().startswith("# Run configuration reference")


def test_px_mm_figure_draws_episodes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import pandas as pd

    from shapeservo.report.figures import px_mm_figure

    t = [0.0, 0.1, 0.2]
    logs = {
        "one camera": pd.DataFrame(
            {"t": t, "rms_px_true": [40, 5, 1], "rms_mm_true": [60, 30, 29]}
        ),
        "depth": pd.DataFrame({"t": t, "rms_px_true": [40, 8, 2], "rms_mm_true": [60, 9, 2]}),
    }
    out = px_mm_figure(logs, tmp_path / "f.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_perf_scenes_takes_its_count_and_seed(tmp_path: Path, capsys) -> None:
    out = tmp_path / "scenes.json"
    argv = ["perf", "perception", "--scenes", "--per-kind", "1", "--scene-seed", "5"]
    assert main([*argv, "--json", str(out)]) == 0
    settings = json.loads(out.read_text())["settings"]
    assert settings["per_kind"] == 1 and settings["seed"] == 5
    for alone in (
        ["perf", "perception", "--per-kind", "2"],
        ["perf", "control", "--scene-seed", "1"],
    ):
        assert main(alone) == 2
        assert "go with perf perception --scenes" in capsys.readouterr().err
