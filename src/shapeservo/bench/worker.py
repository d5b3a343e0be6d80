"""One benchmark episode in a worker process: its spec -> :class:`RunConfig` -> the record.

:func:`run_bench_episode` is the top-level function the local pool or Ray calls; it never
raises (an exception becomes an error record, see :func:`error_record`). The episode is
exactly what ``shapeservo run`` would run with the same configuration and target
(:func:`~shapeservo.episode.assemble.run_configured`).
"""

from __future__ import annotations

import gzip
import math
import os
import time
import traceback
from collections.abc import Mapping
from typing import Any

import shapeservo.sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)
from shapeservo.bench.metrics import (
    episode_metrics,
)
from shapeservo.bench.store import (
    json_safe,
)
from shapeservo.episode.explore_cache import ExploreCache
from shapeservo.episode.warmup import warm_up
from shapeservo.experiments.config import (
    RunConfig,
)
from shapeservo.perception.config import PerceptionConfig

__all__ = ["controller_run_config", "episode_run_config", "error_record", "run_bench_episode"]


def _base_record(spec: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "controller": spec["controller"],
        "target_id": int(spec["target_id"]),
        "seed": int(spec["seed"]),
        "error": None,
    }


#: Metric fields of a record (null in an error record).
METRIC_FIELDS = (
    "success",
    "success_metric",
    "success_px",
    "success_mm",
    "initial_rms_px",
    "final_rms_px",
    "initial_rms_mm",
    "final_rms_mm",
    "time_to_converge_s",
    "overshoot_px",
    "overshoot_pct",
    "saturated_fraction",
    "chattering",
    "limit_violations",
    "max_limit_violation",
    "step_time_us_median",
    "step_time_us_p99",
    "steps",
    "sim_time_s",
    "t_min_s",
    "t_conv_over_t_min",
    "event_t_s",
    "recovery_s",
    "stall_events",
    "cond_guard_events",
    "lyapunov_bound_holds",
)


def error_record(spec: Mapping[str, Any], message: str) -> dict[str, Any]:
    """The record of an episode that did not run: its key, ``error`` and null metrics."""
    rec = _base_record(spec)
    rec.update(dict.fromkeys(METRIC_FIELDS))
    rec["error"] = message or "unknown error"
    return {"record": rec, "files": {}}


def _log_path(spec: Mapping[str, Any]) -> str:
    return (
        f"episodes/{spec['controller']}/t{int(spec['target_id']):04d}_s{int(spec['seed'])}.csv.gz"
    )


