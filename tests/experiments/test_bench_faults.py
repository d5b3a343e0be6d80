"""Benchmark faults: workers die with their parent, one bench per folder, Ray optional, bounds."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from shapeservo.bench import executors as bench_exec
from shapeservo.bench.config import MAX_SEEDS, BenchConfig, parse_seeds
from shapeservo.cli import main
from shapeservo.errors import ConfigError

SRC = str(Path(bench_exec.__file__).parents[2])


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for its reaper counts as dead)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == pid:
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_pool_workers_and_resource_tracker_end_with_a_killed_parent(tmp_path: Path) -> None:
    (tmp_path / "slowmod.py").write_text(
        textwrap.dedent(
            """
            import os, time
            from pathlib import Path

            def slow(spec):
                Path(spec["dir"], f"worker-{os.getpid()}").write_text("")
                time.sleep(120)
                return {}

            def crash(spec, msg):
                return {}
            """
        )
    )
    parent = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        from slowmod import slow, crash
        from shapeservo.bench.executors import run_local
        specs = [{{"dir": {str(tmp_path)!r}}} for _ in range(2)]
        for _ in run_local(specs, slow, crash, workers=2):
            pass
        """
    )
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen([sys.executable, "-c", parent], env=env)
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("worker-*"))) < 2:
            assert time.monotonic() < deadline, "workers did not start"
            assert proc.poll() is None, "the parent ended early"
            time.sleep(0.1)
        workers = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
        children = _children(proc.pid)
        assert set(workers) <= set(children)  # + the resource tracker
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 15
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [c for c in children if _alive(c)]
    for c in left:
        os.kill(c, signal.SIGKILL)
    assert not left, f"processes outlived their killed parent: {left}"


def test_parent_watch_ends_a_worker_whose_parent_is_gone() -> None:
    code = (
        "import time\n"
        "from shapeservo.bench.executors import _die_with_parent\n"
        "_die_with_parent(1, poll_s=0.05)\n"  # pid 1 is never our parent: exit at once
        "time.sleep(30)\n"
    )
    env = {**os.environ, "PYTHONPATH": SRC}
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", code], env=env, timeout=60)
    assert r.returncode == 1 and time.monotonic() - t0 < 30


def test_second_bench_on_a_folder_is_refused_at_once(tmp_path: Path, capsys) -> None:
    code = (
        "import sys, time; from shapeservo.io import folder_lock\n"
        "with folder_lock(sys.argv[1], 'shapeservo bench'):\n"
        "    print('locked', flush=True); time.sleep(60)\n"
    )
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        args = ["bench", "--out", str(tmp_path), "--targets", "1", "--controllers", "smc"]
        assert main([*args, "--perfect-perception", "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"in use by shapeservo bench, pid {proc.pid} on host" in err
        assert not (tmp_path / "episodes.jsonl").exists() and not (tmp_path / "bench.json").exists()
    finally:
        proc.kill()
        proc.wait()


# ------------------------------------------------------------------------------------ Ray
def test_ray_missing_is_a_clear_error(monkeypatch, tmp_path: Path, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ConfigError, match=r'pip install "shapeservo\[ray\]"'):
        bench_exec.check_ray()
    args = ["bench", "--executor", "ray", "--out", str(tmp_path / "b"), "--targets", "1"]
    assert main(args) == 2
    assert "--executor ray needs Ray, which is not installed" in capsys.readouterr().err


def test_ray_address_is_checked_with_a_timeout(monkeypatch) -> None:
    pytest.importorskip("ray")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    with socket.socket() as s:  # a port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    for addr in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        with pytest.raises(ConfigError, match=f"cannot reach the Ray cluster at '{addr}'"):
            bench_exec.check_ray(addr, timeout_s=2.0)
    for bad in ("nohost", "http://x:1", "x:99999", "x:"):
        with pytest.raises(ConfigError, match="expected host:port"):
            bench_exec.check_ray(bad)
    bench_exec.check_ray(None)  # a local instance: nothing to probe


# --------------------------------------------------------------------------------- bounds
def test_seed_ranges_are_bounded_before_they_are_expanded() -> None:
    with pytest.raises(ConfigError, match=f"at most {MAX_SEEDS}"):
        parse_seeds("0-100000000")  # would be 4 GB as a list
    with pytest.raises(ConfigError, match=f"at most {MAX_SEEDS}"):
        parse_seeds(f"0-{MAX_SEEDS - 1},{MAX_SEEDS}")
    assert len(parse_seeds(f"0-{MAX_SEEDS - 1}")) == MAX_SEEDS
    with pytest.raises(ConfigError, match=r"seed\(s\) \[3\] named twice"):
        parse_seeds("1-5,3")


def test_benchmark_size_is_bounded() -> None:
    with pytest.raises(ConfigError, match=r"n_targets must be an integer in \[1, 10000\]"):
        BenchConfig(n_targets=100_000_000)
    with pytest.raises(ConfigError, match="episodes; at most 200000"):
        BenchConfig(n_targets=10_000, seeds="0-99", controllers="smc")


def test_cli_seed_bound_is_one_line(tmp_path: Path, capsys) -> None:
    assert main(["bench", "--out", str(tmp_path / "b"), "--seeds", "0-100000000"]) == 2
    err = capsys.readouterr().err
    assert "too many seeds" in err and "Traceback" not in err
    assert not (tmp_path / "b").exists()


def test_ray_init_that_hangs_is_given_up_after_a_timeout() -> None:
    import threading

    release = threading.Event()

    class HangingRay:
        @staticmethod
        def init(**kw: object) -> None:
            release.wait(30)  # like ray.init against something that is not a Ray head

    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"within 0.5 s .*check --address"):
        bench_exec._ray_connect(HangingRay, "10.0.0.1:6379", timeout_s=0.5)
    assert time.monotonic() - t0 < 10
    release.set()

    class FailingRay:
        @staticmethod
        def init(**kw: object) -> None:
            raise ConnectionError("no GCS")

    with pytest.raises(ConfigError, match="no GCS"):
        bench_exec._ray_connect(FailingRay, "10.0.0.1:6379", timeout_s=5)
