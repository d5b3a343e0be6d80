"""The benchmark end to end on a tiny bench: local pool == Ray, kill + resume loses nothing.

Tiny: 2 targets x 2 controllers (smc, mpc) x 1 seed, 2 s episodes after a short
exploration, perfect perception, 2 workers.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from shapeservo.bench.driver import TIMING_FIELDS, BenchConfig, run_bench
from shapeservo.experiments.config import RunConfig

LOOP = {
    "loop_perfect_perception": True,
    "loop_duration": 2.0,
    "loop_explore_duration": 0.1,
    "loop_explore_settle": 0.0,
    "loop_frame_every": 0,
}
CONTROLLERS = ("smc", "mpc")
CLI_ARGS = ["--targets", "2", "--controllers", "smc,mpc", "--perfect-perception"]


def tiny_config() -> BenchConfig:
    return BenchConfig(
        n_targets=2,
        controllers=CONTROLLERS,
        seeds=(0,),
        run=RunConfig().with_overrides(**LOOP),
        timing_steps=200,
    )


def comparable(records: list[dict]) -> dict:
    return {
        (r["controller"], r["target_id"], r["seed"]): {
            k: v for k, v in r.items() if k not in TIMING_FIELDS
        }
        for r in records
    }


def lines(path: Path) -> list[str]:
    return [x for x in path.read_text().split("\n") if x]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> tuple[Path, list[dict]]:
    out = tmp_path_factory.mktemp("bench") / "local"
    res = run_bench(tiny_config(), out, executor="local", workers=2, verbose=False)
    return out, res.records


def test_local_run_writes_every_file(local_run) -> None:
    out, records = local_run
    for name in (
        "episodes.jsonl",
        "summary.csv",
        "summary.md",
        "summary.json",
        "targets.npz",
        "bench.json",
        "success_vs_time.png",
        "error_distributions.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert len(records) == 4 and len(lines(out / "episodes.jsonl")) == 4
    for r in records:
        assert r["error"] is None
        for k in (
            "success",
            "final_rms_px",
            "final_rms_mm",
            "time_to_converge_s",
            "limit_violations",
            "step_time_us_median",
        ):
            assert k in r
        assert r["limit_violations"] == 0 and r["max_limit_violation"] == 0.0
        assert np.isfinite(r["final_rms_px"]) and np.isfinite(r["final_rms_mm"])
        if r["controller"] == "mpc":  # fast enough to get somewhere in 2 s
            assert r["final_rms_px"] < 0.5 * r["initial_rms_px"]
        assert (out / r["log"]).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_episodes"] == 4 and summary["n_errors"] == 0
    assert summary["mpc_over_smc_step_time_source"] == "episodes"
    assert summary["mpc_over_smc_step_time"] > 1.0  # the QP costs more than the SMC law
    assert summary["mpc_over_smc_step_time_micro"] > 1.0
    assert [r["controller"] for r in summary["controllers"]] == list(CONTROLLERS)
    assert "| smc" in (out / "summary.md").read_text()


def test_same_spec_same_result_in_a_fresh_process(local_run) -> None:
    """One episode re-run in this process (not a pool worker) reproduces its record."""
    from shapeservo.bench.driver import make_specs, run_bench_episode
    from shapeservo.sim.targets import load_targets

    out, records = local_run
    specs = make_specs(tiny_config(), load_targets(out / "targets.npz"))
    again = run_bench_episode(specs[1])["record"]
    assert comparable([again]) == {
        k: v for k, v in comparable(records).items() if k == ("mpc", 0, 0)
    }


def test_local_and_ray_give_identical_episodes(local_run, tmp_path) -> None:
    ray = pytest.importorskip("ray", reason="ray is not installed")
    out_local, records = local_run
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f"a local Ray instance cannot start here: {exc}")
    try:
        out = tmp_path / "ray"
        out.mkdir()
        shutil.copy(out_local / "targets.npz", out / "targets.npz")
        res = run_bench(tiny_config(), out, executor="ray", verbose=False)
    finally:
        ray.shutdown()
    assert res.n_run == 4
    assert comparable(res.records) == comparable(records)
    a = json.loads((out_local / "summary.json").read_text())["controllers"]
    b = json.loads((out / "summary.json").read_text())["controllers"]
    for ra, rb in zip(a, b, strict=True):
        assert ra["success_rate"] == rb["success_rate"]
        assert ra["final_rms_px_mean"] == rb["final_rms_px_mean"]


def test_killed_run_resumes_without_losing_or_repeating(local_run, tmp_path) -> None:
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-c",
        "import sys; from shapeservo.cli import main; sys.exit(main(sys.argv[1:]))",
        "bench",
        *CLI_ARGS,
        "--duration",
        "2",
        "--workers",
        "1",
        "--timing-steps",
        "200",
        "--quiet",
        "--out",
        str(out),
    ]
    # the CLI has no flags for the short exploration: pass it through a config file
    cfg = tmp_path / "run.toml"
    cfg.write_text("[loop]\nexplore_duration = 0.1\nexplore_settle = 0.0\n")
    cmd += ["--config", str(cfg)]
    proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.PIPE)
    jsonl = out / "episodes.jsonl"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            if jsonl.exists() and len(lines(jsonl)) >= 1:
                break
            if proc.poll() is not None:
                pytest.fail(f"bench exited early: {proc.stderr.read().decode()[-2000:]}")
            time.sleep(0.05)
        else:
            pytest.fail("no episode finished within 120 s")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the bench and its pool worker
        proc.wait()
        proc.stderr.close()
    before = lines(jsonl)
    assert 1 <= len(before) < 4, "the kill should land mid-run"
    with open(jsonl, "ab") as fh:  # and a torn last write on top
        fh.write(b'{"controller": "mpc", "target_id": 1, "seed": 0, "succ')
    with pytest.warns(RuntimeWarning, match="partial"):
        res = run_bench(tiny_config(), out, executor="local", workers=2, verbose=False)
    after = lines(jsonl)
    assert res.n_skipped == len(before) and res.n_run == 4 - len(before)
    assert after[: len(before)] == before  # finished episodes untouched
    keys = [tuple(json.loads(x)[k] for k in ("controller", "target_id", "seed")) for x in after]
    assert len(keys) == len(set(keys)) == 4  # nothing lost, nothing twice
    assert comparable(res.records) == comparable(local_run[1])  # and the same results
    # nothing left to do: a third run repeats nothing
    res3 = run_bench(tiny_config(), out, executor="local", workers=2, verbose=False)
    assert res3.n_run == 0 and lines(jsonl) == after


def test_resume_refuses_different_settings(local_run, tmp_path) -> None:
    out = tmp_path / "other"
    shutil.copytree(local_run[0], out)
    cfg = BenchConfig(
        n_targets=2,
        controllers=CONTROLLERS,
        run=RunConfig().with_overrides(**{**LOOP, "loop_duration": 3.0}),
        timing_steps=0,
    )
    from shapeservo.errors import ConfigError

    with pytest.raises(ConfigError, match="different episode settings \\(loop\\)"):
        run_bench(cfg, out, verbose=False)


def test_seed_seeds_the_disturbance(local_run) -> None:
    """With a noisy camera the episode seed changes the episode; the same seed repeats it."""
    from shapeservo.bench.driver import make_specs, run_bench_episode
    from shapeservo.experiments.scenario import Scenario
    from shapeservo.sim.targets import load_targets

    out, _ = local_run
    run = RunConfig().with_overrides(
        **{**LOOP, "loop_duration": 1.0}, disturbance=Scenario(noise_px=2.0)
    )
    cfg = BenchConfig(n_targets=1, controllers=("classic",), seeds=(0, 7), run=run)
    specs = make_specs(cfg, load_targets(out / "targets.npz"))
    a, b = (run_bench_episode(s)["record"] for s in specs)
    assert a["error"] is None and b["error"] is None
    assert a["disturbance"]["noise_px"] == 2.0
    assert a["final_rms_px"] != b["final_rms_px"]
    assert run_bench_episode(specs[0])["record"]["final_rms_px"] == a["final_rms_px"]
