"""The command line: figure, perf control, error reporting."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shapeservo.cli import main
from shapeservo.perf import perf_control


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


def test_unknown_subcommand_exits() -> None:
    with pytest.raises(SystemExit):
        main(["fly"])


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
