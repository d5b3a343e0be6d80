"""Checked output paths, the folder lock, atomic writes and tables."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shapeservo import io
from shapeservo.errors import ConfigError, ShapeServoError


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


# ------------------------------------------------------------------ checked output paths
def test_prepare_out_dir_makes_and_checks(tmp_path: Path) -> None:
    p = io.prepare_out_dir(tmp_path / "a" / "b")
    assert p.is_dir() and list(p.iterdir()) == []  # the write probe is gone
    f = tmp_path / "f"
    f.write_text("")
    for bad, msg in [("", "is empty"), (f, "not a folder"), (f / "x", "cannot create")]:
        with pytest.raises(ConfigError, match=msg):
            io.prepare_out_dir(bad, "--out")
    with pytest.raises(ConfigError, match="not writable"):
        io.prepare_out_dir("/proc")


def test_check_out_file(tmp_path: Path) -> None:
    assert io.check_out_file(tmp_path / "new" / "x.json") == tmp_path / "new" / "x.json"
    assert (tmp_path / "new").is_dir() and not (tmp_path / "new" / "x.json").exists()
    for bad, msg in [("", "is empty"), (tmp_path, "is a folder"), ("/proc/a/b.json", "create")]:
        with pytest.raises(ConfigError, match=msg):
            io.check_out_file(bad)


# ------------------------------------------------------------------------ folder lock
def test_folder_lock_refuses_a_second_holder(tmp_path: Path) -> None:
    with io.folder_lock(tmp_path, "shapeservo bench"):
        with pytest.raises(
            ShapeServoError, match=rf"in use by shapeservo bench, pid {os.getpid()} on host"
        ):
            with io.folder_lock(tmp_path, "x"):
                pass
    with io.folder_lock(tmp_path, "again"):  # released at the end of the block
        pass


def test_folder_lock_names_another_process_and_dies_with_it(tmp_path: Path) -> None:
    code = (
        "import sys, time; from shapeservo.io import folder_lock\n"
        "with folder_lock(sys.argv[1], 'shapeservo bench'):\n"
        "    print('locked', flush=True); time.sleep(60)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(io.__file__).parents[1])}
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        with pytest.raises(ShapeServoError) as exc:
            with io.folder_lock(tmp_path, "shapeservo bench"):
                pass
        msg = str(exc.value)
        assert f"pid {proc.pid} on host {socket.gethostname()}" in msg and "--out" in msg
    finally:
        proc.kill()  # SIGKILL: the kernel drops its lock
        proc.wait()
    with io.folder_lock(tmp_path, "after"):
        pass
