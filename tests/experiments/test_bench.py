"""The benchmark's parts without running episodes: store, metrics, intervals, configs, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from shapeservo.bench.driver import (
    BENCH_CONTROLLERS,
    BenchConfig,
    error_record,
    parse_controllers,
    parse_seeds,
    run_bench_episode,
)
from shapeservo.bench.metrics import (
    bootstrap_interval,
    episode_metrics,
    min_time_to,
    summarise,
    wilson_interval,
)
from shapeservo.bench.store import EpisodeStore
from shapeservo.cli import main
from shapeservo.errors import ConfigError
from shapeservo.experiments.config import DEFAULT_CONTROLLER_PARAMS, RunConfig
from shapeservo.experiments.scenario import Scenario

# ------------------------------------------------------------------------------- store


def rec(c: str, t: int, s: int = 0, **kw: object) -> dict:
    return {"controller": c, "target_id": t, "seed": s, "error": None, **kw}


def test_store_roundtrip_and_json_safety(tmp_path) -> None:
    st = EpisodeStore(tmp_path / "e.jsonl")
    assert st.load() == {}
    st.append(rec("smc", 0, x=np.float64(1.5), y=float("nan"), z=np.int64(3)))
    st.append(rec("mpc", 0, x=2.0))
    text = (tmp_path / "e.jsonl").read_text()
    assert text.count("\n") == 2 and "NaN" not in text
    got = st.load()
    assert list(got) == [("smc", 0, 0), ("mpc", 0, 0)]
    assert got[("smc", 0, 0)]["y"] is None and got[("smc", 0, 0)]["z"] == 3


def test_store_drops_a_partial_last_line_and_repairs_the_file(tmp_path) -> None:
    p = tmp_path / "e.jsonl"
    st = EpisodeStore(p)
    st.append(rec("smc", 0))
    st.append(rec("smc", 1))
    whole = p.read_bytes()
    with open(p, "ab") as fh:  # a torn write: half a record, no newline
        fh.write(b'{"controller": "smc", "target_id": 2, "se')
    with pytest.warns(RuntimeWarning, match="partial"):
        got = st.load()
    assert list(got) == [("smc", 0, 0), ("smc", 1, 0)]
    assert p.read_bytes() == whole  # repaired: the next append starts on a fresh line
    st.append(rec("smc", 2))
    assert len(st.load()) == 3


def test_store_last_record_of_a_key_wins_and_bad_lines_are_dropped(tmp_path) -> None:
    p = tmp_path / "e.jsonl"
    p.write_text(
        json.dumps(rec("smc", 0, error="boom"))
        + "\n[1, 2]\n"
        + json.dumps({"no": "key"})
        + "\n"
        + json.dumps(rec("smc", 0, ok=True))
        + "\n"
    )
    with pytest.warns(RuntimeWarning, match="2 partial or corrupt"):
        got = EpisodeStore(p).load()
    assert got == {("smc", 0, 0): rec("smc", 0, ok=True)}


def test_store_refuses_a_record_without_its_key(tmp_path) -> None:
    with pytest.raises(KeyError):
        EpisodeStore(tmp_path / "e.jsonl").append({"controller": "smc"})


# ----------------------------------------------------------------------------- metrics


def fake_log(err: list[float], v: np.ndarray, u: np.ndarray, viol: list[float] | None = None):
    n = len(err)
    lim_lo = np.array([-0.1, -0.2])
    lim_hi = np.array([0.2, 0.1])
    d: dict[str, object] = {
        "t": np.arange(n) / 10.0,
        "rms_px": err,
        "rms_px_true": err,
        "rms_mm_true": [e * 2 for e in err],
        "status": ["ok"] * n,
        "violation": viol or [0.0] * n,
        "ms_control": np.arange(1, n + 1) * 0.001,
    }
    for j in range(2):
        d[f"v_{j}"], d[f"u_{j}"] = v[:, j], u[:, j]
        d[f"u_min_{j}"], d[f"u_max_{j}"] = [lim_lo[j]] * n, [lim_hi[j]] * n
    return pd.DataFrame(d)


def test_episode_metrics_by_hand() -> None:
    err = [8.0, 4.0, 6.0, 3.0, 1.5, 2.5, 1.0, 0.5]  # start error 10
    v = np.array([[0.5, 0.0], [0.2, 0.0], [0.1, 0.0], [0.0, -0.3], [0, 0], [0, 0], [0, 0], [0, 0]])
    u = np.clip(v, [-0.1, -0.2], [0.2, 0.1])
    m = episode_metrics(fake_log(err, v, u), 10.0, 0.1, converge_px=2.0)
    assert m["success"] is True
    assert m["initial_rms_px"] == 10.0 and m["final_rms_px"] == 0.5
    # E = [10, 8, 4, 6, 3, 1.5, 2.5, 1, 0.5]: last above 2 px is index 6 (2.5) -> t = 0.7 s
    assert m["time_to_converge_s"] == pytest.approx(0.7)
    assert m["overshoot_px"] == pytest.approx(2.0)  # 4 -> 6
    assert m["overshoot_pct"] == pytest.approx(20.0)
    # steps 0, 1 (v >= 0.999 * 0.2) and 3 (v = -0.3 < -0.2) are saturated
    assert m["saturated_fraction"] == pytest.approx(3 / 8)
    tv = np.abs(np.diff(u, axis=0)).sum()
    assert m["chattering"] == pytest.approx(tv / 0.8)
    assert m["limit_violations"] == 0 and m["max_limit_violation"] == 0.0
    assert m["final_rms_mm"] == pytest.approx(1.0)
    assert m["step_time_us_median"] == pytest.approx(4.5)


def test_t_min_is_the_slowest_joint_under_asymmetric_limits_and_recovery_counts_from_the_event():
    err = [8.0, 4.0, 6.0, 3.0, 1.5, 2.5, 1.0, 0.5]
    v = np.zeros((8, 2))
    log = fake_log(err, v, v)
    log["q_0"], log["q_1"] = 0.0, 0.0
    # joint 0 goes down 0.05 rad at 0.1 rad/s (0.5 s), joint 1 up 0.02 at 0.1 rad/s (0.2 s)
    m = episode_metrics(log, 10.0, 0.1, 2.0, target_q=[-0.05, 0.02])
    assert m["t_min_s"] == pytest.approx(0.5)
    assert m["t_conv_over_t_min"] == pytest.approx(0.7 / 0.5)
    m = episode_metrics(log, 10.0, 0.1, 2.0, target_q=[-0.05, 0.02], event_t=0.3)
    assert m["event_t_s"] == 0.3 and m["recovery_s"] == pytest.approx(0.4)
    assert m["t_conv_over_t_min"] is None  # the time to converge includes the recovery
    assert min_time_to([0.0, 0.0], [0.05, -0.02], [-0.1, -0.2], [0.2, 0.1]) == pytest.approx(0.25)
    plain = episode_metrics(log, 10.0, 0.1, 2.0)
    assert plain["t_min_s"] is None and plain["recovery_s"] is None


def test_summary_counts_lyapunov_stalls_and_guards() -> None:
    def r(ok: bool, holds: bool | None, stalls: int = 0, guards: int = 0) -> dict:
        return {
            "controller": "smc",
            "error": None,
            "success": ok,
            "lyapunov_bound_holds": holds,
            "stall_events": stalls,
            "cond_guard_events": guards,
            "t_conv_over_t_min": 1.5,
        }

    recs = [r(True, True), r(True, False, 2), r(True, True, 0, 3), r(False, False), r(False, None)]
    row = summarise(recs, ["smc"])[0]
    assert row["lyapunov_holds_rate"] == pytest.approx(2 / 3)
    assert row["lyapunov_fails_rate"] == 1.0
    assert row["stall_events_total"] == 2 and row["cond_guard_episodes"] == 1
    assert row["t_conv_over_t_min_median"] == 1.5
    assert summarise([r(True, None)], ["smc"])[0]["lyapunov_holds_rate"] is None
    assert row["t_over_mpc_paired_median"] is None  # no mpc in the run


def test_times_are_paired_by_target_against_mpc() -> None:
    def r(c: str, tid: int, t: float | None) -> dict:
        return {
            "controller": c,
            "target_id": tid,
            "seed": 0,
            "error": None,
            "success": t is not None,
            "time_to_converge_s": t,
        }

    recs = [r("mpc", 0, 2.0), r("mpc", 1, 4.0), r("mpc", 2, None)]
    recs += [r("smc", 0, 3.0), r("smc", 1, 4.0), r("smc", 2, 9.0)]
    rows = {x["controller"]: x for x in summarise(recs, ["smc", "mpc"])}
    assert rows["smc"]["t_over_mpc_paired_median"] == pytest.approx(1.25)  # 1.5 and 1.0
    assert rows["smc"]["n_paired"] == 2 and rows["mpc"]["t_over_mpc_paired_median"] == 1.0


def test_episode_metrics_failure_and_violations() -> None:
    err = [5.0, 1.0, 3.0]
    v = np.zeros((3, 2))
    u = np.array([[0.0, 0.0], [0.25, 0.0], [0.0, 0.0]])  # u above u_max = 0.2 at step 1
    m = episode_metrics(fake_log(err, v, u, viol=[0.0, 0.0, 0.01]), 6.0, 0.1, 2.0)
    assert m["success"] is False and m["time_to_converge_s"] is None
    assert m["limit_violations"] == 2
    assert m["max_limit_violation"] == pytest.approx(0.05)
    assert m["overshoot_px"] == pytest.approx(2.0)


def test_wilson_interval_reference_values() -> None:
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27753, abs=1e-5)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_bootstrap_interval_respects_the_range() -> None:
    # a skewed, small sample of errors: a t interval would dip below 0
    x = [0.1, 0.2, 0.15, 0.3, 9.0, None, float("nan")]
    a = np.array([0.1, 0.2, 0.15, 0.3, 9.0])
    t_lo, _ = stats.t.interval(0.95, a.size - 1, loc=a.mean(), scale=stats.sem(a))
    assert t_lo < 0.0
    lo, hi = bootstrap_interval(x)
    assert a.min() <= lo < a.mean() < hi <= a.max()
    assert bootstrap_interval(x) == (lo, hi)  # deterministic
    assert all(math.isnan(v) for v in bootstrap_interval([1.0]))
    # on a large sample it agrees with the normal approximation
    big = np.random.default_rng(1).normal(10.0, 1.0, 400)
    lo, hi = bootstrap_interval(big)
    half = 1.96 * big.std(ddof=1) / np.sqrt(big.size)
    assert (lo, hi) == pytest.approx((big.mean() - half, big.mean() + half), abs=0.03)


def test_summary_counts_errors_as_failures() -> None:
    spec = {"controller": "mpc", "target_id": 3, "seed": 0}
    records = [
        {**rec("mpc", 0), "success": True, "final_rms_px": 1.0, "limit_violations": 0},
        {**rec("mpc", 1), "success": False, "final_rms_px": 5.0, "limit_violations": 0},
        error_record(spec, "ShapeServoError: boom")["record"],
    ]
    (row,) = summarise(records, ["mpc"])
    assert row["n"] == 3 and row["n_error"] == 1
    assert row["success_rate"] == pytest.approx(1 / 3)
    assert row["final_rms_px_mean"] == pytest.approx(3.0)


# ------------------------------------------------------------------------------ config


def test_parse_controllers_and_seeds() -> None:
    assert parse_controllers("smc, mpc") == ("smc", "mpc")
    assert parse_controllers(list(BENCH_CONTROLLERS)) == BENCH_CONTROLLERS
    with pytest.raises(ConfigError, match="'pid'"):
        parse_controllers("smc,pid")
    with pytest.raises(ConfigError, match="twice"):
        parse_controllers("smc,smc")
    with pytest.raises(ConfigError, match="no controller"):
        parse_controllers(" , ")
    assert parse_seeds("0,2,5-7") == (0, 2, 5, 6, 7)
    assert parse_seeds(3) == (3,)
    for bad, match in [("x", "'x'"), ("3-1", "empty"), ("1,1", "twice"), ("-2", "bad seed")]:
        with pytest.raises(ConfigError, match=match):
            parse_seeds(bad)


def test_bench_config_validation() -> None:
    with pytest.raises(ConfigError, match="n_targets"):
        BenchConfig(n_targets=0)
    with pytest.raises(ConfigError, match="reset_noise"):
        BenchConfig(reset_noise=-1.0)
    with pytest.raises(ConfigError, match="'lqr'"):
        BenchConfig(controller_params={"lqr": {}})
    with pytest.raises(ConfigError, match="episode_logs"):
        BenchConfig(episode_logs="parquet")
    cfg = BenchConfig(controller_params={"mpc": {"horizon": 15}})
    assert cfg.params_of("mpc") == {"horizon": 15}
    assert cfg.params_of("smc") == DEFAULT_CONTROLLER_PARAMS["smc"]
    assert BenchConfig(reset_noise=0.01).reset_noise == 0.01  # run_configured seeds the reset
    assert cfg.params_of("classic") == {}
    json.dumps(cfg.to_dict())  # JSON-able


def test_episode_settings_change_with_what_matters() -> None:
    a = BenchConfig().episode_settings()
    assert BenchConfig(n_targets=3, seeds=(1, 2)).episode_settings() == a
    run = RunConfig().with_overrides(loop_duration=5.0)
    assert BenchConfig(run=run).episode_settings()["loop"] != a["loop"]
    noisy = RunConfig().with_overrides(disturbance=Scenario(noise_px=1.0, seed=5))
    b = BenchConfig(run=noisy).episode_settings()
    assert b["disturbance"]["noise_px"] == 1.0 and "seed" not in b["disturbance"]
    assert BenchConfig(run=RunConfig().with_overrides(seed=3)).episode_settings() != a


def test_the_preset_reaches_the_episodes_the_warm_up_and_the_timing() -> None:
    from shapeservo.bench.config import BENCH_ESTIMATORS
    from shapeservo.bench.worker import controller_run_config

    assert "preset" not in BenchConfig().episode_settings()  # default manifests unchanged
    paper = BenchConfig(run=RunConfig(preset="paper"))
    assert paper.episode_settings()["preset"] == "paper"
    for c in ("smc", "classic"):
        run = controller_run_config(paper, c)
        assert (run.preset, run.controller, run.estimator_name) == ("paper", c, BENCH_ESTIMATORS[c])
        assert dict(run.controller_params) == paper.params_of(c)
    assert controller_run_config(BenchConfig(), "smc").preset == "tuned"


def test_reset_noise_goes_into_the_episode_settings() -> None:
    w = BenchConfig(reset_noise=0.01).episode_settings()["world"]
    assert w["reset_noise"] == 0.01


def test_worker_records_an_exception_and_never_raises() -> None:
    spec = {
        "controller": "smc",
        "target_id": 0,
        "seed": 0,
        "target": {"centreline_px": [], "centreline_3d": [], "meta": {}},
        "settings": {**BenchConfig().episode_settings(), "features": "no-such-map"},
    }
    out = run_bench_episode(spec)
    r = out["record"]
    assert "ConfigError: unknown feature map 'no-such-map'" in r["error"]
    assert r["success"] is None and r["final_rms_px"] is None
    assert (r["controller"], r["target_id"], r["seed"]) == ("smc", 0, 0)
    assert out["files"] == {}


# --------------------------------------------------------------------------------- CLI


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--targets", "0"], "an integer in [1, 10000]"),
        (["--targets", "ten"], "an integer in [1, 10000]"),
        (["--targets", "100000000"], "an integer in [1, 10000]"),
        (["--workers", "0"], "an integer in [1, 1024]"),
        (["--executor", "dask"], "invalid choice"),
        (["--duration", "-1"], "positive number"),
    ],
)
def test_cli_rejects_bad_arguments(args, message, capsys, tmp_path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--out", str(tmp_path), *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_unknown_controller_is_a_clear_error(capsys, tmp_path) -> None:
    code = main(["bench", "--out", str(tmp_path / "b"), "--controllers", "smc,pid"])
    assert code == 2
    err = capsys.readouterr().err
    assert "unknown controller(s) ['pid']" in err and "smc-clip" in err
    assert not (tmp_path / "b").exists()  # failed before touching the disk


def test_episode_metrics_honour_the_hold_and_judge_3d_runs_in_mm() -> None:
    # an excursion to 91 px, then the very last step under 2 px: not a success with a hold
    err = [30.0, 1.0, 1.0, 1.0, 91.0, 1.5]
    v = u = np.zeros((len(err), 2))
    log = fake_log(err, v, u)
    assert episode_metrics(log, 40.0, 0.1, 2.0)["success"] is True  # no hold: last step
    m = episode_metrics(log, 40.0, 0.1, 2.0, hold_s=0.3)
    assert m["success"] is False and m["success_px"] is False
    assert m["time_to_converge_s"] is None
    ok = episode_metrics(fake_log([30.0, 1.0, 1.0, 1.0], v[:4], u[:4]), 40.0, 0.1, 2.0, hold_s=0.3)
    assert ok["success"] is True and ok["time_to_converge_s"] == pytest.approx(0.2)
    # fake_log's mm error is twice the px error: 2 mm at the end is under 5 mm, 20 px is not 2
    log3 = fake_log([30.0, 10.0, 1.0, 1.0, 1.0], np.zeros((5, 2)), np.zeros((5, 2)))
    m3 = episode_metrics(log3, 40.0, 0.1, 0.5, hold_s=0.2, converge_mm=5.0, metric="mm")
    assert m3["success"] is True and m3["success_mm"] is True and m3["success_px"] is False
    assert m3["success_metric"] == "mm" and m3["initial_rms_mm"] == pytest.approx(60.0)
    with pytest.raises(ValueError, match="metric"):
        episode_metrics(log3, 40.0, 0.1, 0.5, metric="cm")


def test_summary_counts_within_mm_with_a_proportion_interval() -> None:
    recs = [
        {"controller": "smc", "error": None, "success": s, "success_mm": m, "final_rms_mm": mm}
        for s, m, mm in [(True, True, 2.0), (True, False, 30.0), (False, False, 40.0)]
    ]
    row = summarise(recs, ["smc"])[0]
    assert row["success_rate"] == pytest.approx(2 / 3)
    assert row["success_mm_rate"] == pytest.approx(1 / 3)
    assert 0.0 <= row["success_mm_ci_low"] <= 1 / 3 <= row["success_mm_ci_high"] <= 1.0
    assert row["final_rms_mm_median"] == pytest.approx(30.0)


def test_cli_applies_the_configs_controller_params(tmp_path, monkeypatch, capsys) -> None:
    """``--config``'s [controller_params] reach its controller (they used to be ignored),
    and params for a controller the bench does not run are an error."""
    import shapeservo.bench.driver as driver

    seen = {}

    def fake_run_bench(cfg, out, **kw):
        seen["params"] = cfg.params_of("smc")
        raise SystemExit(0)

    monkeypatch.setattr(driver, "run_bench", fake_run_bench)
    conf = tmp_path / "k1.toml"
    conf.write_text("[controller_params]\nk1 = 1.5\n")
    with pytest.raises(SystemExit):
        main(["bench", "--out", str(tmp_path / "b"), "--config", str(conf), "--controllers", "smc"])
    assert seen["params"]["k1"] == 1.5
    code = main(
        ["bench", "--out", str(tmp_path / "c"), "--config", str(conf), "--controllers", "mpc"]
    )
    assert code == 2
    assert "controller_params for 'smc', which --controllers does not run (mpc)" in (
        capsys.readouterr().err
    )