def run_bench_episode(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Run one benchmark episode from its spec; never raises.

    Parameters
    ----------
    spec : mapping
        Made by :func:`make_specs`: ``controller``, ``target_id``, ``seed``, ``target``
        (arrays as lists), ``settings`` (:meth:`BenchConfig.episode_settings`) and
        ``episode_logs`` (``csv`` or ``none``).

    Returns
    -------
    dict
        ``record``: the flat JSON-able episode record (``error`` is null when it ran, else
        the last line of the traceback and the metrics are null); ``files``: relative path
        -> bytes to write under the results folder (the step log).
    """
    try:
        return _run_episode(spec)
    except BaseException as exc:  # recorded, never raised
        if isinstance(exc, KeyboardInterrupt | SystemExit):
            raise
        lines = traceback.format_exception_only(type(exc), exc)
        msg = lines[-1].strip() if lines else type(exc).__name__
        return error_record(spec, msg)


#: One exploration cache per folder and worker process (its memory outlives an episode).
_CACHES: dict[str, ExploreCache] = {}


def episode_run_config(spec: Mapping[str, Any]) -> RunConfig:
    """The :class:`RunConfig` of one benchmark episode (what ``shapeservo run`` would use)."""
    from shapeservo.experiments.scenario import Scenario
    from shapeservo.loop import LoopConfig
    from shapeservo.sim.config import WorldConfig
    from shapeservo.sim.depth_sensor import DepthSensorConfig

    st = spec["settings"]
    name = spec["controller"]
    est = st["estimators"][name]
    return RunConfig(
        world=None if st["world"] is None else WorldConfig.from_dict(st["world"]),
        world_factory=st.get("world_factory", "mujoco"),
        world_params=st.get("world_params", {}),
        loop=LoopConfig(**st["loop"]),
        controller=name,
        estimator=est["name"],
        features=st["features"],
        controller_params=st["controller_params"][name],
        estimator_params=est["params"],
        feature_params=st["feature_params"],
        seed=int(st["target_seed"]),
        target_min_rms_px=float(st["target_min_rms_px"]),
        target_max_rms_px=float(st["target_max_rms_px"]),
        disturbance=Scenario.from_dict({**st["disturbance"], "seed": int(spec["seed"])}),
        sensing=st.get("sensing", "auto"),
        depth_sensor=DepthSensorConfig.from_dict(st.get("depth_sensor", {})),
        perception=PerceptionConfig.from_dict(st.get("perception")),
        preset=st.get("preset", "tuned"),
    )


def controller_run_config(config: Any, controller: str) -> RunConfig:
    """The :class:`RunConfig` of ``controller``'s episodes in the benchmark ``config`` (a
    :class:`~shapeservo.bench.config.BenchConfig`): what its warm-up compiles and its
    timing times, from the same settings as the episodes themselves."""
    spec = {"controller": controller, "seed": 0, "settings": config.episode_settings()}
    return episode_run_config(spec)


def _run_episode(spec: Mapping[str, Any]) -> dict[str, Any]:
    from shapeservo.episode.assemble import run_configured
    from shapeservo.polyline import rms_distance
    from shapeservo.sim.targets import Target

    t_wall = time.perf_counter()
    cfg = episode_run_config(spec)
    tgt = spec["target"]
    target = Target(
        q=tgt["q"],
        centreline_px=tgt["centreline_px"],
        centreline_3d=tgt["centreline_3d"],
        camera=tgt["camera"],
        meta=tgt["meta"],
    )
    warm_up(cfg)  # compile before the clock of the episode starts
    kw: dict[str, Any] = {}
    if cfg.world is not None and cfg.world.reset_noise > 0:
        kw["reset_seed"] = int(spec["seed"])
    folder = spec.get("explore_cache")
    if folder:
        kw["explore_cache"] = _CACHES.setdefault(folder, ExploreCache(folder))
    ep, _ = run_configured(cfg, target=target, **kw)
    start_err = rms_distance(ep.start_px, ep.target_px)
    loop = cfg.loop
    s = ep.summary
    m = episode_metrics(
        ep.log,
        start_err,
        float(s["dt"]),
        float(loop.converge_px),
        hold_s=float(loop.hold_s),
        converge_mm=float(loop.converge_mm),
        metric=s.get("success_metric", "px"),
        target_q=tgt["q"],
        event_t=cfg.disturbance.camera_move_time,
    )
    rec = _base_record(spec)
    rec.update(m)
    rec.update(
        {
            "estimator": s["estimator_name"],
            "features": s["features"],
            "perfect_perception": bool(s["perfect_perception"]),
            "disturbance": s.get("disturbance"),
            "stopped_by": s["stopped_by"],
            "perception_failures": int(s["perception_failures"]),
            "controller_faults": int(s["controller_faults"]),
            "explore_s": float(s["explore_s"]),
            "target_rms_px_from_start": float(tgt["meta"].get("rms_px_from_start", math.nan)),
            "duration_s": float(loop.duration),
            "converge_px": float(loop.converge_px),
            "wall_s": time.perf_counter() - t_wall,
            "explore_wall_s": float(s["explore_wall_s"]),
            "explore_cached": bool(s.get("explore_cached", False)),
            "ms_per_step_median": dict(s["ms_per_step_median"]),
            "pid": os.getpid(),
            # what `run` reports of the safety rules, the Lyapunov check and the laws
            "stall_events": int(s.get("stall_events", 0)),
            "cond_guard_events": int(s.get("cond_guard_events", 0)),
            **{k: v for k, v in s.items() if k.startswith("lyapunov_")},
            "controller_stats": dict(s.get("controller_stats", {})),
            "estimator_stats": dict(s.get("estimator_stats", {})),
            "log": None,
        }
    )
    files: dict[str, bytes] = {}
    if spec.get("episode_logs", "csv") == "csv":
        rel = _log_path(spec)
        files[rel] = gzip.compress(ep.log.to_csv(index=False).encode("utf-8"), mtime=0)
        rec["log"] = rel
    return {"record": json_safe(rec), "files": files}
