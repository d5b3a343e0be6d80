"""Atomic writes and tables."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from shapeservo import io


def test_atomic_write_replaces_whole_file_with_normal_mode(tmp_path: Path) -> None:
    p = tmp_path / "sub" / "x.json"
    io.write_json(p, {"a": np.float64(1.5), "b": np.arange(3)})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [0, 1, 2]}
    assert p.stat().st_mode & 0o777 == 0o666 & ~io._UMASK
    io.atomic_write_text(p, "new")
    assert p.read_text() == "new"
    assert [f.name for f in p.parent.iterdir()] == ["x.json"]  # no temp file left


def test_failed_write_leaves_old_file(tmp_path: Path) -> None:
    p = tmp_path / "x.json"
    io.atomic_write_text(p, "old")
    with pytest.raises(TypeError):
        io.write_json(p, {"bad": object()})
    assert p.read_text() == "old"
    assert os.listdir(tmp_path) == ["x.json"]


def test_format_table() -> None:
    out = io.format_table([{"name": "smc", "us": 24.7512}, {"name": "classic", "us": 3.0}])
    lines = out.splitlines()
    assert lines[0].startswith("| name") and "24.75" in out and len(lines) == 4
    assert io.format_table([]) == "(no rows)"
