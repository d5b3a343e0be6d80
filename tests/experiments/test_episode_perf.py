"""``shapeservo perf episode``: the stages add up to the episode's wall time."""

from __future__ import annotations

import json
from dataclasses import replace

from shapeservo.experiments.config import RunConfig
from shapeservo.perf.episode import time_episode


def _short() -> RunConfig:
    cfg = RunConfig()
    return replace(cfg, loop=replace(cfg.loop, duration=0.5, frame_every=3))


def test_stages_add_up_to_the_wall_time(tmp_path) -> None:
    rec = time_episode(_short(), report_dir=tmp_path / "report")
    st = rec["stages_s"]
    assert set(st) >= {
        "setup",
        "exploration",
        "render",
        "perceive",
        "estimate",
        "control",
        "physics",
        "logging",
        "other",
        "report",
    }
    assert all(v >= 0.0 for k, v in st.items() if k != "other")
    body = sum(v for k, v in st.items() if k != "report")
    assert abs(body - rec["wall_s"]) < 1e-6 * max(1.0, rec["wall_s"])
    assert st["render"] > 0 and st["perceive"] > 0 and st["estimate"] > 0
    assert (tmp_path / "report" / "summary.json").is_file()
    assert rec["steps"] == 15 and rec["sim_s"] > 0.5


def test_perf_episode_writes_the_numbers(tmp_path, monkeypatch) -> None:
    import shapeservo.perf.episode as mod
    from shapeservo.experiments import config as config_mod

    short = _short()
    monkeypatch.setattr(config_mod, "RunConfig", lambda: short)
    lines: list[str] = []
    res = mod.perf_episode(seeds=(0,), json_path=tmp_path / "p.json", say=lines.append)
    data = json.loads((tmp_path / "p.json").read_text())
    for key in ("median_s", "p90_s", "realtime_factor"):
        assert data[key] == res[key] and data[key] > 0
    assert any("exploration" in ln for ln in lines)
